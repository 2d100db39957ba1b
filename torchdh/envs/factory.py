"""Build the environment from the config and the resolved artifacts: backend, weather pool, transforms.

``make_env(cfg, artifacts)`` is pure: it reads the composed root config (``cfg.env``,
``cfg.reward``, ``cfg.building``, ``cfg.weather``, and ``cfg.agent.action_mode`` when an agent
is composed) and the artifacts it is given (:class:`EnvArtifacts`: the fitted surrogate, the
fitted water curve). It never fits anything: an artifact it needs and was not given raises
:class:`MissingArtifactError` naming the stage to call (:func:`torchdh.artifacts.prepare`).
Keyword arguments override single config values (the PSO fit and the evaluation use them).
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
from torchdh.envs.district_heating import WARMUP_KEY, DistrictHeatingEnv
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
    "ACTION_MODES",
    "ACTION_SPACES",
    "EnvArtifacts",
    "MissingArtifactError",
    "resolve_action_mode",
    "resolve_action_space",
    "make_env",
    "env_transforms",
    "make_backend",
    "make_weather_pool",
    "price_by_clock_hour",
    "observe_forecast",
    "reward_terms",
    "reward_transforms",
    "cost_term",
    "season_ids",
    "forecast_horizon",
    "HEATING_END_RULES",
    "heating_end_hours",
    "scored_hours_end",
    "resolve_cities",
    "resolve_water_curve",
    "action_offsets",
    "supply_temp_bounds",
    "targets_by_hour",
]

#: ``absolute``: no action transform, the policy writes ``supply_temp_setpoint`` (baselines).
ACTION_MODES = ("incremental", "residual", "absolute")
#: ``discrete``: a one-hot over ``env.action_offsets`` (DQN); ``continuous``: the offset in K (DDPG, TD3).
ACTION_SPACES = ("discrete", "continuous")

_BACKEND_CACHE: dict[str, Any] = {}


class MissingArtifactError(RuntimeError):
    """An environment needs an artifact (the surrogate, the fitted water curve) it was not given."""


@dataclass(frozen=True)
class EnvArtifacts:
    """What :func:`make_env` needs already built (the artifact stage, :mod:`torchdh.artifacts`).

    Attributes:
        surrogate: the fitted surrogate for ``backend="surrogate"``: a checkpoint path or a
            :class:`torchdh.surrogate.Surrogate`; None when only the physics backend is used.
        water_curve: the fitted water curve ``(alpha, beta)`` (C, K/K) for
            ``env.water_curve: fitted``; None when the config gives ``[alpha, beta]``.
    """

    surrogate: Any = None
    water_curve: tuple[float, float] | None = None


_NO_ARTIFACTS = EnvArtifacts()
_WEATHER_CACHE: dict[str, TensorDictBase] = {}


def _get(cfg: Any, path: str) -> Any:
    node = cfg
    for part in path.split("."):
        if node is None or part not in node:
            raise KeyError(f"the config has no '{path}'; add it (see conf/env/multi_apartment.yaml)")
        node = node[part]
    return node


def action_offsets(env_cfg: Mapping[str, Any]) -> list[float]:
    """The agent's action grid (K), from ``env.action_offsets`` (the one place it lives)."""
    offsets = [float(a) for a in env_cfg["action_offsets"]]
    if len(set(offsets)) != len(offsets):
        raise ValueError(f"env.action_offsets has duplicates: {offsets}")
    return offsets


def supply_temp_bounds(env_cfg: Mapping[str, Any]) -> tuple[float, float]:
    """``(supply_temp_min, supply_temp_max)``, C, from ``env``."""
    return float(env_cfg["supply_temp_min"]), float(env_cfg["supply_temp_max"])


