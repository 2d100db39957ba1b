# @package _global_
# Table 1 (district heat, flat price, reward=constant, the paper's setting): both DQN agents x seeds 0, 1, 2, each
# agent's seeds trained together in one process (vectorised, compiled), then evaluated with the water curve and
# the PID on 20 Yuncheng test seasons, on the detailed building and the surrogate.
#   python train.py -m experiment=table1
#   python summarize.py outputs/sweeps/table1
train:
  seeds: [0, 1, 2]
  compile: true
hydra:
  sweep:
    dir: outputs/sweeps/table1
  sweeper:
    params:
      agent: incremental,residual
