"""torchdh: a TorchRL framework for district-heating supply-temperature control.

Subpackages: ``weather`` (city registry, synthetic seasons, EPW reader), ``building``
(detailed batched RC model of the substation's building), ``data`` (simulated datasets),
``surrogate`` (LSTM surrogate), ``envs`` (TorchRL environment and transforms),
``baselines`` (water curve, PID, PSO), ``agents`` (DQN), ``metrics``.
"""

__version__ = "0.1.0"
