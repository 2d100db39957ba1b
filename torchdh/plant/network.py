"""The distribution pipes between the plant and the substation, and the plant they make with a source.

``DistributionPipe``: a supply and a return pipe of ``length`` m each, buried in ground at ``ground_temp`` C, each
losing ``u`` W per metre and kelvin above the ground (the linear heat loss coefficient of a pre-insulated pipe;
``../shared/notes/control-levers.md``, section 3): ``loss = length * u * ((Ts - Tg) + (Tr - Tg))`` W. The plant makes up
the loss, so the water reaches the substation at the supply temperature asked for, and the heat produced is the
building's heat (never negative: no plant buys heat back) plus the loss, hour by hour (``Plant.hourly``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch

from torchdh.plant.sources import HeatSource, make_source

__all__ = ["DistributionPipe", "Plant"]


class DistributionPipe:
    """Two buried pipes (supply and return) of ``length`` m, ``u`` W/(m K) each, in ground at ``ground_temp`` C."""

    def __init__(self, length: float, u: float, ground_temp: float):
        if length < 0 or u < 0:
            raise ValueError(f"plant.pipe: length and u must be >= 0, got {length} m, {u} W/(m K)")
        self.length, self.u, self.ground_temp = float(length), float(u), float(ground_temp)

    def loss(self, supply_temp: torch.Tensor, return_temp: torch.Tensor) -> torch.Tensor:
        """Heat lost by both pipes, W (>= 0)."""
        supply = torch.as_tensor(supply_temp, dtype=torch.float64)
        back = torch.as_tensor(return_temp, dtype=torch.float64)
        excess = (supply - self.ground_temp).clamp(min=0.0) + (back - self.ground_temp).clamp(min=0.0)
        return self.length * self.u * excess


class Plant:
    """A heat source and (optionally) the pipes to the substation: heat delivered -> final energy bought."""

    def __init__(self, source: HeatSource, pipe: DistributionPipe | None = None):
        self.source, self.pipe = source, pipe

    @property
    def carrier(self) -> str:
        return self.source.carrier

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> Plant:
        """From a ``plant`` config node: ``source`` (``kind`` and its parameters) and ``pipe`` (or null)."""
        pipe = cfg.get("pipe")
        return cls(make_source(cfg["source"]), None if pipe is None else DistributionPipe(**dict(pipe)))

    def hourly(
        self, delivered: torch.Tensor, supply_temp: torch.Tensor, return_temp: torch.Tensor, outdoor_temp: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Per hour, W: ``delivered`` (to the building), ``loss`` (the pipes), ``produced`` = their sum, ``final``."""
        delivered = torch.as_tensor(delivered, dtype=torch.float64)
        loss = torch.zeros_like(delivered) if self.pipe is None else self.pipe.loss(supply_temp, return_temp)
        produced = delivered.clamp(min=0.0) + loss
        final = self.source.final_power(produced, supply_temp, return_temp, outdoor_temp)
        return {"delivered": delivered, "loss": loss, "produced": produced, "final": final}
