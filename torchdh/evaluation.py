"""The evaluation protocol (paper, Table 1): policies on the test city's seasons, on each backend.

``evaluation.num_seasons`` test seasons (weather seeds ``evaluation.seed`` + 0, 1, ...) run as one batch, on
``evaluation.weather`` when set, else on ``weather`` (nothing is refitted); each metric is the mean over
them, ``results["per_season"]`` keeps the values. The energy gain is relative to the water curve, season
by season, on the same backend. The results schema is docs/ARCHITECTURE.md's ("Evaluation"); rollouts of
the first season go to ``OUT/rollouts/NAME-BACKEND.pt``. Extra policies come as :class:`AgentSpec`
(``run_evaluation(..., extra={...})``) or from ``agents.NAME.{loader, checkpoint, action_mode}``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import Any

import torch
from tensordict import unravel_key
from torchrl.envs import TensorDictPrimer

from torchdh import metrics
from torchdh.agents import agent_action_space, load_agent_file, load_policy
from torchdh.artifacts import Artifacts
from torchdh.baselines import Controller, WaterCurvePolicy, controller_names, make_controller
from torchdh.config import with_evaluation_weather
from torchdh.constants import EVALUATION_SEED_BASE
from torchdh.envs import BACKENDS, EnvSettings, make_env
from torchdh.utils.imports import load_callable
from torchdh.utils.io import atomic_torch_save, config_hash, load_torch_file, to_plain

__all__ = [
    "REFERENCE",
    "AgentSpec",
    "EvaluationSettings",
    "agents_from_config",
    "evaluation_backends",
    "evaluation_policies",
    "evaluation_seeds",
    "headline_metric",
    "run_evaluation",
]

log = logging.getLogger(__name__)

#: The policy every energy gain is relative to.
REFERENCE = "water_curve"


@dataclass
class AgentSpec:
    """A policy to evaluate besides the baselines: its action mode, a factory ``env -> policy``, whether it
    observes the forecast, its action space (``discrete`` | ``continuous``)."""

    action_mode: str
    make_policy: Callable[[Any], Any]
    observe_forecast: bool = False
    action_space: str = "discrete"


def agents_from_config(cfg: Any) -> dict[str, AgentSpec]:
    """``cfg.agents``: NAME -> {loader, checkpoint, action_mode} as :class:`AgentSpec`; torchdh's own loader
    reads the action mode from the agent file (a disagreeing ``action_mode`` is refused), a custom one states it."""
    specs: dict[str, AgentSpec] = {}
    for name, node in (cfg.get("agents") or {}).items():
        missing = [k for k in ("loader", "checkpoint") if k not in node]
        if missing:
            raise KeyError(f"agents.{name} needs {missing} (loader: 'pkg.module:function', checkpoint: PATH)")
        loader, checkpoint, stated = load_callable(str(node.loader)), str(node.checkpoint), node.get("action_mode")
        forecast, space = bool(node.get("observe_forecast", False)), str(node.get("action_space", "discrete"))
        if loader is load_policy:  # torchdh's own agent files record their mode (and their observation)
            blob = load_agent_file(checkpoint)
            saved = str(blob["action_mode"])
            forecast = bool(blob["agent"].get("observe_forecast", False))
            space = agent_action_space(blob)
            if stated is not None and str(stated) != saved:
                raise ValueError(
                    f"agents.{name}.action_mode={stated} but {checkpoint} was trained as {saved!r}: "
                    "drop the override (the mode is read from the file)"
                )
            mode = saved
        elif stated is None:
            raise KeyError(f"agents.{name} uses the custom loader {node.loader}: state agents.{name}.action_mode")
        else:
            mode = str(stated)
        specs[str(name)] = AgentSpec(
            mode, lambda env, _l=loader, _c=checkpoint: _l(_c, env=env, cfg=cfg), forecast, space
        )
    return specs


def evaluation_backends(cfg: Any) -> list[str]:
    """``evaluation.models``: ``physics`` | ``surrogate`` | ``both`` as a list of env backends."""
    choice = str(cfg.evaluation.models)
    if choice == "both":
        return list(BACKENDS)
    if choice not in BACKENDS:
        raise ValueError(f"evaluation.models must be one of {BACKENDS} or 'both', got {choice!r}")
    return [choice]


def evaluation_seeds(cfg: Any) -> list[int]:
    """The test seasons' weather seeds: ``evaluation.seed`` + 0 .. ``evaluation.num_seasons`` - 1."""
    ev = cfg.evaluation
    count = int(ev.num_seasons)
    if count < 1:
        raise ValueError(f"evaluation.num_seasons must be >= 1, got {count}")
    if int(ev.seed) < EVALUATION_SEED_BASE:
        raise ValueError(
            f"evaluation.seed={int(ev.seed)}: seeds below {EVALUATION_SEED_BASE} are the dataset's and the training "
            "pool's (the baselines are fitted on them); test on seeds >= that"
        )
    weather = with_evaluation_weather(cfg).get("weather")
    if count != 1 and weather is not None and str(weather.get("kind", "")) == "epw":
        raise ValueError(
            f"the test seasons run on weather=epw, one season per file: evaluation.num_seasons={count} would be "
            "copies of one season (an interval of 0); set evaluation.num_seasons=1"
        )
    return [int(ev.seed) + i for i in range(count)]


