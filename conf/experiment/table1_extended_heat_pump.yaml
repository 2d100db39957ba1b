# @package _global_
# The README's headline table, heat-pump half: the same sweep on an air-source heat pump billed at time-of-use
# prices, the agents trained (and the curve and the PID fitted) on reward=comfort_cost. Commands: table1_extended.
defaults:
  - table1_extended
  - override /reward: comfort_cost
  - override /plant: heat_pump
  - override /tariff: time_of_use
