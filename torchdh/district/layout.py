"""The description of a radial district-heating network: nodes, pipes and substations.

A :class:`NetworkLayout` is one heat plant (node 0), junctions and substations joined by
pipes that form a tree rooted at the plant. Every pipe is a trench holding a supply and a
return pipe of the same length, inner diameter and linear heat-loss coefficient. Each
substation hangs on a node and feeds one building (a ``conf/building/<name>.yaml`` config,
``scale`` parallel copies of it).

Pipe order: pipes point away from the plant (``pipe_from`` is the upstream node) and are
sorted by depth (1 for the pipes leaving the plant), ties in the order the source listed
them. So the pipes of depth ``d`` only feed pipes of depth ``d + 1``, and a pass over the
pipes in order (or depth by depth) sees every pipe after the pipe feeding it.

Sources: :func:`read_destest_csv` (the CSV layout of IBPSA Project 1's DESTEST network),
:func:`generate_radial` (a seeded northern-Chinese secondary network) and
:func:`layout_from_config` (``conf/network/*.yaml``: ``layout.source`` generated, csv or
inline). Units: m, W/(m K), kg/s, degrees, hours.
"""

from __future__ import annotations

import csv
import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import torch

from torchdh.constants import WATER_DENSITY
from torchdh.utils.io import to_plain

__all__ = [
    "EMITTERS",
    "PIPE_SERIES",
    "NetworkLayout",
    "PipeSize",
    "Substation",
    "generate_radial",
    "layout_from_config",
    "read_destest_csv",
    "supply_delay_hours",
]

#: Emitter kinds of a substation's building.
EMITTERS = ("radiator", "floor")
#: Facade turns a building accepts, degrees clockwise.
ORIENTATIONS = (0.0, 90.0, 180.0, 270.0)
RADIATOR_EXPONENT_RANGE = (1.0, 1.6)
MIN_OVERSIZE = 0.5


@dataclass(frozen=True)
class PipeSize:
    """One size of the pre-insulated pipe series (m, W/(m K), m/s)."""

    dn: int
    inner_diameter: float
    steel_outer: float
    casing_outer: float
    u_value: float
    velocity_limit: float


def _buried_pair_u(steel_od: float, casing_od: float, casing_wall: float) -> float:
    """Heat-loss coefficient of one pipe of a buried supply/return pair, W/(m K).

    Symmetric-loss multipole formula (Wallentén 1991, as in EN 13941): both pipes at the same
    temperature, ``U = 1 / (R_pur + R_pe + R_soil + R_mutual)`` with PUR foam 0.027 W/(m K)
    (EN 253 asks <= 0.029 at 50 C), PE casing 0.43 W/(m K), soil 1.5 W/(m K), 0.8 m of cover
    over the casings and 0.15 m between them. Assumed values, not a manufacturer's catalogue.
    """
    lam_pur, lam_pe, lam_soil, cover, gap = 0.027, 0.43, 1.5, 0.8, 0.15
    foam_od = casing_od - 2.0 * casing_wall
    r_pur = math.log(foam_od / steel_od) / (2.0 * math.pi * lam_pur)
    r_pe = math.log(casing_od / foam_od) / (2.0 * math.pi * lam_pe)
    h = cover + casing_od / 2.0  # depth of the pipe axis
    r_soil = math.log(4.0 * h / casing_od) / (2.0 * math.pi * lam_soil)
    e = casing_od + gap  # axis-to-axis distance of the pair
    r_mutual = math.log(math.sqrt(1.0 + (2.0 * h / e) ** 2)) / (2.0 * math.pi * lam_soil)
    return 1.0 / (r_pur + r_pe + r_soil + r_mutual)


# EN 253 steel service pipes, insulation series 1: DN, steel outer diameter x wall (mm; EN 253 /
# EN 10217 dimensions as the pre-insulated pipe makers list them: DN 250-600 agree with the Logstor
# data of energyville/modesto's PipeCatalog), series-1 PE casing outer diameter x wall (mm), and the
# design velocity limit (m/s). The velocity limits are an assumption (no standard found): 0.5 m/s
# at DN 25 rising to 1.5 m/s from DN 200 on, the usual "keep small pipes slow" rule that holds the
# pressure gradient near 100-200 Pa/m. DN 350-600 go beyond the DN 25-300 of a secondary network,
# for the trunks of the large test network.
_SERIES_1 = (
    (25, 33.7, 3.2, 90.0, 3.0, 0.5),
    (32, 42.4, 3.2, 110.0, 3.0, 0.6),
    (40, 48.3, 3.2, 110.0, 3.0, 0.7),
    (50, 60.3, 3.2, 125.0, 3.0, 0.8),
    (65, 76.1, 3.2, 140.0, 3.0, 0.9),
    (80, 88.9, 3.2, 160.0, 3.0, 1.0),
    (100, 114.3, 3.6, 200.0, 3.2, 1.1),
    (125, 139.7, 3.6, 225.0, 3.4, 1.2),
    (150, 168.3, 4.0, 250.0, 3.6, 1.3),
    (200, 219.1, 4.5, 315.0, 4.1, 1.5),
    (250, 273.0, 5.0, 400.0, 4.8, 1.5),
    (300, 323.9, 5.6, 450.0, 5.2, 1.5),
    (350, 355.6, 5.6, 500.0, 5.6, 1.5),
    (400, 406.4, 6.3, 560.0, 6.0, 1.5),
    (450, 457.0, 6.3, 630.0, 6.6, 1.5),
    (500, 508.0, 6.3, 670.0, 6.6, 1.5),
    (600, 610.0, 7.1, 800.0, 7.9, 1.5),
)
#: The pipe series the generator sizes from (and that ``dn:`` in an inline YAML refers to):
#: inner diameter = outer - 2 wall; U from :func:`_buried_pair_u` (DN 100: 0.28 W/(m K)).
PIPE_SERIES: tuple[PipeSize, ...] = tuple(
    PipeSize(
        dn=dn,
        inner_diameter=round((od - 2.0 * wall) / 1000.0, 6),
        steel_outer=od / 1000.0,
        casing_outer=casing / 1000.0,
        u_value=round(_buried_pair_u(od / 1000.0, casing / 1000.0, casing_wall / 1000.0), 4),
        velocity_limit=v,
    )
    for dn, od, wall, casing, casing_wall, v in _SERIES_1
)