def evaluation_policies(cfg: Any) -> list[str]:
    """The controllers to evaluate (``policies``: names under ``baselines``), the reference among them
    whether listed or not."""
    names = [str(n) for n in cfg.policies]
    unknown = [n for n in names if n not in controller_names(cfg)]
    if unknown:
        raise ValueError(
            f"policies {unknown} are not composed controllers ({controller_names(cfg)}): compose one with "
            "+baseline@baselines.NAME=NAME; agents go in agents.NAME"
        )
    return names if REFERENCE in names else [REFERENCE, *names]


#: Top-level settings that do not change a baseline's rollout (a partial one made under others is resumed).
ROLLOUT_VOLATILE = ("progress", "figures", "policies", "agents", "resume", "logger", "evaluate", "paths", "control")


def _rollout_key(cfg: Any) -> str:
    """The hash of what a baseline's rollout depends on: the composed config without :data:`ROLLOUT_VOLATILE`
    and ``evaluation.checkpoint_minutes``."""
    plain = {k: to_plain(cfg[k]) for k in cfg.keys() if k not in ROLLOUT_VOLATILE}  # resolved after the selection
    plain["evaluation"] = {k: v for k, v in plain.get("evaluation", {}).items() if k != "checkpoint_minutes"}
    return config_hash(plain)


@dataclass(frozen=True)
class EvaluationSettings:
    """What :func:`run_evaluation` reads, typed; :meth:`from_config` is the one place that reads a composed config."""

    env: EnvSettings  # the test seasons' env settings (``evaluation.weather`` applied)
    city: str  # evaluation.city: the test city
    seeds: tuple[int, ...]  # the test seasons' weather seeds (:func:`evaluation_seeds`)
    backends: tuple[str, ...]  # the env backends the policies run on (:func:`evaluation_backends`)
    baselines: tuple[str, ...]  # the controllers evaluated, the reference among them (:func:`evaluation_policies`)
    controllers: Mapping[str, Controller]  # the evaluated baselines' controllers, by name
    composed: tuple[str, ...]  # every composed controller's name (``baselines``: no agent may take one)
    agents: Mapping[str, AgentSpec]  # the config's agents (:func:`agents_from_config`)
    comfort_band: tuple[float, float]  # K below and above the target: evaluation.comfort_band
    frontier_shifts: tuple[float, ...] | None  # K, evaluation.frontier.shifts; None: no frontier
    max_ramp: float  # K/h, substation.max_ramp
    record: Mapping[str, Any]  # results["evaluation"]: the evaluation node and the seeds
    names: Mapping[str, str | None]  # results' "reward", "plant" (their names) and "tariff" (its kind)
    progress: bool  # print a line per policy
    #: the composed config (``evaluation.weather`` applied) a controller's ``policy(cfg=...)`` reads
    controller_config: Any = None
    checkpoint_minutes: float = 0.0  # evaluation.checkpoint_minutes: a baseline's rollout saved this often; 0: never
    rollout_key: str = ""  # the hash of the settings a saved partial rollout must match (:data:`ROLLOUT_VOLATILE`)

    @classmethod
    def from_config(cls, cfg: Any) -> EvaluationSettings:
        """The settings of a composed root config (conf/evaluate.yaml, conf/train.yaml)."""
        baselines, agents, seeds = evaluation_policies(cfg), agents_from_config(cfg), evaluation_seeds(cfg)
        test_cfg = with_evaluation_weather(cfg)
        node, band = cfg.evaluation.get("frontier"), cfg.evaluation.comfort_band
        shifts = None if node is None or node.get("shifts") is None else tuple(float(v) for v in node.shifts)
        named = {"reward": "name", "plant": "name", "tariff": "kind"}  # results' names of the groups (a kind)
        return cls(
            env=EnvSettings.from_config(test_cfg),
            city=str(cfg.evaluation.city),
            seeds=tuple(seeds),
            backends=tuple(evaluation_backends(cfg)),
            baselines=tuple(baselines),
            controllers={name: make_controller(cfg, name) for name in baselines},
            composed=tuple(controller_names(cfg)),
            agents=agents,
            comfort_band=(float(band.below), float(band.above)),
            frontier_shifts=shifts,
            max_ramp=float(cfg.substation.max_ramp),
            record={**to_plain(cfg.evaluation), "seeds": list(seeds)},
            names={k: None if cfg.get(k) is None else str(cfg[k][attr]) for k, attr in named.items()},
            progress=bool(cfg.get("progress", True)),
            controller_config=test_cfg,
            checkpoint_minutes=float(cfg.evaluation.checkpoint_minutes),
            rollout_key=_rollout_key(test_cfg),
        )


