# The training pool's weather apart from the fit and test weather (`weather=`): cold spells with clear
# skies (conf/weather/coupled.yaml). The dataset, the surrogate, the baseline fits and the test seasons
# keep `weather`, so the agent is compared on the same test case and nothing is refitted.
#   python train.py train.weather=coupled
defaults:
  - /weather/coupled@_here_
  - _self_
