# r = -sum_j |Tin_j - target|, target 17 C at night and 18 C by day (paper, section 3).
defaults:
  - constant               # its terms (the comfort term)
  - _self_
name: two_level
comfort: absolute          # absolute: -sum_j |err| (paper, eq. 1; centres the median) | squared: -sum_j err^2 (the mean)
day_target: 18.0
night_target: 17.0
day_start_hour: 6          # clock hours [day_start_hour, day_end_hour) use day_target
day_end_hour: 22