def _test_env(settings: EvaluationSettings, artifacts: Artifacts, backend: str, copies: int = 1, **options: Any):
    """The test city's seasons stepping together, one per batch row (row b: seed + b; ``copies`` of them)."""
    seeds = list(settings.seeds)
    where = {"cities": [settings.city] * len(seeds), "seeds": seeds, "sampling": "cycle"}
    return make_env(settings.env, artifacts.env, backend=backend, batch_size=copies * len(seeds), **where, **options)


#: Controlled hours per ``env.rollout`` call of :func:`_rollout` (a checkpoint is written between calls).
CHUNK_HOURS = 24


@dataclass(frozen=True)
class RolloutCheckpoint:
    """Where a slow rollout saves its progress (``path``), at most every ``minutes`` of wall time, and what a
    saved one must have been made under to be resumed (``key``: the hash of the settings it depends on)."""

    path: Path
    key: str
    minutes: float


def _memory_keys(env: Any) -> list[Any]:
    """The keys a stateful policy carries from hour to hour (a ``TensorDictPrimer``'s: the MPC's model state and
    plan), at the root and under ``next``: the rollout does not keep them, only the hour it goes on from does."""
    transforms = getattr(env, "transform", None)
    keys = [k for t in (transforms or []) if isinstance(t, TensorDictPrimer) for k in t.primers.keys(True, True)]
    return [*keys, *(unravel_key(("next", k)) for k in keys)]


def _resume(env: Any, checkpoint: RolloutCheckpoint | None, label: str) -> tuple[int, list[Any], Any]:
    """``(hours done, rollout parts, TensorDict to go on from)`` of a saved partial rollout, the env put back
    where it was; ``(0, [], None)`` when there is none or it was made under other settings."""
    if checkpoint is None or not checkpoint.path.exists():
        return 0, [], None
    remedy = "the policy starts afresh (the file is replaced)"
    try:
        saved = load_torch_file(checkpoint.path, "partial rollout", remedy)
    except ValueError as error:
        log.warning("%s", error)
        return 0, [], None
    if saved.get("key") != checkpoint.key:
        log.warning("%s was rolled out under other settings: %s starts afresh", checkpoint.path, label)
        return 0, [], None
    env.base_env.load_episode_state(saved["env"])
    print(f"{label}: resuming at hour {saved['hours']} of {env.base_env.control_hours} from {checkpoint.path}")
    return int(saved["hours"]), [saved["rollout"]], saved["next"]


