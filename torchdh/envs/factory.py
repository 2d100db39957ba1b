"""Build the environment from typed settings and the resolved artifacts: backend, weather pool, transforms.

``make_env(settings, artifacts)`` reads :class:`EnvSettings` (:meth:`EnvSettings.from_config` is the one reader of
the composed config) and the artifacts it is given (:class:`EnvArtifacts`). It never fits anything: a missing
artifact raises :class:`MissingArtifactError` naming the stage to call. Keyword arguments override single settings.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import Compose, TransformedEnv

from torchdh.envs.backends import BACKENDS, PhysicsBackend, SurrogateBackend
from torchdh.envs.district_heating import DistrictHeatingEnv
from torchdh.envs.forecast import FORECAST_SUMMARY_KEYS, ForecastSummary, forecast_from_config
from torchdh.envs.transforms import (
    CostTerm,
    FixedScaling,
    History,
    HourEncoding,
    OffsetAction,
    PriceSignal,
    RewardTerm,
    TargetReward,
    target_schedule,
)
from torchdh.utils.io import config_hash, to_plain

__all__ = [
    "ACTION_MODES", "ACTION_SPACES", "EnvArtifacts", "EnvSettings", "MissingArtifactError", "make_env",
    "env_transforms", "make_backend", "make_weather_pool", "price_by_clock_hour", "reward_terms", "reward_transforms",
    "cost_term", "season_ids", "HEATING_END_RULES", "heating_end_hours", "scored_hours_end", "resolve_cities",
    "resolve_water_curve", "action_offsets", "supply_temp_bounds",
]  # fmt: skip

#: ``absolute``: no action transform, the policy writes ``supply_temp_setpoint`` (baselines).
ACTION_MODES = ("incremental", "residual", "absolute")
#: ``discrete``: a one-hot over ``env.action_offsets`` (DQN); ``continuous``: the offset in K (DDPG, TD3).
ACTION_SPACES = ("discrete", "continuous")

_BACKEND_CACHE: dict[str, Any] = {}


class MissingArtifactError(RuntimeError):
    """An environment needs an artifact (the surrogate, the fitted water curve) it was not given."""


@dataclass(frozen=True)
class EnvArtifacts:
    """What :func:`make_env` needs already built (the artifact stage, :mod:`torchdh.artifacts`)."""

    surrogate: Any = None  # for backend="surrogate": a checkpoint path or a torchdh.surrogate.Surrogate
    water_curve: tuple[float, float] | None = None  # (alpha C, beta K/K) for env.water_curve: fitted


_NO_ARTIFACTS = EnvArtifacts()
_WEATHER_CACHE: dict[str, TensorDictBase] = {}


def _plain_node(cfg: Mapping[str, Any], key: str, required: bool = False) -> Any:
    """The composed root config's ``key`` group as plain data (None when absent; KeyError when ``required``)."""
    node = cfg.get(key, None)
    if node is None and required:
        raise KeyError(f"the config has no '{key}'; add it (see conf/env/multi_apartment.yaml)")
    return to_plain(node)


def _agent_choice(agent: Any, key: str, default: str, known: tuple[str, ...]) -> str:
    """``agent.<key>`` of the composed agent (``default`` without an agent or the key), one of ``known``."""
    value = str(agent[key]) if agent is not None and key in agent else default
    if value not in known:
        raise ValueError(f"agent.{key} must be one of {known}, got {value!r}")
    return value


