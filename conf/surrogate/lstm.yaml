# The LSTM surrogate (paper, section 2.2): 2 LSTM layers of 32 units, 120-hour window.
hidden_size: 32
num_layers: 2
window: 120                 # h: windowed mode reads hours t-119..t (torchdh.constants.SURROGATE_WINDOW)
use_facade_irradiance: true # also read the 4 facade irradiances (weather key facade_irradiance)
fit:
  seed: 0
  batch_size: 64            # sequences per step
  seq_len: 240              # h per training sequence, each from a fresh LSTM state ...
  burn_in: 119              # ... scored on hours >= 119 (the first scored hour = the windowed case)
  early_weight: 3.0         # hour k after the burn-in weighs 1 + early_weight * exp(-k / early_hours):
  early_hours: 24.0         #   short-context hours (the windowed case) count more
  lr: 3.0e-3                # Adam, cosine decay to lr * lr_final_fraction over max_epochs
  lr_final_fraction: 0.03
  weight_decay: 0.0
  grad_clip: 1.0
  loss: mse                 # on normalised outputs: mse | l1 | huber
  max_epochs: 30
  steps_per_epoch: 350      # an "epoch" = this many batches, then validation + checkpoint
  patience: 8               # epochs without a better validation metric before stopping
  val_windows: 4096         # windowed validation on this fixed sample of val windows
  select_on: mean           # model selection on val MAE: window | stream | mean | max
  max_train_seconds: null   # s, optional wall-clock cap; null: the fit stops on epochs alone, so it does not depend on machine load (1020 stopped a loaded-machine fit at 24 of 30 epochs)
  fit_normalization: true   # fit input/output normalisation on the train split (fine-tuning keeps the pre-trained one)
eval:
  test_window_stride: 1     # score every test (and holdout) window (1) or every k-th
  holdout:                  # after the fit, score the surrogate on simulated seasons of one city (metrics holdout_*)
    city: Yuncheng          #   the paper's test city: unseen with dataset.cities=train, in-distribution with all
    seasons: 8              #   seasons scored whole, windowed and streaming (0: off)
    weather_seed_base: 800000000  # seeds 8e8 + i: below the env's training pool (1e9), far from the dataset's
                                  # [0, n_series) and from experiments/transfer.py's 9e8 + i