def _rollout(env: Any, policy: Any, progress: str | None = None, checkpoint: RolloutCheckpoint | None = None):
    """The policy over the env's controlled hours, ``CHUNK_HOURS`` per ``env.rollout`` call, without the policy's
    memory (:func:`_memory_keys`). ``progress``: a bar of hours with this label (a slow policy, the MPC on a network,
    runs for hours); ``checkpoint``: save the rollout so far every ``checkpoint.minutes`` and resume from it (the
    file is removed when the rollout is complete)."""
    hours, label = env.base_env.control_hours, progress or "rollout"
    done, parts, tensordict = _resume(env, checkpoint, label)
    drop, saved_at = _memory_keys(env), time.monotonic()
    bar = None
    if progress is not None:
        from tqdm.auto import tqdm

        bar = tqdm(total=hours, initial=done, desc=progress, unit="h", leave=False, mininterval=5.0)
    try:
        with torch.no_grad():
            tensordict = env.reset() if tensordict is None else tensordict
            while done < hours:
                n = min(CHUNK_HOURS, hours - done)
                part = env.rollout(
                    n, policy, break_when_any_done=False, auto_reset=False, tensordict=tensordict,
                    callback=None if bar is None else (lambda *_: bar.update()),
                )  # fmt: skip
                # where the next call goes on from: a copy, not views of the whole chunk (its memory keys too)
                tensordict = env.maybe_reset(env.step_mdp(part[..., -1])).clone()
                parts.append(part.exclude(*drop).contiguous())
                done += n
                if bar is not None:
                    bar.update(done - bar.n)
                due = checkpoint is not None and time.monotonic() - saved_at >= 60.0 * checkpoint.minutes
                if due and done < hours:
                    parts = [torch.cat(parts, dim=1)]
                    blob = {"key": checkpoint.key, "hours": done, "rollout": parts[0], "next": tensordict}
                    atomic_torch_save({**blob, "env": env.base_env.episode_state()}, checkpoint.path)
                    saved_at = time.monotonic()
    finally:
        if bar is not None:
            bar.close()
    if checkpoint is not None:
        checkpoint.path.unlink(missing_ok=True)
    return torch.cat(parts, dim=1)


def _series(rollout: Any) -> dict[str, torch.Tensor]:
    """The hourly series of the first test season (batch row 0), as the figures read them."""
    nxt = rollout["next"]
    return {
        "outdoor_temp": rollout["outdoor_temp"][0, :, 0],
        "supply_temp": nxt["supply_temp"][0, :, 0],
        "return_temp": nxt["return_temp"][0, :, 0],
        "indoor_temp": nxt["indoor_temp"][0],
        "target_temp": nxt["target_temp"][0, :, 0],
        "hour_of_day": rollout["hour_of_day"][0, :, 0],
        "reward": nxt["reward"][0, :, 0],
        **{k: nxt[k][0, :, 0] for k in ("farthest_supply_temp", "plant_flow") if k in nxt.keys()},
    }


def _policy_runs(
    settings: EvaluationSettings, artifacts: Artifacts, backend: str, agents: Mapping[str, AgentSpec]
) -> list[tuple[str, Any, Any]]:
    """``(name, env, policy)`` for every baseline and agent on ``backend``."""
    runs: list[tuple[str, Any, Any]] = []
    seasons = ([settings.city] * len(settings.seeds), list(settings.seeds))
    baseline_env = {"action_mode": "absolute", "action_space": "discrete", "history": False, "with_forecast": False}
    for name in settings.baselines:
        env = _test_env(settings, artifacts, backend, **baseline_env)
        policy = settings.controllers[name].policy(
            env, artifacts.baselines[name], cfg=settings.controller_config, artifacts=artifacts.env, seasons=seasons
        )
        runs.append((name, env, policy))
    for name, spec in agents.items():
        options = {"action_mode": spec.action_mode, "action_space": spec.action_space}
        env = _test_env(settings, artifacts, backend, history=True, with_forecast=spec.observe_forecast, **options)
        runs.append((name, env, spec.make_policy(env)))
    return runs


def _buys_district_heat(settings: EvaluationSettings) -> bool:
    """Whether the substation buys heat from the network (the paper's case; also without a ``plant`` group)."""
    plant = settings.env.plant
    return plant is None or str(plant["source"]["kind"]) == "district_heat"


def _season_metrics(
    settings: EvaluationSettings, rollout: Any, energy: torch.Tensor, reference: torch.Tensor, mass_flow: Any
) -> dict[str, torch.Tensor]:
    """The metrics of one policy, one value per test season (results.json's keys)."""
    below, above = settings.comfort_band
    gain = metrics.energy_gain_pct(energy, reference)
    low, high = settings.env.supply_temp_min, settings.env.supply_temp_max
    # the paper's formula is coal-CHP district heat's: under another plant its co2_kg (the bill) tells
    co2_saved = metrics.co2_saved_g_m2(gain) if _buys_district_heat(settings) else torch.full_like(gain, float("nan"))
    return {
        "mae": metrics.mae(rollout),
        "std": metrics.error_std(rollout),
        "energy_kwh": energy,
        "energy_gain_pct": gain,
        "co2_saved_g_m2": co2_saved,
        "discomfort_kh": metrics.thermal_discomfort_kh(rollout, below, above),
        "mean_error": metrics.mean_error(rollout),
        "median_error": metrics.median_error(rollout),
        "floor_hours": metrics.hours_at_bound(rollout, low),
        "ceiling_hours": metrics.hours_at_bound(rollout, high),
        "supply_change": metrics.supply_change(rollout),
        "ramp_hours": metrics.hours_over_ramp(rollout, settings.max_ramp),
        **_bills(settings, rollout, mass_flow),
        **(metrics.network_metrics(rollout, below, above) if "plant_flow" in rollout["next"].keys() else {}),
    }


