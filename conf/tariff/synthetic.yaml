# A synthetic electricity price for experiments: the flat price times (1 + daily cosine + weekly step).
defaults:
  - flat
  - _self_
kind: synthetic
shape:
  daily_amplitude: 0.35     # relative, peak at peak_hour
  peak_hour: 18
  weekly_amplitude: 0.1     # relative: weekends lower, weekdays slightly higher
