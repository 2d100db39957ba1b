# python simulate.py: build (or reuse) the simulated dataset and write dataset_summary.json.
defaults:
  - building: multi_apartment
  - network: default          # the district network building=network runs (env=network selects it)
  - valves: constant          # its substations' valves: constant | thermostatic
  - weather: synthetic
  - dataset: default
  - paths: default
  - substation: default
  - _self_

progress: true
force: false                # rebuild even when the cached dataset exists
