"""Compose the project's Hydra config from Python (:func:`compose_config`; the apps use ``@hydra.main``) and check it.

The groups users edit most have a schema (a dataclass in Hydra's ``ConfigStore``, group ``schema``):
:func:`check_config` refuses a misspelt or appended key (``+env.warmup_hourz=3``) and a value of the wrong type,
naming it. :func:`compose_config` and every app call it first.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf, open_dict
from omegaconf.errors import OmegaConfBaseException

__all__ = [
    "CONF_DIR", "ConfigError", "check_config", "compose_config", "group_option", "resolve_device", "seed_tag",
    "with_evaluation_weather", "with_training_weather",
]  # fmt: skip

DEVICE_TYPES = ("cpu", "cuda", "mps")


def resolve_device(name: Any) -> Any:
    """``device=cpu|cuda|cuda:N|mps`` as a ``torch.device``, refused when this machine lacks it."""
    import torch

    try:
        device = torch.device(str(name))
    except RuntimeError:
        device = None
    if device is None or device.type not in DEVICE_TYPES:
        raise ValueError(f"device must be one of {DEVICE_TYPES} (cuda:N for a given GPU), got {name!r}")
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(
            f"device={name} but torch sees no CUDA GPU here (torch.cuda.is_available() is False): use device=cpu"
        )
    if device.type == "cuda" and device.index is not None and device.index >= torch.cuda.device_count():
        raise ValueError(f"device={name} but this machine has {torch.cuda.device_count()} CUDA GPU(s)")
    if device.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"device={name} but MPS is not available here: use device=cpu")
    return device


def seed_tag(seed: Any, seeds: Any = None) -> str:
    """A run folder's seed part: ``seed0`` for one seed, ``seeds0-1-2`` for ``train.seeds=[0,1,2]``."""
    return f"seed{int(seed)}" if seeds is None else "seeds" + "-".join(str(int(s)) for s in seeds)


if not OmegaConf.has_resolver("seed_tag"):  # ${seed_tag:${seed},${train.seeds}} in conf/train.yaml
    OmegaConf.register_new_resolver("seed_tag", seed_tag)

#: The repository's ``conf/`` folder (an editable install; ``$TORCHDH_CONF_DIR`` overrides it).
CONF_DIR = Path(os.environ.get("TORCHDH_CONF_DIR", Path(__file__).resolve().parents[1] / "conf"))


def compose_config(overrides: Sequence[str] = (), config_name: str = "evaluate") -> DictConfig:
    """The composed ``conf/<config_name>.yaml`` with command-line style ``overrides``; ``paths.cache_dir``, unless
    overridden, is ``$TORCHDH_CACHE`` or else ``./.cache/torchdh`` (``${hydra:runtime.cwd}`` needs a Hydra run)."""
    from hydra import compose, initialize_config_dir

    if not (CONF_DIR / f"{config_name}.yaml").is_file():
        raise FileNotFoundError(
            f"no {config_name}.yaml in {CONF_DIR}: install torchdh editable from a clone of the repository "
            "(pip install -e .) or set $TORCHDH_CONF_DIR to the repository's conf/"
        )
    overrides = list(overrides)
    if not any(o.lstrip("+").startswith("paths.cache_dir=") for o in overrides):  # resolvable outside Hydra
        overrides.append(f"paths.cache_dir={os.environ.get('TORCHDH_CACHE') or Path.cwd() / '.cache' / 'torchdh'}")
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name, overrides=overrides)
    check_config(cfg)
    return cfg


# -------------------------------------------- schemas of the groups users edit most (units as in the YAMLs)
# A field without a default may be absent (not checked); a key the schema lacks, or a value of another type, is refused.


@dataclass
class LocScale:
    loc: float = MISSING
    scale: float = MISSING


@dataclass
class SeasonPool:
    cities: Any = MISSING  # train | test | a city | a list of cities
    seed_start: int = MISSING
    seeds_per_city: int = MISSING
    sampling: str = MISSING
    randomize: Any = None


@dataclass
class HistoryWindow:
    hours: int = MISSING
    keys: list[str] = MISSING


