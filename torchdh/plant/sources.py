"""Heat sources: what a substation's heat costs in final energy, hour by hour.

Each source turns the heat the plant must produce (W, the building's heat plus the network's losses) into the final
energy it buys (W of heat, electricity or gas), given the water temperatures and the outdoor temperature of the hour.
The values and their sources are in ``conf/plant/*.yaml`` (``../shared/notes/control-levers.md``, section 1).

- :class:`BoughtHeat`: district heat bought at the substation, final = heat (the paper's case).
- :class:`HeatPump`: ``COP = eta_C * T_h / (T_h - T_l)``, ``T_h = Ts + condenser approach``,
  ``T_l = source - evaporator approach`` (K), the source the outdoor air (with a defrost factor) or a fixed temperature
  (ground, sewage); a capacity limit with an electric backup heater.
- :class:`GasBoiler`: a condensing boiler whose efficiency (HHV) falls with the return temperature, interpolated in a
  table.

Units: W, C, K; tensors of any shape, broadcast together, float64.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import torch

__all__ = ["CARRIERS", "HeatSource", "BoughtHeat", "HeatPump", "GasBoiler", "interp", "make_source"]

#: What a source buys.
CARRIERS = ("heat", "electricity", "gas")
_KELVIN = 273.15


def interp(x: torch.Tensor, xp: Sequence[float], fp: Sequence[float]) -> torch.Tensor:
    """Piecewise-linear ``fp(x)`` through the points ``(xp, fp)`` (``xp`` increasing), held flat outside."""
    xs = torch.as_tensor(list(xp), dtype=torch.float64)
    fs = torch.as_tensor(list(fp), dtype=torch.float64)
    if xs.numel() != fs.numel() or xs.numel() < 2 or not bool((xs[1:] > xs[:-1]).all()):
        raise ValueError(f"need >= 2 points with increasing x, got x={list(xp)}, f={list(fp)}")
    x = torch.as_tensor(x, dtype=torch.float64).clamp(float(xs[0]), float(xs[-1]))
    xs, fs = xs.to(x.device), fs.to(x.device)  # the table where the temperatures are (a cost reward on a GPU)
    i = torch.searchsorted(xs, x.contiguous(), right=True).clamp(1, xs.numel() - 1)
    x0, x1, f0, f1 = xs[i - 1], xs[i], fs[i - 1], fs[i]
    return f0 + (f1 - f0) * (x - x0) / (x1 - x0)


class HeatSource(Protocol):
    name: str
    carrier: str

    def final_power(
        self, heat: torch.Tensor, supply_temp: torch.Tensor, return_temp: torch.Tensor, outdoor_temp: torch.Tensor
    ) -> torch.Tensor:
        """Final energy bought, W, for producing ``heat`` W in the hour."""
        ...


class BoughtHeat:
    """District heat bought at the substation: one kWh of heat is one kWh bought."""

    name = "district_heat"
    carrier = "heat"

    def final_power(self, heat, supply_temp, return_temp, outdoor_temp) -> torch.Tensor:
        return torch.as_tensor(heat, dtype=torch.float64).clamp(min=0.0)


class HeatPump:
    """A heat pump on the outdoor air (``source="air"``) or a fixed-temperature source.

    Args:
        carnot_fraction: eta_C, the COP as a fraction of the Carnot COP between the approach temperatures.
        condenser_approach: K above the supply temperature the refrigerant condenses at.
        evaporator_approach: K below the source temperature it evaporates at.
        source: ``air`` (the outdoor temperature, with defrost) or ``fixed`` (``source_temp``).
        source_temp: C, the source of a ``fixed`` heat pump (ground brine, sewage).
        defrost: ``[[To, factor], ...]``: the COP factor of frosting by outdoor temperature (piecewise linear, flat
            outside); None or empty for none.
        capacity: W, the most heat the heat pump gives (None: unlimited); the rest comes from an electric backup heater
            of COP ``backup_cop``.
        min_lift: K, the smallest condensing - evaporating difference (keeps the COP finite).
    """

    carrier = "electricity"

    def __init__(
        self, *, carnot_fraction: float, condenser_approach: float, evaporator_approach: float, source: str = "air",
        source_temp: float | None = None, defrost: Sequence[Sequence[float]] | None = None,
        capacity: float | None = None, backup_cop: float = 1.0, min_lift: float = 5.0, name: str = "heat_pump",
    ):  # fmt: skip
        if not 0 < carnot_fraction <= 1:
            raise ValueError(f"plant.carnot_fraction must lie in (0, 1], got {carnot_fraction}")
        if source not in ("air", "fixed"):
            raise ValueError(f"plant.source must be 'air' or 'fixed', got {source!r}")
        if source == "fixed" and source_temp is None:
            raise ValueError("plant.source=fixed needs plant.source_temp (C)")
        if capacity is not None and capacity <= 0:
            raise ValueError(f"plant.capacity must be > 0 W or null, got {capacity}")
        if backup_cop <= 0 or min_lift <= 0:
            raise ValueError(f"plant.backup_cop and plant.min_lift must be > 0, got {backup_cop}, {min_lift}")
        self.name, self.carnot_fraction = name, float(carnot_fraction)
        self.condenser_approach, self.evaporator_approach = float(condenser_approach), float(evaporator_approach)
        self.source, self.source_temp = source, None if source_temp is None else float(source_temp)
        self.defrost = [tuple(map(float, p)) for p in (defrost or [])]
        self.capacity = None if capacity is None else float(capacity)
        self.backup_cop, self.min_lift = float(backup_cop), float(min_lift)

    def cop(self, supply_temp: torch.Tensor, outdoor_temp: torch.Tensor) -> torch.Tensor:
        """The heat pump's COP (defrost included) at these temperatures."""
        supply = torch.as_tensor(supply_temp, dtype=torch.float64)
        outdoor = torch.as_tensor(outdoor_temp, dtype=torch.float64)
        source = outdoor if self.source == "air" else torch.full_like(outdoor, self.source_temp)
        hot = supply + self.condenser_approach + _KELVIN
        cold = source - self.evaporator_approach + _KELVIN
        cop = self.carnot_fraction * hot / (hot - cold).clamp(min=self.min_lift)
        if self.source == "air" and self.defrost:
            xs, fs = zip(*self.defrost)
            cop = cop * interp(outdoor, xs, fs)
        return cop

    def final_power(self, heat, supply_temp, return_temp, outdoor_temp) -> torch.Tensor:
        heat = torch.as_tensor(heat, dtype=torch.float64).clamp(min=0.0)
        cop = self.cop(supply_temp, outdoor_temp)
        if self.capacity is None:
            return heat / cop
        pumped = heat.clamp(max=self.capacity)
        return pumped / cop + (heat - pumped) / self.backup_cop


