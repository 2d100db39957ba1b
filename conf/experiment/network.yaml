# @package _global_
# The district network's baselines: the design curve, the PSO-fitted water curve and the PID on the measured
# buildings, on 20 test seasons (docs/results.md, "The district network"):
#   python evaluate.py +experiment=network                         # valves=constant (manually balanced)
#   python evaluate.py +experiment=network valves=thermostatic
#   python train.py experiment=network valves=thermostatic 'train.seeds=[0,1,2]' train.compile=true  # Agent 1 on
#       the network surrogate (fit_surrogate.py building=network substation=heat_station dataset=network ...)
#   python train.py experiment=network train.model=physics          # an agent trained on the physics network
# The fits' swarm sizes and the PID's measured buildings come with env=network (conf/env/network.yaml).
defaults:
  - /baseline@baselines.design_curve: design_curve
  - override /env: network
  - _self_

policies: [design_curve, water_curve, pid]
evaluation:
  models: physics           # the policies run on the physics network (the surrogate is what agents train on)
  frontier:                 # the design curve runs up to ~6 K warmer indoors: a wider span of shifts
    shifts: [-4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0, 8.0, 12.0]
