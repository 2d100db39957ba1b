# PID on the indoor-temperature error (target - mean of the occupied apartments), output Ts,
# anti-windup by conditional integration; gains tuned by the same batched PSO. Compose as
#   - baseline@baselines.pid: pid
defaults:
  - pso: default
  - _self_

_target_: torchdh.baselines.PID
name: pid
model: physics              # the model it is fitted on: physics | surrogate
measurement: mean           # mean | min | median over the rooms of the signal
signal: indoor_temp         # what it measures: indoor_temp (every room) | sentinel_temp (a network's measured buildings)
feedforward: water_curve    # water_curve: Ts = fitted curve + PID trim | constant: Ts = bias + PID
seasons:
  cities: train
  seeds: ["${env.seasons.seed_start}"]  # the training pool's first seed
bounds:
  kp: [0.0, 50.0]           # K of Ts per K of error
  ki: [0.0, 5.0]            # K of Ts per K h of integrated error
  kd: [0.0, 100.0]          # K of Ts per K of error change in one hour
  bias: ["${substation.supply_temp_min}", "${substation.supply_temp_max}"]  # C (feedforward: constant only)
pso:
  seed: 1
