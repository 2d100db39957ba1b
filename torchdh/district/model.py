"""A district network as a physics model: one plant, radial supply and return pipes, many buildings.

Each substation's building is one of the building configs (``conf/building``), turned to its
orientation, with its envelope scaled, fed directly by the network water (the direct connection of
a Chinese secondary network) through its emitter:

- ``radiator``: EN 442, Q = Qn (dT_lm / 49.83 K)^n, sized at the design point (``design``: supply and
  return temperature, indoor and outdoor temperature) times the substation's ``oversize``; heat split
  between the room air and the walls (``radiator_convective_share``);
- ``floor``: the config's radiant floor, Q = m cp (1 - exp(-UA / (m cp))) (Ts - Tfloor).

A building of ``scale`` s is s parallel copies of its config: its flow and heat are s times one copy's,
its temperatures one copy's. The envelope's RC network (air, mass, floor of every apartment) is
discretised exactly over a sub-step (flow-independent); the emitters act on it as heat inputs held over
the sub-step, the mean of their heat at its start and at its predicted end (Heun's predictor-corrector:
second order; against the single-building model's exact hourly coupling 2e-5 K at 6 sub-steps, the
first-order start value gave 0.0017 K). The substation's flow is set each hour by its valve
(``valves``): ``constant`` (manually balanced design flows) or ``thermostatic`` (a proportional valve on
the building's mean indoor temperature, open at ``setpoint - band / 2``, closed at ``setpoint + band / 2``).

Pipes: :class:`torchdh.district.pipes.PipeNetwork` (plug flow, losses to a ground whose temperature
follows the outdoor temperature's running mean, damped: ``ground``). The plant's flow is the sum of
the substations' flows; the pump lifts the worst path's pressure drop plus ``substation_pressure``.

The model is a :class:`torchdh.building.PhysicsModel`: ``indoor_temp`` is one temperature per building
(the mean over its heated apartments), ``return_temp`` the plant's return, ``heat_delivered`` the heat
the plant puts into the network (W, hour means); ``mass_flow`` is the plant's flow with every valve
open (its design flow at 1x: :attr:`nominal_mass_flow`), which the valves share in their design ratio.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from tqdm.auto import tqdm

from torchdh.building.network import BOUNDARIES, FLUXES, BuildingNetwork, build_network
from torchdh.constants import FACADES, STEP_SECONDS, WATER_CP, WATER_DENSITY
from torchdh.district.layout import NetworkLayout, Substation, layout_from_config, supply_delay_hours
from torchdh.district.pipes import PipeNetwork
from torchdh.utils.io import to_plain

__all__ = ["DistrictNetwork", "building_config", "VALVES", "EN442_DELTA_T"]

#: Valve modes of the substations.
VALVES = ("constant", "thermostatic")
#: K, the logarithmic mean temperature difference of EN 442's nominal point 75/65/20 C.
EN442_DELTA_T = 10.0 / math.log(55.0 / 45.0)
WEATHER_KEYS = ("hour_of_day", "outdoor_temp", "facade_irradiance")
_N_INPUTS = len(BOUNDARIES) + len(FLUXES)


def building_config(name: str) -> dict[str, Any]:
    """The building config ``conf/building/<name>.yaml`` as a plain dict, its ``defaults`` merged in."""
    from torchdh.config import CONF_DIR

    path = CONF_DIR / "building" / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (CONF_DIR / "building").glob("*.yaml"))
        raise ValueError(f"no building config {name!r} (conf/building/{name}.yaml); known: {known}")
    node = OmegaConf.load(path)
    defaults = list(node.pop("defaults", []))
    merged = OmegaConf.create()
    for entry in defaults:
        merged = OmegaConf.merge(merged, node if entry == "_self_" else building_config(str(entry)))
    if "_self_" not in defaults:
        merged = OmegaConf.merge(merged, node)
    return to_plain(merged)


@dataclass(frozen=True)
class Design:
    """The network's design point: temperatures C."""

    supply_temp: float = 75.0
    return_temp: float = 50.0
    indoor_temp: float = 18.0
    outdoor_temp: float = -7.0

    @property
    def log_mean_difference(self) -> float:
        """dT_lm of a radiator at the design point, K."""
        a, b = self.supply_temp - self.indoor_temp, self.return_temp - self.indoor_temp
        return (a - b) / math.log(a / b)