@dataclass(frozen=True)
class EnvSettings:
    """What :func:`make_env` reads, typed: the ``env`` node's values, the groups it builds from as plain data, and
    the composed agent's action settings. :meth:`from_config` is the one place that reads a composed config;
    ``dataclasses.replace`` changes a value (e.g. the warm-up of a plant that starts mid-season)."""

    model: str  # env.model: surrogate | physics
    batch_size: int  # B seasons stepping together
    seed: int  # seed of the season draws
    warmup_hours: int  # h, run under the water curve at reset
    control_hours: int  # h, controlled steps per episode
    supply_temp_min: float  # C
    supply_temp_max: float  # C
    action_offsets: tuple[float, ...]  # K, the agent's action grid
    mass_flow: float | None  # kg/s; None: the physics model's nominal flow (a network's design flow)
    water_curve: str | tuple[float, ...]  # "fitted" or (alpha C, beta K/K)
    seasons: Mapping[str, Any]  # env.seasons: cities, seed_start, seeds_per_city, sampling, randomize
    history_hours: int  # h, past hours in the observation
    history_keys: tuple[str, ...]  # the features of each History frame
    scaling: Mapping[str, Any]  # feature -> {loc, scale}
    reward: Mapping[str, Any]  # conf/reward: the target schedule (C, clock hours) and its terms
    weather: Mapping[str, Any] | None = None  # conf/weather: the pool's weather
    building: Mapping[str, Any] | None = None  # conf/building: the physics backend's
    heating_end: Mapping[str, Any] | None = None  # env.heating_end: rule, threshold C, days
    price_hours: int = 0  # hours of price in each History frame (0: none)
    forecast_observation: Mapping[str, Any] | None = None  # env.forecast_observation: windows h, scaling
    forecast: Mapping[str, Any] | None = None  # conf/forecast (None: no forecast)
    plant: Mapping[str, Any] | None = None  # conf/plant
    tariff: Mapping[str, Any] | None = None  # conf/tariff
    action_mode: str = "absolute"  # agent.action_mode: absolute without an agent (baselines)
    action_space: str = "discrete"  # agent.action_space
    observe_forecast: bool = False  # agent.observe_forecast
    sentinels: int = 0  # env.sentinels: a network's measured buildings in the observation (sentinel_temp)
    max_ramp: float | None = None  # K/h, substation.max_ramp held for every policy (None: substation.limit_ramp off)

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> EnvSettings:
        """The settings of a composed root config: ``env`` and ``reward``, the ``weather``, ``building``,
        ``forecast``, ``plant`` and ``tariff`` groups when composed, and the composed ``agent``'s action mode,
        action space and ``observe_forecast``. The pool's weather is ``cfg.weather``: apply
        :func:`torchdh.config.with_training_weather` (or ``with_evaluation_weather``) first."""
        env, agent = _plain_node(cfg, "env", required=True), cfg.get("agent", None)
        spec, substation = env["water_curve"], _plain_node(cfg, "substation") or {}
        return cls(
            model=str(env["model"]),
            batch_size=int(env["batch_size"]),
            seed=int(env["seed"]),
            warmup_hours=int(env["warmup_hours"]),
            control_hours=int(env["control_hours"]),
            supply_temp_min=float(env["supply_temp_min"]),
            supply_temp_max=float(env["supply_temp_max"]),
            action_offsets=tuple(float(a) for a in env["action_offsets"]),
            mass_flow=None if env["mass_flow"] is None else float(env["mass_flow"]),
            water_curve=spec if isinstance(spec, str) else tuple(float(v) for v in spec),
            seasons=env["seasons"],
            history_hours=int(env["history"]["hours"]),
            history_keys=tuple(str(k) for k in env["history"]["keys"]),
            scaling=env["scaling"],
            reward=_plain_node(cfg, "reward", required=True),
            weather=_plain_node(cfg, "weather"),
            building=_plain_node(cfg, "building"),
            heating_end=env.get("heating_end", None),
            price_hours=int(env.get("price_hours", None) or 0),
            forecast_observation=env.get("forecast_observation", None),
            forecast=_plain_node(cfg, "forecast"),
            plant=_plain_node(cfg, "plant"),
            tariff=_plain_node(cfg, "tariff"),
            action_mode=_agent_choice(agent, "action_mode", "absolute", ACTION_MODES),
            action_space=_agent_choice(agent, "action_space", "discrete", ACTION_SPACES),
            observe_forecast=bool(agent.get("observe_forecast", False)) if agent is not None else False,
            sentinels=int(env.get("sentinels", 0) or 0),
            # K/h, held for every policy with substation.limit_ramp
            max_ramp=float(substation["max_ramp"]) if substation.get("limit_ramp", False) else None,
        )

    @property
    def forecast_horizon(self) -> int:
        """``forecast.horizon`` (h) of the composed forecast; 0 without one (no look-ahead)."""
        return 0 if self.forecast is None else int(self.forecast.get("horizon", 0) or 0)

    @property
    def priced_quantity(self) -> str:
        """What the cost term prices and ``env.price_hours`` observes (``reward.cost``): ``cost`` or ``co2``."""
        return str(self.reward.get("cost", "cost"))