class GasBoiler:
    """A condensing gas boiler: efficiency (on the gas's higher heating value) by return temperature.

    Its final energy is gas on the **lower** heating value, the basis of the tariff's gas price and carbon factor
    (IPCC's 0.202 kg CO2/kWh_LHV): ``heat / eta_HHV / hhv_per_lhv`` (natural gas: about 1.11, control-levers.md 1.3).
    """

    carrier = "gas"

    def __init__(
        self, *, return_temp: Sequence[float], efficiency: Sequence[float], hhv_per_lhv: float, name: str = "gas_boiler"
    ):
        if any(not 0 < e <= 1.1 for e in efficiency):
            raise ValueError(f"plant.efficiency values must lie in (0, 1.1], got {list(efficiency)}")
        if not 1.0 <= float(hhv_per_lhv) <= 1.2:
            raise ValueError(f"plant.source.hhv_per_lhv must lie in [1, 1.2] (natural gas ~1.11), got {hhv_per_lhv}")
        interp(torch.zeros(1), return_temp, efficiency)  # checks the table
        self.return_temps, self.efficiencies = list(map(float, return_temp)), list(map(float, efficiency))
        self.name, self.hhv_per_lhv = name, float(hhv_per_lhv)

    def efficiency(self, return_temp: torch.Tensor) -> torch.Tensor:
        """Efficiency on the higher heating value, by return temperature (C)."""
        return interp(return_temp, self.return_temps, self.efficiencies)

    def final_power(self, heat, supply_temp, return_temp, outdoor_temp) -> torch.Tensor:
        """Gas bought, W on the lower heating value (the tariff's basis)."""
        hhv = torch.as_tensor(heat, dtype=torch.float64).clamp(min=0.0) / self.efficiency(return_temp)
        return hhv / self.hhv_per_lhv


def make_source(cfg: Mapping[str, Any]) -> HeatSource:
    """The heat source of a ``plant`` config node (``conf/plant/*.yaml``, key ``source``)."""
    node = dict(cfg)
    kind = str(node.pop("kind"))
    if kind == "district_heat":
        return BoughtHeat()
    if kind == "heat_pump":
        return HeatPump(**node)
    if kind == "gas_boiler":
        return GasBoiler(**node)
    raise ValueError(f"plant.source.kind must be district_heat, heat_pump or gas_boiler, got {kind!r}")
