"""Hydra composition: every app config and every config-group option compose."""

from __future__ import annotations

import pytest

from torchdh.config import CONF_DIR, compose_config

APPS = ["simulate", "fit_surrogate", "evaluate", "train"]
GROUPS = {
    # agent/dqn.yaml is the shared base the agent options include, not an option itself
    group: sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml") if (group, p.stem) != ("agent", "dqn"))
    for group in ("building", "weather", "env", "reward", "agent")
}


@pytest.mark.parametrize("app", APPS)
def test_app_configs_compose(app: str) -> None:
    cfg = compose_config(config_name=app)
    assert cfg.building.name == "multi_apartment"
    assert cfg.weather.kind == "synthetic"


@pytest.mark.parametrize("group, option", [(g, o) for g, opts in GROUPS.items() for o in opts])
def test_every_group_option_composes_into_train(group: str, option: str) -> None:
    cfg = compose_config(config_name="train", overrides=[f"{group}={option}"])
    assert group in cfg


def test_env_single_apartment_selects_the_single_apartment_building() -> None:
    cfg = compose_config(config_name="train", overrides=["env=single_apartment"])
    assert cfg.building.name == "single_apartment" and cfg.env.name == "single_apartment"
    assert cfg.env.mass_flow == cfg.building.nominal_mass_flow == 0.12
    # the action grid and supply range are the same one definition
    base = compose_config(config_name="train")
    assert list(cfg.env.action_offsets) == list(base.env.action_offsets)
    assert len(base.env.action_offsets) == 13 and base.env.supply_temp_min == 20 and base.env.supply_temp_max == 50


def test_default_launcher_is_installed_by_the_core_dependencies():
    """Regression: `pip install -e . && python train.py` stopped at "Could not load
    'hydra/launcher/joblib'": the default launcher came only with an extra."""
    import tomllib

    from omegaconf import OmegaConf

    project = tomllib.loads((CONF_DIR.parent / "pyproject.toml").read_text())["project"]
    core = {dep.split(">")[0].split("=")[0].split("<")[0].strip() for dep in project["dependencies"]}
    train_defaults = OmegaConf.load(CONF_DIR / "train.yaml").defaults
    launcher = next(d["override hydra/launcher"] for d in train_defaults if "override hydra/launcher" in d)
    plugin = OmegaConf.load(CONF_DIR / "hydra" / "launcher" / f"{launcher}.yaml").defaults[0]
    assert plugin == "joblib" and "hydra-joblib-launcher" in core


def test_seed_ranges_in_the_yaml_are_the_constants():
    """The seed bases live in torchdh.constants; the YAML values that start each range must equal them."""
    from torchdh.constants import EVALUATION_SEED_BASE, TRAINING_POOL_SEED_BASE

    cfg = compose_config(config_name="train")
    assert cfg.env.seasons.seed_start == TRAINING_POOL_SEED_BASE
    assert cfg.evaluation.seed == EVALUATION_SEED_BASE
    assert (
        list(cfg.baselines.water_curve.seasons.seeds)
        == list(cfg.baselines.pid.seasons.seeds)
        == [TRAINING_POOL_SEED_BASE]
    )
    assert cfg.dataset.weather_seed_base + cfg.dataset.n_series <= TRAINING_POOL_SEED_BASE
