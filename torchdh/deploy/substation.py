"""A simulated substation: the detailed building and its weather behind a real OPC UA server.

:class:`SimulatedSubstation` steps the detailed building (the ``physics`` backend, B = 1, the evaluation's
season) one hour per period of its clock and publishes at every period start what a substation's sensors
report then (``outdoor_temp``, ``ghi`` of the coming hour; ``supply_temp``, ``return_temp``, ``mass_flow``
of the hour that ended; ``indoor_temp_<room>`` now), Good, stamped with the period start.

As the README's PLC contract says, it applies the supervisor's ``supply_temp_setpoint`` while the ``heartbeat``
keeps changing, else (``heartbeat_timeout_periods``) its own (fitted) water curve. It starts serving at
``start_hour`` of the season (the hours before under its own curve).

Faults (``control.io.faults``: ``{kind, signals, start, hours, value}`` in season hours) corrupt what the
server publishes, never the building: ``dropout`` (BadNoCommunication, no value), ``bad``
(BadSensorFailure), ``nan`` (Good, NaN), ``stale`` (source time ``value`` hours old), ``spike`` (``value``
K added), ``stuck`` (the first hour's value repeated), ``server_down`` (the server stops for ``hours``).

``python -m torchdh.deploy.substation [hydra overrides]`` serves it on the wall clock (:func:`serve`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from datetime import UTC, datetime, timedelta
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase

from torchdh.deploy.clock import WallClock, period_index, period_start
from torchdh.deploy.signals import HEARTBEAT, SETPOINT, indoor_signals, measurement_signals
from torchdh.envs import EnvArtifacts, EnvSettings, make_env, supply_temp_bounds
from torchdh.supply import SETPOINT_KEY, water_curve

__all__ = ["Fault", "FAULT_KINDS", "SimulatedSubstation", "start_hour"]

log = logging.getLogger(__name__)

FAULT_KINDS = ("dropout", "bad", "nan", "stale", "spike", "stuck", "server_down")
#: Where ``python -m torchdh.deploy.substation`` listens unless ``control.io.endpoint`` says otherwise: loopback.
DEFAULT_ENDPOINT = "opc.tcp://127.0.0.1:4840/torchdh/"


@dataclass(frozen=True)
class Fault:
    """A scripted sensor or server fault over season hours ``[start, start + hours)``."""

    kind: str
    start: int
    hours: int
    signals: tuple[str, ...] = ()
    value: float = 0.0

    @classmethod
    def from_mapping(cls, node: Mapping[str, Any]) -> Fault:
        kind = str(node["kind"])
        if kind not in FAULT_KINDS:
            raise ValueError(f"plant.faults: kind must be one of {FAULT_KINDS}, got {kind!r}")
        signals = node.get("signals", ())
        signals = (signals,) if isinstance(signals, str) else tuple(str(s) for s in signals)
        if kind != "server_down" and not signals:
            raise ValueError(f"plant.faults: a {kind} fault needs signals (e.g. [outdoor_temp] or [indoor_temp_*])")
        fault = cls(kind, int(node["start"]), int(node.get("hours", 1)), signals, float(node.get("value", 0.0)))
        if fault.hours < 1:
            raise ValueError(f"plant.faults: hours must be >= 1, got {fault.hours}")
        return fault

    def active(self, hour: int) -> bool:
        return self.start <= hour < self.start + self.hours

    def matches(self, signal: str) -> bool:
        return any(signal == s or (s.endswith("*") and signal.startswith(s[:-1])) for s in self.signals)


def start_hour(cfg: Any) -> int:
    """``control.io.start_hour`` (the season hour the plant starts serving), by default ``env.warmup_hours -
    env.history.hours``, so a controller started with it has its history when the control starts."""
    hour = cfg.control.io.get("start_hour")
    return int(cfg.env.warmup_hours) - int(cfg.env.history.hours) if hour is None else int(hour)


class SimulatedSubstation:
    """The detailed building of one evaluation season served over OPC UA (module docstring).

    Args:
        cfg: the composed root config (env, building, weather; ``control.io``: city, seed,
            ``heartbeat_timeout_periods``, faults).
        artifacts: the env artifacts (the fitted water curve: the plant's own curve).
        server: the OPC UA server it publishes on (:class:`torchdh.deploy.opcua.SubstationServer`).
        start_hour: the season hour the plant starts serving at.
        season_start: the time of season hour 0 (its clock's time).
        faults: :class:`Fault` s or their mappings (default ``control.io.faults``).
        period_seconds: clock seconds per simulated hour (less runs the season faster on a wall clock).
    """

    def __init__(
        self, cfg: Any, artifacts: EnvArtifacts, server: Any, *, start_hour: int, season_start: datetime,
        faults: Sequence[Fault | Mapping[str, Any]] | None = None, period_seconds: int = 3600,
    ):  # fmt: skip
        io_cfg = cfg.control.io
        faults = list(io_cfg.faults) if faults is None else faults
        self.faults = [f if isinstance(f, Fault) else Fault.from_mapping(f) for f in faults]
        start_hour, heartbeat_timeout = int(start_hour), int(io_cfg.heartbeat_timeout_periods)
        season_hours = int(cfg.env.warmup_hours) + int(cfg.env.control_hours)
        if not 1 <= start_hour < season_hours:
            raise ValueError(f"plant.start_hour must lie in [1, {season_hours}), got {start_hour}")
        if heartbeat_timeout < 1:
            raise ValueError(f"plant.heartbeat_timeout_periods must be >= 1, got {heartbeat_timeout}")
        settings = replace(
            EnvSettings.from_config(cfg), warmup_hours=start_hour, control_hours=season_hours - start_hour
        )
        self.env = make_env(
            settings, artifacts, backend="physics", action_mode="absolute", batch_size=1,
            cities=[str(io_cfg.city)], seeds=[int(io_cfg.seed)], sampling="cycle", history=False,
        )  # fmt: skip
        base = self.env.base_env
        model = base.backend.model
        measured = base.sentinels.tolist() or list(range(model.n_rooms))  # a network: its sentinel buildings
        self.rooms = [model.room_names[i] for i in measured]
        self._measured = torch.as_tensor(measured)
        self.low, self.high = supply_temp_bounds(cfg.env)
        self.curve = base.water_curve[:1].clone()
        self.mass_flow = float(base.mass_flow[0])
        self._ghi = base.weather_pool["ghi"][0].float()
        self.season_hours = season_hours
        self.season_start = season_start
        self.server = server
        self.heartbeat_timeout = heartbeat_timeout
        self.period_seconds = int(period_seconds)
        self._td = self.env.reset()
        self.hour = start_hour
        self._last_heartbeat: Any = None
        self._last_setpoint: float | None = None
        self._heartbeat_hour: int | None = None
        self._stuck: dict[tuple[int, str], float] = {}
        self._server_up = True
        #: the hours the plant ran: the applied supply temperature and what followed
        self.log: list[TensorDictBase] = []

    def time_of(self, hour: int) -> datetime:
        """The clock time of season hour ``hour``."""
        return self.season_start + timedelta(seconds=hour * self.period_seconds)

    def _command(self) -> tuple[float | None, bool]:
        """The supervisor's setpoint and whether its heartbeat is alive, as the PLC sees them now."""
        if self._server_up:
            heartbeat, _ = self.server.command(HEARTBEAT)
            setpoint, _ = self.server.command(SETPOINT)
        else:
            heartbeat, setpoint = self._last_heartbeat, self._last_setpoint
        if heartbeat is not None and heartbeat != self._last_heartbeat:
            self._last_heartbeat, self._heartbeat_hour = heartbeat, self.hour
        self._last_setpoint = setpoint
        alive = self._heartbeat_hour is not None and self.hour - self._heartbeat_hour < self.heartbeat_timeout
        usable = setpoint is not None and math.isfinite(float(setpoint))
        return (float(setpoint) if usable else None), alive and usable

    def advance(self) -> None:
        """Run the current hour with the PLC's choice of supply temperature, then publish the next period."""
        if self.hour >= self.season_hours:
            return  # the season is over: the values go stale
        setpoint, alive = self._command()
        local_curve = water_curve(self._td["outdoor_temp"], self.curve[:, :1], self.curve[:, 1:], self.low, self.high)
        supply = torch.tensor([[setpoint]], dtype=torch.float32) if alive else local_curve
        self._td.set(SETPOINT_KEY, supply)
        nxt = self.env.step(self._td)["next"]
        row = {"season_hour": torch.tensor(self.hour), "outdoor_temp": self._td["outdoor_temp"][0].clone()}
        row |= {key: nxt[key][0].clone() for key in ("supply_temp", "return_temp", "indoor_temp", "target_temp")}
        row["local_curve"] = torch.tensor(not alive)
        self.log.append(TensorDict(row, batch_size=[]))
        self._td = nxt.exclude("reward", "done", "terminated", "truncated")
        self.hour += 1
        self.publish()

    def on_period(self, when: datetime) -> None:
        """Clock listener: advance to the season hour of ``when`` (one hour per period)."""
        target = int(round((when - self.season_start).total_seconds() / self.period_seconds))
        while self.hour < min(target, self.season_hours):
            self.advance()
            self._server_faults()

    def readings(self) -> dict[str, float]:
        """What the sensors report at the current hour (before faults)."""
        td, h = self._td, min(self.hour, self.season_hours - 1)
        values = {"outdoor_temp": float(td["outdoor_temp"].reshape(())), "ghi": float(self._ghi[h])}
        values |= {key: float(td[key].reshape(())) for key in ("supply_temp", "return_temp")}
        # the flow meter: a network's plant flow of the hour just run (its valves set it), else the constant flow
        values["mass_flow"] = float(td["plant_flow"].reshape(())) if "plant_flow" in td.keys() else self.mass_flow
        indoor = td["indoor_temp"].reshape(-1)[self._measured].tolist()
        values |= {s: float(v) for s, v in zip(indoor_signals(self.rooms), indoor)}
        return values

    def _server_faults(self) -> None:
        for fault in (f for f in self.faults if f.kind == "server_down"):
            if self.hour == fault.start and self._server_up:
                log.warning("plant: the OPC UA server goes down at season hour %d for %d h", self.hour, fault.hours)
                self.server.stop()
                self._server_up = False
            elif self.hour == fault.start + fault.hours and not self._server_up:
                self.server.start()
                self._server_up = True
                self.publish()

    def publish(self) -> None:
        """Publish the current hour's readings with the active faults applied."""
        if not self._server_up:
            return
        now = self.time_of(self.hour)
        values = self.readings()
        status: dict[str, str] = {}
        times: dict[str, datetime] = {}
        for fault in self.faults:
            if fault.kind == "server_down" or not fault.active(self.hour):
                continue
            for signal in [s for s in values if fault.matches(s)]:
                if fault.kind == "dropout":
                    values[signal], status[signal] = math.nan, "BadNoCommunication"
                elif fault.kind == "bad":
                    status[signal] = "BadSensorFailure"
                elif fault.kind == "nan":
                    values[signal] = math.nan
                elif fault.kind == "stale":
                    times[signal] = now - timedelta(hours=fault.value or 3.0)
                elif fault.kind == "spike":
                    values[signal] += fault.value or 80.0
                elif fault.kind == "stuck":
                    values[signal] = self._stuck.setdefault((fault.start, signal), values[signal])
        self.server.publish(values, now, status=status, source_times=times)

    def rollout(self, from_hour: int | None = None) -> TensorDictBase:
        """The hours run since ``from_hour``, shaped as an env rollout [1, T] (``torchdh.metrics`` reads it)."""
        rows = [r for r in self.log if from_hour is None or int(r["season_hour"]) >= from_hour]
        if not rows:
            raise ValueError(f"the plant has run no hour since {from_hour}")
        stacked = torch.stack(rows).unsqueeze(0)
        nxt = stacked.select("supply_temp", "return_temp", "indoor_temp", "target_temp")
        out = stacked.select("season_hour", "outdoor_temp", "local_curve")
        out.set("next", nxt)
        return out


def _first_period(cfg: Any, seconds: int) -> tuple[int, int]:
    """(the current period, the period of season hour 0): season hour h runs in period p0 + h, p0 a local
    midnight, so that the hour of day matches the clock's."""
    offset = round(float(cfg.control.site.utc_offset_hours))
    now_period = period_index(datetime.now(UTC), seconds)
    first = now_period - start_hour(cfg)
    return now_period, first - (first + offset) % 24


def _serve_season(plant: SimulatedSubstation, seconds: int) -> None:
    """Advance the plant one hour per ``seconds`` on the wall clock to the season's end, logging each hour."""
    clock = WallClock(seconds)
    while plant.hour < plant.season_hours:
        boundary = period_start(period_index(clock.now(), seconds) + 1, seconds)
        clock.sleep_until(boundary)
        plant.on_period(boundary)
        if plant.log:
            last = plant.log[-1]
            source = "local curve" if bool(last["local_curve"]) else "supervisor"
            log.info(
                "hour %d: supply %.2f C (%s), mean indoor %.2f C",
                *(int(last["season_hour"]), float(last["supply_temp"]), source, float(last["indoor_temp"].mean())),
            )
    log.info("the season is over")


def serve(overrides: Sequence[str] = ()) -> None:
    """``python -m torchdh.deploy.substation [overrides]``: serve the simulated substation on the wall clock.

    Composes ``conf/control.yaml`` with ``control.io=simulated`` and the overrides. It listens on
    ``control.io.endpoint`` (default :data:`DEFAULT_ENDPOINT`, loopback; another address is served with a
    warning: the server has no security), one simulated hour per ``control.io.seconds_per_period`` seconds,
    season hour 0 at a local midnight. Ctrl-C stops it.
    """
    from torchdh.artifacts import prepare
    from torchdh.config import compose_config
    from torchdh.deploy.opcua import SubstationServer
    from torchdh.envs import make_backend

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    cfg = compose_config(["control.io=simulated", *overrides], config_name="control")
    io_cfg = cfg.control.io
    seconds = int(io_cfg.seconds_per_period)
    artifacts = prepare(cfg, backends=["physics"], baselines=["water_curve"])
    now_period, first = _first_period(cfg, seconds)
    rooms = list(make_backend(cfg.building, "physics").model.room_names)
    server = SubstationServer(str(io_cfg.endpoint or DEFAULT_ENDPOINT), measurement_signals(rooms))
    server.start()
    try:
        start, season_start = now_period - first, period_start(first, seconds)
        plant = SimulatedSubstation(
            cfg, artifacts.env, server, start_hour=start, season_start=season_start, period_seconds=seconds
        )
        plant.publish()
        log.info("serving %s at season hour %d, %d s per hour; node ids:", server.endpoint, plant.hour, seconds)
        for signal, node in server.node_ids().items():
            log.info("  %s: %s", signal, node)
        _serve_season(plant, seconds)
    except KeyboardInterrupt:
        log.info("stopped")
    finally:
        server.stop()


if __name__ == "__main__":
    import sys

    serve(sys.argv[1:])
