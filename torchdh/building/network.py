"""Assembly of the building's lumped RC network from its config.

Each apartment has three nodes: air ``a`` (air and furniture), mass ``m`` (envelope, internal walls, the
ceiling slab) and floor ``f`` (the screed holding the radiant floor's pipes). State layout: ``[Ta(0..n-1),
Tm(0..n-1), Tf(0..n-1)]``, apartment ``k = storey * len(facades) + position``. The network is
``C dx/dt = -L x + K_b T_b + K_s(m) (Ts - ...) + S q`` with ``L`` the node-node Laplacian plus the diagonal of
the conductances to ``T_b = (To, T_ground, T_neighbour)``, ``S q`` the solar and internal gains; the
flow-dependent water coupling is added in ``model``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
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
    """The assembled (unbatched, float64) RC network of one building."""

    names: tuple[str, ...]  # apartment names "<storey><facade>" (storey 1 = ground floor), all apartments
    occupied: torch.Tensor  # bool [n_apartments]: heated apartments (their air temperature is an output)
    capacity: torch.Tensor  # [n_states] J/K
    laplacian: torch.Tensor  # [n_states, n_states] W/K: node-node conductances and the boundary diagonal
    boundary: torch.Tensor  # [n_states, 3] W/K to (outdoor, ground, neighbour)
    #: [n_states, 5] W per W/m2 of facade irradiance (E, S, W, N) and W per unit of the internal-gain profile
    flux_gain: torch.Tensor
    emitter_ua: torch.Tensor  # [n_apartments] W/K water-to-screed (0 for empty apartments)
    flow_weights: torch.Tensor  # [n_apartments] share of the substation flow (sum 1, 0 if empty)
    ground_temp: float  # C
    neighbour_temp: float  # C
    internal_profile: torch.Tensor  # [24] dimensionless daily profile of internal gains (local hour)
    mass_flow_range: tuple[float, float]  # (min, max) accepted substation flow, kg/s
    nominal_mass_flow: float  # kg/s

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


def _require(cfg: Mapping[str, Any], key: str) -> Any:
    if key not in cfg:
        raise KeyError(f"building config is missing '{key}' (see conf/building/multi_apartment.yaml)")
    return cfg[key]


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not value > 0:
        raise ValueError(f"building config: '{name}' must be > 0, got {value}")
    return value


@dataclass(frozen=True)
class _Layout:
    """Which apartments the building has and what lies around it (validated)."""

    storeys: int
    facades: tuple[str, ...]
    names: tuple[str, ...]
    occupied: torch.Tensor  # bool [n]
    below_lowest: str  # "ground" | "neighbour"
    above_highest: str  # "roof" | "neighbour"
    gable_ends: bool

    @property
    def per_storey(self) -> int:
        return len(self.facades)

    @property
    def n(self) -> int:
        return len(self.names)

    @property
    def storey_of(self) -> torch.Tensor:
        return torch.arange(self.n) // self.per_storey

    def n_side_walls(self) -> torch.Tensor:
        """Side walls of each apartment to outside its storey's row: 2 on a one-facade storey, else 1 at the ends."""
        position = torch.arange(self.n) % self.per_storey
        is_end = (position == 0) | (position == self.per_storey - 1)
        return torch.where(torch.tensor(self.per_storey == 1), 2, is_end.to(torch.int64))


@dataclass(frozen=True)
class _Elements:
    """Per-apartment capacities (J/K), conductances (W/K) and window areas (m2) after the seeded spread."""

    c_air: torch.Tensor
    c_mass: torch.Tensor
    c_floor: torch.Tensor
    h_air_mass: torch.Tensor
    h_floor_air: torch.Tensor
    h_vent: torch.Tensor
    window_area: torch.Tensor  # [n, 4] by facade E, S, W, N
    h_window: torch.Tensor
    h_wall: torch.Tensor
    h_roof: torch.Tensor
    h_party: float
    h_slab: float
    h_ground: torch.Tensor


def _layout(cfg: Mapping[str, Any]) -> _Layout:
    """Storeys x facades of apartments, the empty ones, and what is below / above the building."""
    storeys = int(_require(cfg, "storeys"))
    facades = tuple(str(f) for f in _require(cfg, "facades"))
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
    return _Layout(storeys, facades, names, occupied, below, above, bool(cfg["gable_ends"]))


def _jitter(n: int, gen: torch.Generator) -> Callable[[float], torch.Tensor]:
    """``jitter(width)``: n factors uniform in [1 - width, 1 + width] (float64), drawn from ``gen`` in call order."""

    def jitter(width: float) -> torch.Tensor:
        return 1.0 + width * (2.0 * torch.rand(n, generator=gen, dtype=torch.float64) - 1.0)

    return jitter


