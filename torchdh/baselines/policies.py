"""Baseline controllers as TorchRL policies (TensorDict modules).

Both write the absolute supply temperature ``supply_temp_setpoint`` [*B, 1] C, so they run on an environment built with
``action_mode="absolute"`` (no action transform), in the same ``env.rollout(policy=...)`` / collector code as the
agents. Parameters may be scalars or one value per environment row ([B]), which is how the PSO evaluates a whole swarm
at once.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer

from torchdh.supply import SETPOINT_KEY, water_curve

__all__ = ["WaterCurvePolicy", "PIDPolicy", "PID_STATE_KEYS", "MEASUREMENTS"]

PID_STATE_KEYS = ("pid_integral", "pid_prev_error", "pid_started")
MEASUREMENTS = ("mean", "min", "median")


def _column(value: float | torch.Tensor) -> torch.Tensor:
    """A scalar stays 0-d; a [B] vector becomes [B, 1] to broadcast against [B, 1] keys."""
    t = torch.as_tensor(value, dtype=torch.float32)
    return t.reshape(-1, 1) if t.ndim >= 1 else t


class WaterCurvePolicy(TensorDictModuleBase):
    """``Ts = clip(alpha + beta * To, low, high)``: the water curve (paper, section 2.3)."""

    def __init__(self, alpha: float | torch.Tensor, beta: float | torch.Tensor, low: float, high: float):
        super().__init__()
        self.in_keys = ["outdoor_temp"]
        self.out_keys = [SETPOINT_KEY]
        self.alpha, self.beta = _column(alpha), _column(beta)
        self.low, self.high = float(low), float(high)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        setpoint = water_curve(tensordict["outdoor_temp"], self.alpha, self.beta, self.low, self.high)
        tensordict.set(SETPOINT_KEY, setpoint)
        return tensordict


class PIDPolicy(TensorDictModuleBase):
    """PID on the indoor-temperature error, output the supply temperature.

    Measurement: ``measurement`` over the rooms of ``signal`` (``indoor_temp``: default the *mean* of the 11 occupied
    apartments, the substation-level signal a district controller sees; on a network ``sentinel_temp``, the few
    buildings it measures); error ``e_t = target_t - y_t`` with ``target_temp`` from the reward transform.

    ``Ts_t = clip(ff_t + kp e_t + ki I_t + kd (e_t - e_{t-1}), low, high)``, with the feed-forward ``ff_t`` the water
    curve ``alpha + beta To_t`` (``curve``) or a constant ``bias``; ``I_t = I_{t-1} + e_t`` (K h). Anti-windup by
    conditional integration: the integral is frozen in an hour where the output saturates and the error pushes further
    into the saturation. The derivative is 0 on the first step of an episode.

    The controller state (``pid_integral``, ``pid_prev_error``, ``pid_started``) travels in the TensorDict; append
    :meth:`primer` to the environment so that it is zeroed at reset (partial resets included) and carried from step to
    step.
    """

    def __init__(
        self,
        kp: float | torch.Tensor,
        ki: float | torch.Tensor,
        kd: float | torch.Tensor,
        *,
        low: float,
        high: float,
        curve: tuple[float, float] | None = None,
        bias: float | torch.Tensor | None = None,
        measurement: str = "mean",
        signal: str = "indoor_temp",
    ):
        super().__init__()
        if (curve is None) == (bias is None):
            raise ValueError("give exactly one feed-forward: curve=(alpha, beta) or bias=Ts0")
        if measurement not in MEASUREMENTS:
            raise ValueError(f"measurement must be one of {MEASUREMENTS}, got {measurement!r}")
        self.kp, self.ki, self.kd = _column(kp), _column(ki), _column(kd)
        self.curve = None if curve is None else (float(curve[0]), float(curve[1]))
        self.bias = None if bias is None else _column(bias)
        self.low, self.high = float(low), float(high)
        self.measurement = measurement
        self.signal = signal
        self.in_keys = [signal, "target_temp", "outdoor_temp", *PID_STATE_KEYS]
        self.out_keys = [SETPOINT_KEY, *PID_STATE_KEYS]

    @staticmethod
    def primer() -> TensorDictPrimer:
        """The transform that adds the zeroed controller state to the environment."""
        spec = Composite({k: Unbounded(shape=(1,), dtype=torch.float32) for k in PID_STATE_KEYS})
        return TensorDictPrimer(spec, default_value=0.0, expand_specs=True)

    def _measure(self, indoor: torch.Tensor) -> torch.Tensor:
        if self.measurement == "mean":
            return indoor.mean(-1, keepdim=True)
        if self.measurement == "min":
            return indoor.amin(-1, keepdim=True)
        return indoor.median(-1, keepdim=True).values

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        error = tensordict["target_temp"] - self._measure(tensordict[self.signal])
        integral = tensordict["pid_integral"]
        started = tensordict["pid_started"]
        derivative = (error - tensordict["pid_prev_error"]) * started
        if self.curve is not None:
            feedforward = self.curve[0] + self.curve[1] * tensordict["outdoor_temp"]
        else:
            feedforward = self.bias.expand_as(error)
        candidate = integral + error
        raw = feedforward + self.kp * error + self.ki * candidate + self.kd * derivative
        windup = ((raw > self.high) & (error > 0)) | ((raw < self.low) & (error < 0))
        integral = torch.where(windup, integral, candidate)
        out = feedforward + self.kp * error + self.ki * integral + self.kd * derivative
        tensordict.set(SETPOINT_KEY, out.clamp(self.low, self.high))
        tensordict.set("pid_integral", integral)
        tensordict.set("pid_prev_error", error)
        tensordict.set("pid_started", torch.ones_like(started))
        return tensordict
