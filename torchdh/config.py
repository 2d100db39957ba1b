"""Compose the project's Hydra config from Python (tests, notebooks, the Gymnasium adapter).

The apps use ``@hydra.main``; everything else composes through :func:`compose_config`, the one
composer of the package.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf, open_dict

__all__ = [
    "CONF_DIR",
    "compose_config",
    "group_option",
    "resolve_device",
    "seed_tag",
    "with_evaluation_weather",
    "with_training_weather",
]

DEVICE_TYPES = ("cpu", "cuda", "mps")


def resolve_device(name: Any) -> Any:
    """``device=cpu|cuda|cuda:N|mps`` as a ``torch.device``, refused when this machine lacks it."""
    import torch

    try:
        device = torch.device(str(name))
    except RuntimeError:
        raise ValueError(f"device must be one of {DEVICE_TYPES} (cuda:N for a given GPU), got {name!r}") from None
    if device.type not in DEVICE_TYPES:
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
    if seeds is None:
        return f"seed{int(seed)}"
    return "seeds" + "-".join(str(int(s)) for s in seeds)


if not OmegaConf.has_resolver("seed_tag"):  # ${seed_tag:${seed},${train.seeds}} in conf/train.yaml
    OmegaConf.register_new_resolver("seed_tag", seed_tag)

#: The repository's ``conf/`` folder (the package is installed editable from the repo;
#: ``$TORCHDH_CONF_DIR`` overrides it).
CONF_DIR = Path(os.environ.get("TORCHDH_CONF_DIR", Path(__file__).resolve().parents[1] / "conf"))


def compose_config(overrides: Sequence[str] = (), config_name: str = "evaluate") -> DictConfig:
    """The composed primary config ``conf/<config_name>.yaml`` with command-line style ``overrides``.

    Outside a Hydra run ``${hydra:runtime.cwd}`` cannot resolve, so unless a ``paths.cache_dir=...``
    override is given, ``paths.cache_dir`` is set to ``$TORCHDH_CACHE`` or else ``./.cache/torchdh``.
    """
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
        return compose(config_name, overrides=overrides)


def group_option(group: str, option: str) -> DictConfig:
    """One option of a config group, e.g. ``group_option("building", "single_apartment")``."""
    cfg = compose_config([f"{group}={option}"], config_name="simulate")
    if group not in cfg:
        raise KeyError(f"config group '{group}' is not part of conf/simulate.yaml")
    return cfg[group]


def _with_weather(cfg: Any, section: str) -> tuple[Any, Any]:
    """(``cfg`` with ``weather`` replaced by ``cfg[section].weather``, that weather) when it is set,
    else (``cfg``, None)."""
    node = cfg.get(section, None) if hasattr(cfg, "get") else None
    weather = None if node is None else node.get("weather", None)
    if weather is None:
        return cfg, None
    out = copy.deepcopy(cfg)
    with open_dict(out):
        out.weather = OmegaConf.to_container(weather, resolve=True)
    return out, weather


def with_evaluation_weather(cfg: Any) -> Any:
    """``cfg`` with ``weather`` replaced by ``evaluation.weather`` when that is set (else ``cfg`` itself).

    The artifacts are keyed by, and fitted on, ``cfg.weather``; the test seasons run on
    ``evaluation.weather`` (``conf/evaluation.weather/``: a user's EPW file, another season
    window), so evaluating on new weather refits nothing. An EPW file holds one season, so
    ``evaluation.num_seasons`` must then be 1.
    """
    out, weather = _with_weather(cfg, "evaluation")
    if weather is not None and str(weather.get("kind", "")) == "epw" and int(cfg.evaluation.get("num_seasons", 1)) != 1:
        raise ValueError(
            f"evaluation.weather=epw holds one season per file, but evaluation.num_seasons="
            f"{cfg.evaluation.num_seasons}: set evaluation.num_seasons=1"
        )
    return out


def with_training_weather(cfg: Any) -> Any:
    """``cfg`` with ``weather`` replaced by ``train.weather`` when that is set (else ``cfg`` itself).

    The training pool's weather (``conf/train.weather/``: e.g. ``coupled``) apart from the weather
    the artifacts are fitted on and the test seasons run on: the dataset, the surrogate, the
    baseline fits and the evaluation keep ``weather``, so an agent trained on other weather is
    compared on the same test case and nothing is refitted.
    """
    return _with_weather(cfg, "train")[0]