def pipe_size(dn: int) -> PipeSize:
    """The :data:`PIPE_SERIES` entry of nominal size ``dn``."""
    for size in PIPE_SERIES:
        if size.dn == int(dn):
            return size
    raise ValueError(f"no DN {dn} in the pipe series; sizes are {[s.dn for s in PIPE_SERIES]}")


def _number(value: Any, what: str, where: str | None = None) -> float:
    """``value`` as a finite float, else an error naming ``what`` (after ``where``: when given)."""
    at = f"{where}: " if where else ""
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{at}{what} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{at}{what} must be finite, got {out}")
    return out


@dataclass(frozen=True)
class Substation:
    """A substation on node ``node`` feeding ``scale`` parallel copies of building config ``building``.

    Attributes:
        node: the node it hangs on.
        building: a building config, ``conf/building/<building>.yaml`` (e.g. ``"multi_apartment"``).
        scale: copies of that building (heat and flow times ``scale``), > 0.
        envelope: multiplier of the envelope's conductances (1 = as the config, 1.5 = 50 % leakier), > 0.
        orientation: degrees clockwise the facades are turned, one of 0, 90, 180, 270.
        emitter: ``"radiator"`` (EN 442, Q = Qn (dT/dTn)^n) or ``"floor"`` (the config's radiant floor).
        radiator_exponent: EN 442 exponent n, in [1.0, 1.6].
        oversize: emitter size over what the design load needs, >= 0.5.
    """

    node: str
    building: str
    scale: float
    envelope: float = 1.0
    orientation: float = 0.0
    emitter: str = "radiator"
    radiator_exponent: float = 1.3
    oversize: float = 1.0

    def __post_init__(self) -> None:
        if not str(self.node):
            raise ValueError("substation: node must be a node name, got ''")
        if not isinstance(self.building, str) or not self.building:
            raise ValueError(
                f"substation on {self.node}: no building; give building: <name> of a conf/building/<name>.yaml"
            )
        from torchdh.config import CONF_DIR  # lazy: hydra is a heavy import

        folder = CONF_DIR / "building"
        if not (folder / f"{self.building}.yaml").is_file():
            known = sorted(p.stem for p in folder.glob("*.yaml"))
            raise ValueError(
                f"substation on {self.node}: building '{self.building}' has no config {folder}/{self.building}.yaml; "
                f"use one of {known} or add that file"
            )
        for key in ("scale", "envelope", "orientation", "radiator_exponent", "oversize"):
            object.__setattr__(self, key, _number(getattr(self, key), key))
        if not self.scale > 0:
            raise ValueError(f"scale must be > 0 (copies of the building), got {self.scale}")
        if not self.envelope > 0:
            raise ValueError(f"envelope must be > 0 (1 = the config's envelope), got {self.envelope}")
        if self.orientation % 360.0 not in ORIENTATIONS:
            raise ValueError(f"orientation must be one of 0, 90, 180, 270 degrees, got {self.orientation}")
        object.__setattr__(self, "orientation", self.orientation % 360.0)
        if self.emitter not in EMITTERS:
            raise ValueError(f"emitter must be one of {list(EMITTERS)}, got {self.emitter!r}")
        lo, hi = RADIATOR_EXPONENT_RANGE
        if not lo <= self.radiator_exponent <= hi:
            raise ValueError(f"radiator_exponent must be in [{lo}, {hi}] (EN 442 n), got {self.radiator_exponent}")
        if not self.oversize >= MIN_OVERSIZE:
            raise ValueError(f"oversize must be >= {MIN_OVERSIZE} (emitter / design need), got {self.oversize}")


SUBSTATION_FIELDS = tuple(f.name for f in fields(Substation) if f.name != "node")


