# The training pool's weather apart from the fit and test weather (`weather=`): the synthetic generator
# with other settings, e.g. another season window (train.weather.start="12-15"). Nothing is refitted.
defaults:
  - /weather/synthetic@_here_
  - _self_
