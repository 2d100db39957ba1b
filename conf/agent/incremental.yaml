# Agent 1 (paper): the action is an increment, Ts_t = Ts_{t-1} + a, a in env.action_offsets.
defaults:
  - _dqn_base
  - _self_
name: incremental
action_mode: incremental