@dataclass(frozen=True, eq=False)
class NetworkLayout:
    """A radial network: node 0 the plant, pipes pointing away from it, sorted by depth (see module docstring).

    Attributes:
        name: the network's name.
        nodes: node names, node 0 the plant.
        x, y: [n_nodes] float64 m, coordinates for drawing.
        pipe_from: [P] long, upstream node (towards the plant).
        pipe_to: [P] long, downstream node.
        length: [P] float64 m, trench length (supply and return each this long).
        diameter: [P] float64 m, inner diameter.
        u_value: [P] float64 W/(m K), heat-loss coefficient of one pipe (supply or return).
        substations: one per substation node (the readers give them in node order).

    Derived (set on construction):
        substation_node: [S] long, node of each substation.
        depth: [P] long, 1 for the pipes leaving the plant (non-decreasing over the pipes).
        feed_pipe: [n_nodes] long, the pipe feeding each node (-1 for the plant).
        path: [S, P] bool, the pipes on the path from the plant to each substation.
    """

    name: str
    nodes: tuple[str, ...]
    x: torch.Tensor
    y: torch.Tensor
    pipe_from: torch.Tensor
    pipe_to: torch.Tensor
    length: torch.Tensor
    diameter: torch.Tensor
    u_value: torch.Tensor
    substations: tuple[Substation, ...]
    substation_node: torch.Tensor = field(init=False, repr=False)
    depth: torch.Tensor = field(init=False, repr=False)
    feed_pipe: torch.Tensor = field(init=False, repr=False)
    path: torch.Tensor = field(init=False, repr=False)

    def __post_init__(self) -> None:
        where = f"network {self.name}"
        n, p = len(self.nodes), int(self.pipe_from.numel())
        if len(set(self.nodes)) != n:
            raise ValueError(f"{where}: node names must be unique")
        for key in ("x", "y", "pipe_from", "pipe_to", "length", "diameter", "u_value"):
            size, dtype = (n if key in ("x", "y") else p), (torch.long if key.startswith("pipe_") else torch.float64)
            value = getattr(self, key)
            if value.shape != (size,) or value.dtype != dtype:
                raise ValueError(f"{where}: {key} must be {dtype} [{size}], got {value.dtype} {list(value.shape)}")
        if p != n - 1:
            raise ValueError(f"{where}: a radial network has n_nodes - 1 = {n - 1} pipes, got {p}")
        if not (bool((self.length > 0).all()) and bool((self.diameter > 0).all()) and bool((self.u_value >= 0).all())):
            raise ValueError(f"{where}: lengths and diameters must be > 0 and U-values >= 0")
        feed, depth, node_path = self._walk(where)
        sub = torch.tensor(self._substation_indices(where), dtype=torch.long)
        object.__setattr__(self, "substation_node", sub)
        object.__setattr__(self, "depth", torch.tensor(depth, dtype=torch.long))
        object.__setattr__(self, "feed_pipe", torch.tensor(feed, dtype=torch.long))
        object.__setattr__(self, "path", node_path[sub])

    def _walk(self, where: str) -> tuple[list[int], list[int], torch.Tensor]:
        """Feed pipe of each node, depth of each pipe, [n_nodes, P] path to each node; refuses a bad pipe order."""
        n, p = len(self.nodes), int(self.pipe_from.numel())
        feed, depth = [-1] * n, [0] * p
        node_path = torch.zeros(n, p, dtype=torch.bool)
        for k, (a, b) in enumerate(zip(self.pipe_from.tolist(), self.pipe_to.tolist())):
            if not (0 <= a < n and 0 < b < n):
                raise ValueError(
                    f"{where}: pipe {k} joins node indices {a} -> {b}, outside 0..{n - 1} (or into the plant)"
                )
            if feed[b] != -1:
                raise ValueError(f"{where}: node {self.nodes[b]} is fed by two pipes ({feed[b]} and {k})")
            if a != 0 and feed[a] == -1:
                raise ValueError(
                    f"{where}: pipe {k} leaves {self.nodes[a]} before the pipe feeding it: "
                    "pipes must be sorted by depth (read_destest_csv, generate_radial and layout_from_config do that)"
                )
            feed[b] = k
            depth[k] = 1 if a == 0 else depth[feed[a]] + 1
            node_path[b] = node_path[a]
            node_path[b, k] = True
        if any(d1 > d2 for d1, d2 in zip(depth, depth[1:])):
            raise ValueError(f"{where}: pipes must be sorted by depth, got depths {depth}")
        return feed, depth, node_path

    def _substation_indices(self, where: str) -> list[int]:
        """The node index of each substation; refuses unknown nodes, the plant and shared nodes."""
        index = {name: i for i, name in enumerate(self.nodes)}
        sub_nodes = []
        for s in self.substations:
            if s.node not in index:
                raise ValueError(f"{where}: substation on unknown node {s.node!r}")
            if index[s.node] == 0:
                raise ValueError(f"{where}: substation on the plant node {s.node}: hang it on a node behind a pipe")
            sub_nodes.append(index[s.node])
        if len(set(sub_nodes)) != len(sub_nodes):
            raise ValueError(f"{where}: a node carries two substations; give each its own node")
        return sub_nodes

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def n_pipes(self) -> int:
        return int(self.pipe_from.numel())

    @property
    def n_substations(self) -> int:
        return len(self.substations)

    @property
    def max_depth(self) -> int:
        return int(self.depth.max()) if self.n_pipes else 0

    @property
    def water_mass(self) -> torch.Tensor:
        """[P] kg of water in one pipe (supply or return) of each trench."""
        return WATER_DENSITY * math.pi / 4.0 * self.diameter**2 * self.length

    def node_index(self, name: str) -> int:
        """Index of node ``name``."""
        try:
            return self.nodes.index(name)
        except ValueError:
            raise ValueError(f"network {self.name} has no node {name!r}") from None

    def pipe_flow(self, substation_flow: torch.Tensor) -> torch.Tensor:
        """[..., P] kg/s through each pipe: the sum of the substation flows [..., S] downstream of it."""
        flow = torch.as_tensor(substation_flow, dtype=torch.float64)
        if flow.shape[-1:] != (self.n_substations,):
            raise ValueError(f"substation flow must be [..., {self.n_substations}] kg/s, got {list(flow.shape)}")
        return flow @ self.path.to(device=flow.device, dtype=torch.float64)


def supply_delay_hours(layout: NetworkLayout, substation_flow: torch.Tensor) -> torch.Tensor:
    """Steady plug-flow delay (h) from the plant to each substation, [..., S] for flows [..., S] kg/s.

    Each pipe carries the sum of the flows downstream; the delay is the sum over the path of
    the pipe's water mass over its flow (rho = :data:`WATER_DENSITY`). A path with a pipe
    that carries no flow never delivers: its delay is ``inf``.
    """
    flow = torch.as_tensor(substation_flow, dtype=torch.float64)
    if bool((flow < 0).any()) or not bool(torch.isfinite(flow).all()):
        raise ValueError("supply_delay_hours: substation flows must be finite and >= 0 kg/s")
    pipe = layout.pipe_flow(flow)
    path = layout.path.to(device=flow.device, dtype=torch.float64)
    mass = layout.water_mass.to(flow.device)
    still = pipe <= 0
    seconds = torch.where(still, 0.0, mass / torch.where(still, 1.0, pipe)) @ path.T
    blocked = (still.to(torch.float64) @ path.T) > 0
    return torch.where(blocked, math.inf, seconds) / 3600.0


# ---------------------------------------------------------------- assembly from records


@dataclass
class _Pipe:
    a: str
    b: str
    length: float
    diameter: float
    u_value: float
    where: str  # e.g. "network pipes.csv line 7: pipe N3 -> N9"
    peak_kw: float | None = None


@dataclass
class _Tree:
    nodes: list[str]  # plant first
    pipes: list[_Pipe]  # oriented a -> b (away from the plant), sorted by depth
    children: dict[str, list[str]]


def _orient(
    nodes: list[str] | None,
    pipes: list[_Pipe],
    plant: str,
    where: str,
    nodes_label: str,
    node_where: Mapping[str, str] | None = None,
) -> _Tree:
    """Orient the pipes away from ``plant`` and sort them by depth; refuse loops and islands.

    ``nodes``: the declared node names (then every pipe end must be one), or None to take
    them from the pipes in order of appearance; ``node_where``: where each was declared.
    """
    nodes = list(dict.fromkeys(n for p in pipes for n in (p.a, p.b))) if nodes is None else nodes
    known = set(nodes)
    for p in pipes:
        for end in (p.a, p.b):
            if end not in known:
                raise ValueError(f"{p.where}: node {end!r} is not in {nodes_label}: add it there or correct the name")
    if plant not in nodes:
        raise ValueError(f"{where}: plant node {plant!r} is not a node of the network (nodes: {nodes[:12]})")
    fed_by, oriented = _breadth_first(nodes, pipes, plant)
    islands = [n for n in nodes if n not in fed_by]
    if islands:
        first = islands[0]
        mention = (node_where or {}).get(first) or next((p.where for p in pipes if first in (p.a, p.b)), where)
        raise ValueError(
            f"{mention}: node {first!r} is not connected to the plant {plant} ({len(islands)} node(s) are not: "
            f"{islands[:8]}): add a pipe towards the plant or remove them"
        )
    oriented.sort(key=lambda t: (t[0], t[1]))
    order = [plant] + [n for n in nodes if n != plant]
    children: dict[str, list[str]] = {n: [] for n in order}
    for _, _, p in oriented:
        children[p.a].append(p.b)
    return _Tree(order, [p for _, _, p in oriented], children)