def _elements(
    cfg: Mapping[str, Any], layout: _Layout, jitter: Callable[[float], torch.Tensor], scale: Mapping[str, float]
) -> _Elements:
    """The RC elements of every apartment; the draws' order is part of the seeded building."""
    spread = float(_require(cfg, "spread"))
    if not 0 <= spread < 1:
        raise ValueError(f"building config: spread must be in [0, 1), got {spread}")
    area = _positive("floor_area", cfg["floor_area"])
    cap = _require(cfg, "capacity")
    cond = _require(cfg, "conductance")
    uval = _require(cfg, "u_value")
    env_scale = float(scale["envelope"])

    capacities = [_positive(f"capacity.{k}", cap[k]) * jitter(spread) * scale["capacity"] for k in NODE_KINDS]
    h_air_mass = _positive("conductance.air_mass", cond["air_mass"]) * jitter(spread)
    h_floor_air = _positive("conductance.floor_air", cond["floor_air"]) * jitter(spread)
    h_vent = (
        _positive("conductance.ventilation", cond["ventilation"]) * jitter(float(cfg["ventilation_spread"])) * env_scale
    )
    windows_cfg = _require(cfg, "windows")
    facade_of = [layout.facades[k % layout.per_storey] for k in range(layout.n)]
    windows = [[float(windows_cfg[facade].get(f, 0.0)) for f in FACADES] for facade in facade_of]
    window_area = torch.tensor(windows, dtype=torch.float64) * jitter(spread)[:, None]
    h_window = window_area.sum(1) * _positive("u_value.window", uval["window"]) * env_scale
    wall_area = torch.full((layout.n,), float(cfg["opaque_wall_area"]), dtype=torch.float64)
    if layout.gable_ends:  # a single-facade storey has two gable walls
        wall_area = wall_area + layout.n_side_walls() * float(cfg["gable_wall_area"])
    h_wall = wall_area * _positive("u_value.wall", uval["wall"]) * jitter(spread) * env_scale
    h_roof = area * _positive("u_value.roof", uval["roof"]) * jitter(spread) * env_scale
    h_party = _positive("conductance.party_wall", cond["party_wall"])
    h_slab = _positive("conductance.slab", cond["slab"])
    h_ground = _positive("conductance.ground", cond["ground"]) * jitter(spread) * env_scale
    return _Elements(
        *capacities, h_air_mass, h_floor_air, h_vent, window_area, h_window, h_wall, h_roof, h_party, h_slab, h_ground
    )


