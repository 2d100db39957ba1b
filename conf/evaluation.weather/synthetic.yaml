# The evaluation's weather, apart from the fit weather (`weather=`): the synthetic generator, e.g. another
# season window (evaluation.weather.start="12-15"). The cached artifacts run on it unchanged.
defaults:
  - /weather/synthetic@_here_
  - _self_
