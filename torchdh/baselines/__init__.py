"""Baseline controllers as TorchRL policies: the PSO-fitted water curve and PID, and model-predictive control.

Each is a :class:`Controller` chosen by the ``_target_`` of its config node ``baselines.<name>``.
"""

from torchdh.baselines.controller import Controller, controller_names, make_controller
from torchdh.baselines.fit import PID, DesignCurve, WaterCurve, episode_cost
from torchdh.baselines.mpc import MPC
from torchdh.baselines.policies import MEASUREMENTS, PID_STATE_KEYS, PIDPolicy, WaterCurvePolicy
from torchdh.baselines.pso import PSOResult, particle_swarm

__all__ = [
    "MEASUREMENTS",
    "MPC",
    "PID",
    "PID_STATE_KEYS",
    "Controller",
    "PIDPolicy",
    "PSOResult",
    "DesignCurve",
    "WaterCurve",
    "WaterCurvePolicy",
    "controller_names",
    "episode_cost",
    "make_controller",
    "particle_swarm",
]
