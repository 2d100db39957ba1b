# The evaluation's weather, apart from the weather the artifacts were fitted on (`weather=`): EPW files.
#   python evaluate.py evaluation.weather=epw evaluation.weather.files.Beijing=F.epw evaluation.city=Beijing
# The cached baselines, surrogate and agents run on it unchanged: nothing is refitted.
defaults:
  - /weather/epw@_here_
  - _self_