def _bills(settings: EvaluationSettings, rollout: Any, mass_flow: Any) -> dict[str, torch.Tensor]:
    """Final energy, cost, CO2 and network loss of each season under ``plant`` and ``tariff`` (when composed)."""
    env = settings.env
    if env.plant is None or env.tariff is None:
        return {}
    from torchdh.plant import Plant, make_tariff
    from torchdh.plant.accounting import season_bills
    from torchdh.weather import season_start_time

    start = season_start_time(env.weather, city=settings.city) + timedelta(hours=env.warmup_hours)
    plant = Plant.from_config(to_plain(env.plant))
    tariff = make_tariff(to_plain(env.tariff))
    tariff.check_prices(plant.carrier)
    return season_bills(rollout, mass_flow, plant, tariff, start)


def _frontier(settings: EvaluationSettings, artifacts: Artifacts, backend: str) -> dict[str, torch.Tensor] | None:
    """The water curve shifted in level by ``evaluation.frontier.shifts`` (K), all shifts and seasons in one
    batch: ``shifts`` [K] and [K, S] ``mean_error``, ``mae``, ``discomfort_kh``, ``energy_kwh`` (and the bills);
    None when ``evaluation.frontier`` is null."""
    if settings.frontier_shifts is None:  # either null: no frontier (conf/evaluate.yaml)
        return None
    shifts = torch.tensor(settings.frontier_shifts, dtype=torch.float32)
    if shifts.numel() < 2 or not bool((shifts[1:] > shifts[:-1]).all()):
        raise ValueError(f"evaluation.frontier.shifts must be >= 2 increasing values (K), got {shifts.tolist()}")
    n_seasons, n_shifts = len(settings.seeds), shifts.numel()
    fit = artifacts.baselines[REFERENCE]
    alpha = (float(fit["alpha"]) + shifts).repeat_interleave(n_seasons)  # row k * S + s: shift k, season s
    curves = torch.stack([alpha, torch.full_like(alpha, float(fit["beta"]))], dim=1)
    env = _test_env(settings, artifacts, backend, n_shifts, action_mode="absolute", water_curve=curves, history=False)
    low, high = settings.env.supply_temp_min, settings.env.supply_temp_max
    rollout = _rollout(env, WaterCurvePolicy(alpha, float(fit["beta"]), low, high))
    out = {
        "shifts": shifts.double(),
        "mean_error": metrics.mean_error(rollout),
        "mae": metrics.mae(rollout),
        "discomfort_kh": metrics.thermal_discomfort_kh(rollout, *settings.comfort_band),
        "energy_kwh": metrics.energy_kwh(rollout, env.base_env.mass_flow),
    }
    out.update(_bills(settings, rollout, env.base_env.mass_flow))
    return {k: (v if k == "shifts" else v.reshape(n_shifts, n_seasons)) for k, v in out.items()}


def headline_metric(settings: EvaluationSettings) -> str:
    """The resource of the headline saving: ``energy_kwh`` with bought heat (district heat), else ``cost``."""
    return "energy_kwh" if _buys_district_heat(settings) else "cost"


def _agents(settings: EvaluationSettings, artifacts: Artifacts, extra: Mapping[str, AgentSpec] | None):
    """The agents to evaluate (the config's and ``extra``), after checking the fits and the names."""
    missing = [n for n in settings.baselines if n not in artifacts.baselines]
    if missing:
        raise ValueError(
            f"the artifacts hold no fit of {missing}: prepare(cfg, baselines={list(settings.baselines)}) first"
        )
    configured, extra = settings.agents, dict(extra or {})
    clash = sorted((set(configured) | set(extra)) & set(settings.composed)) + sorted(set(configured) & set(extra))
    if clash:  # one rollout per name: an agent would replace a baseline (the energy gain's reference too)
        raise ValueError(f"agent names {clash} are taken by a baseline or given twice: rename agents.<name>")
    return {**configured, **extra}


