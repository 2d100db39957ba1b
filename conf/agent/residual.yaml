# Agent 2 (paper): the action corrects the water curve, Ts_t = Tb(To_t) + a, a in env.action_offsets.
defaults:
  - _dqn_base
  - _self_
name: residual
action_mode: residual