def _breadth_first(
    nodes: list[str], pipes: list[_Pipe], plant: str
) -> tuple[dict[str, int | None], list[tuple[int, int, _Pipe]]]:
    """Walk from ``plant`` depth by depth: each reached node's feed pipe, the pipes (depth, source order, pipe)."""
    adjacent: dict[str, list[int]] = {n: [] for n in nodes}
    for k, p in enumerate(pipes):
        if p.a == p.b:
            raise ValueError(f"{p.where}: a pipe from a node to itself; join two different nodes")
        adjacent[p.a].append(k)
        adjacent[p.b].append(k)
    fed_by: dict[str, int | None] = {plant: None}
    oriented: list[tuple[int, int, _Pipe]] = []
    depth, frontier = {plant: 0}, [plant]
    while frontier:
        nxt = []
        for u in frontier:
            for k in adjacent[u]:
                if k == fed_by[u]:
                    continue
                p = pipes[k]
                v = p.b if p.a == u else p.a
                if v in fed_by:
                    other = fed_by[v]
                    via = "the plant" if other is None else pipes[other].where
                    raise ValueError(
                        f"{p.where}: closes a loop: {v} is already reached from the plant ({via}); "
                        "a radial network has one path from the plant to each node: remove one of these pipes"
                    )
                fed_by[v] = k
                depth[v] = depth[u] + 1
                oriented.append((depth[v], k, _Pipe(u, v, p.length, p.diameter, p.u_value, p.where, p.peak_kw)))
                nxt.append(v)
        frontier = nxt
    return fed_by, oriented


def _tree_coordinates(tree: _Tree) -> dict[str, tuple[float, float]]:
    """Drawing coordinates without a nodes file: x the distance from the plant along the pipes, leaves 20 m apart."""
    x = {tree.nodes[0]: 0.0}
    for p in tree.pipes:  # sorted by depth: the upstream node is placed first
        x[p.b] = x[p.a] + p.length
    y: dict[str, float] = {}
    stack, leaves = [tree.nodes[0]], 0
    while stack:  # depth first, children in pipe order: the leaves' order down the drawing
        node = stack.pop()
        if not tree.children[node]:
            y[node], leaves = 20.0 * leaves, leaves + 1
        stack.extend(reversed(tree.children[node]))
    for p in reversed(tree.pipes):  # deepest first: a junction at the mean of its children
        if p.a not in y:  # its children, one pipe deeper, all have theirs
            kids = tree.children[p.a]
            y[p.a] = sum(y[k] for k in kids) / len(kids)
    return {n: (x[n], y[n]) for n in tree.nodes}


def _make_layout(
    name: str, tree: _Tree, xy: Mapping[str, tuple[float, float]], substations: Sequence[Substation]
) -> NetworkLayout:
    index = {n: i for i, n in enumerate(tree.nodes)}
    f64 = torch.float64
    return NetworkLayout(
        name=name,
        nodes=tuple(tree.nodes),
        x=torch.tensor([float(xy[n][0]) for n in tree.nodes], dtype=f64),
        y=torch.tensor([float(xy[n][1]) for n in tree.nodes], dtype=f64),
        pipe_from=torch.tensor([index[p.a] for p in tree.pipes], dtype=torch.long),
        pipe_to=torch.tensor([index[p.b] for p in tree.pipes], dtype=torch.long),
        length=torch.tensor([p.length for p in tree.pipes], dtype=f64),
        diameter=torch.tensor([p.diameter for p in tree.pipes], dtype=f64),
        u_value=torch.tensor([p.u_value for p in tree.pipes], dtype=f64),
        substations=tuple(sorted(substations, key=lambda s: index[s.node])),
    )


def _read_pipe(a: str, b: str, cells: Sequence[Any], names: Sequence[str], where: str, peak: Any = None) -> _Pipe:
    """Pipe ``a -> b`` from length, inner diameter, U-value (named ``names``) and peak load cells; refuses bad ones."""
    length, diameter, u_value = (_number(cell, what, where) for cell, what in zip(cells, names))
    p = _Pipe(a, b, length, diameter, u_value, where, _number(peak, _PIPE_OPTIONAL["peak"], where) if peak else None)
    for value, what in zip((length, diameter), names):
        if not value > 0:
            raise ValueError(f"{where}: {what} must be > 0, got {value}")
    if not u_value >= 0:
        raise ValueError(f"{where}: {names[2]} must be >= 0, got {u_value}")
    return p


@dataclass
class _Nodes:
    """Declared nodes in order: coordinates, where each was declared, its first mention for duplicates."""

    xy: dict[str, tuple[float, float]] = field(default_factory=dict)
    where: dict[str, str] = field(default_factory=dict)
    first: dict[str, str] = field(default_factory=dict)

    def add(self, node: str, x: Any, y: Any, names: tuple[str, str], where: str, first: str) -> None:
        if node in self.first:
            raise ValueError(f"{where}: duplicated node (first {self.first[node]}): give each node once")
        self.first[node], self.where[node] = first, where
        self.xy[node] = (_number(x, names[0], where), _number(y, names[1], where))


