# Linear water curve Ts = clip(alpha + beta To), fitted by PSO minimising sum_t -r_t
# (paper, section 2.3) over one season per training city. Compose as
#   - baseline@baselines.water_curve: water_curve
name: water_curve
backend: physics            # physics (the strongest curve the true building allows) | surrogate
seasons:
  cities: train
  seeds: [1000000000]         # every city with every seed (or one seed per city if as many)
bounds:                     # PSO search box
  alpha: [20.0, 60.0]       # C, Ts at To = 0 C
  beta: [-2.0, 0.5]         # K of Ts per K of To
pso:
  n_particles: 16
  n_iterations: 20
  inertia: 0.72
  cognitive: 1.49
  social: 1.49
  max_velocity: 0.5         # fraction of the box width per iteration
  seed: 0
