"""The surrogate on the real (tiny) simulated dataset: cached fit, modes, app, transfer.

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
from torchdh.surrogate import Surrogate, evaluate_windowed, load_surrogate
from torchdh.surrogate.api import fit_from_config, load_or_fit_surrogate, surrogate_dir
from torchdh.surrogate.measured import load_measured_csv
from torchdh.surrogate.sequences import hourly_view
from torchdh.surrogate.train import TrainingInterrupted
from torchdh.surrogate.transfer import export_simulated_building, transfer_experiment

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
    assert len(model.metrics["per_output_mae"]) == 12 and all(n.startswith("indoor_temp[") for n in model.output_names[:11])
    assert model.config["dataset"]["n_series"] == 6  # the config that made it travels with it
    for key in ("test_mae", "test_std", "val_mae", "test_mae_stream", "train_seconds"):
        assert model.metrics[key] > 0
    assert (path.parent / "losses.csv").read_text().startswith("epoch,")
    # another surrogate config is another cache entry
    other = compose_config(config_name="fit_surrogate", overrides=[*TINY, "surrogate.fit.seed=1"])
    assert surrogate_dir(other) != surrogate_dir(tiny_cfg)


def test_streaming_equals_windowed_on_dataset(tiny_cfg, tiny_surrogate):
    from torchdh.data import load_or_build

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


def test_interrupted_fit_resumes_through_the_cache(tmp_path):
    cfg = compose_config(config_name="fit_surrogate", overrides=[*TINY, "surrogate.fit.seed=7", "surrogate.fit.max_epochs=3", "surrogate.fit.steps_per_epoch=10"])
    work = surrogate_dir(cfg).with_name(surrogate_dir(cfg).name + ".work")
    with pytest.raises(TrainingInterrupted):
        fit_from_config(cfg, work, progress=False, stop_after_epochs=1)
    first = (work / "losses.csv").read_text().splitlines()
    assert len(first) == 2
    path = load_or_fit_surrogate(cfg, progress=False)  # picks the checkpoint up and finishes
    lines = (path.parent / "losses.csv").read_text().splitlines()
    assert len(lines) == 4 and lines[1] == first[1]
    assert load_surrogate(path).metrics["epochs"] == 3


def test_fit_surrogate_app_writes_report(tiny_surrogate, tmp_path):
    run_dir = tmp_path / "run"
    cmd = [sys.executable, "fit_surrogate.py", *TINY, "benchmark.batch_sizes=[1,4]", "benchmark.repeats=1", f"hydra.run.dir={run_dir}"]
    proc = subprocess.run(cmd, cwd=REPO, env={**os.environ}, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads((run_dir / "surrogate.json").read_text())
    assert report["checkpoint"] == str(tiny_surrogate)  # found the cached fit
    for key in ("test_mae", "test_std", "val_mae", "test_mae_stream", "train_seconds"):
        assert isinstance(report[key], float)
    assert len(report["per_output_mae"]) == 12 and "return_temp" in report["per_output_mae"]
    for b in ("B1", "B4"):
        speed = report["speed"][b]
        assert speed["surrogate_step_s"] > 0 and speed["detailed_simulate_s"] > 0
        assert speed["ratio_simulate_vs_surrogate_step"] == pytest.approx(speed["detailed_simulate_s"] / speed["surrogate_step_s"], rel=0.01)
    assert (run_dir / "losses.csv").exists()


def test_fine_tuning_on_another_building_lowers_its_error(tiny_cfg, tiny_surrogate, tmp_path):
    csv, site = export_simulated_building(tiny_cfg, tmp_path / "target.csv", n_seasons=2)
    measured = load_measured_csv(csv, site, n_rooms=11)
    assert len(measured.segments) == 2 and measured.segments[0].batch_size[0] == 2002
    # angles recomputed from the timestamps match the simulated weather of season 1
    from torchdh.data import load_or_build
    from torchdh.surrogate.transfer import DEFAULT_TARGET_SCALE, EXPORT_SEED_BASE

    plain = compose_config(config_name="fit_surrogate", overrides=[*TINY, "dataset.n_series=2", "dataset.cities=[Beijing]", f"dataset.weather_seed_base={EXPORT_SEED_BASE}",
                                      *(f"building.scale.{k}={v}" for k, v in DEFAULT_TARGET_SCALE.items())])
    sim = load_or_build(plain, progress=False)
    torch.testing.assert_close(measured.segments[0]["solar_altitude"], sim["solar_altitude"][0].float(), atol=0.05, rtol=0)
    torch.testing.assert_close(measured.segments[0]["facade_irradiance"], sim["facade_irradiance"][0].float(), atol=0.5, rtol=0)
    torch.testing.assert_close(measured.segments[1]["indoor_temp"], sim["indoor_temp"][1].float(), atol=1e-3, rtol=0)

    cfg = compose_config(config_name="fit_surrogate", overrides=[*TINY, "data=measured", f"data.path={csv}", "surrogate.fit.max_epochs=3",
                                    "surrogate.fit.steps_per_epoch=15", "surrogate.fit.lr=2e-3", "surrogate.fit.batch_size=16",
                                    "surrogate.fit.seq_len=240"])
    result = transfer_experiment(cfg, tiny_surrogate, csv, site)
    assert result["finetune"]["test_mae"] < result["before"]["test_mae"]
    assert result["finetune"]["n_train_hours"] == round(0.4 * 4004)
    assert result["scratch"]["test_mae"] > 0