def _substation(node: str, spec: Mapping[str, Any], where: str, peak_kw: float | None = None) -> Substation:
    """A Substation on ``node`` from a mapping of its fields; ``scale: from_peak_power`` uses ``peak_kw``."""
    spec = dict(spec)
    design_kw = spec.pop("building_design_kw", None)
    unknown = sorted(set(spec) - set(SUBSTATION_FIELDS))
    if unknown:
        raise ValueError(f"{where}: unknown substation field(s) {unknown}; known: {list(SUBSTATION_FIELDS)}")
    if not spec.get("building"):
        raise ValueError(
            f"{where}: substation on {node} has no building: give building: <name> (a conf/building/<name>.yaml)"
        )
    scale = spec.get("scale", 1.0)
    if scale == "from_peak_power":
        if design_kw is None:
            raise ValueError(f"{where}: scale: from_peak_power needs building_design_kw (design load of one copy, kW)")
        if peak_kw is None:
            raise ValueError(f"{where}: scale: from_peak_power but no peak power is known for node {node}")
        kw = _number(design_kw, "building_design_kw", where)
        if not kw > 0:
            raise ValueError(f"{where}: building_design_kw must be > 0, got {kw}")
        scale = peak_kw / kw
    spec["scale"] = scale
    try:
        return Substation(node=node, **spec)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None


# ---------------------------------------------------------------- DESTEST CSV

_PIPE_COLUMNS = {
    "from": "Beginning Node",
    "to": "Ending Node",
    "length": "Length [m]",
    "diameter": "Inner Diameter [m]",
    "u_value": "U-value [W/mK]",
}
_PIPE_OPTIONAL = {"peak": "Peak Load [kW]"}
_NODE_COLUMNS = {"node": "Node", "x": "X-Position [m]", "y": "Y-Position [m]", "peak": "Peak power [kW]"}


def _norm(header: str) -> str:
    return " ".join(header.split()).lower()


def _read_csv(path: Path, required: Mapping[str, str], optional: Mapping[str, str]) -> list[tuple[int, dict]]:
    """Rows of a CSV as (line number, {key: cell}), columns matched by name (whitespace and case aside)."""
    if not path.is_file():
        raise FileNotFoundError(f"network CSV {path} does not exist")
    with path.open(newline="", encoding="utf-8-sig") as handle:
        text = handle.read()
    first = text.splitlines()[0] if text.strip() else ""
    delimiter = ";" if first.count(";") > first.count(",") else ","
    reader = csv.reader(text.splitlines(), delimiter=delimiter)
    header = next(reader, None)
    if header is None:
        raise ValueError(f"network {path.name}: the file is empty; it needs a header {list(required.values())}")
    position = {_norm(h): i for i, h in enumerate(header)}
    columns: dict[str, int] = {}
    for key, title in {**required, **optional}.items():
        if _norm(title) in position:
            columns[key] = position[_norm(title)]
        elif key in required:
            raise ValueError(
                f"network {path.name} line 1: no column '{title}' (found {[h.strip() for h in header]}); "
                f"the file needs {list(required.values())}"
            )
    rows = []
    for cells in reader:
        if not any(c.strip() for c in cells):
            continue
        line = reader.line_num
        if len(cells) <= max(columns.values()):
            raise ValueError(f"network {path.name} line {line}: {len(cells)} cells, the header has {len(header)}")
        rows.append((line, {key: cells[i].strip() for key, i in columns.items()}))
    return rows


def read_destest_csv(
    pipes_csv: str | Path,
    nodes_csv: str | Path | None = None,
    *,
    plant_node: str,
    substation: Mapping[str, Any] | None = None,
    name: str | None = None,
) -> NetworkLayout:
    """A layout from CSVs in the layout of IBPSA Project 1's DESTEST network.

    ``pipes_csv``: columns ``Beginning Node, Ending Node, Length [m], Inner Diameter [m],
    U-value [W/mK]`` (``Peak Load [kW]`` optional; others such as ``Insulation Thickness [m]``
    ignored). Pipes may be listed in either direction; they are re-oriented away from
    ``plant_node``. ``nodes_csv``: columns ``Node, X-Position [m], Y-Position [m], Peak power
    [kW]``; its nodes with peak power > 0 are the substations. Without it the leaves are, peak
    power taken from their pipe's ``Peak Load [kW]`` and coordinates drawn from the tree.
    ``substation``: the substations' fields (``building`` required; ``scale: from_peak_power``
    with ``building_design_kw`` sets scale = peak power / building_design_kw).
    """
    pipes_path = Path(pipes_csv)
    label = f"network {pipes_path.name}"
    if not substation or not substation.get("building"):
        raise ValueError(
            f"{label}: substation must give at least building: <name> (a conf/building/<name>.yaml), "
            f"got {dict(substation or {})}"
        )
    pipes = _csv_pipes(pipes_path)
    if nodes_csv is None:
        tree = _orient(None, pipes, plant_node, label, "the pipes")
        xy = _tree_coordinates(tree)
        feed = {p.b: p for p in tree.pipes}
        subs = [
            _substation(n, substation, feed[n].where, feed[n].peak_kw) for n in tree.nodes[1:] if not tree.children[n]
        ]
    else:
        nodes_path = Path(nodes_csv)
        nodes, peaks = _csv_nodes(nodes_path)
        tree = _orient(list(nodes.xy), pipes, plant_node, f"network {nodes_path.name}", nodes_path.name, nodes.where)
        xy = nodes.xy
        # DESTEST gives the plant node the total peak: the plant is never a substation
        subs = [_substation(n, substation, nodes.where[n], peaks[n]) for n in tree.nodes[1:] if peaks[n] > 0]
    if not subs:
        raise ValueError(f"{label}: no substations (no node with Peak power [kW] > 0, or no leaf)")
    return _make_layout(name or pipes_path.stem, tree, xy, subs)


def _csv_pipes(path: Path) -> list[_Pipe]:
    """The pipes of a DESTEST pipes CSV, as listed."""
    label = f"network {path.name}"
    names = (_PIPE_COLUMNS["length"], _PIPE_COLUMNS["diameter"], _PIPE_COLUMNS["u_value"])
    pipes = []
    for line, row in _read_csv(path, _PIPE_COLUMNS, _PIPE_OPTIONAL):
        where = f"{label} line {line}: pipe {row['from']} -> {row['to']}"
        if not row["from"] or not row["to"]:
            raise ValueError(f"{where}: Beginning Node and Ending Node must both be given")
        cells = (row["length"], row["diameter"], row["u_value"])
        pipes.append(_read_pipe(row["from"], row["to"], cells, names, where, row.get("peak")))
    if not pipes:
        raise ValueError(f"{label}: no pipes")
    return pipes


