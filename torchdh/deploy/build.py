"""Assemble a controller from the config, as ``control.py`` reads top to bottom: :func:`resolve_policy`,
:func:`open_site` (the interface and its clock: ``opcua`` on the wall clock, ``csv`` replay or the
``simulated`` substation on a simulated clock), :func:`make_site_env` (the training transforms over the
site, and the policy on it), :func:`make_shield`, :func:`run_summary`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf
from torchrl.envs import TransformedEnv

from torchdh.agents import agent_action_space, load_agent_file, load_policy
from torchdh.artifacts import Artifacts
from torchdh.baselines import controller_names, make_controller
from torchdh.deploy.clock import Clock, SimulatedClock, WallClock
from torchdh.deploy.shield import Shield, ShieldConfig
from torchdh.deploy.signals import COMMANDS, INDOOR_PREFIX, measurement_signals
from torchdh.deploy.site import SiteEnv
from torchdh.envs import EnvSettings, env_transforms, resolve_water_curve, supply_temp_bounds
from torchdh.utils.imports import load_callable
from torchdh.utils.io import file_digest, to_plain

__all__ = [
    "PolicyChoice", "SiteConnection", "resolve_policy", "open_site", "make_site_env", "make_shield", "run_summary",
    "open_simulated",
]  # fmt: skip

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PolicyChoice:
    """The policy to run: its name, the agent file (agents only) and why it was chosen."""

    name: str
    checkpoint: Path | None
    note: str

    @property
    def record_name(self) -> str:
        """The policy as the decision store records it: an agent with its file and the file's digest
        (``agent:runs/a/agent.pt@1a2b3c4d``), so a restart onto another agent file shows in the records."""
        if self.checkpoint is None:
            return self.name
        return f"{self.name}:{self.checkpoint}@{file_digest(self.checkpoint)[:8]}"


def resolve_policy(cfg: Any, root: Path | None = None) -> PolicyChoice:
    """``control.policy``: ``name`` (``agent`` or a controller under ``baselines``) and, for ``agent``,
    ``checkpoint`` (a path, or ``latest``).

    ``latest`` is the newest ``agent.pt`` under ``control.policy.search`` (relative to ``root``,
    the project root): the default train.py run of the composed agent, reward, env and seed.
    Without one, the water curve runs, and the note says so.
    """
    node = cfg.control.policy
    name = str(node.name)
    if name != "agent" and name not in controller_names(cfg):
        raise ValueError(
            f"control.policy.name must be 'agent' or a composed controller {controller_names(cfg)}, got {name!r}"
        )
    if name != "agent":
        return PolicyChoice(name, None, f"control.policy.name={name}")
    spec = str(node.checkpoint)
    if spec != "latest":
        path = Path(spec)
        if not path.is_file():
            raise FileNotFoundError(f"control.policy.checkpoint={spec}: no agent file (train.py writes RUN/agent.pt)")
        return PolicyChoice("agent", path, f"agent {path}")
    search = Path(str(node.search))
    if root is not None and not search.is_absolute():
        search = root / search
    found = sorted(search.glob("**/agent.pt"), key=lambda p: p.stat().st_mtime)
    if not found:
        note = f"no agent.pt under {search} (run python train.py first): the water curve runs instead"
        log.warning(note)
        return PolicyChoice("water_curve", None, note)
    return PolicyChoice("agent", found[-1], f"the newest agent under {search}: {found[-1]}")


def make_site_env(cfg: Any, artifacts: Artifacts, choice: PolicyChoice, rooms: list[str]) -> tuple[TransformedEnv, Any]:
    """The site env with the training transforms for ``choice``, and the policy on it.

    An agent comes through ``control.policy.loader`` (evaluate.py's protocol, ``loader(checkpoint,
    env=env, cfg=cfg)``; torchdh's own reads the action mode from the file, a custom one needs
    ``control.policy.action_mode``); a baseline from its fit record.
    """
    settings = EnvSettings.from_config(cfg)
    if settings.forecast_horizon:
        raise ValueError(
            f"forecast={cfg.forecast.name}: the supervisory controller reads no weather forecast from the site yet; "
            "run it with forecast=none"
        )
    low, high = supply_temp_bounds(cfg.env)
    curve = resolve_water_curve(settings.water_curve, artifacts.env)
    loader = load_callable(str(cfg.control.policy.loader)) if choice.name == "agent" else None
    mode, space = "absolute", "discrete"
    if loader is load_policy:  # torchdh's agent files record their mode and action space
        blob = load_agent_file(choice.checkpoint)
        mode, space = str(blob["action_mode"]), agent_action_space(blob)
    elif loader is not None:
        stated = cfg.control.policy.get("action_mode")
        if stated is None:
            raise ValueError(
                f"control.policy.loader={cfg.control.policy.loader} is a custom loader: state "
                "control.policy.action_mode (incremental | residual | absolute)"
            )
        mode, space = str(stated), str(cfg.control.policy.get("action_space", "discrete"))
    if settings.sentinels and len(rooms) != settings.sentinels:
        raise ValueError(
            f"env.sentinels={settings.sentinels}: the network's policy observes that many measured buildings, but "
            f"the site has {len(rooms)} indoor sensors ({rooms}); map one per sentinel building"
        )
    env = TransformedEnv(
        SiteEnv(len(rooms), low, high, network=bool(settings.sentinels)),
        env_transforms(settings, action_mode=mode, action_space=space, water_curve=curve, history=True),
    )
    if loader is not None:
        return env, loader(choice.checkpoint, env=env, cfg=cfg)
    return env, make_controller(cfg, choice.name).policy(env, artifacts.baselines[choice.name], cfg=cfg)


def make_shield(cfg: Any, rooms: list[str]) -> Shield:
    """The shield of ``control.shield`` for a site with these rooms."""
    return Shield(ShieldConfig.from_mapping(to_plain(cfg.control.shield)), rooms)


@dataclass
class SiteConnection:
    """An opened interface: it, its clock, its rooms, the season start, and the plant when simulated."""

    io: Any
    clock: Clock
    rooms: list[str]
    season_start: datetime
    plant: Any = None
    server: Any = None

    def periods(self, hours: int | None) -> int:
        """Periods to run: ``hours``, or with None as long as the data last (a site: until stopped)."""
        if hours is not None:
            if int(hours) < 1:
                raise ValueError(f"control.hours must be >= 1 (or null), got {hours}")
            return int(hours)
        if self.plant is not None:
            return self.plant.season_hours - self.plant.hour
        if hasattr(self.io, "hours"):
            return int(self.io.hours)
        return 10**9

    def close(self) -> None:
        if hasattr(self.io, "close"):
            self.io.close()
        if self.server is not None:
            self.server.stop()


def _nodes(io_cfg: Any) -> dict[str, str]:
    if io_cfg.get("nodes_file"):
        path = Path(str(io_cfg.nodes_file))
        if not path.is_file():
            raise FileNotFoundError(f"control.io.nodes_file={path}: no such file (a YAML mapping signal -> NodeId)")
        nodes = to_plain(OmegaConf.load(path))
        if not isinstance(nodes, dict) or not all(isinstance(v, str) for v in nodes.values()):
            raise ValueError(f"{path}: expected a YAML mapping of signal name -> NodeId string (README, 'A real site')")
        return {str(k): v for k, v in nodes.items()}
    return {str(k): str(v) for k, v in to_plain(io_cfg.nodes).items()}


def _season_start(cfg: Any, default: datetime) -> datetime:
    text = cfg.control.site.get("season_start")
    if not text:
        return default
    when = datetime.fromisoformat(str(text))
    if when.tzinfo is None:
        raise ValueError(f"control.site.season_start={text}: give the UTC offset, e.g. 2024-11-15T00:00+08:00")
    return when


def open_site(cfg: Any, artifacts: Artifacts, out_dir: Path) -> SiteConnection:
    """The interface of ``control.io`` (``opcua``, ``csv``, ``simulated``) with its clock."""
    from torchdh.deploy.opcua import OpcUaIO

    io_cfg = cfg.control.io
    kind = str(io_cfg.kind)
    period = int(cfg.control.period_seconds)
    if kind == "opcua":
        nodes = _nodes(io_cfg)
        io = OpcUaIO(str(io_cfg.endpoint), nodes, timeout_s=float(io_cfg.timeout_s))
        missing = [c for c in COMMANDS if c not in nodes]
        if missing and str(cfg.control.mode) == "live":
            raise ValueError(f"control.mode=live needs the node ids of {missing} in control.io.nodes")
        io.connect()
        rooms = [s[len(INDOOR_PREFIX) :] for s in io.signals if s.startswith(INDOOR_PREFIX)]
        return SiteConnection(io, WallClock(period), rooms, _season_start(cfg, datetime.now(UTC)))
    if kind == "csv":
        from torchdh.deploy.replay import CsvReplayIO

        if period != 3600:  # the file's rows are hours and a period is one hour of the model
            raise ValueError(f"control.io=csv replays hourly rows: keep control.period_seconds=3600, got {period}")
        offset = float(cfg.control.site.utc_offset_hours)
        io = CsvReplayIO(str(io_cfg.path), utc_offset_hours=offset, setpoints_path=out_dir / "setpoints.csv")
        clock = SimulatedClock(io.start_time(), period)
        io.clock = clock
        return SiteConnection(io, clock, list(io.rooms), _season_start(cfg, io.start_time()))
    if kind == "simulated":
        if period != 3600:
            raise ValueError("control.io=simulated steps the building hourly: keep control.period_seconds=3600")
        return open_simulated(cfg, artifacts)
    raise ValueError(f"control.io.kind must be opcua, csv or simulated, got {kind!r}")


def run_summary(
    cfg: Any, choice: PolicyChoice, decisions: list[Any], controller: Any, site: SiteConnection
) -> dict[str, Any]:
    """``control_summary.json``: the decisions' summary, the policy, and with the simulated plant its comfort."""
    from torchdh import metrics
    from torchdh.deploy.controller import summarize_decisions

    summary = {
        **summarize_decisions(decisions, *supply_temp_bounds(cfg.env)),
        "mode": str(cfg.control.mode),
        "io": str(cfg.control.io.kind),
        "policy": choice.name,
        "policy_note": choice.note,
        "write_failures": int(controller.write_failures),
    }
    if site.plant is not None and site.plant.log:
        control_start = int(cfg.env.warmup_hours)
        first = control_start if int(site.plant.log[-1]["season_hour"]) >= control_start else None
        rollout = site.plant.rollout(first)
        summary["plant"] = {
            "hours": int(rollout.batch_size[1]),
            "from_season_hour": int(rollout["season_hour"][0, 0]),
            "mae": float(metrics.mae(rollout)[0]),
            "energy_kwh": float(metrics.energy_kwh(rollout, site.plant.mass_flow)[0]),
            "local_curve_hours": int(rollout["local_curve"].sum()),
        }
    return summary