def targets_by_hour(reward_cfg: Mapping[str, Any]) -> torch.Tensor:
    """The reward target by clock hour [24] C, from a ``conf/reward`` node."""
    return target_schedule(
        float(reward_cfg["day_target"]),
        float(reward_cfg["night_target"]),
        int(reward_cfg["day_start_hour"]),
        int(reward_cfg["day_end_hour"]),
    )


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
    cfg: Any, cities: Sequence[str], seeds: Sequence[int], randomize: Mapping[str, Any] | None = None
) -> TensorDictBase:
    """Seasons ``(cities[i], seeds[i])`` from the ``weather`` config group, TensorDict [N, T] (cached);
    ``randomize``: per-season generator parameter ranges (domain randomisation, synthetic weather)."""
    from torchdh.weather import load_weather

    if len(cities) != len(seeds):
        raise ValueError(f"need one seed per city, got {len(cities)} cities and {len(seeds)} seeds")
    randomize = to_plain(randomize) if randomize else None
    key = config_hash(cfg.weather, list(cities), [int(s) for s in seeds], randomize)
    if key not in _WEATHER_CACHE:
        _WEATHER_CACHE[key] = load_weather(cfg.weather, list(cities), [int(s) for s in seeds], randomize=randomize)
    return _WEATHER_CACHE[key]


#: The rules ``env.heating_end.rule`` may name.
HEATING_END_RULES = ("none", "outdoor")


def heating_end_hours(weather_pool: TensorDictBase, warmup_hours: int, threshold: float, days: int) -> torch.Tensor:
    """Season hour [N] at which each season's heating ends by the outdoor rule (the season's length: never).

    Heating ends at the midnight after the first run of ``days`` consecutive calendar days whose
    mean outdoor temperature exceeds ``threshold`` C, counting only runs that end after the
    warm-up's last day. Days are the season's full days from its first hour, which must be
    midnight (the weather's seasons start at 00:00 local time). All seasons in one pass.
    """
    if days < 1:
        raise ValueError(f"env.heating_end.days must be >= 1, got {days}")
    hour0 = weather_pool["hour_of_day"][:, 0]
    if bool((hour0 != 0).any()):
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


def _heating_end(cfg: Any, pool: TensorDictBase, warmup_hours: int) -> torch.Tensor | None:
    """``env.heating_end`` applied to ``pool``: None with ``rule: none``."""
    node = _get(cfg, "env").get("heating_end", None)
    rule = "none" if node is None else str(node.get("rule", "none"))
    if rule not in HEATING_END_RULES:
        raise ValueError(f"env.heating_end.rule must be one of {HEATING_END_RULES}, got {rule!r}")
    if rule == "none":
        return None
    return heating_end_hours(pool, warmup_hours, float(node.threshold), int(node.days))


def scored_hours_end(cfg: Any, pool: TensorDictBase) -> torch.Tensor:
    """Per pool season [N], the first season hour whose step the env does not reward: its episode's end
    (``env.warmup_hours`` + ``env.control_hours``) or, with ``env.heating_end``, the heating's end if
    earlier. A planner scores only the hours before it (it is the env's reward it maximises)."""
    warmup = int(_get(cfg, "env").warmup_hours)
    end = torch.full((pool.batch_size[0],), warmup + int(_get(cfg, "env").control_hours), dtype=torch.long)
    heating = _heating_end(cfg, pool, warmup)
    return end if heating is None else torch.minimum(end, heating.long())


