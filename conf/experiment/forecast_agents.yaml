# @package _global_
# Agents 1 and 2 with the medium-error 24 h forecast's summary in their state (district heat, reward=constant),
# seeds 0, 1, 2 trained together (vectorised, compiled), evaluated on 20 Yuncheng seasons.
#   python train.py -m experiment=forecast_agents
#   python summarize.py outputs/sweeps/forecast_agents
# On the heat pump's bill: add reward=comfort_cost plant=heat_pump tariff=time_of_use
# hydra.sweep.dir=outputs/sweeps/forecast_agents_heat_pump.
defaults:
  - table1
  - override /forecast: medium

agent:
  observe_forecast: true
hydra:
  sweep:
    dir: outputs/sweeps/forecast_agents
