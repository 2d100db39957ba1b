"""Hydra config access for library code and tests (the apps use ``@hydra.main``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from omegaconf import DictConfig

#: The repository's ``conf/`` folder (the package is installed editable from the repo).
CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


def compose(config_name: str, overrides: Sequence[str] = ()) -> DictConfig:
    """Compose ``conf/<config_name>.yaml`` with command-line style ``overrides``."""
    if not CONF_DIR.is_dir():
        raise FileNotFoundError(
            f"torchdh's config folder {CONF_DIR} is missing: install the package editable from a "
            "clone of the repository (pip install -e .)"
        )
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=list(overrides))


def group_option(group: str, option: str) -> DictConfig:
    """One option of a config group, e.g. ``group_option("building", "single_apartment")``."""
    cfg = compose("simulate", [f"{group}={option}"])
    if group not in cfg:
        raise KeyError(f"config group '{group}' is not part of conf/simulate.yaml")
    return cfg[group]
