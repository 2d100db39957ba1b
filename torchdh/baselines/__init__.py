"""Baseline controllers as TorchRL policies: the PSO-fitted water curve and PID, and model-predictive control."""

from torchdh.baselines.fit import (
    BASELINES,
    FITTED_BASELINES,
    baseline_config,
    episode_cost,
    fit_baseline,
    fit_pid,
    fit_water_curve,
    make_baseline_policy,
)
from torchdh.baselines.policies import MEASUREMENTS, PID_STATE_KEYS, PIDPolicy, WaterCurvePolicy
from torchdh.baselines.pso import PSOResult, particle_swarm

__all__ = [
    "BASELINES",
    "FITTED_BASELINES",
    "MEASUREMENTS",
    "PID_STATE_KEYS",
    "PIDPolicy",
    "PSOResult",
    "WaterCurvePolicy",
    "baseline_config",
    "episode_cost",
    "fit_baseline",
    "fit_pid",
    "fit_water_curve",
    "make_baseline_policy",
    "particle_swarm",
]
