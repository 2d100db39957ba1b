"""Hydra composition: every app config and every config-group option compose."""

from __future__ import annotations

import functools

import pytest

from torchdh.config import CONF_DIR, compose_config

APPS = sorted(p.stem for p in CONF_DIR.glob("*.yaml"))  # every app's primary config


@functools.cache
def _choices(app: str) -> dict[str, str | None]:
    """The config groups an app composes (``group`` or ``group@package``) and their default options."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(app, overrides=["paths.cache_dir=unused"], return_hydra_config=True)
    return {k: v for k, v in cfg.hydra.runtime.choices.items() if not k.startswith("hydra/")}


def _group_options() -> list[tuple[str, str, str]]:
    """(app, group key, option) for every option file of every group some app composes: each group with the
    first app that has it (review, 2026-12-22: only 5 of the groups were composed, a broken plant option passed)."""
    cases, seen = [], set()
    for app in sorted(APPS, key=lambda a: (a != "train", a)):  # train's groups first, then the others' own
        for key in _choices(app):
            folder = key.split("@")[0]
            if folder in seen:
                continue
            seen.add(folder)
            for path in sorted((CONF_DIR / folder).glob("*.yaml")):
                if not path.stem.startswith("_"):  # a shared base the options include (conf/agent/_dqn_base.yaml)
                    cases.append((app, key, path.stem))
    return cases


GROUP_OPTIONS = _group_options()


def test_every_config_folder_is_a_group_some_app_composes():
    folders = {p.parent.relative_to(CONF_DIR).as_posix() for p in CONF_DIR.rglob("*.yaml") if p.parent != CONF_DIR}
    covered = {key.split("@")[0] for _, key, _ in GROUP_OPTIONS}
    assert {f for f in folders if not f.startswith("hydra")} == covered


@pytest.mark.parametrize("app", APPS)
def test_app_configs_compose(app: str) -> None:
    cfg = compose_config(config_name=app)
    assert cfg.building.name == "multi_apartment"
    assert cfg.weather.kind == "synthetic"


@pytest.mark.parametrize("app, group, option", GROUP_OPTIONS)
def test_every_group_option_composes(app: str, group: str, option: str) -> None:
    """Each option composes, and one other than the app's default changes the config (it is read)."""
    from omegaconf import OmegaConf

    composed = OmegaConf.to_container(compose_config(config_name=app, overrides=[f"{group}={option}"]), resolve=False)
    assert (composed == _default(app)) == (_choices(app)[group] == option)


@functools.cache
def _default(app: str) -> dict:
    from omegaconf import OmegaConf

    return OmegaConf.to_container(compose_config(config_name=app), resolve=False)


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


@pytest.mark.parametrize(
    ("override", "named"),
    [
        ("+env.warmup_hourz=3", "env.warmup_hourz"),  # appended with +: what Hydra suggests for a misspelt key
        ("env.warmup_hours=abc", "env.warmup_hours"),
        ("+evaluation.num_season=3", "evaluation.num_season"),
        ("+forecast.horizn=6", "forecast.horizn"),
        ("tariff.price.heat=cheap", "tariff.price.heat"),
        ("+plant.source.cop=3", "plant.source.cop"),
        ("+reward.costweight=1", "reward.costweight"),
        ("reward.day_target=warm", "reward.day_target"),
        ("+agent.lrr=1", "agent.lrr"),  # against the agent class's own schema (DQNAgent.config_schema)
        ("agent.gamma=high", "agent.gamma"),
        ("+agent.exploration.sigma_init=1", "agent.exploration.sigma_init"),  # a TD3 key on a DQN agent
        ("+train.episode=3", "train.episode"),
        ("train.compile=maybe", "train.compile"),
    ],
)
def test_a_misspelt_key_or_a_wrong_type_is_refused_naming_it(override: str, named: str) -> None:
    from torchdh.config import ConfigError

    with pytest.raises(ConfigError, match=f"config key {named}:"):
        compose_config([override], config_name="train")


def test_the_schemas_admit_every_option_of_their_groups() -> None:
    """Every shipped option of a schema-checked group composes (the schemas are not stricter than the YAMLs)."""
    from torchdh.config import SCHEMAS

    for group in SCHEMAS:
        folder = CONF_DIR / group
        for option in sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []:
            overrides = [f"{group}={option}"] + (["tariff.path=prices.csv"] if option == "hourly" else [])
            compose_config(overrides)


def test_an_app_refuses_a_misspelt_key_before_any_work(tmp_path) -> None:
    import os
    import subprocess
    import sys

    run = tmp_path / "run"
    done = subprocess.run(
        [sys.executable, "evaluate.py", "+env.warmup_hourz=3", f"hydra.run.dir={run}"],
        cwd=CONF_DIR.parent, capture_output=True, text=True, env={**os.environ, "TORCHDH_CACHE": str(tmp_path / "c")},
    )  # fmt: skip
    assert done.returncode != 0 and "config key env.warmup_hourz" in done.stderr
    assert not (tmp_path / "c").exists() and not (run / "results.json").exists()  # nothing fitted, nothing written
