# Linear water curve Ts = clip(alpha + beta To), fitted by PSO minimising sum_t -r_t
# (paper, section 2.3) over one season per training city. Compose as
#   - baseline@baselines.water_curve: water_curve
defaults:
  - pso: default
  - _self_

_target_: torchdh.baselines.WaterCurve
name: water_curve
model: physics              # the model it is fitted on: physics (the strongest curve the true building allows) | surrogate
seasons:
  cities: train
  seeds: ["${env.seasons.seed_start}"]  # the training pool's first seed; every city with every seed (or one per city if as many)
bounds:                     # PSO search box
  alpha: [20.0, 60.0]       # C, Ts at To = 0 C
  beta: [-2.0, 0.5]         # K of Ts per K of To
pso:
  seed: 0
