"""The evaluation protocol (paper, Table 1): policies on the test city's seasons, on each backend.

``evaluation.num_seasons`` (default 20) test seasons (city ``evaluation.city``, weather seeds
``evaluation.seed`` + 0, 1, ...) run as one batch, on ``evaluation.weather`` when it is set
(``conf/evaluation.weather/``: e.g. a user's EPW file; the artifacts stay those fitted on
``weather``, nothing is refitted), else on ``weather``; each metric is the mean over them and
``results["per_season"]`` keeps the values (``num_seasons=1``: the paper's protocol). The
energy gain is relative to the water curve, season by season, on the same backend, whatever
the order of ``policies``.

Results schema: ``{"policies": {NAME: {BACKEND: {mae, std, energy_kwh, energy_gain_pct,
co2_saved_g_m2, discomfort_kh, mean_error, median_error, floor_hours, ceiling_hours,
supply_change (mean |dTs| K/h), ramp_hours (|dTs| > substation.max_ramp)}}} (co2_saved_g_m2: the paper's coal-CHP
formula, NaN under a plant other than district heat, whose co2_kg tells),
"per_season": {same, lists}, "baselines": {NAME: fit record}, "evaluation": {the evaluation config,
"seeds": [...]}, "reward", "plant", "tariff", "headline_metric"}``; with a plant and a tariff each row also
holds ``final_energy_kwh``, ``cost``, ``co2_kg``, ``loss_kwh``, and with ``evaluation.frontier``
``results["frontier"][BACKEND]`` (the shifted curves) and the savings read off it,
``saving_equal_{comfort,discomfort}_{energy,final_energy,cost,co2}_pct`` and the headline
``saving_equal_comfort_pct`` / ``saving_equal_discomfort_pct`` (energy with district heat, cost
otherwise). A district network's rows also hold ``pumping_kwh``, ``underheating_kh``, ``overheating_kh``
(building means), ``worst_mae`` and ``loss_pct``, and ``results["buildings"][NAME][BACKEND]`` its buildings'
``mae``, ``underheating_kh`` and ``overheating_kh`` (lists in ``room_names`` order, season means).
Rollouts of the first season go to ``OUT/rollouts/NAME-BACKEND.pt``.

Extra policies come as :class:`AgentSpec` (``run_evaluation(settings, artifacts, extra={...})``) or
from the config (``agents.NAME.{loader, checkpoint, action_mode}``, :func:`agents_from_config`).
:meth:`EvaluationSettings.from_config` is the one reader of the composed config for :func:`run_evaluation`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import Any

import torch

from torchdh import metrics
from torchdh.agents import agent_action_space, load_agent_file, load_policy
from torchdh.artifacts import Artifacts
from torchdh.baselines import Controller, WaterCurvePolicy, controller_names, make_controller
from torchdh.config import with_evaluation_weather
from torchdh.constants import EVALUATION_SEED_BASE
from torchdh.envs import BACKENDS, EnvSettings, make_env
from torchdh.utils.imports import load_callable
from torchdh.utils.io import atomic_torch_save, to_plain

__all__ = [
    "REFERENCE",
    "AgentSpec",
    "EvaluationSettings",
    "agents_from_config",
    "evaluation_backends",
    "evaluation_policies",
    "evaluation_seeds",
    "equal_comfort_saving_pct",
    "frontier_value_at",
    "headline_metric",
    "run_evaluation",
]

#: The policy every energy gain is relative to.
REFERENCE = "water_curve"


@dataclass
class AgentSpec:
    """A policy to evaluate besides the baselines: its action mode, a factory ``env -> policy``,
    whether its observation holds the forecast (``agent.observe_forecast`` when it was trained),
    and its action space (``discrete`` one-hot | ``continuous`` offset)."""

    action_mode: str
    make_policy: Callable[[Any], Any]
    observe_forecast: bool = False
    action_space: str = "discrete"


def agents_from_config(cfg: Any) -> dict[str, AgentSpec]:
    """``cfg.agents``: NAME -> {loader, checkpoint, action_mode} as :class:`AgentSpec`.

    For torchdh's own loader the action mode is read from the agent file (an explicit
    ``action_mode`` that disagrees with it is refused); a custom loader must state it.
    """
    specs: dict[str, AgentSpec] = {}
    for name, node in (cfg.get("agents") or {}).items():
        missing = [k for k in ("loader", "checkpoint") if k not in node]
        if missing:
            raise KeyError(f"agents.{name} needs {missing} (loader: 'pkg.module:function', checkpoint: PATH)")
        loader = load_callable(str(node.loader))
        checkpoint = str(node.checkpoint)
        stated = node.get("action_mode", None)
        forecast = bool(node.get("observe_forecast", False))
        space = str(node.get("action_space", "discrete"))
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

    @classmethod
    def from_config(cls, cfg: Any) -> EvaluationSettings:
        """The settings of a composed root config (conf/evaluate.yaml, conf/train.yaml)."""
        baselines, agents, seeds = evaluation_policies(cfg), agents_from_config(cfg), evaluation_seeds(cfg)
        test_cfg = with_evaluation_weather(cfg)
        node, band = cfg.evaluation.get("frontier"), cfg.evaluation.comfort_band
        shifts = None if node is None or node.get("shifts") is None else tuple(float(v) for v in node.shifts)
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
            names={
                "reward": str(cfg.reward.name) if cfg.get("reward") is not None else None,
                "plant": str(cfg.plant.name) if cfg.get("plant") is not None else None,
                "tariff": str(cfg.tariff.kind) if cfg.get("tariff") is not None else None,
            },
            progress=bool(cfg.get("progress", True)),
            controller_config=test_cfg,
        )


def _test_env(
    settings: EvaluationSettings,
    artifacts: Artifacts,
    backend: str,
    action_mode: str,
    history: bool,
    with_forecast: bool = False,
    action_space: str = "discrete",
):
    """The test city's seasons stepping together, one per batch row (row b: seed + b)."""
    seeds = list(settings.seeds)
    return make_env(
        settings.env,
        artifacts.env,
        backend=backend,
        action_mode=action_mode,
        action_space=action_space,
        batch_size=len(seeds),
        cities=[settings.city] * len(seeds),
        seeds=seeds,
        sampling="cycle",
        history=history,
        with_forecast=with_forecast,
    )