def open_simulated(cfg: Any, artifacts: Artifacts, faults: Sequence[Any] | None = None) -> SiteConnection:
    """The simulated substation of ``control.io`` (``kind: simulated``) on a loopback OPC UA server.

    Its clock starts at ``control.io.start_hour`` of the season; ``faults`` (default
    ``control.io.faults``) are :class:`~torchdh.deploy.substation.Fault` s or their mappings.
    """
    from torchdh.deploy.opcua import OpcUaIO, SubstationServer, free_port
    from torchdh.deploy.substation import SimulatedSubstation, start_hour
    from torchdh.envs import make_backend
    from torchdh.weather import season_start_time

    io_cfg = cfg.control.io
    first = start_hour(cfg)
    season_start = season_start_time(cfg.weather, float(cfg.control.site.utc_offset_hours))
    endpoint = io_cfg.get("endpoint") or f"opc.tcp://127.0.0.1:{free_port()}/torchdh/"
    model = make_backend(cfg.building, "physics").model
    sentinels = int(cfg.env.get("sentinels") or 0)  # a network measures its sentinel buildings only
    rooms = [model.room_names[i] for i in model.sentinel_rooms(sentinels)] if sentinels else list(model.room_names)
    server = SubstationServer(endpoint, measurement_signals(rooms))
    server.start()
    try:
        plant = SimulatedSubstation(
            cfg, artifacts.env, server, start_hour=first, season_start=season_start, faults=faults
        )
        clock = SimulatedClock(plant.time_of(first), 3600)
        clock.on_period(plant.on_period)
        plant.publish()
        io = OpcUaIO(endpoint, server.node_ids(), timeout_s=float(io_cfg.timeout_s))
        io.connect()
    except BaseException:
        server.stop()
        raise
    return SiteConnection(io, clock, rooms, season_start, plant=plant, server=server)