@dataclass(frozen=True)
class Buildings:
    """The substations' buildings, one copy each, padded to a common state width n; S substations, r rooms.

    ``phi`` [S, n, n], ``gamma_weather`` [S, n, 9] (inputs: outdoor, ground, neighbour, irradiance E S W N,
    internal-gain profile), ``gamma_heat`` [S, n, r] (W of emitter heat per room) over one sub-step.
    """

    phi: torch.Tensor
    gamma_weather: torch.Tensor
    gamma_heat: torch.Tensor
    laplacian: torch.Tensor  # [S, n, n] W/K, for steady states
    boundary: torch.Tensor  # [S, n, 3]
    flux_gain: torch.Tensor  # [S, n, 5]
    injection: torch.Tensor  # [S, n, r] where a room's emitter heat goes (shares)
    air: torch.Tensor  # [S, r] long, air node of each room
    sensed: torch.Tensor  # [S, r] long, the node the emitter exchanges with (floor or air)
    room: torch.Tensor  # [S, r] bool, a heated room (False: padding)
    flow_share: torch.Tensor  # [S, r] share of the copy's flow through each room's loop
    floor_ua: torch.Tensor  # [S, r] W/K, radiant floor water-to-screed
    radiator_nominal: torch.Tensor  # [S, r] W, EN 442 Qn (0 for floor emitters)
    exponent: torch.Tensor  # [S] EN 442 n
    radiator: torch.Tensor  # [S] bool
    scale: torch.Tensor  # [S] copies
    ground_temp: torch.Tensor  # [S] C, under the building
    neighbour_temp: torch.Tensor  # [S] C
    internal_profile: torch.Tensor  # [S, 24]
    design_heat: torch.Tensor  # [S] W, whole building (x scale) at the design point
    design_flow: torch.Tensor  # [S] kg/s, whole building


def _design_loads(net: BuildingNetwork, design: Design) -> torch.Tensor:
    """Each heated room's steady heat need at the design point (W, one copy): occupied air held at the
    design indoor temperature, no sun, no internal gains, heat given to the air."""
    n = net.n_states
    occupied = torch.nonzero(net.occupied).squeeze(-1)
    fixed = occupied  # air nodes of the heated rooms
    free = torch.tensor([i for i in range(n) if i not in set(fixed.tolist())], dtype=torch.long)
    bound = torch.tensor([design.outdoor_temp, net.ground_temp, net.neighbour_temp], dtype=torch.float64)
    held = torch.full((fixed.numel(),), design.indoor_temp, dtype=torch.float64)
    rhs = net.boundary @ bound - net.laplacian[:, fixed] @ held
    inject = torch.zeros(n, fixed.numel(), dtype=torch.float64)
    inject[fixed, torch.arange(fixed.numel())] = 1.0
    system = torch.cat([net.laplacian[:, free], -inject], 1)
    return torch.linalg.solve(system, rhs)[free.numel() :]


