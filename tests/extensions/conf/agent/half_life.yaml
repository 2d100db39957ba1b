# Agent 1 with an epsilon that halves its distance to eps_end every half_life of the run's frames
# (tests/extensions/half_life_dqn.py).
defaults:
  - incremental
  - _self_
name: half_life
_target_: half_life_dqn.HalfLifeDQN
exploration:
  half_life: 0.1            # share of the run's frames
