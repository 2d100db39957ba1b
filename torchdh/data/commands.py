"""Random substation commands for the simulated dataset.

A command is what an operator (or an agent) could plausibly send: a random linear water curve
on the smoothed outdoor temperature, plus a slow AR(1) excursion, plus random set-point steps
at Poisson times, under the substation's ramp limit, clipped to the supply range. Over many
seasons this covers [20, 50] C with realistic dynamics (not white noise). The mass flow is
constant per season (the paper keeps the flow constant), drawn uniformly from a range.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch

from torchdh.utils.io import to_plain


@dataclass(frozen=True)
class CommandDraws:
    """The random numbers behind the commands of N seasons (drawn once, reproducibly)."""

    level: torch.Tensor  # [N] C at To = 0
    slope: torch.Tensor  # [N] K/K
    excursion_noise: torch.Tensor  # [N, T] standard normal
    step_events: torch.Tensor  # [N, T] bool, a set-point step starts at this hour
    step_sizes: torch.Tensor  # [N, T] K
    mass_flow: torch.Tensor  # [N] kg/s

    def __getitem__(self, index: slice) -> CommandDraws:
        return CommandDraws(*(getattr(self, f)[index] for f in self.__dataclass_fields__))


def _range(cfg: Mapping[str, Any], key: str) -> tuple[float, float]:
    lo, hi = (float(v) for v in cfg[key])
    if not lo <= hi:
        raise ValueError(f"dataset.command.{key} must be [min, max] with min <= max, got {[lo, hi]}")
    return lo, hi


def draw_commands(
    cfg: Mapping[str, Any], n_series: int, n_hours: int, generator: torch.Generator, nominal_mass_flow: float
) -> CommandDraws:
    """Draw the random parts of ``n_series`` commands from ``dataset.command``; the season flows are
    ``mass_flow_factor`` times the building's nominal flow (kg/s)."""
    cfg = to_plain(cfg)
    lo, hi = _range(cfg, "curve_level")
    slo, shi = _range(cfg, "curve_slope")
    flo, fhi = (f * float(nominal_mass_flow) for f in _range(cfg, "mass_flow_factor"))
    rate = 1.0 / float(cfg["step_every_hours"])
    u = lambda n, a, b: a + (b - a) * torch.rand(n, generator=generator)  # noqa: E731
    return CommandDraws(
        level=u(n_series, lo, hi),
        slope=u(n_series, slo, shi),
        excursion_noise=torch.randn(n_series, n_hours, generator=generator),
        step_events=torch.rand(n_series, n_hours, generator=generator) < rate,
        step_sizes=float(cfg["step_std"]) * torch.randn(n_series, n_hours, generator=generator),
        mass_flow=u(n_series, flo, fhi),
    )


def supply_commands(cfg: Mapping[str, Any], draws: CommandDraws, outdoor_temp: torch.Tensor) -> torch.Tensor:
    """Supply temperatures [N, T] (C) from the draws and the seasons' outdoor temperature [N, T]."""
    cfg = to_plain(cfg)
    smin, smax = _range(cfg, "supply_range")
    n, hours = outdoor_temp.shape
    # 6-hour moving average of To: operators' curves react to a smoothed outdoor temperature
    kernel = torch.ones(1, 1, 6) / 6
    padded = torch.nn.functional.pad(outdoor_temp[:, None, :], (5, 0), mode="replicate")
    smoothed = torch.nn.functional.conv1d(padded, kernel)[:, 0]
    curve = draws.level[:, None] + draws.slope[:, None] * smoothed
    # slow excursion: AR(1) with the configured time constant and stationary std
    phi = torch.exp(torch.tensor(-1.0 / float(cfg["excursion_hours"])))
    innovation = float(cfg["excursion_std"]) * torch.sqrt(1 - phi**2)
    steps = torch.cumsum(draws.step_events * draws.step_sizes, dim=1)
    steps = steps - steps.mean(1, keepdim=True)  # steps move the set point, not the season mean
    max_ramp = float(cfg["max_ramp"])
    excursion = float(cfg["excursion_std"]) * draws.excursion_noise[:, 0]
    target = (curve + steps).clamp(smin, smax)
    supply = torch.empty(n, hours)
    current = (target[:, 0] + excursion).clamp(smin, smax)
    supply[:, 0] = current
    for t in range(1, hours):
        excursion = phi * excursion + innovation * draws.excursion_noise[:, t]
        wanted = (target[:, t] + excursion).clamp(smin, smax)
        current = current + (wanted - current).clamp(-max_ramp, max_ramp)
        supply[:, t] = current
    return supply
