# Default launcher of `python train.py -m ...` (hydra-joblib-launcher): runs in parallel
# processes on this machine, one run per core (each run trains single-threaded).
defaults:
  - joblib
  - _self_
n_jobs: -1                  # all cores
backend: loky