@dataclass
class HeatingEnd:
    rule: str = MISSING
    threshold: float = MISSING
    days: int = MISSING


@dataclass
class ForecastObservation:
    windows: list[int] = MISSING
    scaling: dict[str, LocScale] = MISSING


@dataclass
class EnvSchema:  # conf/env/
    name: str = MISSING
    model: str = MISSING  # surrogate | physics
    batch_size: int = MISSING
    seed: int = MISSING
    warmup_hours: int = MISSING
    control_hours: int = MISSING
    supply_temp_min: float = MISSING
    supply_temp_max: float = MISSING
    action_offsets: list[float] = MISSING
    mass_flow: Optional[float] = MISSING  # noqa: UP045 (OmegaConf reads Optional) kg/s; null: the model's nominal
    water_curve: Any = MISSING  # fitted | [alpha C, beta K/K]
    seasons: SeasonPool = MISSING
    history: HistoryWindow = MISSING
    heating_end: HeatingEnd = MISSING
    price_hours: int = MISSING
    forecast_observation: ForecastObservation = MISSING
    scaling: dict[str, LocScale] = MISSING
    sentinels: int = 0  # a network: buildings whose indoor temperature is observed (the farthest from the plant)
    evaluation_models: Optional[str] = None  # noqa: UP045 what train.py evaluates on by default (None: both)


@dataclass
class NetworkDesign:
    supply_temp: float = MISSING
    return_temp: float = MISSING
    indoor_temp: float = MISSING
    outdoor_temp: float = MISSING


@dataclass
class GroundSchema:
    mean: float = MISSING
    damping: float = MISSING
    days: float = MISSING


@dataclass
class NetworkSchema:  # conf/network/ (torchdh.district.layout checks the layout)
    layout: Any = MISSING
    design: NetworkDesign = MISSING
    ground: GroundSchema = MISSING
    substeps: int = MISSING
    buffer_hours: float = MISSING
    radiator_convective_share: float = MISSING
    substation_pressure: float = MISSING
    pump_efficiency: float = MISSING


@dataclass
class ValvesSchema:  # conf/valves/
    mode: str = MISSING  # constant | thermostatic
    setpoint: float = 18.5
    band: float = 2.0


@dataclass
class ComfortBand:
    below: float = MISSING
    above: float = MISSING


@dataclass
class Frontier:
    shifts: list[float] | None = None


@dataclass
class EvaluationSchema:  # conf/evaluate.yaml, conf/evaluation.weather/
    models: str = MISSING  # physics | surrogate | both
    city: str = MISSING
    seed: int = MISSING
    num_seasons: int = MISSING
    comfort_band: ComfortBand = MISSING
    frontier: Frontier | None = None
    checkpoint_minutes: float = MISSING
    weather: Any = None


@dataclass
class ForecastSchema:  # conf/forecast/
    name: str = MISSING
    horizon: int = MISSING
    seed: int = MISSING
    error: dict[str, dict[str, float]] = field(default_factory=dict)


@dataclass
class TouPeriod:
    start: int = MISSING
    end: int = MISSING
    price: float = MISSING


@dataclass
class TariffSchema:  # conf/tariff/: every kind's keys
    kind: str = MISSING
    currency: str = MISSING
    price: dict[str, float] = MISSING
    carbon: dict[str, float] = MISSING
    carrier: str | None = None  # hourly
    path: str | None = None  # hourly
    shape: dict[str, float] | None = None  # synthetic
    periods: list[TouPeriod] | None = None  # time_of_use


@dataclass
class SourceSchema:  # plant.source: every kind's parameters
    kind: str = MISSING
    return_temp: list[float] | None = None  # gas_boiler: C
    efficiency: list[float] | None = None  # gas_boiler: on the HHV
    hhv_per_lhv: float | None = None
    source: str | None = None  # heat_pump: air | fixed
    source_temp: float | None = None  # C
    carnot_fraction: float | None = None
    condenser_approach: float | None = None  # K
    evaporator_approach: float | None = None  # K
    defrost: list[list[float]] | None = None  # [[outdoor C, factor], ...]
    capacity: float | None = None  # W
    backup_cop: float | None = None
    min_lift: float | None = None  # K


