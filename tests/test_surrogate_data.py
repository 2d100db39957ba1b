"""The surrogate on the real (tiny) simulated dataset: cached fit, modes, holdout city, apps, transfer, benchmark.

Datasets are built by torchdh.data.load_or_build into the test session's cache
($TORCHDH_CACHE, tests/conftest.py); fits are a few dozen steps.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from torchdh.config import compose_config
from torchdh.constants import TRAINING_POOL_SEED_BASE
from torchdh.data import load_or_build
from torchdh.surrogate import load_surrogate
from torchdh.surrogate.api import fit_from_config, load_or_fit_surrogate, surrogate_dir
from torchdh.surrogate.holdout import holdout_plan
from torchdh.surrogate.measured import SiteLocation, load_measured_csv
from torchdh.surrogate.sequences import hourly_view
from torchdh.surrogate.train import TrainingInterrupted
from torchdh.weather import CITY_NAMES, TEST_CITY, get_city

REPO = Path(__file__).resolve().parents[1]
TINY = [
    "dataset.n_series=6",
    "surrogate.fit.batch_size=16",
    "surrogate.fit.seq_len=240",
    "surrogate.fit.steps_per_epoch=25",
    "surrogate.fit.max_epochs=2",
    "surrogate.fit.val_windows=256",
    "surrogate.eval.test_window_stride=4",
    "progress=false",
]

#: A tiny pre-training that learns enough for fine-tuning to help (measured: target test MAE 0.99 C as is,
#: 0.58 C fine-tuned, 1.80 C from scratch).
PRETRAIN = [
    "surrogate.fit.max_epochs=8",
    "surrogate.fit.steps_per_epoch=30",
    "surrogate.fit.lr=1e-2",
    "surrogate.eval.holdout.seasons=0",
]


@pytest.fixture(scope="module")
def tiny_cfg():
    return compose_config(config_name="fit_surrogate", overrides=TINY)


@pytest.fixture(scope="module")
def tiny_surrogate(tiny_cfg):
    return load_or_fit_surrogate(tiny_cfg, progress=False)


def test_load_or_fit_caches_one_file_with_metrics(tiny_cfg, tiny_surrogate):
    path = tiny_surrogate
    assert path == surrogate_dir(tiny_cfg) / "surrogate.pt" and path.is_file()
    assert not path.parent.with_name(path.parent.name + ".work").exists()  # work folder cleaned up
    mtime = path.stat().st_mtime_ns
    assert load_or_fit_surrogate(tiny_cfg, progress=False) == path and path.stat().st_mtime_ns == mtime  # reused
    model = load_surrogate(path)
    assert model.n_rooms == 11 and model.output_names[-1] == "return_temp"
    assert len(model.metrics["per_output_mae"]) == 12
    assert all(n.startswith("indoor_temp[") for n in model.output_names[:11])
    assert model.config["dataset"]["n_series"] == 6  # the config that made it travels with it
    for key in ("test_mae", "test_std", "val_mae", "test_mae_stream", "train_seconds"):
        assert model.metrics[key] > 0
    assert (path.parent / "losses.csv").read_text().startswith("epoch,")
    # another surrogate config is another cache entry
    other = compose_config(config_name="fit_surrogate", overrides=[*TINY, "surrogate.fit.seed=1"])
    assert surrogate_dir(other) != surrogate_dir(tiny_cfg)


def test_streaming_equals_windowed_on_dataset(tiny_cfg, tiny_surrogate):
    model = load_surrogate(tiny_surrogate)
    seasons = hourly_view(load_or_build(tiny_cfg, progress=False))
    window = seasons[:3, 500:620]
    with torch.no_grad():
        ref = model.predict_window(window)
        state = model.initial_state(3)
        for t in range(120):
            out, state = model.step(window[:, t], state)
    torch.testing.assert_close(out["indoor_temp"], ref["indoor_temp"], atol=1e-4, rtol=0)
    torch.testing.assert_close(out["return_temp"], ref["return_temp"], atol=1e-4, rtol=0)
    assert out["indoor_temp"].shape == (3, 11) and out["return_temp"].shape == (3,)


@pytest.mark.parametrize("app", ["fit_surrogate", "train"])
def test_interrupted_fit_resumes_through_the_cache(tmp_path, caplog, app):
    """The artifact stage resumes an interrupted fit whatever the app's own ``resume`` key says
    (``train.py``'s, false by default, is the agent's: the fit restarted from epoch 0 under it)."""
    seed = {"fit_surrogate": 7, "train": 9}[app]  # two cache entries (the apps share the surrogate's key)
    short = [f"surrogate.fit.seed={seed}", "surrogate.fit.max_epochs=3", "surrogate.fit.steps_per_epoch=10"]
    cfg = compose_config(config_name=app, overrides=[*TINY, *short])
    work = surrogate_dir(cfg).with_name(surrogate_dir(cfg).name + ".work")
    with pytest.raises(TrainingInterrupted):
        fit_from_config(cfg, work, progress=False, stop_after_epochs=1)
    first = (work / "losses.csv").read_text().splitlines()
    assert len(first) == 2
    with caplog.at_level("INFO", logger="torchdh.surrogate.train"):
        path = load_or_fit_surrogate(cfg, progress=False)  # picks the checkpoint up and finishes
    assert "resumed surrogate fit" in caplog.text
    lines = (path.parent / "losses.csv").read_text().splitlines()
    assert len(lines) == 4 and lines[1] == first[1]
    assert load_surrogate(path).metrics["epochs"] == 3


def test_a_fit_started_over_ignores_the_interrupted_checkpoint(caplog):
    """``fit_surrogate.py resume=false``: the fit starts from epoch 0 (and, seeded, repeats the same epochs)."""
    short = ["surrogate.fit.seed=8", "surrogate.fit.max_epochs=2", "surrogate.fit.steps_per_epoch=10"]
    cfg = compose_config(config_name="fit_surrogate", overrides=[*TINY, *short])
    work = surrogate_dir(cfg).with_name(surrogate_dir(cfg).name + ".work")
    with pytest.raises(TrainingInterrupted):
        fit_from_config(cfg, work, progress=False, stop_after_epochs=1)
    with caplog.at_level("INFO", logger="torchdh.surrogate.train"):
        path = load_or_fit_surrogate(cfg, progress=False, resume=False)
    assert "resumed surrogate fit" not in caplog.text
    assert load_surrogate(path).metrics["epochs"] == 2


def test_holdout_city_is_scored_on_unseen_seasons(tiny_cfg, tiny_surrogate):
    """The fit's metrics hold the error on Yuncheng seasons the surrogate never saw (default dataset: 7 cities)."""
    m = load_surrogate(tiny_surrogate).metrics
    hold = tiny_cfg.surrogate.eval.holdout
    assert m["holdout_city"] == TEST_CITY == hold.city and m["holdout_in_distribution"] is False
    assert m["holdout_n_seasons"] == hold.seasons == 8
    for key in ("holdout_mae", "holdout_std", "holdout_mae_stream", "holdout_std_stream"):
        assert 0 < m[key] < 20
    # every window of every holdout season, at the configured stride (seasons of 2002 h, 120-h windows)
    assert m["holdout_n_predictions"] == -(-8 * (2002 - 119) // tiny_cfg.surrogate.eval.test_window_stride)
    # the scored seasons are Yuncheng's, with seeds that the training dataset does not use
    plan = holdout_plan(tiny_cfg)
    seasons = load_or_build(plan.dataset_config(tiny_cfg), progress=False)
    assert (seasons["city_index"] == CITY_NAMES.index(TEST_CITY)).all()
    training = load_or_build(tiny_cfg, progress=False)
    assert TEST_CITY not in {CITY_NAMES[i] for i in training["city_index"].tolist()}
    assert set(seasons["seed"].tolist()).isdisjoint(training["seed"].tolist())
    assert seasons["seed"].max() < TRAINING_POOL_SEED_BASE


def test_holdout_config_is_checked_before_the_fit():
    with_test_city = holdout_plan(compose_config(config_name="fit_surrogate", overrides=[*TINY, "dataset.cities=all"]))
    assert with_test_city is not None and with_test_city.in_distribution  # still scored, labelled in-distribution
    assert (
        holdout_plan(compose_config(config_name="fit_surrogate", overrides=[*TINY, "surrogate.eval.holdout.seasons=0"]))
        is None
    )
    overlap = compose_config(config_name="fit_surrogate", overrides=[*TINY, "dataset.weather_seed_base=799999998"])
    with pytest.raises(ValueError, match="overlap the dataset"):
        fit_from_config(overlap, Path("unused"), progress=False)
    with pytest.raises(ValueError, match="training pool"):
        too_high = f"surrogate.eval.holdout.weather_seed_base={TRAINING_POOL_SEED_BASE - 4}"
        holdout_plan(compose_config(config_name="fit_surrogate", overrides=[*TINY, too_high]))
    with pytest.raises(ValueError, match="unknown"):
        holdout_plan(
            compose_config(config_name="fit_surrogate", overrides=[*TINY, "surrogate.eval.holdout.city=Atlantis"])
        )


def test_fit_surrogate_app_writes_report(tiny_surrogate, tmp_path):
    run_dir = tmp_path / "run"
    cmd = [sys.executable, "fit_surrogate.py", *TINY, f"hydra.run.dir={run_dir}"]
    proc = subprocess.run(cmd, cwd=REPO, env={**os.environ}, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads((run_dir / "surrogate.json").read_text())
    assert report["checkpoint"] == str(tiny_surrogate)  # found the cached fit
    numbers = (
        "test_mae",
        "test_std",
        "val_mae",
        "test_mae_stream",
        "train_seconds",
        "holdout_mae",
        "holdout_mae_stream",
    )
    for key in numbers:
        assert isinstance(report[key], float)
    assert report["holdout_city"] == TEST_CITY and report["holdout_in_distribution"] is False
    assert len(report["per_output_mae"]) == 12 and "return_temp" in report["per_output_mae"]
    assert "speed" not in report  # benchmarks/bench_surrogate.py measures it
    assert (run_dir / "losses.csv").exists()


def test_surrogate_speed_benchmark(tiny_surrogate, tmp_path):
    out = tmp_path / "bench.json"
    cmd = [
        sys.executable,
        "benchmarks/bench_surrogate.py",
        "--checkpoint",
        str(tiny_surrogate),
        "--batch-sizes",
        "1",
        "4",
        "--repeats",
        "1",
        "--out",
        str(out),
        "weather.n_hours=240",
    ]
    proc = subprocess.run(cmd, cwd=REPO, env={**os.environ}, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(out.read_text())
    assert result["checkpoint"] == str(tiny_surrogate)
    for b in ("B1", "B4"):
        speed = result[b]
        assert speed["hours"] == 240 and speed["surrogate_step_s"] > 0 and speed["detailed_simulate_s"] > 0
        ratio = speed["detailed_simulate_s"] / speed["surrogate_step_s"]
        assert speed["ratio_simulate_vs_surrogate_step"] == pytest.approx(ratio, rel=0.01)


def test_transfer_experiment_app_fine_tunes_to_another_building(tmp_path):
    # a pre-trained surrogate that has learnt something (240 steps; the 50-step tiny one has not)
    pretrained = load_or_fit_surrogate(
        compose_config(config_name="fit_surrogate", overrides=[*TINY, *PRETRAIN]), progress=False
    )
    run_dir = tmp_path / "transfer"
    fit = ["surrogate.fit.max_epochs=3", "surrogate.fit.steps_per_epoch=15", "surrogate.fit.lr=2e-3"]
    cmd = [
        sys.executable,
        "experiments/transfer.py",
        f"init_from={pretrained}",
        *TINY,
        *fit,
        f"hydra.run.dir={run_dir}",
    ]
    proc = subprocess.run(cmd, cwd=REPO, env={**os.environ}, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads((run_dir / "transfer.json").read_text())
    assert result["finetune"]["test_mae"] < result["before"]["test_mae"]
    assert result["finetune"]["test_mae"] < result["scratch"]["test_mae"]  # the pre-training helps on little data
    assert result["finetune"]["n_train_hours"] == round(0.4 * 4004)
    assert result["scratch"]["test_mae"] > 0

    # the exported CSV is the simulated target building: angles recomputed from its timestamps match
    transfer = compose_config(config_name="transfer", overrides=["init_from=x"]).transfer
    c = get_city(transfer.city)
    site = SiteLocation(c.latitude, c.longitude, c.elevation, int(c.utc_offset))
    measured = load_measured_csv(run_dir / "target_building.csv", site, n_rooms=11)
    assert len(measured.segments) == 2 and measured.segments[0].batch_size[0] == 2002
    plain = compose_config(
        config_name="fit_surrogate",
        overrides=[
            *TINY,
            "dataset.n_series=2",
            f"dataset.cities=[{transfer.city}]",
            f"dataset.weather_seed_base={transfer.weather_seed_base}",
            *(f"building.scale.{k}={v}" for k, v in transfer.scale.items()),
        ],
    )
    sim = load_or_build(plain, progress=False)
    first, second = measured.segments
    torch.testing.assert_close(first["solar_altitude"], sim["solar_altitude"][0].float(), atol=0.05, rtol=0)
    torch.testing.assert_close(first["facade_irradiance"], sim["facade_irradiance"][0].float(), atol=0.5, rtol=0)
    torch.testing.assert_close(second["indoor_temp"], sim["indoor_temp"][1].float(), atol=1e-3, rtol=0)