def _csv_nodes(path: Path) -> tuple[_Nodes, dict[str, float]]:
    """The nodes of a DESTEST nodes CSV and their peak power, kW."""
    label = f"network {path.name}"
    nodes, peaks = _Nodes(), {}
    for line, row in _read_csv(path, _NODE_COLUMNS, {}):
        node = row["node"]
        where = f"{label} line {line}: node {node}"
        if not node:
            raise ValueError(f"{label} line {line}: the Node cell is empty")
        nodes.add(node, row["x"], row["y"], (_NODE_COLUMNS["x"], _NODE_COLUMNS["y"]), where, f"on line {line}")
        peaks[node] = _number(row["peak"] or 0.0, _NODE_COLUMNS["peak"], where)
        if peaks[node] < 0:
            raise ValueError(f"{where}: Peak power [kW] must be >= 0, got {peaks[node]}")
    return nodes, peaks


# ---------------------------------------------------------------- generator


def _uniform(gen: torch.Generator, lo: float, hi: float, n: int | None = None) -> Any:
    """Uniform in [lo, hi): a float, or [n] float64 when ``n`` is given."""
    u = lo + (hi - lo) * torch.rand(1 if n is None else n, generator=gen, dtype=torch.float64)
    return float(u) if n is None else u


def generate_radial(
    *,
    seed: int,
    n_substations: int,
    design_flow: Callable[[tuple[Substation, ...]], torch.Tensor],
    name: str | None = None,
    building: str = "multi_apartment",
    trunks: int = 1,
    branch_size: tuple[int, int] = (1, 4),
    scale: tuple[float, float] = (3.0, 12.0),
    envelope: tuple[float, float] = (0.8, 1.6),
    side_facing: float = 0.2,
    floor_heating: float = 0.2,
    radiator_exponent: tuple[float, float] = (1.25, 1.35),
    oversize: tuple[float, float] = (1.0, 1.6),
    design_delay_h: tuple[float, float] = (0.6, 0.9),
) -> NetworkLayout:
    """A seeded radial network like a northern Chinese secondary network.

    One heat station (node ``plant`` at the origin); ``trunks`` mains along streets (east, west,
    then parallel streets 600 m further north before stretching), each with branch lines of
    ``branch_size`` buildings (uniform, inclusive) perpendicular to it, each on a service pipe.
    Buildings (all ``building`` config) draw, in this order: scale (copies, uniform in
    ``scale``), an age that sets envelope (uniform in ``envelope``, older leakier) and floor
    heating (only the newest 40 %, half of them: ``floor_heating`` of all on average), facades
    turned 90 or 270 degrees with probability ``side_facing`` (else 0), the radiator exponent
    and the oversize factor (uniform in their ranges).

    Diameters: the smallest :data:`PIPE_SERIES` size whose velocity stays within its limit at
    the pipe's design flow, the sum of ``design_flow(substations)`` ([S] kg/s) downstream.
    Lengths: feeders (30-100 m) and trunk sections (60-120 m) are drawn, then stretched by one
    factor so that the plug-flow delay to the farthest substation at design flow is a value
    drawn uniform in ``design_delay_h`` (h; at 35 % of design flow it is 1 / 0.35 times that);
    branch (15-30 m, then 30-70 m steps) and service pipes (10-25 m) keep their drawn lengths.
    Node names: ``plant``, ``T<trunk>.<junction>``, ``B<trunk>.<junction>.<i>``, ``S<nnn>``.
    """
    _check_generator(n_substations, trunks, branch_size, side_facing, floor_heating, design_delay_h)
    gen = torch.Generator().manual_seed(int(seed))
    subs = _draw_buildings(
        gen, n_substations, building, scale, envelope, side_facing, floor_heating, radiator_exponent, oversize
    )
    place, pipes = _draw_topology(gen, n_substations, trunks, int(branch_size[0]), int(branch_size[1]))
    label = name or f"radial{n_substations}_seed{seed}"
    records = [_Pipe(a, b, length, 1.0, 0.0, f"network {label}: pipe {a} -> {b}") for a, b, length in pipes]
    tree = _orient(list(place), records, "plant", f"network {label}", "the generated nodes")
    draft = _make_layout(label, tree, {n: (v[0] + v[2], v[1] + v[3]) for n, v in place.items()}, subs)
    flow = torch.as_tensor(design_flow(draft.substations), dtype=torch.float64).cpu()
    if flow.shape != (n_substations,) or not bool(torch.isfinite(flow).all()) or not bool((flow > 0).all()):
        raise ValueError(f"generate_radial: design_flow must return [{n_substations}] finite kg/s > 0, got {flow}")
    return _size_and_stretch(draft, place, flow, _uniform(gen, *design_delay_h))


def _check_generator(
    n_substations: int,
    trunks: int,
    branch_size: tuple[int, int],
    side_facing: float,
    floor_heating: float,
    design_delay_h: tuple[float, float],
) -> None:
    """Refuse :func:`generate_radial` arguments out of range, before anything is drawn."""
    if n_substations < 1 or trunks < 1:
        raise ValueError(f"generate_radial: need n_substations >= 1 and trunks >= 1, got {n_substations}, {trunks}")
    if not 1 <= int(branch_size[0]) <= int(branch_size[1]):
        raise ValueError(f"generate_radial: branch_size must be 1 <= min <= max, got {list(branch_size)}")
    if not (0.0 <= side_facing <= 1.0 and 0.0 <= floor_heating <= 0.4):
        raise ValueError(
            f"generate_radial: side_facing must be in [0, 1] and floor_heating in [0, 0.4] (only the newest 40 % "
            f"of blocks get floor heating), got {side_facing}, {floor_heating}"
        )
    if not 0 < design_delay_h[0] <= design_delay_h[1]:
        raise ValueError(f"generate_radial: design_delay_h must be 0 < min <= max h, got {list(design_delay_h)}")