def _unique_offsets(offsets: Sequence[float]) -> list[float]:
    offsets = [float(a) for a in offsets]
    if len(set(offsets)) != len(offsets):
        raise ValueError(f"env.action_offsets has duplicates: {offsets}")
    return offsets


def action_offsets(env_cfg: Mapping[str, Any]) -> list[float]:
    """The agent's action grid (K), from ``env.action_offsets`` (the one place it lives)."""
    return _unique_offsets(env_cfg["action_offsets"])


def supply_temp_bounds(env_cfg: Mapping[str, Any]) -> tuple[float, float]:
    """``(supply_temp_min, supply_temp_max)``, C, from ``env``."""
    return float(env_cfg["supply_temp_min"]), float(env_cfg["supply_temp_max"])


def resolve_cities(cities: str | Sequence[str]) -> list[str]:
    """``"train"`` -> the 7 training cities, ``"test"`` -> [Yuncheng], a name or a list as is."""
    from torchdh.weather import CITIES, TEST_CITY, TRAIN_CITIES

    if isinstance(cities, str):
        names = {"train": list(TRAIN_CITIES), "test": [TEST_CITY]}.get(cities, [cities])
    else:
        names = [str(c) for c in cities]
    unknown = [c for c in names if c not in CITIES]
    if unknown:
        raise ValueError(f"unknown cities {unknown}; known: {sorted(CITIES)} (or 'train' / 'test')")
    return names


def make_weather_pool(
    weather: Mapping[str, Any], cities: Sequence[str], seeds: Sequence[int], randomize: Mapping[str, Any] | None = None
) -> TensorDictBase:
    """Seasons ``(cities[i], seeds[i])`` of the ``weather`` group (``cfg.weather``), TensorDict [N, T] (cached);
    ``randomize``: per-season generator parameter ranges (domain randomisation, synthetic weather)."""
    from torchdh.weather import load_weather

    if len(cities) != len(seeds):
        raise ValueError(f"need one seed per city, got {len(cities)} cities and {len(seeds)} seeds")
    randomize = to_plain(randomize) if randomize else None
    key = config_hash(weather, list(cities), [int(s) for s in seeds], randomize)
    if key not in _WEATHER_CACHE:
        _WEATHER_CACHE[key] = load_weather(weather, list(cities), [int(s) for s in seeds], randomize=randomize)
    return _WEATHER_CACHE[key]


#: The rules ``env.heating_end.rule`` may name.
HEATING_END_RULES = ("none", "outdoor")


