# @package _global_
# The continuous agents (TD3, DDPG: residual offsets in [-3, 3] K), one process per seed, 100 training episodes
# (a third of the DQNs' 300), district heat, reward=constant, evaluated on 20 Yuncheng seasons.
#   python train.py -m experiment=continuous_agents
#   python summarize.py outputs/sweeps/continuous_agents
train:
  episodes: 100
hydra:
  sweep:
    dir: outputs/sweeps/continuous_agents
  sweeper:
    params:
      agent: td3,ddpg
      seed: 0,1,2