def _draw_buildings(
    gen: torch.Generator,
    s: int,
    building: str,
    scale: tuple[float, float],
    envelope: tuple[float, float],
    side_facing: float,
    floor_heating: float,
    radiator_exponent: tuple[float, float],
    oversize: tuple[float, float],
) -> tuple[Substation, ...]:
    """The substations ``S001``.. in the draw order :func:`generate_radial` gives."""
    scales = _uniform(gen, *scale, s)
    age = torch.rand(s, generator=gen, dtype=torch.float64)  # 0 newest .. 1 oldest
    envelopes = envelope[0] + (envelope[1] - envelope[0]) * age
    floor = (age < 0.4) & (torch.rand(s, generator=gen, dtype=torch.float64) < floor_heating / 0.4)
    turned = torch.rand(s, generator=gen, dtype=torch.float64) < side_facing
    turn = torch.where(torch.rand(s, generator=gen, dtype=torch.float64) < 0.5, 90.0, 270.0)
    exponents = _uniform(gen, *radiator_exponent, s)
    oversizes = _uniform(gen, *oversize, s)
    return tuple(
        Substation(
            node=f"S{i + 1:03d}",
            building=building,
            scale=round(float(scales[i]), 3),
            envelope=round(float(envelopes[i]), 3),
            orientation=float(turn[i]) if bool(turned[i]) else 0.0,
            emitter="floor" if bool(floor[i]) else "radiator",
            radiator_exponent=round(float(exponents[i]), 3),
            oversize=round(float(oversizes[i]), 3),
        )
        for i in range(s)
    )


#: A drawn node's place (ax, ay, bx, by): at x = ax f + bx, y = ay f + by for a stretch f of the mains.
_Place = tuple[float, float, float, float]