@dataclass
class PipeSchema:
    length: float = MISSING  # m
    u: float = MISSING  # W/(m K)
    ground_temp: float = MISSING  # C


@dataclass
class PlantSchema:  # conf/plant/
    name: str = MISSING
    source: SourceSchema = MISSING
    pipe: PipeSchema | None = None


@dataclass
class RewardSchema:  # conf/reward/ (each term is checked when built)
    name: str = MISSING
    comfort: str = MISSING  # absolute | squared
    day_target: float = MISSING  # C
    night_target: float = MISSING  # C
    day_start_hour: int = MISSING
    day_end_hour: int = MISSING
    cost_weight: float | None = None  # reward units per currency unit (or kg CO2) of the bill: comfort_cost
    cost: str | None = None  # cost | co2: comfort_cost
    terms: dict[str, Any] = MISSING


@dataclass
class TrainSchema:  # conf/train.yaml, conf/train.weather/
    model: str = MISSING  # surrogate | physics: the model the agent learns in
    episodes: int = MISSING
    num_envs: int = MISSING
    seeds: list[int] | None = None
    steps_per_batch: int = MISSING
    updates_per_frame: int = MISSING
    checkpoint_every_rounds: int = MISSING
    num_threads: int = MISSING
    compile: bool = MISSING
    max_rounds: int | None = None  # a time-boxed session: +train.max_rounds=N
    weather: Any = None


#: Root key -> its schema, stored in Hydra's ConfigStore as ``schema/<key>``.
SCHEMAS: dict[str, type] = {
    "env": EnvSchema, "evaluation": EvaluationSchema, "forecast": ForecastSchema, "tariff": TariffSchema,
    "plant": PlantSchema, "reward": RewardSchema, "train": TrainSchema, "network": NetworkSchema,
    "valves": ValvesSchema,
}  # fmt: skip
for _key, _schema in SCHEMAS.items():
    ConfigStore.instance().store(group="schema", name=_key, node=_schema)


class ConfigError(ValueError):
    """A composed config that its schema refuses (the message names the key)."""


def check_config(cfg: Any) -> None:
    """Raise :class:`ConfigError`, naming the full key, for a key no schema declares, a value of the wrong type or
    one outside the range the code assumes (:data:`RANGES`). The config is not changed."""
    for key in (*SCHEMAS, "agent"):
        node = cfg.get(key) if isinstance(cfg, DictConfig) else None
        if node is None:
            continue
        schema = _agent_schema(node) if key == "agent" else ConfigStore.instance().load(f"schema/{key}.yaml").node
        if schema is None:
            continue
        try:
            plain = OmegaConf.to_container(node, resolve=True)
            OmegaConf.merge(OmegaConf.create({key: schema}), {key: plain})
        except OmegaConfBaseException as err:
            where = getattr(err, "full_key", None) or key
            what = str(err).splitlines()[0]
            agent = f"the config_schema of {node.get('_target_')}"
            name = agent if key == "agent" else f"torchdh.config.{SCHEMAS[key].__name__}"
            raise ConfigError(
                f"config key {where}: {what}. Check its spelling and type against the group's YAML "
                f"(conf/{key}/ or conf/*.yaml) or its schema ({name})"
            ) from None
    if isinstance(cfg, DictConfig):
        _check_ranges(cfg)


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and math.isfinite(float(x))


#: Ranges the code assumes, checked after the schemas: (dotted key, test, what it must be); an absent or null key
#: is not checked, ``*`` stands for every key of a mapping.
RANGES: tuple[tuple[str, Any, str], ...] = (
    ("substation.max_ramp", lambda v: _finite(v) and v > 0, "a finite ramp > 0 K/h"),
    ("substation.supply_temp_min", _finite, "finite (C)"),
    ("substation.supply_temp_max", _finite, "finite (C)"),
    ("reward.cost_weight", lambda v: _finite(v) and v >= 0, "finite and >= 0"),
    ("reward.terms.*.weight", lambda v: _finite(v) and v >= 0, "finite and >= 0"),
    ("reward.day_target", _finite, "finite (C)"),
    ("reward.night_target", _finite, "finite (C)"),
    ("agent.lr", lambda v: _finite(v) and v > 0, "finite and > 0"),
    ("agent.actor_lr", lambda v: _finite(v) and v > 0, "finite and > 0"),
    ("agent.critic_lr", lambda v: _finite(v) and v > 0, "finite and > 0"),
    ("evaluation.comfort_band.below", lambda v: _finite(v) and v >= 0, "finite and >= 0 K"),
    ("evaluation.comfort_band.above", lambda v: _finite(v) and v >= 0, "finite and >= 0 K"),
)