def _rollout(env: Any, policy: Any):
    with torch.no_grad():
        return env.rollout(env.base_env.control_hours, policy, break_when_any_done=False, auto_reset=True)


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
    for name in settings.baselines:
        env = _test_env(settings, artifacts, backend, "absolute", history=False)
        policy = settings.controllers[name].policy(
            env, artifacts.baselines[name], cfg=settings.controller_config, artifacts=artifacts.env, seasons=seasons
        )
        runs.append((name, env, policy))
    for name, spec in agents.items():
        env = _test_env(
            settings,
            artifacts,
            backend,
            spec.action_mode,
            history=True,
            with_forecast=spec.observe_forecast,
            action_space=spec.action_space,
        )
        runs.append((name, env, spec.make_policy(env)))
    return runs


#: Metrics every policy's row must hold finite (the others are NaN by definition where they do not apply).
FINITE_METRICS = ("mae", "std", "energy_kwh", "discomfort_kh", "final_energy_kwh", "cost", "co2_kg")


def _check_finite_metrics(name: str, backend: str, row: Mapping[str, torch.Tensor]) -> None:
    """Refuse to report a policy whose rollout gave a non-finite comfort or energy (a NaN network or model)."""
    for key in FINITE_METRICS:
        if key in row and not bool(torch.isfinite(row[key]).all()):
            seasons = (~torch.isfinite(row[key])).nonzero().reshape(-1).tolist()
            raise FloatingPointError(
                f"{name} on the {backend} model gave a non-finite {key} in test seasons {seasons[:5]}: its policy or "
                "the model is not finite (a diverged agent, a damaged surrogate); nothing is reported"
            )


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
    return {
        "mae": metrics.mae(rollout),
        "std": metrics.error_std(rollout),
        "energy_kwh": energy,
        "energy_gain_pct": gain,
        # the paper's formula is coal-CHP district heat's: under another plant its co2_kg (the bill) tells
        "co2_saved_g_m2": metrics.co2_saved_g_m2(gain)
        if _buys_district_heat(settings)
        else torch.full_like(gain, float("nan")),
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


def _building_rows(settings: EvaluationSettings, rollout: Any) -> dict[str, list[float]]:
    """A network's comfort per building (``room_names`` order), means over the test seasons: ``mae`` (K),
    ``underheating_kh``, ``overheating_kh`` (outside ``evaluation.comfort_band``)."""
    per_room = metrics.room_comfort(rollout, *settings.comfort_band)
    return {k: v.mean(0).tolist() for k, v in per_room.items()}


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
    """The water curve shifted in level by ``evaluation.frontier.shifts`` (K), all shifts and seasons in one batch.

    Returns ``shifts`` [K] and, per shift and season [K, S]: ``mean_error``, ``mae``, ``discomfort_kh``,
    ``energy_kwh`` and, with a plant and a tariff, ``final_energy_kwh``, ``cost``, ``co2_kg``. None when
    ``evaluation.frontier`` is null.
    """
    if settings.frontier_shifts is None:  # either null: no frontier (conf/evaluate.yaml)
        return None
    shifts = torch.tensor(settings.frontier_shifts, dtype=torch.float32)
    if shifts.numel() < 2 or not bool((shifts[1:] > shifts[:-1]).all()):
        raise ValueError(f"evaluation.frontier.shifts must be >= 2 increasing values (K), got {shifts.tolist()}")
    seeds = list(settings.seeds)
    n_seasons, n_shifts = len(seeds), shifts.numel()
    fit = artifacts.baselines[REFERENCE]
    alpha = (float(fit["alpha"]) + shifts).repeat_interleave(n_seasons)  # row k * S + s: shift k, season s
    curves = torch.stack([alpha, torch.full_like(alpha, float(fit["beta"]))], dim=1)
    env = make_env(
        settings.env,
        artifacts.env,
        backend=backend,
        action_mode="absolute",
        batch_size=n_seasons * n_shifts,
        cities=[settings.city] * n_seasons,
        seeds=seeds,
        sampling="cycle",
        water_curve=curves,
        history=False,
    )
    low, high = settings.env.supply_temp_min, settings.env.supply_temp_max
    rollout = _rollout(env, WaterCurvePolicy(alpha, float(fit["beta"]), low, high))
    out = {
        "shifts": shifts.double(),
        "mean_error": metrics.mean_error(rollout),
        "mae": metrics.mae(rollout),
        "discomfort_kh": metrics.thermal_discomfort_kh(rollout, *settings.comfort_band),
        "energy_kwh": metrics.energy_kwh(rollout, env.base_env.mass_flow),
    }
    for key, value in _bills(settings, rollout, env.base_env.mass_flow).items():
        out[key] = value
    return {k: (v if k == "shifts" else v.reshape(n_shifts, n_seasons)) for k, v in out.items()}


def frontier_value_at(x: torch.Tensor, frontier_x: torch.Tensor, frontier_y: torch.Tensor) -> torch.Tensor:
    """Per season, the frontier's ``y`` where it first reaches ``x``, walking the shifts from the coldest.

    ``x``: [S]; ``frontier_x``, ``frontier_y``: [K, S], rows in shift order. Linear between
    neighbouring shifts; the first (coldest, so cheapest) segment that contains ``x`` is used, so a
    frontier that is not monotone in ``x`` (discomfort: falling, then rising) is read on its cheap
    side. NaN where the frontier never reaches ``x`` (no extrapolation: widen the shifts).
    """
    fx, fy = frontier_x.double().T, frontier_y.double().T  # [S, K]
    x = x.double().reshape(-1, 1)
    x0, x1, y0, y1 = fx[:, :-1], fx[:, 1:], fy[:, :-1], fy[:, 1:]
    inside = (x >= torch.minimum(x0, x1)) & (x <= torch.maximum(x0, x1))
    span = x1 - x0
    t = torch.where(span != 0, (x - x0) / torch.where(span != 0, span, torch.ones_like(span)), torch.zeros_like(span))
    value = y0 + t * (y1 - y0)
    first = inside.double().argmax(dim=1, keepdim=True)  # the first segment that contains x
    picked = value.gather(1, first).squeeze(1)
    return torch.where(inside.any(dim=1), picked, torch.full_like(picked, float("nan")))


def equal_comfort_saving_pct(
    policy_x: torch.Tensor, policy_y: torch.Tensor, frontier_x: torch.Tensor, frontier_y: torch.Tensor
) -> torch.Tensor:
    """Per season, % of the frontier's ``y`` (energy, cost, CO2) the policy saves at its own ``x``.

    ``x`` is the comfort measure (mean error: equal mean indoor temperature; discomfort: equal
    discomfort), ``policy_x``, ``policy_y``: [S]; ``frontier_x``, ``frontier_y``: [K, S], the
    shifted curves in shift order, read by :func:`frontier_value_at` (NaN off the frontier).
    """
    at = frontier_value_at(policy_x, frontier_x, frontier_y)
    return 100.0 * (at - policy_y.double()) / at


#: Comfort measures a saving is read at: results key suffix -> the metric held equal.
EQUAL = {"comfort": "mean_error", "discomfort": "discomfort_kh"}


def headline_metric(settings: EvaluationSettings) -> str:
    """The resource of the headline saving: ``energy_kwh`` with bought heat (district heat), else ``cost``."""
    return "energy_kwh" if _buys_district_heat(settings) else "cost"


def _savings(
    settings: EvaluationSettings, row: Mapping[str, torch.Tensor], frontier: Mapping[str, torch.Tensor]
) -> dict[str, Any]:
    """A policy's savings read off the frontier (energy, final energy, cost, CO2), at equal mean indoor
    temperature (``saving_equal_comfort_*``) and at equal discomfort (``saving_equal_discomfort_*``)."""
    out = {}
    headline = headline_metric(settings).removesuffix("_kwh")
    for equal, x in EQUAL.items():
        for key in ("energy_kwh", "final_energy_kwh", "cost", "co2_kg"):
            if key in frontier and key in row:
                name = f"saving_equal_{equal}_" + key.removesuffix("_kwh").removesuffix("_kg") + "_pct"
                out[name] = equal_comfort_saving_pct(row[x], row[key], frontier[x], frontier[key])
        if f"saving_equal_{equal}_{headline}_pct" in out:
            out[f"saving_equal_{equal}_pct"] = out[f"saving_equal_{equal}_{headline}_pct"]
    return out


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


def run_evaluation(
    settings: EvaluationSettings,
    artifacts: Artifacts,
    extra: Mapping[str, AgentSpec] | None = None,
    out_dir: str | Path | None = None,
) -> dict[str, Any]:
    """Roll out the baselines and agents on the test seasons; returns the results mapping.

    ``settings``: :meth:`EvaluationSettings.from_config` of the composed config. ``artifacts`` come from
    :func:`torchdh.artifacts.prepare` with the evaluation backends and the baselines of :func:`evaluation_policies`.
    """
    agents = _agents(settings, artifacts, extra)
    results: dict[str, Any] = {
        "policies": {},
        "baselines": {
            n: {k: v for k, v in artifacts.baselines[n].items() if k != "config"} for n in settings.baselines
        },
        "per_season": {},
        "evaluation": dict(settings.record),
        **settings.names,
        "headline_metric": headline_metric(settings),
    }
    for backend in settings.backends:
        rollouts, flows = {}, {}
        for name, env, policy in _policy_runs(settings, artifacts, backend, agents):
            start = time.perf_counter()
            rollout = _rollout(env, policy)
            energy = metrics.energy_kwh(rollout, env.base_env.mass_flow)
            rollouts[name] = (rollout, energy, time.perf_counter() - start)
            flows[name] = env.base_env.mass_flow
            if out_dir is not None:
                atomic_torch_save(_series(rollout), Path(out_dir) / "rollouts" / f"{name}-{backend}.pt")
        reference = rollouts[REFERENCE][1]
        frontier = _frontier(settings, artifacts, backend)
        if frontier is not None:
            results.setdefault("frontier", {})[backend] = {k: v.tolist() for k, v in frontier.items()}
        for name, (rollout, energy, seconds) in rollouts.items():
            row = _season_metrics(settings, rollout, energy, reference, flows[name])
            _check_finite_metrics(name, backend, row)
            if frontier is not None:
                row.update(_savings(settings, row, frontier))
            results["policies"].setdefault(name, {})[backend] = {k: float(v.mean()) for k, v in row.items()}
            results["per_season"].setdefault(name, {})[backend] = {k: v.reshape(-1).tolist() for k, v in row.items()}
            if "plant_flow" in rollout["next"].keys():  # a network: each building's comfort too
                results.setdefault("buildings", {}).setdefault(name, {})[backend] = _building_rows(settings, rollout)
            if settings.progress:
                r = results["policies"][name][backend]
                print(
                    f"[{backend}] {name}: MAE {r['mae']:.3f} C, std {r['std']:.3f} C, "
                    f"energy {r['energy_kwh']:.0f} kWh ({r['energy_gain_pct']:+.2f} %), {seconds:.1f} s"
                )
    return results
