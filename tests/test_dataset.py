"""The simulated dataset: commands, the simulate.py app, caching, resume."""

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
from torchdh.data import dataset as dataset_module
from torchdh.data import dataset_dir, draw_commands, load_or_build, read_summary, supply_commands
from torchdh.data.dataset import dataset_key
from torchdh.weather import CITY_NAMES, TEST_CITY, TRAIN_CITIES

REPO = Path(__file__).resolve().parents[1]
SMALL = ["dataset.n_series=6", "dataset.chunk_size=2", "weather.n_hours=240"]


def test_commands_cover_the_range_with_realistic_dynamics() -> None:
    cfg = compose_config(config_name="simulate").dataset.command
    n, hours = 64, 2002
    draws = draw_commands(cfg, n, hours, torch.Generator().manual_seed(0), nominal_mass_flow=1.32)
    t = torch.arange(hours)
    offset = 4 * torch.randn(n, 1, generator=torch.Generator().manual_seed(1))
    outdoor = 2 + 8 * torch.sin(2 * torch.pi * t / 400) + offset
    supply = supply_commands(cfg, draws, outdoor)
    lo, hi = cfg.supply_range
    assert supply.min() >= lo and supply.max() <= hi
    assert supply.min() < lo + 1 and supply.max() > hi - 1  # the whole range is visited
    # every part of the range is visited, not only the ends
    hist = torch.histc(supply, bins=6, min=lo, max=hi) / supply.numel()
    assert (hist > 0.03).all()
    assert (supply.diff(dim=1).abs() <= cfg.max_ramp + 1e-5).all()
    # realistic dynamics: strongly autocorrelated hour to hour, not white noise
    centred = supply - supply.mean(1, keepdim=True)
    lag1 = (centred[:, 1:] * centred[:, :-1]).sum(1) / (centred**2).sum(1)
    assert lag1.min() > 0.9
    lo, hi = (1.32 * f for f in cfg.mass_flow_factor)
    assert ((draws.mass_flow >= lo - 1e-6) & (draws.mass_flow <= hi + 1e-6)).all()