def heating_end_hours(weather_pool: TensorDictBase, warmup_hours: int, threshold: float, days: int) -> torch.Tensor:
    """Season hour [N] at which each season's heating ends (the season's length: never): the midnight after the
    first run of ``days`` calendar days whose mean outdoor temperature exceeds ``threshold`` C and that ends after
    the warm-up's last day. The seasons must start at midnight."""
    if days < 1:
        raise ValueError(f"env.heating_end.days must be >= 1, got {days}")
    if bool((weather_pool["hour_of_day"][:, 0] != 0).any()):
        raise ValueError("env.heating_end needs seasons that start at midnight (weather.start is 00:00 local)")
    n_seasons, n_hours = weather_pool.batch_size
    n_days = n_hours // 24
    daily = weather_pool["outdoor_temp"][:, : n_days * 24].double().reshape(n_seasons, n_days, 24).mean(-1)
    warm = (daily > float(threshold)).double()  # [N, D]
    run = torch.nn.functional.conv1d(warm.unsqueeze(1), torch.ones(1, 1, days, dtype=torch.float64)).squeeze(1)
    # run[:, j]: warm days among j .. j + days - 1; the run ends on day j + days - 1
    last_day = torch.arange(run.shape[1]) + days - 1
    eligible = (run >= days) & (last_day > (int(warmup_hours) - 1) // 24)  # the warm-up's last day: (W - 1) // 24
    first = torch.where(eligible, last_day, torch.full_like(last_day, n_days)).min(dim=1).values
    return torch.where(first < n_days, 24 * (first + 1), torch.full_like(first, n_hours)).clamp(max=n_hours)


def _heating_end(node: Mapping[str, Any] | None, pool: TensorDictBase, warmup_hours: int) -> torch.Tensor | None:
    """``env.heating_end`` (``node``) applied to ``pool``: None with ``rule: none``."""
    rule = "none" if node is None else str(node.get("rule", "none"))
    if rule not in HEATING_END_RULES:
        raise ValueError(f"env.heating_end.rule must be one of {HEATING_END_RULES}, got {rule!r}")
    if rule == "none":
        return None
    return heating_end_hours(pool, warmup_hours, float(node["threshold"]), int(node["days"]))


def scored_hours_end(settings: EnvSettings, pool: TensorDictBase) -> torch.Tensor:
    """Per pool season [N], the first season hour the env does not reward: the episode's end or, with
    ``env.heating_end``, the heating's end if earlier (a planner scores only the hours before it)."""
    warmup = settings.warmup_hours
    end = torch.full((pool.batch_size[0],), warmup + settings.control_hours, dtype=torch.long)
    heating = _heating_end(settings.heating_end, pool, warmup)
    return end if heating is None else torch.minimum(end, heating.long())


def make_backend(
    building: Mapping[str, Any] | None, name: str, artifacts: EnvArtifacts = _NO_ARTIFACTS
) -> PhysicsBackend | SurrogateBackend:
    """The ``physics`` (of the ``building`` group) or ``surrogate`` (``artifacts.surrogate``) backend, cached."""
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {name!r}")
    if name == "physics":
        if building is None:
            raise KeyError("the physics backend needs the building: compose a building (conf/building)")
        key = "physics-" + config_hash(building)
        if key not in _BACKEND_CACHE:
            from torchdh.building import make_physics_model

            _BACKEND_CACHE[key] = PhysicsBackend(make_physics_model(to_plain(building)))
        return _BACKEND_CACHE[key]
    surrogate = artifacts.surrogate
    if surrogate is None:
        raise MissingArtifactError(
            "the surrogate backend needs a fitted surrogate and none was given: run the artifact stage "
            "first, artifacts = torchdh.artifacts.prepare(cfg, backends=['surrogate']), and pass "
            "make_env(settings, artifacts.env)"
        )
    if isinstance(surrogate, (str, Path)):
        from torchdh.surrogate import load_surrogate

        key = f"surrogate-{Path(surrogate).resolve()}"
        if key not in _BACKEND_CACHE:
            _BACKEND_CACHE[key] = SurrogateBackend(load_surrogate(surrogate))
        return _BACKEND_CACHE[key]
    return SurrogateBackend(surrogate)


def resolve_water_curve(spec: str | Sequence[float], artifacts: EnvArtifacts = _NO_ARTIFACTS) -> tuple[float, float]:
    """``env.water_curve`` (``spec``): ``fitted`` (``artifacts.water_curve``) or ``[alpha, beta]``, (C, K/K)."""
    if isinstance(spec, str):
        if spec != "fitted":
            raise ValueError(f"env.water_curve must be 'fitted' or [alpha, beta], got {spec!r}")
        if artifacts.water_curve is None:
            raise MissingArtifactError(
                "env.water_curve=fitted needs the fitted water curve and none was given: run the artifact "
                "stage first, artifacts = torchdh.artifacts.prepare(cfg), and pass make_env(settings, artifacts.env) "
                "(or set env.water_curve=[alpha,beta])"
            )
        alpha, beta = artifacts.water_curve
        return float(alpha), float(beta)
    alpha, beta = (float(v) for v in to_plain(spec))
    return alpha, beta


def _season_pool(
    settings: EnvSettings, cities: str | Sequence[str] | None, seeds: Sequence[int] | None
) -> tuple[list[str], list[int], TensorDictBase]:
    """The pool's cities, weather seeds and weather: ``env.seasons``, or the given ``cities`` and ``seeds`` (one
    seed per city, or every city with every seed)."""
    node, explicit = settings.seasons, cities is not None or seeds is not None
    names = resolve_cities(cities if cities is not None else node["cities"])
    if seeds is None:
        per_city, start = int(node["seeds_per_city"]), int(node["seed_start"])
        names, seeds = [c for c in names for _ in range(per_city)], [start + i for _ in names for i in range(per_city)]
    elif len(seeds) != len(names):
        names, seeds = [c for c in names for _ in seeds], [int(s) for _ in names for s in seeds]
    seeds = [int(s) for s in seeds]
    # domain randomisation is a property of the training pool (env.seasons): explicit seasons
    # (evaluation, baseline fits) get the calibrated generator
    randomize = None if explicit else node.get("randomize")
    return names, seeds, make_weather_pool(settings.weather, names, seeds, randomize)


def _price_hours(settings: EnvSettings) -> int:
    """``env.price_hours``: 0 (no price observation) or the hours of price the observation holds."""
    hours = settings.price_hours
    if hours < 0:
        raise ValueError(f"env.price_hours must be >= 0 (0: no price observation), got {hours}")
    return hours


def _frame_transforms(settings: EnvSettings, with_forecast: bool = False) -> list[Any]:
    """The per-hour features the History frames are made of: hour encoding, the price (``env.price_hours``),
    scaling, and with ``with_forecast`` the forecast's summary and its scaling (``env.forecast_observation``)."""
    features: list[Any] = [HourEncoding()]
    if _price_hours(settings):
        price = price_by_clock_hour(settings.plant, settings.tariff, settings.priced_quantity)
        features.append(PriceSignal(price, _price_hours(settings)))
    features.append(FixedScaling(to_plain(settings.scaling)))
    if with_forecast:
        if (node := settings.forecast_observation) is None:
            raise KeyError("the config has no 'env.forecast_observation'; add it (see conf/env/multi_apartment.yaml)")
        features += [ForecastSummary([int(v) for v in node["windows"]]), FixedScaling(to_plain(node["scaling"]))]
    return features


def make_env(
    settings: EnvSettings,
    artifacts: EnvArtifacts = _NO_ARTIFACTS,
    *,
    backend: str | None = None,
    action_mode: str | None = None,
    action_space: str | None = None,
    batch_size: int | None = None,
    cities: str | Sequence[str] | None = None,
    seeds: Sequence[int] | None = None,
    sampling: str | None = None,
    water_curve: tuple[float, float] | torch.Tensor | None = None,
    history: bool = True,
    seed: int | Sequence[int] | None = None,
    with_forecast: bool | None = None,
) -> TransformedEnv:
    """The environment with its transforms, from typed settings; a keyword argument overrides one setting.

    Args:
        settings: ``EnvSettings.from_config(cfg)``; a composed config is converted here (notebooks).
        artifacts: :func:`torchdh.artifacts.prepare`'s ``.env`` (the surrogate, the fitted water curve).
        backend: ``surrogate`` | ``physics``. action_mode: ``incremental`` | ``residual`` | ``absolute`` (no action
            transform: baselines write ``supply_temp_setpoint``). action_space: ``discrete`` | ``continuous``.
        batch_size: B. sampling: ``random`` | ``cycle``. seed: of the season draws, or one per block of rows.
        cities, seeds: the pool (default ``env.seasons``, with its ``randomize``): season i is ``(cities[i],
            seeds[i])`` for lists of one length, else every city gets every seed.
        water_curve: the warm-up (and residual) curve (C, K/K), default ``env.water_curve``; [B, 2]: one per row.
        history: add the 24-hour ``observation``. with_forecast: the forecast's summary in it (default
            ``agent.observe_forecast``).
    """
    if not isinstance(settings, EnvSettings):  # a composed root config: the one documented conversion
        settings = EnvSettings.from_config(settings)
    action_mode = action_mode or settings.action_mode
    if action_mode not in ACTION_MODES:
        raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {action_mode!r}")
    names, season_seeds, pool = _season_pool(settings, cities, seeds)
    water_curve = resolve_water_curve(settings.water_curve, artifacts) if water_curve is None else water_curve
    if (hours := settings.history_hours) < 0:
        raise ValueError(f"env.history.hours must be >= 0 (past hours in the observation), got {hours}")
    base = DistrictHeatingEnv(
        make_backend(settings.building, backend or settings.model, artifacts),
        pool,
        water_curve=water_curve,
        seed=settings.seed if seed is None else seed,
        season_ids=season_ids(names, season_seeds),
        sentinels=_sentinels(settings),
        **_base_env_settings(settings, pool, batch_size, sampling, history),
    )
    chain = env_transforms(
        settings,
        action_mode=action_mode,
        action_space=action_space or settings.action_space,
        water_curve=water_curve,
        history=history,
        with_forecast=with_forecast,
    )
    return TransformedEnv(base, chain)


def _base_env_settings(
    settings: EnvSettings, pool: TensorDictBase, batch_size: int | None, sampling: str | None, history: bool
) -> dict[str, Any]:
    """The :class:`DistrictHeatingEnv` arguments that come from the settings (``batch_size``, ``sampling``:
    overrides)."""
    return {
        "batch_size": int(batch_size if batch_size is not None else settings.batch_size),
        "mass_flow": resolve_mass_flow(settings),
        "supply_temp_min": settings.supply_temp_min,
        "supply_temp_max": settings.supply_temp_max,
        "warmup_hours": settings.warmup_hours,
        "control_hours": settings.control_hours,
        "sampling": str(sampling or settings.seasons["sampling"]),
        "warmup_history": min(settings.history_hours, settings.warmup_hours - 1) if history else 0,
        "heating_end_hours": _heating_end(settings.heating_end, pool, settings.warmup_hours),
        "lookahead_hours": settings.forecast_horizon,
        "max_ramp": settings.max_ramp,
    }


def resolve_mass_flow(settings: EnvSettings) -> float:
    """``env.mass_flow`` (kg/s), or with ``null`` the physics model's ``nominal_mass_flow``."""
    if settings.mass_flow is not None:
        return settings.mass_flow
    model = make_backend(settings.building, "physics").model
    if not hasattr(model, "nominal_mass_flow"):
        raise ValueError(f"env.mass_flow=null needs a physics model with a nominal_mass_flow; {model.name} has none")
    return float(model.nominal_mass_flow)


def _sentinels(settings: EnvSettings) -> list[int]:
    """The rooms of ``env.sentinels`` (a count: the physics model's ``sentinel_rooms``, a network's farthest)."""
    if not settings.sentinels:
        return []
    model = make_backend(settings.building, "physics").model
    if not hasattr(model, "sentinel_rooms"):
        raise ValueError(f"env.sentinels={settings.sentinels} needs a model with measured buildings (env=network)")
    return model.sentinel_rooms(settings.sentinels)


def season_ids(cities: Sequence[str], seeds: Sequence[int]) -> torch.Tensor:
    """The int64 key of each season (city, weather seed): what its forecast errors are drawn from."""
    from torchdh.utils.random import season_keys

    return torch.from_numpy(season_keys(list(cities), [int(s) for s in seeds]).view(np.int64).copy())


def cost_term(weight: float, plant: Mapping[str, Any], tariff: Mapping[str, Any], priced: str = "cost") -> CostTerm:
    """The bill's reward term (``conf/reward/comfort_cost.yaml``): ``weight`` (reward units per currency unit or kg
    CO2) x the hour's bill under ``plant`` at ``tariff``'s price (``priced="cost"``) or carbon factor (``"co2"``)."""
    from torchdh.plant import Plant

    price = price_by_clock_hour(plant, tariff, str(priced))
    return CostTerm(Plant.from_config(to_plain(plant)), price, float(weight))


def reward_terms(reward: Mapping[str, Any]) -> list[RewardTerm]:
    """The terms of ``reward.terms`` (name -> a node with ``_target_``), in order, built by Hydra's ``instantiate``
    (the node's other keys are the arguments)."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    terms = []
    for name, node in (reward.get("terms", None) or {}).items():
        try:
            term = instantiate(node, _recursive_=False)
        except InstantiationException as error:
            if isinstance(error.__cause__, ValueError):  # the term's own check of its arguments says what to set
                raise error.__cause__ from None
            raise
        if not isinstance(term, RewardTerm):
            raise TypeError(
                f"reward.terms.{name}: _target_ {node.get('_target_')!r} built a {type(term).__name__}, not a "
                "torchdh.envs.transforms.RewardTerm: subclass it (docs/extending.md, 'A reward term')"
            )
        terms.append(term)
    return terms


def reward_transforms(settings: EnvSettings) -> TargetReward:
    """The reward transform of ``settings.reward`` (its target by clock hour, C) at the env's mass flow (the env's
    chain and an MPC use it)."""
    node = settings.reward
    targets = target_schedule(
        float(node["day_target"]), float(node["night_target"]), int(node["day_start_hour"]), int(node["day_end_hour"])
    )
    return TargetReward(targets, reward_terms(node), resolve_mass_flow(settings))


def price_by_clock_hour(plant: Mapping[str, Any] | None, tariff: Mapping[str, Any] | None, what: str) -> torch.Tensor:
    """The ``tariff``'s price (``what="cost"``, per kWh) or carbon factor (``"co2"``, kg/kWh) by clock hour [24],
    for the carrier of ``plant``: a weekday's shape (an hourly tariff, a file of dated prices, is refused)."""
    from datetime import datetime, timedelta, timezone

    from torchdh.plant import Plant, make_tariff

    if what not in ("cost", "co2"):
        raise ValueError(f"reward.cost must be 'cost' or 'co2', got {what!r}")
    if tariff is None or plant is None:
        raise ValueError("a price by clock hour needs a plant and a tariff in the config (conf/plant, conf/tariff)")
    made = make_tariff(to_plain(tariff))
    if made.kind == "hourly":
        raise ValueError(
            "reward=comfort_cost and env.price_hours need a price by clock hour: use tariff=time_of_use or "
            "synthetic (evaluate on the file)"
        )
    source = Plant.from_config(to_plain(plant))
    monday = datetime(2019, 2, 4, tzinfo=timezone(timedelta(hours=8)))  # a weekday midnight: the daily shape
    price, carbon = made.series(source.carrier, monday, 24)
    return torch.as_tensor(price if what == "cost" else carbon)