def _node_indices(n: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """State indices of the air, mass and floor nodes of the n apartments."""
    return torch.arange(n), torch.arange(n) + n, torch.arange(n) + 2 * n


def _node_coupling(layout: _Layout, el: _Elements) -> torch.Tensor:
    """Symmetric node-node conductances, [3n, 3n] W/K (zero diagonal)."""
    n, per_storey = layout.n, layout.per_storey
    air, mass, floor = _node_indices(n)
    coupling = torch.zeros(3 * n, 3 * n, dtype=torch.float64)

    def connect(i: torch.Tensor, j: torch.Tensor, h: torch.Tensor | float) -> None:
        h = torch.as_tensor(h, dtype=torch.float64).expand(i.shape)
        coupling.index_put_((i, j), h, accumulate=True)
        coupling.index_put_((j, i), h, accumulate=True)

    connect(air, mass, el.h_air_mass)
    connect(floor, air, el.h_floor_air)
    # party walls between neighbours on one storey (air to air)
    left = torch.tensor([k for k in range(n) if (k % per_storey) < per_storey - 1], dtype=torch.long)
    if len(left):
        connect(air[left], air[left + 1], el.h_party)
    # slab: floor screed of storey s+1 sits on the ceiling mass of storey s
    lower = torch.arange(n - per_storey)
    if len(lower):
        connect(floor[lower + per_storey], mass[lower], el.h_slab)
    return coupling


def _boundary_conductances(layout: _Layout, el: _Elements) -> torch.Tensor:
    """Conductances of every node to (outdoor, ground, neighbour), [3n, 3] W/K."""
    air, mass, floor = _node_indices(layout.n)
    boundary = torch.zeros(3 * layout.n, len(BOUNDARIES), dtype=torch.float64)
    out, gnd, nbr = (BOUNDARIES.index(b) for b in ("outdoor", "ground", "neighbour"))
    boundary[air, out] += el.h_vent + el.h_window
    boundary[mass, out] += el.h_wall
    top = layout.storey_of == layout.storeys - 1
    bottom = layout.storey_of == 0
    if layout.above_highest == "roof":
        boundary[mass[top], out] += el.h_roof[top]
    else:  # the ceiling slab of the top modelled storey is the floor of a heated neighbour
        boundary[mass[top], nbr] += el.h_slab
    if layout.below_lowest == "ground":
        boundary[floor[bottom], gnd] += el.h_ground[bottom]
    else:
        boundary[floor[bottom], nbr] += el.h_slab
    if not layout.gable_ends:  # the end apartments share a party wall with a heated neighbour
        boundary[air, nbr] += layout.n_side_walls() * el.h_party
    return boundary


def _flux_gains(cfg: Mapping[str, Any], layout: _Layout, el: _Elements) -> torch.Tensor:
    """Solar (W per W/m2 of facade irradiance) and internal (W per unit profile) gains, [3n, 5]."""
    g_value = float(cfg["solar_transmittance"])
    solar_split = cfg["solar_split"]
    internal_split = cfg["internal_split"]
    for name, split, known in (
        ("solar_split", solar_split, NODE_KINDS),
        ("internal_split", internal_split, ("air", "mass")),
    ):
        unknown = sorted(set(split) - set(known))
        if unknown:  # a typo or an unsupported node would drop its share of the gains
            raise ValueError(f"building config: {name} has unknown keys {unknown}; it takes shares of {list(known)}")
    if abs(sum(solar_split.values()) - 1) > 1e-9 or abs(sum(internal_split.values()) - 1) > 1e-9:
        raise ValueError("building config: solar_split and internal_split must each sum to 1")
    air, mass, floor = _node_indices(layout.n)
    flux_gain = torch.zeros(3 * layout.n, len(FLUXES), dtype=torch.float64)
    solar = el.window_area * g_value  # [n, 4] W per W/m2
    for kind, idx in zip(NODE_KINDS, (air, mass, floor)):
        flux_gain[idx, :4] = solar * float(solar_split.get(kind, 0.0))
    internal_w = float(cfg["internal_gains"]) * float(cfg["floor_area"]) * layout.occupied.to(torch.float64)
    flux_gain[air, 4] = internal_w * float(internal_split.get("air", 0.0))
    flux_gain[mass, 4] = internal_w * float(internal_split.get("mass", 0.0))
    return flux_gain


def _design_share(cfg: Mapping[str, Any], layout: _Layout, boundary: torch.Tensor) -> torch.Tensor:
    """Each apartment's design heat loss over the occupied mean (1 everywhere without design sizing): the
    loops and valves are sized by it, so exposed apartments get larger loops and flows."""
    if not bool(cfg["design_sizing"]):
        return torch.ones(layout.n, dtype=torch.float64)
    exposure = boundary.reshape(3, layout.n, len(BOUNDARIES)).sum((0, 2))
    return exposure / exposure[layout.occupied].mean()


def _flow_weights(cfg: Mapping[str, Any], layout: _Layout, design: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """Share of the substation flow of each apartment, [n] (sum 1, 0 when empty): a lognormal balancing
    error, and the upper storeys get less."""
    sigma = float(cfg["hydraulic_sigma"])
    height = layout.storey_of.to(torch.float64) / max(layout.storeys - 1, 1)
    balancing_error = torch.exp(sigma * torch.randn(layout.n, generator=gen, dtype=torch.float64))
    raw = balancing_error * (1 - float(cfg["riser_loss"]) * height) * design * layout.occupied.to(torch.float64)
    return raw / raw.sum()


def build_network(cfg: Mapping[str, Any]) -> BuildingNetwork:
    """Assemble the RC network of a ``conf/building/*.yaml`` config; its seeded spread is drawn here, so one
    config always gives one building."""
    cfg = to_plain(cfg)
    layout = _layout(cfg)
    gen = torch.Generator().manual_seed(int(_require(cfg, "seed")))
    jitter = _jitter(layout.n, gen)
    scale = {"envelope": 1.0, "emitter": 1.0, "capacity": 1.0}
    unknown = sorted(set(cfg.get("scale") or {}) - set(scale))
    if unknown:
        raise ValueError(f"building.scale has unknown keys {unknown}; it scales {list(scale)}")
    scale.update(dict(cfg.get("scale") or {}))
    elements = _elements(cfg, layout, jitter, scale)
    coupling = _node_coupling(layout, elements)
    boundary = _boundary_conductances(layout, elements)
    laplacian = torch.diag(coupling.sum(1) + boundary.sum(1)) - coupling
    flux_gain = _flux_gains(cfg, layout, elements)
    design = _design_share(cfg, layout, boundary)
    ua = _positive("emitter_ua", cfg["emitter_ua"]) * jitter(float(cfg["emitter_spread"])) * float(scale["emitter"])
    emitter_ua = ua * design * layout.occupied.to(torch.float64)
    flow_weights = _flow_weights(cfg, layout, design, gen)
    profile = torch.tensor([float(v) for v in cfg["internal_profile"]], dtype=torch.float64)
    if profile.numel() != 24:
        raise ValueError(f"building config: internal_profile needs 24 hourly values, got {profile.numel()}")
    lo, hi = (float(v) for v in cfg["mass_flow_range"])
    if not 0 < lo < hi:
        raise ValueError(f"building config: mass_flow_range must be 0 < min < max, got {[lo, hi]}")
    return BuildingNetwork(
        names=layout.names,
        occupied=layout.occupied,
        capacity=torch.cat([elements.c_air, elements.c_mass, elements.c_floor]),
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
