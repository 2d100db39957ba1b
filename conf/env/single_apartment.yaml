# @package _global_
# The paper's first experiment: one apartment (building=single_apartment), same environment.
defaults:
  - multi_apartment@env
  - override /building: single_apartment

env:
  name: single_apartment
