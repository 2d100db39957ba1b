# PID on the indoor-temperature error (target - mean of the occupied apartments), output Ts,
# anti-windup by conditional integration; gains tuned by the same batched PSO. Compose as
#   - baseline@baselines.pid: pid
name: pid
backend: physics            # physics | surrogate
measurement: mean           # mean | min | median over the rooms of indoor_temp
feedforward: water_curve    # water_curve: Ts = fitted curve + PID trim | constant: Ts = bias + PID
seasons:
  cities: train
  seeds: [1000000000]
bounds:
  kp: [0.0, 50.0]           # K of Ts per K of error
  ki: [0.0, 5.0]            # K of Ts per K h of integrated error
  kd: [0.0, 100.0]          # K of Ts per K of error change in one hour
  bias: [20.0, 50.0]        # C (feedforward: constant only)
pso:
  n_particles: 16
  n_iterations: 20
  inertia: 0.72
  cognitive: 1.49
  social: 1.49
  max_velocity: 0.5
  seed: 1