def test_simulate_app_writes_summary(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    cmd = [sys.executable, "simulate.py", *SMALL, f"hydra.run.dir={run_dir}", "progress=false"]
    subprocess.run(cmd, cwd=REPO, check=True, env=os.environ.copy(), capture_output=True)
    summary = json.loads((run_dir / "dataset_summary.json").read_text())
    assert summary["n_series"] == 6 and summary["n_hours"] == 240 and summary["n_rooms"] == 11
    assert sum(summary["split"].values()) == 6 and all(v >= 1 for v in summary["split"].values())
    assert summary["energy_balance_max_rel_error"] < 1e-3
    assert summary["seconds"] > 0
    assert sum(c["n_series"] for c in summary["cities"].values()) == 6
    for name, stats in summary["cities"].items():
        assert name in CITY_NAMES
        assert set(stats) == {"n_series", "mean_To", "std_To", "max_phi_mean", "max_phi_std"}
    # the dataset itself: memory-mapped, with inputs, outputs, city, seed and its config
    folder = Path(summary["dataset_path"])
    assert json.loads((folder / "config.json").read_text())["dataset"]["n_series"] == 6
    data = load_or_build(compose_config(config_name="simulate", overrides=SMALL), progress=False)
    assert data.batch_size == torch.Size([6])
    assert data["indoor_temp"].shape == (6, 240, 11)
    assert data["facade_irradiance"].shape == (6, 240, 4)
    for key in ("supply_temp", "mass_flow", "return_temp", "outdoor_temp", "ghi", "city_index", "seed", "split"):
        assert key in data.keys()
    assert data["seed"].max() < TRAINING_POOL_SEED_BASE  # below the env's training pool and evaluation seeds
    assert torch.isfinite(data["indoor_temp"]).all()
    assert (data["return_temp"] < data["supply_temp"]).float().mean() > 0.95


def _cities_of(data) -> set[str]:
    return {CITY_NAMES[i] for i in data["city_index"].tolist()}


def test_default_dataset_leaves_the_test_city_out() -> None:
    """Regression: the dataset drew seasons from all eight cities, the test city Yuncheng included."""
    small = ["dataset.n_series=24", "dataset.chunk_size=24", "weather.n_hours=48"]
    default = load_or_build(compose_config(config_name="simulate", overrides=small), progress=False)
    assert TEST_CITY not in _cities_of(default) and _cities_of(default) == set(TRAIN_CITIES)
    assert TEST_CITY not in read_summary(dataset_dir(compose_config(config_name="simulate", overrides=small)))["cities"]
    # the eight cities stay an option (the same draw gives Yuncheng seasons), and so does a list of names
    assert TEST_CITY in _cities_of(
        load_or_build(compose_config(config_name="simulate", overrides=[*small, "dataset.cities=all"]), progress=False)
    )
    two = load_or_build(
        compose_config(config_name="simulate", overrides=[*small, "dataset.cities=[Harbin,Yuncheng]"]), progress=False
    )
    assert _cities_of(two) == {"Harbin", "Yuncheng"}
    assert dataset_module.dataset_cities({"cities": "Harbin"}) == ["Harbin"]
    assert dataset_module.dataset_cities({"cities": "test"}) == [TEST_CITY]


def test_interrupted_build_resumes_and_matches_a_fresh_build(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    overrides = ["dataset.n_series=5", "dataset.chunk_size=2", "weather.n_hours=120", "dataset.seed=3"]
    cfg = compose_config(config_name="simulate", overrides=overrides)
    real = dataset_module._simulate_chunk
    calls: list[int] = []

    def failing(cfg_, model, plan, sl):
        calls.append(sl.start)
        if sl.start == 2:
            raise KeyboardInterrupt("simulated interruption")
        return real(cfg_, model, plan, sl)

    monkeypatch.setattr(dataset_module, "_simulate_chunk", failing)
    with pytest.raises(KeyboardInterrupt):
        dataset_module.build_dataset(cfg, progress=False)
    final = dataset_dir(cfg)
    partial = final.with_name(final.name + ".partial")
    assert not final.exists()  # no half-written dataset
    assert sorted(p.name for p in partial.glob("chunk_*.pt")) == ["chunk_0000000.pt"]
    calls.clear()
    monkeypatch.setattr(dataset_module, "_simulate_chunk", lambda *a: (calls.append(a[3].start), real(*a))[1])
    resumed = dataset_module.load_dataset(dataset_module.build_dataset(cfg, progress=False))
    assert calls == [2, 4]  # the finished chunk was not simulated again
    assert not partial.exists()
    # a fresh build elsewhere gives the same data: the dataset is a pure function of its config
    monkeypatch.setenv("TORCHDH_CACHE", str(tmp_path / "fresh"))
    fresh = dataset_module.load_dataset(dataset_module.build_dataset(cfg, progress=False))
    assert torch.equal(resumed["indoor_temp"], fresh["indoor_temp"])
    assert torch.equal(resumed["supply_temp"], fresh["supply_temp"])


@pytest.mark.parametrize(
    "override, message",
    [
        ("dataset.n_series=0", "n_series"),
        ("dataset.split.train=0.95", "split"),
        ("dataset.weather_seed_base=999999999", "seeds"),
        ("dataset.cities=everywhere", "dataset.cities"),
        ("dataset.cities=[Beijing,Atlantis]", "unknown"),
    ],
)
def test_bad_dataset_config_fails_loudly(override: str, message: str) -> None:
    cfg = compose_config(config_name="simulate", overrides=["weather.n_hours=48", override])
    with pytest.raises(ValueError, match=message):
        dataset_module.build_dataset(cfg, progress=False)


def test_an_edited_weather_file_is_a_new_dataset_and_surrogate(tmp_path: Path) -> None:
    from torchdh.surrogate.api import surrogate_key

    path = tmp_path / "CHN_Beijing.epw"
    path.write_text("LOCATION,Beijing\n")  # the key hashes the bytes; reading is the build's job
    cfg = compose_config(["weather=epw", f"weather.files.Beijing={path}"])
    keys = (dataset_key(cfg), surrogate_key(cfg))
    path.write_text("LOCATION,Beijing\n1\n")
    assert dataset_key(cfg) != keys[0] and surrogate_key(cfg) != keys[1]
    assert dataset_key(compose_config([])) == dataset_key(compose_config([]))  # synthetic weather: no files


def test_one_builder_per_cache_entry(tmp_path: Path) -> None:
    import threading
    import time

    from torchdh.utils.io import cache_lock

    entry, order, held = tmp_path / "datasets" / "abc", [], threading.Event()

    def first() -> None:
        with cache_lock(entry, "dataset"):
            held.set()
            time.sleep(0.3)
            order.append("first done")

    thread = threading.Thread(target=first)
    thread.start()
    held.wait(5)
    with cache_lock(entry, "dataset"):  # waits for the first builder
        order.append("second in")
    thread.join()
    assert order == ["first done", "second in"]