def make_backend(cfg: Any, name: str, artifacts: EnvArtifacts = _NO_ARTIFACTS) -> PhysicsBackend | SurrogateBackend:
    """The ``physics`` (from cfg.building) or ``surrogate`` (``artifacts.surrogate``) backend, cached."""
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {name!r}")
    if name == "physics":
        key = "physics-" + config_hash(cfg.building)
        if key not in _BACKEND_CACHE:
            from torchdh.building import make_physics_model

            _BACKEND_CACHE[key] = PhysicsBackend(make_physics_model(to_plain(cfg.building)))
        return _BACKEND_CACHE[key]
    surrogate = artifacts.surrogate
    if surrogate is None:
        raise MissingArtifactError(
            "the surrogate backend needs a fitted surrogate and none was given: run the artifact stage "
            "first, artifacts = torchdh.artifacts.prepare(cfg, backends=['surrogate']), and pass "
            "make_env(cfg, artifacts.env)"
        )
    if isinstance(surrogate, (str, Path)):
        from torchdh.surrogate import load_surrogate

        key = f"surrogate-{Path(surrogate).resolve()}"
        if key not in _BACKEND_CACHE:
            _BACKEND_CACHE[key] = SurrogateBackend(load_surrogate(surrogate))
        return _BACKEND_CACHE[key]
    return SurrogateBackend(surrogate)


def resolve_water_curve(cfg: Any, artifacts: EnvArtifacts = _NO_ARTIFACTS) -> tuple[float, float]:
    """``env.water_curve``: ``fitted`` (``artifacts.water_curve``) or ``[alpha, beta]``, (C, K/K)."""
    spec = _get(cfg, "env.water_curve")
    if isinstance(spec, str):
        if spec != "fitted":
            raise ValueError(f"env.water_curve must be 'fitted' or [alpha, beta], got {spec!r}")
        if artifacts.water_curve is None:
            raise MissingArtifactError(
                "env.water_curve=fitted needs the fitted water curve and none was given: run the artifact "
                "stage first, artifacts = torchdh.artifacts.prepare(cfg), and pass make_env(cfg, artifacts.env) "
                "(or set env.water_curve=[alpha,beta])"
            )
        alpha, beta = artifacts.water_curve
        return float(alpha), float(beta)
    alpha, beta = (float(v) for v in to_plain(spec))
    return alpha, beta


def resolve_action_mode(cfg: Any) -> str:
    """The composed agent's ``agent.action_mode`` (the one place it is stated), else ``absolute``.

    Without an agent in the config the policies are baselines that write the supply
    temperature themselves (no action transform).
    """
    agent = cfg.get("agent", None) if hasattr(cfg, "get") else None
    mode = str(agent["action_mode"]) if agent is not None and "action_mode" in agent else "absolute"
    if mode not in ACTION_MODES:
        raise ValueError(f"agent.action_mode must be one of {ACTION_MODES}, got {mode!r}")
    return mode


def resolve_action_space(cfg: Any) -> str:
    """The composed agent's ``agent.action_space`` (``discrete`` | ``continuous``), else ``discrete``
    (without an agent there is no action transform to shape)."""
    agent = cfg.get("agent", None) if hasattr(cfg, "get") else None
    space = str(agent["action_space"]) if agent is not None and "action_space" in agent else "discrete"
    if space not in ACTION_SPACES:
        raise ValueError(f"agent.action_space must be one of {ACTION_SPACES}, got {space!r}")
    return space


def _season_list(seasons_cfg: Mapping[str, Any], cities: str | Sequence[str] | None, seeds: Sequence[int] | None):
    names = resolve_cities(cities if cities is not None else seasons_cfg["cities"])
    if seeds is not None:
        seeds = [int(s) for s in seeds]
        if len(seeds) == len(names):
            return names, seeds
        # every city with every given seed
        return [c for c in names for _ in seeds], [s for _ in names for s in seeds]
    per_city = int(seasons_cfg["seeds_per_city"])
    start = int(seasons_cfg["seed_start"])
    return [c for c in names for _ in range(per_city)], [start + i for _ in names for i in range(per_city)]


def _price_hours(cfg: Any) -> int:
    """``env.price_hours``: 0 (no price observation) or the hours of price the observation holds."""
    hours = int(_get(cfg, "env").get("price_hours", None) or 0)
    if hours < 0:
        raise ValueError(f"env.price_hours must be >= 0 (0: no price observation), got {hours}")
    return hours


