"""Evaluating on other weather than the artifacts were fitted on: ``evaluation.weather=``.

A user's EPW file runs the cached curve, PID and agents without refitting anything.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import torch

from tests.test_weather import _write_epw
from tests.tiny import TINY_RUN, TINY_SEASONS
from torchdh import baselines
from torchdh.agents import TrainSettings
from torchdh.artifacts import prepare
from torchdh.config import compose_config, with_evaluation_weather
from torchdh.evaluation import EvaluationSettings, run_evaluation
from torchdh.weather import generate_seasons

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def beijing_epw(tmp_path_factory):
    """A real-format EPW file of a Beijing season (240 h from Feb 1), and the weather written into it."""
    weather = generate_seasons(["Beijing"], [123], n_hours=240)
    path = tmp_path_factory.mktemp("epw") / "CHN_Beijing_test.epw"
    _write_epw(path, "Beijing", weather, pd.Timestamp("2019-02-01"))
    return path, weather


def _eval_overrides(path: Path) -> list[str]:
    return [
        "evaluation.weather=epw",
        f"evaluation.weather.files.Beijing={path}",
        "evaluation.weather.n_hours=240",
        "evaluation.city=Beijing",
        "evaluation.num_seasons=1",
    ]


def test_the_evaluation_runs_on_the_file_and_fits_nothing(beijing_epw, tmp_path, monkeypatch):
    path, weather = beijing_epw
    fit_cfg = compose_config(TINY_RUN)
    prepare(fit_cfg, backends=["physics"], baselines=["water_curve", "pid"])  # the cached fits
    cfg = compose_config([*TINY_RUN, *_eval_overrides(path)])
    assert cfg.weather.kind == "synthetic" and with_evaluation_weather(cfg).weather.kind == "epw"

    def no_refit(*args, **kwargs):
        raise AssertionError("a PSO ran: evaluation.weather must not change what the artifacts are fitted on")

    monkeypatch.setattr(baselines.fit, "particle_swarm", no_refit)
    artifacts = prepare(cfg, backends=["physics"], baselines=["water_curve", "pid"])
    results = run_evaluation(EvaluationSettings.from_config(cfg), artifacts, out_dir=tmp_path)
    assert set(results["policies"]) == {"water_curve", "pid"} and results["evaluation"]["weather"]["kind"] == "epw"
    series = torch.load(tmp_path / "rollouts" / "water_curve-physics.pt")
    start = int(cfg.env.warmup_hours)
    written = weather["outdoor_temp"][0, start : start + int(cfg.env.control_hours)]
    torch.testing.assert_close(series["outdoor_temp"], written, atol=0.051, rtol=0)  # the file's 0.1 C rounding


def test_an_epw_evaluation_with_several_seasons_is_refused(beijing_epw):
    cfg = compose_config([*TINY_RUN, *_eval_overrides(beijing_epw[0]), "evaluation.num_seasons=3"])
    with pytest.raises(ValueError, match="evaluation.num_seasons=1"):
        with_evaluation_weather(cfg)


def test_evaluate_py_on_a_weather_file_writes_results_and_no_new_fit(beijing_epw, tmp_path):
    path, _ = beijing_epw
    cache = Path(os.environ["TORCHDH_CACHE"])
    prepare(compose_config(TINY_RUN), backends=["physics"], baselines=["water_curve", "pid"])
    fits = sorted((cache / "baselines").rglob("*.json"))
    run_dir = tmp_path / "run"
    done = subprocess.run(
        [sys.executable, "evaluate.py", *TINY_RUN, *_eval_overrides(path), f"hydra.run.dir={run_dir}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "PSO" not in done.stderr and sorted((cache / "baselines").rglob("*.json")) == fits
    results = json.loads((run_dir / "results.json").read_text())
    assert results["evaluation"]["city"] == "Beijing" and results["evaluation"]["weather"]["files"]["Beijing"] == str(
        path
    )


def test_train_weather_changes_the_training_pool_only():
    """``train.weather=coupled``: the pool is the coupled generator's, the fit and test weather stay ``weather``."""
    from torchdh.agents import make_train_env
    from torchdh.config import with_training_weather
    from torchdh.envs import EnvArtifacts

    base = [*TINY_SEASONS, "train.model=physics", "train.num_envs=4", "env.seasons.seeds_per_city=1"]
    plain = compose_config(base, config_name="train")
    coupled_pool = compose_config([*base, "train.weather=coupled"], config_name="train")
    coupled_world = compose_config([*base, "weather=coupled"], config_name="train")
    assert coupled_pool.weather == plain.weather and with_evaluation_weather(coupled_pool).weather == plain.weather
    assert with_training_weather(coupled_pool).weather.anomaly_clearness_corr == -0.5
    assert with_training_weather(plain) is plain
    pools = [
        make_train_env(TrainSettings.from_config(c), EnvArtifacts(), seed=0).base_env.weather_pool["outdoor_temp"]
        for c in (plain, coupled_pool, coupled_world)
    ]
    assert torch.equal(pools[1], pools[2]) and not torch.equal(pools[0], pools[1])


def test_evaluate_py_runs_the_papers_dec_15_window_of_a_typical_year_file(tmp_path):
    """The paper's window (Dec 15 on) read from a typical-year file (January's rows first, from another year, December
    last): evaluate.py reads the season across the year end and the rollout's outdoor temperature is the file's."""
    import warnings

    with warnings.catch_warnings():  # December sun can hardly meet the calibration's table; calibration_seeds=16:
        warnings.simplefilter("ignore", UserWarning)  # not the cached fit test_weather's warning test needs
        weather = generate_seasons(["Beijing"], [5], start="12-15", year=2019, n_hours=24 * 24, calibration_seeds=16)
    path = tmp_path / "CHN_Beijing_typical.epw"
    n_december = 17 * 24  # Dec 15 .. Dec 31
    _write_epw(path, "Beijing", weather, pd.Timestamp("2019-12-15"), year_of=lambda h: 2007 if h.month == 1 else 2019,
               order=list(range(n_december, 24 * 24)) + list(range(n_december)))  # fmt: skip
    prepare(compose_config(TINY_RUN), backends=["physics"], baselines=["water_curve", "pid"])
    run_dir = tmp_path / "run"
    overrides = [*_eval_overrides(path), "evaluation.weather.start=12-15", "evaluation.weather.n_hours=576"]
    done = subprocess.run(
        [sys.executable, "evaluate.py", *TINY_RUN, *overrides, f"hydra.run.dir={run_dir}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads((run_dir / "results.json").read_text())
    assert results["evaluation"]["weather"]["start"] == "12-15"
    cfg = compose_config(TINY_RUN)
    start, hours = int(cfg.env.warmup_hours), int(cfg.env.control_hours)
    assert start + hours < n_december < 576  # the season read crosses the year end; the controlled hours are December's
    series = torch.load(run_dir / "rollouts" / "water_curve-physics.pt")
    written = weather["outdoor_temp"][0, start : start + hours]
    torch.testing.assert_close(series["outdoor_temp"], written, atol=0.051, rtol=0)
