# @package _global_
# Fine-tune (init_from=<surrogate.pt>) or train on measured substation data: one CSV in the
# schema of docs/measured-data.md.  python fit_surrogate.py data=measured data.path=... init_from=...
data:
  kind: measured
  path: ???                 # the CSV file
  site:                     # the building's location: solar angles are computed from it (pvlib)
    latitude: 39.80         # deg North (default: Beijing's WMO station)
    longitude: 116.47       # deg East
    elevation: 32.0         # m
    utc_offset: 8           # h east of UTC; naive timestamps are read in this zone
  on_gap: split             # split: cut into contiguous segments at timestamp gaps (logged) | error
  min_segment_hours: 120    # shorter contiguous stretches are dropped (logged)
  split: [0.4, 0.1, 0.5]    # train / val / test fractions of the hours, in time order
# Small data: fewer, smaller steps; a lower learning rate suits fine-tuning.
surrogate:
  fit:
    batch_size: 32
    lr: 1.0e-3
    max_epochs: 30
    steps_per_epoch: 40
    patience: 6
    max_train_seconds: 600
