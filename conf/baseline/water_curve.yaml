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
bounds: ${substation.curve_box}  # PSO search box: alpha C (Ts at To = 0 C), beta K/K (conf/substation)
pso:
  seed: 0