def _rotate(flux_gain: torch.Tensor, degrees: float) -> torch.Tensor:
    """Flux gains of a building turned clockwise by a multiple of 90 degrees (facades E, S, W, N)."""
    if degrees % 90:
        raise ValueError(f"substation orientation must be a multiple of 90 degrees, got {degrees}")
    k = int(degrees // 90) % 4
    facades = flux_gain[:, : len(FACADES)]
    return torch.cat([torch.roll(facades, k, dims=1), flux_gain[:, len(FACADES) :]], 1)


def _one_building(sub: Substation, design: Design, convective: float) -> dict[str, Any]:
    cfg = building_config(sub.building)
    scale = dict(cfg.get("scale") or {})
    cfg["scale"] = {**scale, "envelope": float(scale.get("envelope", 1.0)) * sub.envelope}
    net = build_network(cfg)
    occupied = torch.nonzero(net.occupied).squeeze(-1)
    n_apt, r = net.n_apartments, occupied.numel()
    loads = _design_loads(net, design)  # [r] W
    radiator = sub.emitter == "radiator"
    inject = torch.zeros(net.n_states, r, dtype=torch.float64)
    rooms = torch.arange(r)
    if radiator:
        inject[occupied, rooms] = convective
        inject[n_apt + occupied, rooms] = 1.0 - convective
        sensed = occupied
    else:
        inject[2 * n_apt + occupied, rooms] = 1.0
        sensed = 2 * n_apt + occupied
    nominal = sub.oversize * loads / (design.log_mean_difference / EN442_DELTA_T) ** sub.radiator_exponent
    weights = net.flow_weights[occupied]
    design_flow = loads.sum() / (WATER_CP * (design.supply_temp - design.return_temp))
    return {
        "net": net,
        "flux_gain": _rotate(net.flux_gain, sub.orientation),
        "inject": inject,
        "air": occupied,
        "sensed": sensed,
        "share": weights / weights.sum(),
        "floor_ua": net.emitter_ua[occupied] * sub.oversize,
        "nominal": nominal if radiator else torch.zeros(r, dtype=torch.float64),
        "design_heat": loads.sum() * sub.scale,
        "design_flow": design_flow * sub.scale,
    }


def design_flows(substations: tuple[Substation, ...], design: Design) -> torch.Tensor:
    """Each substation's design flow [S] kg/s: its building's design heat load over cp (supply - return)."""
    return torch.stack([_one_building(sub, design, 1.0)["design_flow"] for sub in substations])


def _pad(rows: list[torch.Tensor], width: int, fill: float = 0.0) -> torch.Tensor:
    out = torch.full((len(rows), width, *rows[0].shape[1:]), fill, dtype=rows[0].dtype)
    for i, row in enumerate(rows):
        out[i, : row.shape[0]] = row
    return out


def assemble_buildings(
    substations: tuple[Substation, ...], design: Design, substeps: int, convective: float
) -> Buildings:
    """The buildings of ``substations``, each discretised exactly over one sub-step, padded and stacked."""
    parts = [_one_building(sub, design, convective) for sub in substations]
    n = max(p["net"].n_states for p in parts)
    r = max(p["air"].numel() for p in parts)
    count = len(parts)
    lap = torch.zeros(count, n, n, dtype=torch.float64)
    cap = torch.full((count, n), 1e30, dtype=torch.float64)  # padding: inert nodes
    bnd = torch.zeros(count, n, len(BOUNDARIES), dtype=torch.float64)
    flux = torch.zeros(count, n, len(FLUXES), dtype=torch.float64)
    inject = torch.zeros(count, n, r, dtype=torch.float64)
    for i, p in enumerate(parts):
        m, k = p["net"].n_states, p["air"].numel()
        lap[i, :m, :m] = p["net"].laplacian
        lap[i, m:, m:] = torch.eye(n - m, dtype=torch.float64)
        cap[i, :m] = p["net"].capacity
        bnd[i, :m], flux[i, :m], inject[i, :m, :k] = p["net"].boundary, p["flux_gain"], p["inject"]
    inputs = torch.cat([bnd, flux, inject], 2)
    a, b = -lap / cap[..., None], inputs / cap[..., None]
    aug = torch.zeros(count, n + b.shape[2], n + b.shape[2], dtype=torch.float64)
    aug[:, :n, :n], aug[:, :n, n:] = a * (STEP_SECONDS / substeps), b * (STEP_SECONDS / substeps)
    expm = torch.linalg.matrix_exp(aug)
    room = _pad([torch.ones(p["air"].numel(), dtype=torch.bool) for p in parts], r, False)
    return Buildings(
        phi=expm[:, :n, :n].contiguous(),
        gamma_weather=expm[:, :n, n : n + _N_INPUTS].contiguous(),
        gamma_heat=expm[:, :n, n + _N_INPUTS :].contiguous(),
        laplacian=lap,
        boundary=bnd,
        flux_gain=flux,
        injection=inject,
        air=_pad([p["air"] for p in parts], r),
        sensed=_pad([p["sensed"] for p in parts], r),
        room=room,
        flow_share=_pad([p["share"] for p in parts], r),
        floor_ua=_pad([p["floor_ua"] for p in parts], r),
        radiator_nominal=_pad([p["nominal"] for p in parts], r),
        exponent=torch.tensor([s.radiator_exponent for s in substations], dtype=torch.float64),
        radiator=torch.tensor([s.emitter == "radiator" for s in substations]),
        scale=torch.tensor([s.scale for s in substations], dtype=torch.float64),
        ground_temp=torch.tensor([p["net"].ground_temp for p in parts], dtype=torch.float64),
        neighbour_temp=torch.tensor([p["net"].neighbour_temp for p in parts], dtype=torch.float64),
        internal_profile=torch.stack([p["net"].internal_profile for p in parts]),
        design_heat=torch.stack([p["design_heat"] for p in parts]),
        design_flow=torch.stack([p["design_flow"] for p in parts]),
    )


def emitter_heat(
    b: Buildings, supply: torch.Tensor, loop_flow: torch.Tensor, sensed: torch.Tensor, iterations: int = 4
) -> tuple[torch.Tensor, torch.Tensor]:
    """Heat each room's emitter gives (W, one copy) and its loop's return temperature (C), [S, r, B].

    ``supply`` [S, B] C, ``loop_flow`` [S, r, B] kg/s, ``sensed`` [S, r, B] C (floor screed or room air).
    Radiators: EN 442's power law solved for the return by fixed-point iteration on dT_lm = Q / UA(dT_lm).
    """
    rate = (loop_flow * WATER_CP).clamp_min(1e-9)
    difference = supply[:, None] - sensed
    floor = rate * (1.0 - torch.exp(-b.floor_ua[..., None] / rate)) * difference
    excess = difference.clamp_min(0.0)
    n = b.exponent[:, None, None]
    ua_nominal = (b.radiator_nominal / EN442_DELTA_T)[..., None]
    lmtd = 0.75 * excess
    radiator = excess
    for _ in range(iterations):
        ua = ua_nominal * (lmtd.clamp_min(1e-6) / EN442_DELTA_T) ** (n - 1.0)
        radiator = rate * (1.0 - torch.exp(-ua / rate)) * excess
        lmtd = radiator / ua.clamp_min(1e-12)
    heat = torch.where(b.radiator[:, None, None], radiator, floor) * b.room[..., None]
    return heat, supply[:, None] - heat / rate


def _valve_opening(indoor: torch.Tensor, mode: str, setpoint: float, band: float) -> torch.Tensor:
    """Each substation's valve opening in [0, 1] from its building's mean indoor temperature (C)."""
    if mode == "constant":
        return torch.ones_like(indoor)
    return ((setpoint + band / 2.0 - indoor) / band).clamp(0.0, 1.0)


class DistrictNetwork:
    """A radial district network of buildings on one plant (a :class:`torchdh.building.PhysicsModel`).

    Args:
        layout: nodes, pipes and substations (:func:`torchdh.district.layout.layout_from_config`).
        valves: ``constant`` | ``thermostatic``; ``setpoint``, ``band``: the thermostatic valve (C, K).
        design: the design point (sizes radiators and design flows).
        substeps: sub-steps per hour (pipes and emitters).
        ground: the pipes' ground temperature: ``mean`` C, ``damping`` of the outdoor temperature's running
            mean over ``days`` (the annual wave damped at burial depth).
        substation_pressure: Pa, the pressure difference a substation needs; ``pump_efficiency`` (-).
    """

    weather_keys = WEATHER_KEYS
    #: What the env observes of each hour beyond the indoor and return temperatures (each [B]).
    extra_outputs = ("plant_flow", "pipe_loss", "pump_power", "farthest_supply_temp")

    def __init__(
        self,
        layout: NetworkLayout,
        *,
        name: str = "network",
        valves: str = "constant",
        setpoint: float = 18.0,
        band: float = 2.0,
        design: Design = Design(),
        substeps: int = 6,
        buffer_hours: float = 48.0,
        radiator_convective_share: float = 0.7,
        ground: Mapping[str, float] | None = None,
        substation_pressure: float = 50e3,
        pump_efficiency: float = 0.6,
    ) -> None:
        if valves not in VALVES:
            raise ValueError(f"network valves must be one of {VALVES}, got {valves!r}")
        if band <= 0:
            raise ValueError(f"the thermostatic valve's band must be > 0 K, got {band}")
        self.layout, self.name, self.valves, self.setpoint, self.band = layout, name, valves, setpoint, band
        self.design = design
        self.buildings = assemble_buildings(layout.substations, design, substeps, radiator_convective_share)
        self.pipes = PipeNetwork(
            layout.pipe_from, layout.pipe_to, layout.length, layout.diameter, layout.u_value,
            layout.depth, len(layout.nodes), substeps=substeps, buffer_hours=buffer_hours,
        )  # fmt: skip
        self.path = layout.path.to(torch.float64)  # [S, P]
        self.substation_node = layout.substation_node
        self._nominal_mass_flow = float(self.buildings.design_flow.sum())
        #: the substation farthest from the plant in supply delay at design flow (the critical one)
        self.delay_hours = supply_delay_hours(layout, self.buildings.design_flow)  # [S] h at design flow
        self.farthest = int(self.delay_hours.argmax())
        ground = {"mean": 10.0, "damping": 0.6, "days": 30.0, **dict(ground or {})}
        self.ground_mean, self.ground_damping = float(ground["mean"]), float(ground["damping"])
        self.ground_memory = math.exp(-1.0 / (24.0 * float(ground["days"])))
        self.substation_pressure, self.pump_efficiency = float(substation_pressure), float(pump_efficiency)
        s, n = self.buildings.phi.shape[:2]
        k = self.pipes.slots
        self._sizes = (s * n, 2 * self.pipes.n_pipes * k, 2 * self.pipes.n_pipes * k, 1)

    @classmethod
    def from_config(cls, node: Mapping[str, Any]) -> DistrictNetwork:
        """Build from the ``building`` node of ``conf/building/network.yaml``: ``network`` (a ``conf/network/*.yaml``
        node) and ``valves`` (a ``conf/valves/*.yaml`` node)."""
        plain = to_plain(node)
        missing = [k for k in ("network", "valves") if k not in plain]
        if missing:
            raise ValueError(f"the network model's node needs {missing} (see conf/building/network.yaml)")
        node, valves = plain["network"], dict(plain["valves"])
        design = Design(**dict(node.get("design") or {}))
        return cls(
            layout_from_config(node["layout"], design_flow=lambda subs: design_flows(subs, design)),
            name=str(plain.get("name", "network")),
            valves=str(valves.get("mode", "constant")),
            setpoint=float(valves.get("setpoint", 18.0)),
            band=float(valves.get("band", 2.0)),
            design=design,
            substeps=int(node.get("substeps", 6)),
            buffer_hours=float(node.get("buffer_hours", 48.0)),
            radiator_convective_share=float(node.get("radiator_convective_share", 0.7)),
            ground=node.get("ground"),
            substation_pressure=float(node.get("substation_pressure", 50e3)),
            pump_efficiency=float(node.get("pump_efficiency", 0.6)),
        )

    # ------------------------------------------------------------------ sizes and names
    @property
    def n_rooms(self) -> int:
        """One indoor temperature per building."""
        return len(self.layout.substations)

    @property
    def n_states(self) -> int:
        return sum(self._sizes)

    @property
    def room_names(self) -> tuple[str, ...]:
        return tuple(sub.node for sub in self.layout.substations)

    def to(self, device: torch.device | str) -> DistrictNetwork:
        """The network's constants on ``device`` (in place; returns self). Every hour then runs there."""
        self.buildings = Buildings(**{k: v.to(device) for k, v in vars(self.buildings).items()})
        self.pipes.to(device)
        self.path, self.substation_node = self.path.to(device), self.substation_node.to(device)
        self.delay_hours = self.delay_hours.to(device)
        return self

    def sentinel_rooms(self, count: int) -> list[int]:
        """The ``count`` buildings farthest from the plant in supply delay at design flow (the measured ones)."""
        if not 0 <= count <= self.n_rooms:
            raise ValueError(f"env.sentinels must lie in [0, {self.n_rooms}] (the network's buildings), got {count}")
        return self.delay_hours.argsort(descending=True)[:count].tolist()

    @property
    def nominal_mass_flow(self) -> float:
        """The plant's flow with every valve open at its design flow, kg/s."""
        return self._nominal_mass_flow

    # ------------------------------------------------------------------ state
    def _unpack(self, state: torch.Tensor):
        x, s, f, ema = torch.split(state.to(torch.float64), self._sizes, dim=-1)
        batch = state.shape[0]
        shape = (batch, 2 * self.pipes.n_pipes, self.pipes.slots)
        sub, n = self.buildings.phi.shape[:2]
        return (
            x.reshape(batch, sub, n).permute(1, 2, 0).contiguous(),
            s.reshape(shape).clone(),
            f.reshape(shape).clone(),
            ema[:, 0],
        )

    def _pack(self, x: torch.Tensor, s: torch.Tensor, f: torch.Tensor, ema: torch.Tensor) -> torch.Tensor:
        batch = ema.shape[0]
        return torch.cat(
            [x.permute(2, 0, 1).reshape(batch, -1), s.reshape(batch, -1), f.reshape(batch, -1), ema[:, None]], -1
        )

    def indoor(self, x: torch.Tensor) -> torch.Tensor:
        """Each building's mean heated-room air temperature [S, B] from building states [S, n, B]."""
        b = self.buildings
        air = x.gather(1, b.air[..., None].expand(-1, -1, x.shape[2]))
        return (air * b.room[..., None]).sum(1) / b.room.sum(1, keepdim=True)

    def _weather_inputs(self, weather: TensorDict, ground: torch.Tensor | None = None) -> torch.Tensor:
        """Building inputs [S, 9, B] of one hour (weather [B])."""
        b = self.buildings
        missing = [k for k in WEATHER_KEYS if k not in weather.keys()]
        if missing:
            raise KeyError(f"weather is missing {missing}; the network's buildings need {list(WEATHER_KEYS)}")
        outdoor = weather["outdoor_temp"].to(torch.float64)
        if outdoor.dim() != 1:
            raise ValueError(f"one hour of weather needs batch_size [B]; got {list(weather.batch_size)}")
        batch, count = outdoor.shape[0], b.phi.shape[0]
        hour = weather["hour_of_day"].to(torch.long) % 24
        irradiance = weather["facade_irradiance"].to(torch.float64).T  # [4, B]
        return torch.cat(
            [
                outdoor.expand(count, batch)[:, None],
                b.ground_temp[:, None, None].expand(count, 1, batch),
                b.neighbour_temp[:, None, None].expand(count, 1, batch),
                irradiance.expand(count, -1, -1),
                b.internal_profile[:, hour][:, None],
            ],
            1,
        )

    def steady_buildings(self, inputs: torch.Tensor, supply: torch.Tensor, flow_scale: torch.Tensor) -> torch.Tensor:
        """Building states [S, n, B] in steady state under inputs [S, 9, B] and substation supply [S, B] C at the
        design flows times ``flow_scale`` [B] (emitters linearised by fixed-point iteration)."""
        b = self.buildings
        n, batch = b.phi.shape[1], supply.shape[1]
        loop_flow = b.flow_share[..., None] * (b.design_flow / b.scale)[:, None, None] * flow_scale
        drive = torch.einsum("snk,skb->sbn", torch.cat([b.boundary, b.flux_gain], 2), inputs)
        onehot = torch.nn.functional.one_hot(b.sensed, n).to(torch.float64) * b.room[..., None]  # [S, r, n]
        sensed = torch.full_like(loop_flow, self.design.indoor_temp)
        for _ in range(4):
            heat, _ = emitter_heat(b, supply, loop_flow, sensed)
            conductance = heat / (supply[:, None] - sensed).clamp_min(1e-3)  # [S, r, B] W/K
            coupling = torch.einsum("snr,srb,srm->sbnm", b.injection, conductance, onehot)
            rhs = drive + torch.einsum("snr,srb->sbn", b.injection, conductance * supply[:, None])
            x = torch.linalg.solve(b.laplacian[:, None] + coupling, rhs).permute(0, 2, 1)  # [S, n, B]
            sensed = x.gather(1, b.sensed[..., None].expand(-1, -1, batch))
        return x

    def initial_state(self, weather: TensorDict, supply_temp: torch.Tensor, mass_flow: torch.Tensor) -> torch.Tensor:
        """Steady buildings under the mean of these hours (weather [B, T0]), pipes full of water at the mean supply
        temperature (supply) and at the buildings' steady return (return), the ground's mean at the outdoor mean."""
        supply = torch.as_tensor(supply_temp, dtype=torch.float64)
        outdoor = weather["outdoor_temp"].to(torch.float64)
        if weather.batch_dims == 2:  # the mean of the hours' inputs
            rows, hours = weather.batch_size
            inputs = self._weather_inputs(weather.reshape(-1)).reshape(*self.buildings.phi.shape[:1], -1, rows, hours)
            inputs, supply, outdoor = inputs.mean(-1), supply.mean(1), outdoor.mean(1)
        else:
            inputs = self._weather_inputs(weather)
        batch = supply.shape[0]
        flow_scale = self._flow_scale(mass_flow, batch)
        count = self.buildings.phi.shape[0]
        x = self.steady_buildings(inputs, supply.expand(count, batch), flow_scale)
        b = self.buildings
        loop_flow = b.flow_share[..., None] * (b.design_flow / b.scale)[:, None, None] * flow_scale
        sensed = x.gather(1, b.sensed[..., None].expand(-1, -1, batch))
        _, back = emitter_heat(b, supply.expand(count, batch), loop_flow, sensed)
        sub_return = (back * loop_flow).sum(1) / loop_flow.sum(1).clamp_min(1e-12)  # [S, B]
        pipe_flow = self.pipes.pipe_flows((b.design_flow * flow_scale[:, None]), self.path)
        # each return pipe holds the mixed return of what is downstream: flow-weighted over the path
        downstream = self.path[None] * (b.design_flow * flow_scale[:, None])[..., None]  # [B, S, P]
        pipe_return = (downstream * sub_return.T[..., None]).sum(1) / downstream.sum(1).clamp_min(1e-12)
        s, f = self.pipes.initial_history(batch, supply[:, None].expand_as(pipe_flow), pipe_return, pipe_flow)
        return self._pack(x, s, f, outdoor)

    def _flow_scale(self, mass_flow: torch.Tensor, batch: int) -> torch.Tensor:
        flow = torch.as_tensor(mass_flow, dtype=torch.float64).reshape(-1).expand(batch)
        if flow.device.type != "meta" and (not torch.isfinite(flow).all() or (flow <= 0).any()):
            raise ValueError(f"the network's plant flow (mass_flow) must be finite and > 0 kg/s, got {flow.tolist()}")
        return flow / self.nominal_mass_flow

    # ------------------------------------------------------------------ one hour
    def hour(
        self, state: torch.Tensor, weather: TensorDict, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """One hour with the plant's supply ``supply_temp`` [B] C held: the new state and float64 outputs,
        hour means unless named otherwise, and ``substation_supply_steps`` [B, S, n] (each sub-step's mean)."""
        b, pipes = self.buildings, self.pipes
        x, s, f, ema = self._unpack(state)
        supply = torch.as_tensor(supply_temp, dtype=torch.float64).reshape(-1)
        if supply.device.type != "meta" and not torch.isfinite(supply).all():
            raise ValueError("supply_temp contains NaN or inf")
        batch, n_sub, half = supply.shape[0], pipes.substeps, pipes.n_pipes
        flow_scale = self._flow_scale(mass_flow, batch)
        outdoor = weather["outdoor_temp"].to(torch.float64).reshape(batch)
        ema = self.ground_memory * ema + (1.0 - self.ground_memory) * outdoor
        ground = self.ground_mean + self.ground_damping * (ema - self.ground_mean)
        opening = _valve_opening(self.indoor(x), self.valves, self.setpoint, self.band)  # [S, B]
        sub_flow = (b.design_flow[:, None] * flow_scale * opening).T  # [B, S]
        pipe_flow = pipes.pipe_flows(sub_flow, self.path)  # [B, P]
        s_sup, f_sup = s[:, :half].contiguous(), f[:, :half].contiguous()
        nodes, sup_hour = pipes.supply_hour(s_sup, f_sup, supply, pipe_flow, ground)
        sub_supply = nodes[:, self.substation_node]  # [B, S, n]
        x, sub_return, heat = self._buildings_hour(x, weather, sub_supply, sub_flow)
        node_inflow = torch.zeros(batch, pipes.n_nodes, dtype=torch.float64, device=supply.device)
        node_inflow.index_add_(1, self.substation_node, sub_flow)
        node_heat = torch.zeros(batch, pipes.n_nodes, n_sub, dtype=torch.float64, device=supply.device).index_add_(
            1, self.substation_node, sub_return * sub_flow[..., None]
        )
        s_ret, f_ret = s[:, half:].contiguous(), f[:, half:].contiguous()
        plant_return, plant_flow, ret_hour = pipes.return_hour(s_ret, f_ret, node_inflow, node_heat, pipe_flow, ground)
        drop = pipes.pressure_drop(pipe_flow)  # [B, P]
        head = (2.0 * drop @ self.path.T).amax(-1) + self.substation_pressure  # [B] Pa
        return_temp = plant_return.mean(-1)
        out = {
            "indoor_temp": self.indoor(x).T,
            "return_temp": return_temp,
            "heat_delivered": plant_flow * WATER_CP * (supply - return_temp),
            "plant_flow": plant_flow,
            "building_heat": heat,
            "pipe_loss": (sup_hour.lost.sum((1, 2)) + ret_hour.lost.sum((1, 2))) / STEP_SECONDS,
            "pump_power": plant_flow / WATER_DENSITY * head / self.pump_efficiency,
            "substation_supply": sub_supply.mean(-1),
            "farthest_supply_temp": sub_supply[:, self.farthest].mean(-1),
            "substation_flow": sub_flow,
            "substation_return": sub_return.mean(-1),
            "ground_temp": ground,
            "node_supply_temp": nodes.mean(-1),
            "node_return_temp": self._node_return(ret_hour.inlet.mean(-1), return_temp),
            "substation_supply_steps": sub_supply,
        }
        new = self._pack(x, torch.cat([s_sup, s_ret], 1), torch.cat([f_sup, f_ret], 1), ema)
        return new, out

    def _buildings_hour(
        self, x: torch.Tensor, weather: TensorDict, sub_supply: torch.Tensor, sub_flow: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The buildings over the hour's sub-steps from states ``x`` [S, n, B], the substations' supply [B, S, n]
        C and flows [B, S] kg/s: the new states, the substations' returns [B, S, n] C and their heat [B] W."""
        b, batch = self.buildings, x.shape[2]
        drive = b.gamma_weather @ self._weather_inputs(weather)  # [S, n, B]
        loop_flow = b.flow_share[..., None] * (sub_flow.T / b.scale[:, None])[:, None]  # [S, r, B]
        copy_flow = loop_flow.sum(1).clamp_min(1e-12)
        returns, heat = [], 0.0
        index = b.sensed[..., None].expand(-1, -1, batch)
        for j in range(self.pipes.substeps):
            supply = sub_supply[:, :, j].T
            free = b.phi @ x + drive  # the sub-step without the emitters
            q, back = emitter_heat(b, supply, loop_flow, x.gather(1, index))
            ahead = free + b.gamma_heat @ q  # Heun: the emitters again at the predicted end, and their mean
            q_end, back_end = emitter_heat(b, supply, loop_flow, ahead.gather(1, index))
            q, back = 0.5 * (q + q_end), 0.5 * (back + back_end)
            x = free + b.gamma_heat @ q
            returns.append((back * loop_flow).sum(1) / copy_flow)
            heat = heat + (q.sum(1) * b.scale[:, None]).sum(0)
        return x, torch.stack(returns, -1).permute(1, 0, 2), heat / self.pipes.substeps

    def _node_return(self, pipe_inlet: torch.Tensor, plant_return: torch.Tensor) -> torch.Tensor:
        """Mixed return temperature at every node [B, n_nodes] from each return pipe's inlet [B, P] (C)."""
        node = plant_return[:, None].expand(-1, self.pipes.n_nodes).clone()
        node[:, self.pipes.pipe_to] = pipe_inlet
        return node

    def step(
        self, state: torch.Tensor, weather: TensorDict, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> tuple[torch.Tensor, TensorDict]:
        """One hour (see :meth:`hour`): the new state and a float32 TensorDict [B] of its outputs."""
        new, out = self.hour(state, weather, supply_temp, mass_flow)
        out.pop("substation_supply_steps")
        return new, TensorDict({k: v.to(torch.float32) for k, v in out.items()}, batch_size=state.shape[:1])

    def predict(
        self, state: torch.Tensor, weather: TensorDict, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """H hours from ``state`` [N, n_states] (weather and supply [N, H]), differentiable in ``supply_temp``:
        the final state, ``indoor_temp`` [N, H, n_rooms], ``return_temp`` and ``plant_flow`` [N, H] (float64)."""
        keys = ("indoor_temp", "return_temp", "plant_flow")
        hours: dict[str, list[torch.Tensor]] = {k: [] for k in keys}
        for k in range(supply_temp.shape[1]):
            state, out = self.hour(state, weather[:, k], supply_temp[:, k], mass_flow)
            for key in keys:
                hours[key].append(out[key])
        return state, {k: torch.stack(v, 1) for k, v in hours.items()}

    def stored_heat(self, state: torch.Tensor) -> torch.Tensor:
        """Heat held by the pipes' water, J [B] (at its inlet temperatures, relative to 0 C)."""
        _, s, f, _ = self._unpack(state)
        return self.pipes.stored_heat(s, f)

    def simulate(
        self,
        weather: TensorDict,
        supply_temp: torch.Tensor,
        mass_flow: torch.Tensor | float | None = None,
        *,
        initial_state: torch.Tensor | None = None,
        progress: bool = False,
        return_balance: bool = False,
    ) -> TensorDict | tuple[TensorDict, TensorDict]:
        """Whole seasons (weather and supply [B, T]): a float32 TensorDict [B, T] of :meth:`step`'s outputs.

        ``mass_flow`` [B] kg/s (default :attr:`nominal_mass_flow`). ``return_balance``: also the network's
        season energy balance [B] (J): ``produced`` (at the plant), ``delivered`` (to the buildings), ``lost``
        (pipes), ``stored`` (change of the pipes' water heat), ``rel_error`` = |produced - delivered - lost -
        stored| / produced.
        """
        if weather.batch_dims != 2:
            raise ValueError(f"simulate needs weather with batch_size [B, T]; got {list(weather.batch_size)}")
        batch, hours = weather.batch_size
        if mass_flow is None:
            mass_flow = torch.full((batch,), self.nominal_mass_flow, dtype=torch.float64, device=weather.device)
        flow = mass_flow
        supply_temp = torch.as_tensor(supply_temp, dtype=torch.float64)
        state = (
            self.initial_state(weather[:, :24], supply_temp[:, :24], flow) if initial_state is None else initial_state
        )
        first_store = self.stored_heat(state)
        outs = []
        for t in tqdm(range(hours), desc=f"simulate {self.name}", unit="h", disable=not progress):
            state, out = self.step(state, weather[:, t], supply_temp[:, t], flow)
            outs.append(out)
        result = torch.stack(outs, 1)
        if not return_balance:
            return result
        seconds = STEP_SECONDS
        produced = result["heat_delivered"].double().sum(1) * seconds
        delivered = result["building_heat"].double().sum(1) * seconds
        lost = result["pipe_loss"].double().sum(1) * seconds
        stored = self.stored_heat(state) - first_store
        rel = (produced - delivered - lost - stored).abs() / produced.abs().clamp_min(1e-9)
        balance = {"produced": produced, "delivered": delivered, "lost": lost, "stored": stored, "rel_error": rel}
        return result, TensorDict(balance, batch_size=[batch])
