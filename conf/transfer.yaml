# python experiments/transfer.py init_from=<surrogate.pt>: transfer of a pre-trained surrogate to another building.
# Simulates transfer.n_seasons seasons of a building whose parameter groups are scaled (transfer.scale) at
# transfer.city, writes them in the measured-data CSV schema (docs/measured-data.md) to the run folder, and
# scores on that data's test split the pre-trained surrogate as is, fine-tuned on it (data=measured, init_from)
# and trained from scratch on the same hours; writes transfer.json in the run folder.
defaults:
  - building: multi_apartment
  - network: default          # the district network building=network runs (env=network selects it)
  - valves: constant          # its substations' valves: constant | thermostatic
  - weather: synthetic
  - dataset: default          # its command settings make the exported seasons' commands
  - paths: default
  - substation: default
  - surrogate: lstm
  - data: measured            # the fine-tuning / from-scratch fits (its surrogate.fit block: small-data settings)
  - _self_

progress: true
num_threads: 1
resume: true                  # continue an interrupted fit of the same config from its checkpoint
init_from: ???                # the pre-trained surrogate.pt (python fit_surrogate.py prints its path)
transfer:
  n_seasons: 2                # seasons exported (hours split in time order by data.split)
  city: Beijing
  weather_seed_base: 900000000  # exported season i uses seed 9e8 + i: below the env's training pool (1e9),
                                # far from the dataset's [0, n_series) and the surrogate's holdout seeds
  scale: {envelope: 1.2, emitter: 0.8, capacity: 1.0}  # building.scale of the target: 20 % leakier, 20 % weaker emitter