def _rollouts(
    settings: EvaluationSettings,
    artifacts: Artifacts,
    backend: str,
    agents: Mapping[str, AgentSpec],
    out_dir: Any,
    baseline_runs: dict[Any, Any],
) -> dict[str, tuple[Any, torch.Tensor, float, Any]]:
    """Every policy's rollout on ``backend``: ``(rollout, energy kWh [S], seconds, mass flow)``; a baseline's is
    taken from ``baseline_runs`` when there, else kept there."""
    out = {}
    for name, env, policy in _policy_runs(settings, artifacts, backend, agents):
        if (backend, name) in baseline_runs:
            out[name] = baseline_runs[(backend, name)]
        else:
            start, flow = time.perf_counter(), env.base_env.mass_flow
            saved = None
            if out_dir is not None and settings.checkpoint_minutes > 0 and name in settings.baselines:
                key = config_hash(settings.rollout_key, name, backend)
                path = Path(out_dir) / "rollouts" / f"{name}-{backend}.partial.pt"
                saved = RolloutCheckpoint(path, key, settings.checkpoint_minutes)
            rollout = _rollout(env, policy, f"{backend} {name}" if settings.progress else None, saved)
            out[name] = (rollout, metrics.energy_kwh(rollout, flow), time.perf_counter() - start, flow)
            if name in settings.baselines:
                baseline_runs[(backend, name)] = out[name]
        rollout = out[name][0]
        if out_dir is not None:
            atomic_torch_save(_series(rollout), Path(out_dir) / "rollouts" / f"{name}-{backend}.pt")
    return out


def run_evaluation(
    settings: EvaluationSettings,
    artifacts: Artifacts,
    extra: Mapping[str, AgentSpec] | None = None,
    out_dir: str | Path | None = None,
    baseline_runs: dict[Any, Any] | None = None,
) -> dict[str, Any]:
    """Roll out the baselines and agents on the test seasons; the results mapping. ``artifacts``: prepared
    with the evaluation backends and the baselines of :func:`evaluation_policies`. ``baseline_runs``: a dict the
    caller keeps across evaluations of the same settings (train.py's seeds), so each baseline and the frontier
    is rolled out once (they do not depend on the agent)."""
    baseline_runs = {} if baseline_runs is None else baseline_runs
    agents = _agents(settings, artifacts, extra)
    fits = {n: {k: v for k, v in artifacts.baselines[n].items() if k != "config"} for n in settings.baselines}
    results: dict[str, Any] = {
        "policies": {},
        "baselines": fits,
        "per_season": {},
        "evaluation": dict(settings.record),
        **settings.names,
        "headline_metric": headline_metric(settings),
    }
    for backend in settings.backends:
        rollouts = _rollouts(settings, artifacts, backend, agents, out_dir, baseline_runs)
        reference = rollouts[REFERENCE][1]
        if ("frontier", backend) not in baseline_runs:
            baseline_runs[("frontier", backend)] = _frontier(settings, artifacts, backend)
        frontier = baseline_runs[("frontier", backend)]
        if frontier is not None:
            results.setdefault("frontier", {})[backend] = {k: v.tolist() for k, v in frontier.items()}
        for name, (rollout, energy, seconds, flow) in rollouts.items():
            row = _season_metrics(settings, rollout, energy, reference, flow)
            metrics.check_finite(name, backend, row)
            if frontier is not None:
                row.update(metrics.frontier_savings(row, frontier, headline_metric(settings)))
            results["policies"].setdefault(name, {})[backend] = {k: float(v.mean()) for k, v in row.items()}
            results["per_season"].setdefault(name, {})[backend] = {k: v.reshape(-1).tolist() for k, v in row.items()}
            if "plant_flow" in rollout["next"].keys():  # a network: each building's comfort, season means
                rooms = metrics.room_comfort(rollout, *settings.comfort_band)
                results.setdefault("buildings", {}).setdefault(name, {})[backend] = {
                    k: v.mean(0).tolist() for k, v in rooms.items()
                }
            if settings.progress:
                r = results["policies"][name][backend]
                print(
                    f"[{backend}] {name}: MAE {r['mae']:.3f} C, std {r['std']:.3f} C, "
                    f"energy {r['energy_kwh']:.0f} kWh ({r['energy_gain_pct']:+.2f} %), {seconds:.1f} s"
                )
    return results
