"""The supply-temperature facts shared by the environment and every policy (a leaf module).

- :data:`SETPOINT_KEY`: the TensorDict key a policy (or an action transform) writes and the base
  environment reads: the supply temperature to apply this hour, C.
- :func:`water_curve`: the linear heating curve ``clip(alpha + beta * To, low, high)``, C, used
  by the warm-up hours, the residual agent's ``Tb(To)`` and the water-curve baseline.
"""

from __future__ import annotations

import torch

__all__ = ["SETPOINT_KEY", "water_curve"]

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