def _draw_topology(
    gen: torch.Generator, s: int, trunks: int, lo_b: int, hi_b: int
) -> tuple[dict[str, _Place], list[tuple[str, str, float]]]:
    """Branches of lo_b..hi_b buildings dealt to the trunks in turn: the places and pipes (from, to, length)."""
    groups: list[int] = []
    while sum(groups) < s:
        groups.append(min(int(torch.randint(lo_b, hi_b + 1, (1,), generator=gen)), s - sum(groups)))
    place: dict[str, _Place] = {"plant": (0.0, 0.0, 0.0, 0.0)}
    pipes: list[tuple[str, str, float]] = []
    # per trunk: (last node, along-street position, sign, street, branches so far)
    trunk_end: list[tuple[str, float, float, float, int]] = []
    for k in range(min(trunks, len(groups))):
        sign, street = (1.0 if k % 2 == 0 else -1.0), 600.0 * (k // 2)
        first = f"T{k + 1}.0"
        offset = _uniform(gen, 30.0, 100.0)
        place[first] = (sign * offset, street, 0.0, 0.0)
        pipes.append(("plant", first, offset + street))
        trunk_end.append((first, offset, sign, street, 0))
    for g, size in enumerate(groups):
        k = g % len(trunk_end)
        prev, along, sign, street, branch = trunk_end[k]
        spacing = _uniform(gen, 60.0, 120.0)
        along += spacing
        branch += 1
        junction = f"T{k + 1}.{branch}"
        place[junction] = (sign * along, street, 0.0, 0.0)
        pipes.append((prev, junction, spacing))
        trunk_end[k] = (junction, along, sign, street, branch)
        side = 1.0 if torch.rand(1, generator=gen) < 0.5 else -1.0
        up, reach = junction, 0.0
        for i in range(size):
            step = _uniform(gen, 15.0, 30.0) if i == 0 else _uniform(gen, 30.0, 70.0)
            reach += step
            node = f"B{k + 1}.{branch}.{i + 1}"
            place[node] = (sign * along, street, 0.0, side * reach)
            pipes.append((up, node, step))
            service = _uniform(gen, 10.0, 25.0)
            sub = f"S{sum(groups[:g]) + i + 1:03d}"
            place[sub] = (sign * along, street, service, side * reach)
            pipes.append((node, sub, service))
            up = node
    return place, pipes


def _size_and_stretch(
    draft: NetworkLayout, place: Mapping[str, _Place], flow: torch.Tensor, target: float
) -> NetworkLayout:
    """Size the pipes for design flow [S] kg/s; stretch the mains to a ``target`` h delay to the farthest substation."""
    ends = [(draft.nodes[a], draft.nodes[b]) for a, b in zip(draft.pipe_from.tolist(), draft.pipe_to.tolist())]
    is_main = torch.tensor([b.startswith("T") for _, b in ends])  # the mains are the pipes into trunk nodes
    sizes = []
    for m, (a, b) in zip(draft.pipe_flow(flow).tolist(), ends):  # the smallest size within its velocity limit
        fits = [z for z in PIPE_SERIES if m / (WATER_DENSITY * math.pi / 4.0 * z.inner_diameter**2) <= z.velocity_limit]
        if not fits:
            big = PIPE_SERIES[-1]
            raise ValueError(
                f"network {draft.name}: pipe {a} -> {b}: design flow {m:.1f} kg/s exceeds DN {big.dn} at "
                f"{big.velocity_limit} m/s: use more trunks or fewer substations"
            )
        sizes.append(fits[0])
    diameter = torch.tensor([z.inner_diameter for z in sizes], dtype=torch.float64)
    # delay_s(f) = f a_s + b_s; the largest equals the target at f = min_s (target - b_s) / a_s.
    seconds = WATER_DENSITY * math.pi / 4.0 * diameter**2 * draft.length / draft.pipe_flow(flow)
    path = draft.path.to(torch.float64)
    a = torch.where(is_main, seconds, 0.0) @ path.T / 3600.0
    b = torch.where(is_main, 0.0, seconds) @ path.T / 3600.0
    stretch = float(((target - b) / a).min())
    if not stretch > 0:
        raise ValueError(f"generate_radial: the branches alone exceed the {target:.2f} h delay target; lower it")
    return replace(  # drawing: positions along the mains stretch the same way, branch offsets stay as drawn
        draft,
        x=torch.tensor([place[n][0] * stretch + place[n][2] for n in draft.nodes], dtype=torch.float64),
        y=torch.tensor([place[n][1] * stretch + place[n][3] for n in draft.nodes], dtype=torch.float64),
        length=torch.where(is_main, draft.length * stretch, draft.length),
        diameter=diameter,
        u_value=torch.tensor([z.u_value for z in sizes], dtype=torch.float64),
    )


# ---------------------------------------------------------------- conf/network/*.yaml


def _resolve(path: Any) -> Path:
    """``path``, a relative one against the project root."""
    from torchdh.config import CONF_DIR

    p = Path(str(path))
    return p if p.is_absolute() else CONF_DIR.parent / p


_INLINE_PIPE_KEYS = {"from", "to", "length", "diameter", "u_value", "dn"}
_INLINE_NODE_KEYS = {"name", "x", "y", "substation"}


def _inline(layout: Mapping[str, Any], name: str) -> NetworkLayout:
    label = f"network {name} layout"
    defaults = dict(layout.get("substation") or {})
    node_list, pipe_list = layout.get("nodes"), layout.get("pipes")
    if not node_list or not pipe_list:
        raise ValueError(f"{label}: an inline layout needs nodes: [...] and pipes: [...]")
    nodes, specs = _inline_nodes(node_list, label, defaults)
    pipes = [_inline_pipe(pipe, f"{label}.pipes[{i}]") for i, pipe in enumerate(pipe_list)]
    plant = str(layout.get("plant", next(iter(nodes.xy))))
    tree = _orient(list(nodes.xy), pipes, plant, label, "layout.nodes", nodes.where)
    if plant in specs:
        raise ValueError(f"{nodes.where[plant]}: the plant node cannot carry a substation")
    subs = [_substation(n, spec, nodes.where[n]) for n, spec in specs.items()]
    if not subs:
        raise ValueError(f"{label}: no substations; mark nodes with substation: true or {{building: ..., scale: ...}}")
    return _make_layout(name, tree, nodes.xy, subs)


def _inline_nodes(node_list: Sequence[Any], label: str, defaults: Mapping[str, Any]) -> tuple[_Nodes, dict[str, dict]]:
    """An inline layout's nodes and the substation fields (over ``defaults``) of those that carry one."""
    nodes, specs = _Nodes(), {}
    for i, node in enumerate(node_list):
        where = f"{label}.nodes[{i}]"
        if not isinstance(node, Mapping) or "name" not in node:
            raise ValueError(f"{where}: each node is a mapping with a name (and x, y, substation), got {node!r}")
        unknown = sorted(set(node) - _INLINE_NODE_KEYS)
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {unknown}; a node has {sorted(_INLINE_NODE_KEYS)}")
        n = str(node["name"])
        where = f"{where}: node {n}"
        nodes.add(n, node.get("x", 0.0), node.get("y", 0.0), ("x", "y"), where, f"at nodes[{i}]")
        sub = node.get("substation")
        if sub is True or isinstance(sub, Mapping):
            specs[n] = {**defaults, **(sub if isinstance(sub, Mapping) else {})}
        elif sub not in (None, False):
            raise ValueError(f"{where}: substation must be true or a mapping of its fields, got {sub!r}")
    return nodes, specs


def _inline_pipe(pipe: Any, where: str) -> _Pipe:
    """One ``pipes:`` entry of an inline layout; ``dn:`` gives the diameter and U-value not given."""
    if not isinstance(pipe, Mapping) or "from" not in pipe or "to" not in pipe:
        raise ValueError(f"{where}: each pipe is a mapping with from, to, length and diameter/u_value or dn")
    unknown = sorted(set(pipe) - _INLINE_PIPE_KEYS)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; a pipe has {sorted(_INLINE_PIPE_KEYS)}")
    where = f"{where}: pipe {pipe['from']} -> {pipe['to']}"
    size = None
    if "dn" in pipe:
        try:
            size = pipe_size(pipe["dn"])
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None
    missing = [k for k in ("length", "diameter", "u_value") if k not in pipe and (size is None or k == "length")]
    if missing:
        raise ValueError(f"{where}: missing {missing} (diameter and u_value may come from dn: <DN>)")
    diameter, u_value = (size.inner_diameter, size.u_value) if size else (None, None)
    cells = (pipe["length"], pipe.get("diameter", diameter), pipe.get("u_value", u_value))
    return _read_pipe(str(pipe["from"]), str(pipe["to"]), cells, ("length", "diameter", "u_value"), where)


#: The keys of a generated layout: generate_radial's arguments but the ones layout_from_config gives.
_GENERATOR_KEYS = set(inspect.signature(generate_radial).parameters) - {"design_flow", "name"}


def layout_from_config(
    node: Mapping[str, Any], *, design_flow: Callable[[tuple[Substation, ...]], torch.Tensor] | None = None
) -> NetworkLayout:
    """The layout of a ``conf/network/*.yaml`` ``layout`` node (``layout.source``: generated, csv or inline).

    generated: :func:`generate_radial`'s arguments; ``design_flow`` sizes the pipes (else
    an error). csv: ``pipes`` and
    optional ``nodes`` paths (relative ones against the project root), ``plant`` and
    ``substation`` as in :func:`read_destest_csv`. inline: ``plant``, ``substation``
    defaults, ``nodes`` (name, x, y, substation: true or fields) and ``pipes`` (from, to,
    length and diameter + u_value or dn).
    """
    cfg = dict(to_plain(node))
    source = cfg.pop("source", None)
    name = str(cfg.pop("name", None) or source)
    if source == "generated":
        unknown = sorted(set(cfg) - _GENERATOR_KEYS)
        if unknown:
            raise ValueError(
                f"network {name} layout: unknown key(s) {unknown}; generated takes {sorted(_GENERATOR_KEYS)}"
            )
        if design_flow is None:
            raise ValueError(
                f"network {name} layout: a generated layout sizes its pipes from the substations' design flows: "
                "pass design_flow (torchdh.district.model.design_flows does it from the buildings' design loads)"
            )
        missing = [k for k in ("seed", "n_substations") if k not in cfg]
        if missing:
            raise ValueError(f"network {name} layout: a generated layout needs {missing}")
        for key in ("branch_size", "scale", "envelope", "radiator_exponent", "oversize", "design_delay_h"):
            if key in cfg:
                cfg[key] = tuple(cfg[key])
        return generate_radial(name=name, design_flow=design_flow, **cfg)
    if source == "csv":
        for key in ("pipes", "plant", "substation"):
            if key not in cfg:
                raise ValueError(f"network {name} layout: source csv needs {key}")
        nodes = cfg.get("nodes")
        return read_destest_csv(
            _resolve(cfg["pipes"]),
            _resolve(nodes) if nodes else None,
            plant_node=str(cfg["plant"]),
            substation=cfg["substation"],
            name=name,
        )
    if source == "inline":
        return _inline(cfg, name)
    raise ValueError(f"network layout: source must be generated, csv or inline, got {source!r}")
