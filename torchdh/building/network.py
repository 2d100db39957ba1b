"""Assembly of the building's lumped RC network from its config.

Each apartment has three nodes (see ``docs``/the module docstring of ``model``):

- air ``a``: air and furniture,
- mass ``m``: envelope, internal walls and the ceiling slab,
- floor ``f``: the screed holding the radiant floor's water pipes.

State vector layout: ``[Ta(0..n-1), Tm(0..n-1), Tf(0..n-1)]`` for ``n`` apartments, apartment
``k = storey * len(facades) + position``. The network is written as

    C dx/dt = -L x + K_b T_b + K_s(m) (Ts - ...) + S q

with ``L`` the symmetric node-node Laplacian plus the diagonal of every conductance to a
boundary temperature ``T_b = (To, T_ground, T_neighbour)``, and ``S q`` the solar and internal
gains. The water coupling ``G_w(m)`` depends on the mass flow and is added in ``model``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch

from torchdh.constants import FACADES
from torchdh.utils.io import to_plain

#: Boundary temperature inputs, in the order of the input vector after them.
BOUNDARIES = ("outdoor", "ground", "neighbour")
#: Flux inputs: irradiance on the four facades (W/m2) and the internal-gain profile (-).
FLUXES = tuple(f"irradiance_{f}" for f in FACADES) + ("internal_profile",)
NODE_KINDS = ("air", "mass", "floor")


@dataclass(frozen=True)
class BuildingNetwork:
    """The assembled (unbatched, float64) RC network of one building.

    Attributes:
        names: apartment names ``"<storey><facade>"`` (storey 1 = ground floor), all apartments.
        occupied: bool [n_apartments], heated apartments (their air temperature is an output).
        capacity: [n_states] J/K.
        laplacian: [n_states, n_states] W/K, node-node conductances and boundary diagonal.
        boundary: [n_states, 3] W/K to (outdoor, ground, neighbour).
        flux_gain: [n_states, 5] W per W/m2 of facade irradiance (E, S, W, N) and W per unit
            of the internal-gain profile.
        emitter_ua: [n_apartments] W/K water-to-screed (0 for empty apartments).
        flow_weights: [n_apartments] share of the substation flow (sum 1, 0 if empty).
        ground_temp, neighbour_temp: C.
        internal_profile: [24] dimensionless daily profile of internal gains (local hour).
        mass_flow_range: (min, max) accepted substation flow, kg/s.
        nominal_mass_flow: kg/s.
    """

    names: tuple[str, ...]
    occupied: torch.Tensor
    capacity: torch.Tensor
    laplacian: torch.Tensor
    boundary: torch.Tensor
    flux_gain: torch.Tensor
    emitter_ua: torch.Tensor
    flow_weights: torch.Tensor
    ground_temp: float
    neighbour_temp: float
    internal_profile: torch.Tensor
    mass_flow_range: tuple[float, float]
    nominal_mass_flow: float

    @property
    def n_apartments(self) -> int:
        return len(self.names)

    @property
    def n_states(self) -> int:
        return 3 * self.n_apartments

    @property
    def room_names(self) -> tuple[str, ...]:
        """Names of the occupied apartments, in output order."""
        return tuple(n for n, occ in zip(self.names, self.occupied.tolist()) if occ)

    def node(self, kind: str, apartment: int) -> int:
        """State index of node ``kind`` ("air", "mass", "floor") of ``apartment``."""
        return NODE_KINDS.index(kind) * self.n_apartments + apartment


def _require(cfg: Mapping[str, Any], key: str) -> Any:
    if key not in cfg:
        raise KeyError(f"building config is missing '{key}' (see conf/building/multi_apartment.yaml)")
    return cfg[key]


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not value > 0:
        raise ValueError(f"building config: '{name}' must be > 0, got {value}")
    return value


def build_network(cfg: Mapping[str, Any]) -> BuildingNetwork:
    """Assemble the RC network described by a ``conf/building/*.yaml`` config.

    The seeded spread (``seed``, ``spread``, ``emitter_spread``, ``ventilation_spread``,
    ``hydraulic_sigma``) is drawn here, so one config always gives one building.
    """
    cfg = to_plain(cfg)
    storeys = int(_require(cfg, "storeys"))
    facades = [str(f) for f in _require(cfg, "facades")]
    if storeys < 1 or not facades:
        raise ValueError("building config: need storeys >= 1 and at least one facade")
    bad = [f for f in facades if f not in ("E", "S", "W")]
    if bad:
        raise ValueError(f"building config: facades must be among E, S, W; got {bad}")
    per_storey = len(facades)
    n = storeys * per_storey
    names = tuple(f"{s + 1}{facades[p]}" for s in range(storeys) for p in range(per_storey))

    occupied = torch.ones(n, dtype=torch.bool)
    for entry in _require(cfg, "empty"):
        storey, facade = int(entry[0]), str(entry[1])
        if not (0 <= storey < storeys) or facade not in facades:
            raise ValueError(f"building config: empty apartment {entry} is not in the building")
        occupied[storey * per_storey + facades.index(facade)] = False
    if not occupied.any():
        raise ValueError("building config: every apartment is empty; nothing to control")

    below = str(_require(cfg, "below_lowest"))
    above = str(_require(cfg, "above_highest"))
    if below not in ("ground", "neighbour") or above not in ("roof", "neighbour"):
        raise ValueError("building config: below_lowest in {ground, neighbour}, above_highest in {roof, neighbour}")

    gen = torch.Generator().manual_seed(int(_require(cfg, "seed")))
    spread = float(_require(cfg, "spread"))
    if not 0 <= spread < 1:
        raise ValueError(f"building config: spread must be in [0, 1), got {spread}")

    def jitter(width: float) -> torch.Tensor:
        return 1.0 + width * (2.0 * torch.rand(n, generator=gen, dtype=torch.float64) - 1.0)

    scale = {"envelope": 1.0, "emitter": 1.0, "capacity": 1.0, **dict(cfg.get("scale") or {})}
    area = _positive("floor_area", cfg["floor_area"])
    cap = _require(cfg, "capacity")
    cond = _require(cfg, "conductance")
    uval = _require(cfg, "u_value")
    env_scale = float(scale["envelope"])

    c_air = _positive("capacity.air", cap["air"]) * jitter(spread) * scale["capacity"]
    c_mass = _positive("capacity.mass", cap["mass"]) * jitter(spread) * scale["capacity"]
    c_floor = _positive("capacity.floor", cap["floor"]) * jitter(spread) * scale["capacity"]
    h_air_mass = _positive("conductance.air_mass", cond["air_mass"]) * jitter(spread)
    h_floor_air = _positive("conductance.floor_air", cond["floor_air"]) * jitter(spread)
    h_vent = (_positive("conductance.ventilation", cond["ventilation"])
              * jitter(float(cfg["ventilation_spread"])) * env_scale)
    windows_cfg = _require(cfg, "windows")
    window_area = torch.tensor(
        [[float(windows_cfg[facades[k % per_storey]].get(f, 0.0)) for f in FACADES] for k in range(n)],
        dtype=torch.float64,
    ) * jitter(spread)[:, None]
    h_window = window_area.sum(1) * _positive("u_value.window", uval["window"]) * env_scale
    storey_of = torch.arange(n) // per_storey
    pos_of = torch.arange(n) % per_storey
    is_end = (pos_of == 0) | (pos_of == per_storey - 1)
    gable = bool(cfg["gable_ends"])
    wall_area = torch.full((n,), float(cfg["opaque_wall_area"]), dtype=torch.float64)
    if gable:
        # a single-facade storey has two gable walls
        n_gables = torch.where(torch.tensor(per_storey == 1), 2, is_end.to(torch.int64))
        wall_area = wall_area + n_gables * float(cfg["gable_wall_area"])
    h_wall = wall_area * _positive("u_value.wall", uval["wall"]) * jitter(spread) * env_scale
    h_roof = area * _positive("u_value.roof", uval["roof"]) * jitter(spread) * env_scale
    h_party = _positive("conductance.party_wall", cond["party_wall"])
    h_slab = _positive("conductance.slab", cond["slab"])
    h_ground = _positive("conductance.ground", cond["ground"]) * jitter(spread) * env_scale

    ns = 3 * n
    air, mass, floor = torch.arange(n), torch.arange(n) + n, torch.arange(n) + 2 * n
    coupling = torch.zeros(ns, ns, dtype=torch.float64)

    def connect(i: torch.Tensor, j: torch.Tensor, h: torch.Tensor | float) -> None:
        h = torch.as_tensor(h, dtype=torch.float64).expand(i.shape)
        coupling.index_put_((i, j), h, accumulate=True)
        coupling.index_put_((j, i), h, accumulate=True)

    connect(air, mass, h_air_mass)
    connect(floor, air, h_floor_air)
    # party walls between neighbours on one storey (air to air)
    left = torch.tensor([k for k in range(n) if (k % per_storey) < per_storey - 1], dtype=torch.long)
    if len(left):
        connect(air[left], air[left + 1], h_party)
    # slab: floor screed of storey s+1 sits on the ceiling mass of storey s
    lower = torch.arange(n - per_storey)
    if len(lower):
        connect(floor[lower + per_storey], mass[lower], h_slab)

    boundary = torch.zeros(ns, len(BOUNDARIES), dtype=torch.float64)
    out, gnd, nbr = 0, 1, 2
    boundary[air, out] += h_vent + h_window
    boundary[mass, out] += h_wall
    top = storey_of == storeys - 1
    bottom = storey_of == 0
    if above == "roof":
        boundary[mass[top], out] += h_roof[top]
    else:  # the ceiling slab of the top modelled storey is the floor of a heated neighbour
        boundary[mass[top], nbr] += h_slab
    if below == "ground":
        boundary[floor[bottom], gnd] += h_ground[bottom]
    else:
        boundary[floor[bottom], nbr] += h_slab
    if not gable:
        n_sides = torch.where(torch.tensor(per_storey == 1), 2, is_end.to(torch.int64))
        boundary[air, nbr] += n_sides * h_party

    laplacian = torch.diag(coupling.sum(1) + boundary.sum(1)) - coupling

    g_value = float(cfg["solar_transmittance"])
    solar_split = cfg["solar_split"]
    internal_split = cfg["internal_split"]
    if abs(sum(solar_split.values()) - 1) > 1e-9 or abs(sum(internal_split.values()) - 1) > 1e-9:
        raise ValueError("building config: solar_split and internal_split must each sum to 1")
    flux_gain = torch.zeros(ns, len(FLUXES), dtype=torch.float64)
    solar = window_area * g_value  # [n, 4] W per W/m2
    for kind, idx in (("air", air), ("mass", mass), ("floor", floor)):
        flux_gain[idx, :4] = solar * float(solar_split.get(kind, 0.0))
    internal_w = float(cfg["internal_gains"]) * area * occupied.to(torch.float64)
    flux_gain[air, 4] = internal_w * float(internal_split.get("air", 0.0))
    flux_gain[mass, 4] = internal_w * float(internal_split.get("mass", 0.0))

    # design sizing: loops and balancing valves are laid out for each apartment's design
    # heat loss (all neighbours heated), so exposed apartments get larger loops and flows
    exposure = boundary.reshape(3, n, len(BOUNDARIES)).sum((0, 2))
    if bool(cfg["design_sizing"]):
        design = exposure / exposure[occupied].mean()
    else:
        design = torch.ones(n, dtype=torch.float64)
    emitter_ua = (_positive("emitter_ua", cfg["emitter_ua"]) * jitter(float(cfg["emitter_spread"]))
                  * float(scale["emitter"]) * design * occupied.to(torch.float64))
    # hydraulic imbalance: lognormal balancing error, and the upper storeys get less
    sigma = float(cfg["hydraulic_sigma"])
    height = storey_of.to(torch.float64) / max(storeys - 1, 1)
    raw = torch.exp(sigma * torch.randn(n, generator=gen, dtype=torch.float64)) * (1 - float(cfg["riser_loss"]) * height)
    raw = raw * design * occupied.to(torch.float64)
    flow_weights = raw / raw.sum()

    profile = torch.tensor([float(v) for v in cfg["internal_profile"]], dtype=torch.float64)
    if profile.numel() != 24:
        raise ValueError(f"building config: internal_profile needs 24 hourly values, got {profile.numel()}")
    lo, hi = (float(v) for v in cfg["mass_flow_range"])
    if not 0 < lo < hi:
        raise ValueError(f"building config: mass_flow_range must be 0 < min < max, got {[lo, hi]}")
    return BuildingNetwork(
        names=names,
        occupied=occupied,
        capacity=torch.cat([c_air, c_mass, c_floor]),
        laplacian=laplacian,
        boundary=boundary,
        flux_gain=flux_gain,
        emitter_ua=emitter_ua,
        flow_weights=flow_weights,
        ground_temp=float(cfg["ground_temp"]),
        neighbour_temp=float(cfg["neighbour_temp"]),
        internal_profile=profile,
        mass_flow_range=(lo, hi),
        nominal_mass_flow=float(cfg["nominal_mass_flow"]),
    )
