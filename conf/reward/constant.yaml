# r = -sum_j |Tin_j - target|, target constant at 18 C (paper, Table 1).
name: constant
comfort: absolute          # absolute: -sum_j |err| (paper, eq. 1; centres the median) | squared: -sum_j err^2 (the mean)
day_target: 18.0
night_target: 18.0
day_start_hour: 0          # clock hours [day_start_hour, day_end_hour) use day_target
day_end_hour: 24
# The reward is -sum_k weight_k x penalty_k of these terms (torchdh.envs.transforms.RewardTerm, each built by its
# _target_); the env and the MPC's objective sum the same terms. Add one (docs/extending.md, "A reward term"):
#   python evaluate.py '+reward.terms.NAME={_target_: module.Class, weight: 0.5}'
terms:
  comfort:
    _target_: torchdh.envs.transforms.ComfortTerm
    kind: ${reward.comfort}
