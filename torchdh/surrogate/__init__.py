"""LSTM surrogate of the building (paper, section 2.2); see docs/ARCHITECTURE.md.

- :class:`Surrogate` / :func:`load_surrogate`: the model and its one-file checkpoint; windowed
  (:meth:`Surrogate.predict_window`) and streaming (:meth:`Surrogate.step`) modes, :meth:`Surrogate.as_module` for a
  ``tensordict.nn.TensorDictModule``.
- :func:`fit` / :func:`evaluate_windowed` / :func:`evaluate_streaming`: training and scoring.
- :func:`torchdh.surrogate.api.load_or_fit_surrogate`: the cached checkpoint for a config (fits it when missing).
- :mod:`torchdh.surrogate.holdout`: the fit's error on simulated seasons of a held-out city (Yuncheng).
- :mod:`torchdh.surrogate.measured`: CSV schema and loader for measured substation data.
"""

from torchdh.surrogate.features import OUTPUT_KEYS, Normalizer, build_features, feature_names_for, input_keys_for
from torchdh.surrogate.model import Surrogate, load_surrogate
from torchdh.surrogate.scoring import ErrorStats, evaluate_streaming, evaluate_windowed
from torchdh.surrogate.sequences import SequenceData
from torchdh.surrogate.train import FitResult, TrainingInterrupted, fit

__all__ = [
    "OUTPUT_KEYS",
    "ErrorStats",
    "FitResult",
    "Normalizer",
    "SequenceData",
    "Surrogate",
    "TrainingInterrupted",
    "build_features",
    "evaluate_streaming",
    "evaluate_windowed",
    "feature_names_for",
    "fit",
    "input_keys_for",
    "load_surrogate",
]