def _values(node: Any, path: list[str], prefix: str) -> list[tuple[str, Any]]:
    """``(full key, value)`` of ``path`` under ``node``, ``*`` expanded; absent keys give nothing."""
    if not path:
        return [(prefix, node)]
    if not isinstance(node, dict):
        return []
    head, rest = path[0], path[1:]
    keys = list(node) if head == "*" else [head] if head in node else []
    return [kv for k in keys for kv in _values(node[k], rest, f"{prefix}.{k}")]


def _check_ranges(cfg: DictConfig) -> None:
    roots = {path.split(".")[0] for path, _, _ in RANGES}
    plain = {k: OmegaConf.to_container(cfg[k], resolve=True) for k in roots if k in cfg}
    for path, ok, what in RANGES:
        root, *rest = path.split(".")
        for key, value in _values(plain.get(root), rest, root):
            if value is not None and not ok(value):
                raise ConfigError(f"config key {key}={value!r}: it must be {what}")
    substation = plain.get("substation") or {}
    low, high = substation.get("supply_temp_min"), substation.get("supply_temp_max")
    if _finite(low) and _finite(high) and not low < high:
        raise ConfigError(f"substation.supply_temp_min={low} must lie below substation.supply_temp_max={high} (C)")


def _agent_schema(node: Any) -> Any:
    """The structured config of ``agent._target_``'s ``config_schema`` (None: a class without one, or no target)."""
    from hydra.utils import get_class

    target = node.get("_target_")
    if target is None:
        return None
    try:
        schema = getattr(get_class(str(target)), "config_schema", None)
    except Exception as err:  # hydra wraps the import error
        raise ConfigError(f"agent._target_={target}: cannot import it ({err})") from None
    return None if schema is None else OmegaConf.structured(schema)


def group_option(group: str, option: str) -> DictConfig:
    """One option of a config group, e.g. ``group_option("building", "single_apartment")``."""
    cfg = compose_config([f"{group}={option}"], config_name="simulate")
    if group not in cfg:
        raise KeyError(f"config group '{group}' is not part of conf/simulate.yaml")
    return cfg[group]


def _with_weather(cfg: Any, section: str) -> tuple[Any, Any]:
    """(``cfg`` with ``weather`` replaced by ``cfg[section].weather``, that weather), or (``cfg``, None)."""
    node = cfg.get(section, None) if hasattr(cfg, "get") else None
    weather = None if node is None else node.get("weather", None)
    if weather is None:
        return cfg, None
    out = copy.deepcopy(cfg)
    with open_dict(out):
        out.weather = OmegaConf.to_container(weather, resolve=True)
    return out, weather


def with_evaluation_weather(cfg: Any) -> Any:
    """``cfg`` with ``weather`` replaced by ``evaluation.weather`` when that is set (else ``cfg`` itself): the test
    seasons run on it while the artifacts stay fitted on ``cfg.weather``. An EPW file holds one season."""
    out, weather = _with_weather(cfg, "evaluation")
    if weather is not None and str(weather.get("kind", "")) == "epw" and int(cfg.evaluation.get("num_seasons", 1)) != 1:
        raise ValueError(
            f"evaluation.weather=epw holds one season per file, but evaluation.num_seasons="
            f"{cfg.evaluation.num_seasons}: set evaluation.num_seasons=1"
        )
    return out


def with_training_weather(cfg: Any) -> Any:
    """``cfg`` with ``weather`` replaced by ``train.weather`` when that is set (else ``cfg`` itself): the training
    pool's weather; the artifacts and the evaluation keep ``weather``."""
    return _with_weather(cfg, "train")[0]
