"""Time the synthetic weather generator: first-use calibration, then a dataset-sized batch.

    python benchmarks/bench_weather.py [n_seasons]

Also prints the Table 2 statistics achieved over many seeds (a calibration bias check).
"""

from __future__ import annotations

import sys
import time

import torch

from torchdh.weather import CITIES, CITY_NAMES, TRAIN_CITIES, calibrate, generate_seasons, season_statistics


def main(n_seasons: int = 1373, n_check: int = 200) -> None:
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    calibrate()
    t1 = time.perf_counter()
    cities = [TRAIN_CITIES[i % len(TRAIN_CITIES)] for i in range(n_seasons)]
    weather = generate_seasons(cities, list(range(n_seasons)))
    t2 = time.perf_counter()
    weather = generate_seasons(cities, list(range(n_seasons)))
    t3 = time.perf_counter()
    print(f"calibration (first use, cached after): {t1 - t0:.2f} s")
    print(f"{n_seasons} seasons x {weather.batch_size[1]} h: {t2 - t1:.2f} s (again: {t3 - t2:.2f} s)")

    names = [n for n in CITY_NAMES for _ in range(n_check)]
    stats = season_statistics(generate_seasons(names, [s for _ in CITY_NAMES for s in range(n_check)]))
    stats = {k: v.reshape(len(CITY_NAMES), n_check).mean(1) for k, v in stats.items()}
    print(f"\nTable 2 targets vs achieved, averaged over {n_check} seeds")
    print(f"{'city':13s} {'mean To':>15s} {'std To':>13s} {'mean max GHI':>13s} {'std max GHI':>13s}")
    for i, n in enumerate(CITY_NAMES):
        c = CITIES[n]
        print(
            f"{n:13s} {c.mean_temp:6.2f} / {stats['mean_temp'][i]:6.2f} {c.std_temp:5.2f} / {stats['std_temp'][i]:5.2f}"
            f" {c.mean_daily_max_ghi:5.0f} / {stats['mean_daily_max_ghi'][i]:5.0f}"
            f" {c.std_daily_max_ghi:5.0f} / {stats['std_daily_max_ghi'][i]:5.0f}"
        )


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
