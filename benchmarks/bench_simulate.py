"""Speed of the detailed building model and of the dataset build.

    python benchmarks/bench_simulate.py            # seasons/s at batch 1, 16, 64, 128
    python benchmarks/bench_simulate.py --full     # also the default 1,373-season dataset, cold

Prints one table; all figures from this one run (compare ratios, not absolute times).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import torch

from torchdh.building import PhysicsModel, make_physics_model
from torchdh.config import compose_config
from torchdh.data import build_dataset, draw_commands, supply_commands
from torchdh.weather import CITY_NAMES, load_weather


def seasons_per_second(model: PhysicsModel, cfg, batch: int, repeats: int) -> tuple[float, float]:
    cities = [CITY_NAMES[i % len(CITY_NAMES)] for i in range(batch)]
    weather = load_weather(cfg.weather, cities, list(range(batch)))
    draws = draw_commands(
        cfg.dataset.command,
        batch,
        weather.batch_size[1],
        torch.Generator().manual_seed(0),
        cfg.building.nominal_mass_flow,
    )
    supply = supply_commands(cfg.dataset.command, draws, weather["outdoor_temp"])
    model.simulate(weather[:, :48], supply[:, :48], draws.mass_flow)  # warm-up
    best = float("inf")
    for _ in range(repeats):
        model._ops_cache = None  # include the operator build (matrix exponentials)
        t0 = time.perf_counter()
        model.simulate(weather, supply, draws.mass_flow, chunk_size=max(batch, 1))
        best = min(best, time.perf_counter() - t0)
    return batch / best, best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--full", action="store_true", help="also time the full default dataset build")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = compose_config(config_name="simulate")
    model = make_physics_model(cfg.building)
    print(f"detailed model: {model.n_states} states, {model.n_rooms} rooms, {cfg.weather.n_hours} h per season")
    print(f"{'batch':>6} {'s/call':>8} {'seasons/s':>10} {'x batch 1':>10}")
    base = None
    for batch in (1, 16, 64, 128):
        rate, seconds = seasons_per_second(model, cfg, batch, repeats=2 if batch > 1 else 3)
        base = base or rate
        print(f"{batch:>6} {seconds:>8.3f} {rate:>10.1f} {rate / base:>10.1f}")
    if args.full:
        with tempfile.TemporaryDirectory() as tmp:
            os.environ["TORCHDH_CACHE"] = tmp
            t0 = time.perf_counter()
            build_dataset(compose_config(config_name="simulate", overrides=[f"paths.cache_dir={tmp}"]), progress=True)
            seconds = time.perf_counter() - t0
        print(f"full default dataset ({cfg.dataset.n_series} seasons), cold: {seconds:.1f} s")


if __name__ == "__main__":
    main()
