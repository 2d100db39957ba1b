"""The supply-temperature facts shared by the environment and every policy (a leaf module).

- :data:`SETPOINT_KEY`: the TensorDict key a policy (or an action transform) writes and the base
  environment reads: the supply temperature to apply this hour, C.
- :func:`water_curve`: the linear heating curve ``clip(alpha + beta * To, low, high)``, C, used
  by the warm-up hours, the residual agent's ``Tb(To)`` and the water-curve baseline.
- :func:`limit_setpoint`: the ramp and bounds limits on a setpoint, C, as the deployed shield
  applies them (and the environment, for every policy).
"""

from __future__ import annotations

import torch

__all__ = ["SETPOINT_KEY", "limit_setpoint", "water_curve"]

#: Key the base environment reads: the supply temperature to apply this hour, C.
SETPOINT_KEY = "supply_temp_setpoint"


def water_curve(
    outdoor_temp: torch.Tensor,
    alpha: float | torch.Tensor,
    beta: float | torch.Tensor,
    low: float,
    high: float,
) -> torch.Tensor:
    """The linear water curve ``clip(alpha + beta * To, low, high)``, C (To in C, beta in K/K)."""
    return (alpha + beta * outdoor_temp).clamp(low, high)


def limit_setpoint(
    setpoint: torch.Tensor, previous: torch.Tensor, low: float, high: float, max_ramp: float | None
) -> torch.Tensor:
    """The setpoint within ``max_ramp`` of ``previous``, then within ``[low, high]``, C.

    Args:
        setpoint: the proposed supply temperature, C, any shape.
        previous: the setpoint of the period before, C, broadcast against ``setpoint``; where it
            is not finite (no setpoint yet) only the bounds apply.
        low, high: the bounds, C.
        max_ramp: the largest change per period, K (>= 0), or None for no ramp limit.

    The ramp comes first and the bounds last, so the result is always inside the bounds, also
    when ``previous`` lies more than ``max_ramp`` outside them (the result is then the nearer
    bound). This is the value of the shield's order, bounds, then ramp, then bounds again:
    clamping to the bounds before the ramp as well changes nothing. NaN setpoints stay NaN.
    """
    if max_ramp is not None:
        if max_ramp < 0:
            raise ValueError(f"max_ramp must be >= 0 K or None, got {max_ramp}")
        known = torch.isfinite(previous)
        setpoint = torch.clamp(
            setpoint,
            torch.where(known, previous - max_ramp, -torch.inf),
            torch.where(known, previous + max_ramp, torch.inf),
        )
    return setpoint.clamp(low, high)
