# python fit_surrogate.py: fit (or reuse the cached) LSTM surrogate, write surrogate.json.
# Speed vs the detailed model: python benchmarks/bench_surrogate.py.
defaults:
  - building: multi_apartment
  - network: default          # the district network building=network runs (env=network selects it)
  - valves: constant          # its substations' valves: constant | thermostatic
  - weather: synthetic
  - dataset: default
  - paths: default
  - substation: default
  - surrogate: lstm
  - data: simulated
  - _self_

progress: true
num_threads: 1              # 2 threads: 1.5x faster on an idle machine, 10-30x slower when the 2 cores are shared (docs/results.md)
resume: true                # continue an interrupted fit of the same config from its checkpoint
force: false                # refit even when the cached surrogate exists
init_from: null             # a surrogate.pt to fine-tune (keeps its normalisation)
