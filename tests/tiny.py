"""Small configurations shared by the tests (Hydra override lists).

The suite must stay fast: short seasons and a tiny surrogate fitted on a tiny dataset. The
tiny surrogate's quality does not matter where it is used, only the plumbing; the real
accuracy is measured by `python fit_surrogate.py` (README).
"""

#: A surrogate fitted in seconds on 6 simulated seasons (cached once per test session).
TINY_SURROGATE = [
    "dataset.n_series=6",
    "dataset.chunk_size=6",
    "surrogate.fit.max_epochs=1",
    "surrogate.fit.steps_per_epoch=5",
    "surrogate.fit.seq_len=160",
    "surrogate.fit.batch_size=8",
    "surrogate.fit.val_windows=32",
]
