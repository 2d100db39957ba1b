# The network surrogate's training data: simulated seasons of the district network (env=network selects this
# option) under random plant commands, as the building's dataset (conf/dataset/default.yaml) but with a radiator
# network's supply temperatures and fewer seasons (one network season costs about 40 building seasons).
defaults:
  - default
  - _self_
n_series: 320               # seasons (80 % train); the building's 1,373 would take hours to simulate here
chunk_size: 32
command:
  curve_level: [45.0, 75.0]         # C: Ts of the random water curve at To = 0 (the design curve: ~60 C)
  curve_slope: [-2.4, -0.6]         # K/K: its slope vs the (6-h smoothed) outdoor temperature
  excursion_std: 4.0                # K: slow random excursion (AR(1)) around the curve
  step_std: 6.0                     # K: size of the random set-point steps