def env_transforms(
    settings: EnvSettings,
    *,
    action_mode: str,
    water_curve: tuple[float, float] | torch.Tensor,
    history: bool = True,
    with_forecast: bool | None = None,
    action_space: str = "discrete",
) -> Compose:
    """The transform chain of :func:`make_env` on any base env with the raw observation keys (the deployed site
    env's too): ``TargetReward``, the forecast (if composed), with ``history`` the frame features and ``History``,
    then ``OffsetAction`` unless ``action_mode="absolute"``. ``with_forecast`` (default
    ``settings.observe_forecast``): every History frame also holds the forecast's summary."""
    transforms: list[Any] = [reward_transforms(settings)]
    forecast = forecast_from_config(settings.forecast)
    if forecast is not None:
        transforms.append(forecast)
    with_forecast = history and (settings.observe_forecast if with_forecast is None else bool(with_forecast))
    if with_forecast and forecast is None:
        raise ValueError(
            "agent.observe_forecast=true puts the forecast in the agent's History frames: compose a forecast "
            "(forecast=perfect|low|medium|high)"
        )
    if history:  # the frame features and the History over them (env.history)
        keys = [*settings.history_keys, *(["price"] if _price_hours(settings) else [])]
        if with_forecast:
            keys += [k + "_scaled" for k in FORECAST_SUMMARY_KEYS]
        # History's own copy of the features makes the reset data's warm-up frames (their truth ahead first
        # turned into the forecast)
        warmup_frames = [
            *([forecast_from_config(settings.forecast)] if with_forecast else []),
            *_frame_transforms(settings, with_forecast),
        ]
        transforms += _frame_transforms(settings, with_forecast)
        transforms.append(History(keys, hours=settings.history_hours, frame_transform=Compose(*warmup_frames)))
    if action_mode != "absolute":
        transforms.append(_offset_action(settings, action_mode, action_space, water_curve))
    return Compose(*transforms)


def _offset_action(
    settings: EnvSettings, action_mode: str, action_space: str, water_curve: tuple[float, float] | torch.Tensor
) -> OffsetAction:
    """The agent's action (K offsets over ``env.action_offsets``) as the supply setpoint (C)."""
    curve = None  # an incremental agent's action needs no curve (its rows may warm up on their own)
    if action_mode == "residual":
        curve = water_curve
        if isinstance(curve, torch.Tensor) and curve.ndim > 1:
            if not torch.equal(curve, curve[:1].expand_as(curve)):
                raise ValueError("a residual agent needs one water curve for all rows")
            curve = curve[0]
        curve = tuple(float(v) for v in torch.as_tensor(curve).reshape(2))
    if action_space not in ACTION_SPACES:
        raise ValueError(f"action_space must be one of {ACTION_SPACES}, got {action_space!r}")
    low, high = settings.supply_temp_min, settings.supply_temp_max
    offsets = _unique_offsets(settings.action_offsets)
    return OffsetAction(action_mode, offsets, low, high, curve=curve, continuous=action_space == "continuous")
