# @package _global_
# Agents 1 and 2 trained for the bill (reward=comfort_cost, cost weight 1) on an air-source heat pump with
# time-of-use prices; the curve and the PID fitted on the same reward. Seeds 0, 1, 2 per agent in one process.
#   python train.py -m experiment=heat_pump_cost
#   python summarize.py outputs/sweeps/heat_pump_cost
defaults:
  - table1
  - override /reward: comfort_cost
  - override /plant: heat_pump
  - override /tariff: time_of_use

hydra:
  sweep:
    dir: outputs/sweeps/heat_pump_cost