def observe_forecast(cfg: Any) -> bool:
    """``agent.observe_forecast`` of the composed agent (False without an agent or the key)."""
    agent = cfg.get("agent", None) if hasattr(cfg, "get") else None
    return bool(agent.get("observe_forecast", False)) if agent is not None else False


def _forecast_features(cfg: Any) -> list[Any]:
    """The forecast's frame features (``agent.observe_forecast``): :class:`ForecastSummary` and its scaling."""
    node = _get(cfg, "env.forecast_observation")
    return [ForecastSummary([int(v) for v in node.windows]), FixedScaling(to_plain(node.scaling))]


def _frame_transforms(cfg: Any, with_forecast: bool = False) -> list[Any]:
    """The per-hour features the History frames are made of: hour encoding, the price (``env.price_hours``),
    scaling, and with ``with_forecast`` the forecast's summary (``env.forecast_observation``)."""
    env_cfg = _get(cfg, "env")
    features: list[Any] = [HourEncoding()]
    if _price_hours(cfg):
        features.append(PriceSignal(price_by_clock_hour(cfg, priced_quantity(cfg)), _price_hours(cfg)))
    return [*features, FixedScaling(to_plain(env_cfg["scaling"])), *(_forecast_features(cfg) if with_forecast else [])]


def make_env(
    cfg: Any,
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
    """The environment with its transforms, from the config.

    Args:
        cfg: the composed root config (see the module docstring).
        artifacts: the resolved artifacts (:func:`torchdh.artifacts.prepare` returns them as
            ``.env``); needed for the surrogate backend and ``env.water_curve: fitted``.
        backend: ``surrogate`` | ``physics`` (default ``env.model``).
        action_mode: ``incremental`` (Agent 1) | ``residual`` (Agent 2) | ``absolute``
            (no action transform; baselines write ``supply_temp_setpoint``). Default: the
            composed agent's ``agent.action_mode``, ``absolute`` without an agent.
        action_space: ``discrete`` (one-hot over ``env.action_offsets``) | ``continuous`` (the
            offset in K within the grid's range); default the composed agent's ``agent.action_space``.
        batch_size: B (default ``env.batch_size``).
        cities, seeds: the weather pool, default ``env.seasons`` (with its ``randomize``
            ranges, the training pool's domain randomisation; ``cities`` may be
            ``"train"``, ``"test"``, a name or a list). With seeds of the same length as the
            city list, season i is ``(cities[i], seeds[i])``; otherwise every city gets every seed.
        sampling: ``random`` | ``cycle`` (default ``env.seasons.sampling``).
        water_curve: the warm-up (and residual) water curve, overriding ``env.water_curve``;
            a [B, 2] tensor gives each row its own warm-up curve.
        history: add the 24-hour ``observation`` (HourEncoding, FixedScaling, History).
        seed: seed of the season draws (default ``env.seed``), or one per equal block of rows.
        with_forecast: the forecast's summary in every History frame (default ``agent.observe_forecast``;
            evaluating a saved agent passes what it was trained with).
    """
    env_cfg = _get(cfg, "env")
    backend = backend or str(env_cfg["model"])
    action_mode = action_mode or resolve_action_mode(cfg)
    if action_mode not in ACTION_MODES:
        raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {action_mode!r}")
    batch = int(batch_size if batch_size is not None else env_cfg["batch_size"])
    seasons_cfg = env_cfg["seasons"]
    names, season_seeds = _season_list(seasons_cfg, cities, seeds)
    # domain randomisation is a property of the training pool (env.seasons): explicit seasons
    # (evaluation, baseline fits) get the calibrated generator
    randomize = seasons_cfg.get("randomize") if cities is None and seeds is None else None
    pool = make_weather_pool(cfg, names, season_seeds, randomize)
    if water_curve is None:
        water_curve = resolve_water_curve(cfg, artifacts)
    low, high = supply_temp_bounds(env_cfg)
    history_hours = int(env_cfg["history"]["hours"])
    if history_hours < 0:
        raise ValueError(f"env.history.hours must be >= 0 (past hours in the observation), got {history_hours}")
    base = DistrictHeatingEnv(
        make_backend(cfg, backend, artifacts),
        pool,
        batch_size=batch,
        mass_flow=float(env_cfg["mass_flow"]),
        supply_temp_min=low,
        supply_temp_max=high,
        warmup_hours=int(env_cfg["warmup_hours"]),
        control_hours=int(env_cfg["control_hours"]),
        water_curve=water_curve,
        sampling=str(sampling or seasons_cfg["sampling"]),
        seed=int(env_cfg["seed"]) if seed is None else seed,
        warmup_history=min(history_hours, int(env_cfg["warmup_hours"]) - 1) if history else 0,
        heating_end_hours=_heating_end(cfg, pool, int(env_cfg["warmup_hours"])),
        lookahead_hours=forecast_horizon(cfg),
        season_ids=season_ids(names, season_seeds),
    )
    chain = env_transforms(
        cfg,
        action_mode=action_mode,
        action_space=action_space or resolve_action_space(cfg),
        water_curve=water_curve,
        history=history,
        with_forecast=with_forecast,
    )
    return TransformedEnv(base, chain)


def forecast_horizon(cfg: Any) -> int:
    """``forecast.horizon`` (h) of the composed ``forecast`` group; 0 without one (no look-ahead)."""
    node = cfg.get("forecast", None) if hasattr(cfg, "get") else None
    return 0 if node is None else int(node.get("horizon", 0) or 0)


def season_ids(cities: Sequence[str], seeds: Sequence[int]) -> torch.Tensor:
    """The int64 key of each season (city, weather seed): what its forecast errors are drawn from."""
    from torchdh.utils.random import season_keys

    return torch.from_numpy(season_keys(list(cities), [int(s) for s in seeds]).view(np.int64).copy())


def cost_term(weight: float, plant: Mapping[str, Any], tariff: Mapping[str, Any], priced: str = "cost") -> CostTerm:
    """The bill's reward term (``conf/reward/comfort_cost.yaml``): ``weight`` (reward units per currency unit, or
    per kg CO2) x the hour's bill under ``plant`` (a ``conf/plant`` node) at ``tariff``'s (``conf/tariff``) price by
    clock hour, ``priced="cost"``, or its carbon factor, ``"co2"``. An hourly tariff (a file of dated prices) has no
    price by clock hour: train with ``tariff=time_of_use`` or ``synthetic`` (evaluate on the file)."""
    from torchdh.plant import Plant

    price = price_by_clock_hour({"plant": plant, "tariff": tariff}, str(priced))
    return CostTerm(Plant.from_config(to_plain(plant)), price, float(weight))


def priced_quantity(cfg: Any) -> str:
    """What the reward's cost term prices (``reward.cost``): ``cost`` (money, the default) or ``co2``.

    ``env.price_hours`` observes the same quantity, so an agent billed on carbon sees the carbon factor."""
    reward = cfg.get("reward", None) if hasattr(cfg, "get") else None
    return "cost" if reward is None else str(reward.get("cost", "cost"))


def reward_terms(cfg: Any) -> list[RewardTerm]:
    """The terms of ``cfg.reward.terms`` (name -> a node with ``_target_``), in order: each built by Hydra's
    ``instantiate`` (its other keys are its arguments, passed as config values), the one place they are built."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    terms = []
    for name, node in (_get(cfg, "reward").get("terms", None) or {}).items():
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


def reward_transforms(cfg: Any) -> TargetReward:
    """The reward transform of ``cfg.reward``: its terms (:func:`reward_terms`), summed, and the target by clock
    hour. The env's chain and an MPC's objective both use it."""
    return TargetReward(targets_by_hour(_get(cfg, "reward")), reward_terms(cfg), float(_get(cfg, "env.mass_flow")))


def price_by_clock_hour(cfg: Any, what: str) -> torch.Tensor:
    """The tariff's price (``what="cost"``) or carbon factor (``"co2"``) by clock hour [24], for the plant's carrier.

    A weekday's shape (the reward and the price observation have no calendar). An hourly
    tariff (a file of dated prices) has no price by clock hour: refused.
    """
    from datetime import datetime, timedelta, timezone

    from torchdh.plant import Plant, make_tariff

    if what not in ("cost", "co2"):
        raise ValueError(f"reward.cost must be 'cost' or 'co2', got {what!r}")
    if cfg.get("tariff", None) is None or cfg.get("plant", None) is None:
        raise ValueError("a price by clock hour needs a plant and a tariff in the config (conf/plant, conf/tariff)")
    tariff = make_tariff(to_plain(_get(cfg, "tariff")))
    if tariff.kind == "hourly":
        raise ValueError(
            "reward=comfort_cost and env.price_hours need a price by clock hour: use tariff=time_of_use or "
            "synthetic (evaluate on the file)"
        )
    plant = Plant.from_config(to_plain(_get(cfg, "plant")))
    monday = datetime(2019, 2, 4, tzinfo=timezone(timedelta(hours=8)))  # a weekday midnight: the daily shape
    price, carbon = tariff.series(plant.carrier, monday, 24)
    return torch.as_tensor(price if what == "cost" else carbon)


def env_transforms(
    cfg: Any,
    *,
    action_mode: str,
    water_curve: tuple[float, float] | torch.Tensor,
    history: bool = True,
    with_forecast: bool | None = None,
    action_space: str = "discrete",
) -> Compose:
    """The transform chain of :func:`make_env` on any base env with the raw observation keys.

    ``TargetReward`` (``cfg.reward``), then with ``history`` ``HourEncoding``, ``FixedScaling``
    and ``History`` (``env.history``, ``env.scaling``), then ``OffsetAction`` unless
    ``action_mode="absolute"`` (``action_space``: one-hot or continuous offsets). ``with_forecast``
    (default ``agent.observe_forecast``): every History
    frame also holds the forecast's summary (:class:`ForecastSummary`; needs a composed forecast).
    The supervisory controller (:mod:`torchdh.deploy`) puts the same chain over its measured site,
    so a policy sees the observation it was trained on.
    """
    env_cfg = _get(cfg, "env")
    low, high = supply_temp_bounds(env_cfg)
    transforms: list[Any] = [reward_transforms(cfg)]
    forecast = forecast_from_config(cfg.get("forecast", None) if hasattr(cfg, "get") else None)
    if forecast is not None:
        transforms.append(forecast)
    with_forecast = history and (observe_forecast(cfg) if with_forecast is None else bool(with_forecast))
    if with_forecast and forecast is None:
        raise ValueError(
            "agent.observe_forecast=true puts the forecast in the agent's History frames: compose a forecast "
            "(forecast=perfect|low|medium|high)"
        )
    if history:
        hist_cfg = env_cfg["history"]
        # the frame features; History gets its own copy for the warm-up frames of the reset data
        # (which first turns their truth ahead into the forecast issued at that hour)
        keys = list(hist_cfg["keys"]) + (["price"] if _price_hours(cfg) else [])
        if with_forecast:
            keys += [k + "_scaled" for k in FORECAST_SUMMARY_KEYS]
        warmup_frames = [
            *([forecast_from_config(cfg.forecast)] if with_forecast else []),
            *_frame_transforms(cfg, with_forecast),
        ]
        transforms += [
            *_frame_transforms(cfg, with_forecast),
            History(
                keys,
                hours=int(hist_cfg["hours"]),
                frame_transform=Compose(*warmup_frames),
                warmup_key=WARMUP_KEY,
            ),
        ]
    if action_mode != "absolute":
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
        transforms.append(
            OffsetAction(
                action_mode, action_offsets(env_cfg), low, high, curve=curve, continuous=action_space == "continuous"
            )
        )
    return Compose(*transforms)
