"""District network speed: seasons per second of the physics network on the CPU, per network and batch size.

    python benchmarks/bench_network.py                          # default and large networks, B = 1 and 20
    python benchmarks/bench_network.py --networks default --batch 1 4 20 --hours 168 --threads 1
    python benchmarks/bench_network.py --json out.json

One measurement is ``DistrictNetwork.simulate`` over ``--hours`` hours of synthetic Yuncheng weather with a
water-curve supply, for B seasons in one batch; "seasons/s" scales the measured
hours to a 2,002-hour season (B x hours / 2002 / seconds). The network's cost is per hour and depth of the
tree (a Python loop over the tree's levels and the sub-steps, batched over seasons, pipes and buildings), so
the figure scales linearly with the hours.
"""

from __future__ import annotations

import argparse
import json
import time

import torch
from omegaconf import OmegaConf

from torchdh.config import CONF_DIR, compose_config
from torchdh.district import DistrictNetwork
from torchdh.weather import load_weather

SEASON_HOURS = 2002


def measure(name: str, batch: int, hours: int) -> dict[str, float]:
    """Seconds for ``hours`` hours of ``batch`` seasons on network ``name`` (and the network's sizes)."""
    node = {"network": OmegaConf.load(CONF_DIR / "network" / f"{name}.yaml"), "valves": {"mode": "thermostatic"}}
    start = time.perf_counter()
    net = DistrictNetwork.from_config(node)
    build = time.perf_counter() - start
    cfg = compose_config([f"weather.n_hours={hours}"], config_name="evaluate")
    weather = load_weather(cfg.weather, ["Yuncheng"] * batch, [2_000_000_000 + b for b in range(batch)])
    supply = (55.0 - 1.2 * weather["outdoor_temp"].double()).clamp(35.0, 85.0)
    net.simulate(weather[:, :2], supply[:, :2])  # warm up the allocator
    start = time.perf_counter()
    net.simulate(weather, supply)
    seconds = time.perf_counter() - start
    return {
        "network": name,
        "substations": net.n_rooms,
        "pipes": net.pipes.n_pipes,
        "depth": len(net.pipes.levels),
        "batch": batch,
        "hours": hours,
        "build_seconds": build,
        "seconds": seconds,
        "ms_per_hour": 1e3 * seconds / hours,
        "seasons_per_second": batch * hours / (SEASON_HOURS * seconds),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--networks", nargs="+", default=["default", "large"])
    parser.add_argument("--batch", nargs="+", type=int, default=[1, 20])
    parser.add_argument("--hours", type=int, default=240)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 avoids oversubscribing shared cores)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = [measure(name, b, args.hours) for name in args.networks for b in args.batch]
    print(f"{'network':8} {'S':>4} {'P':>4} {'depth':>5} {'B':>3} {'ms/h':>8} {'seasons/s':>10}")
    for r in rows:
        print(
            f"{r['network']:8} {r['substations']:4d} {r['pipes']:4d} {r['depth']:5d} {r['batch']:3d} "
            f"{r['ms_per_hour']:8.1f} {r['seasons_per_second']:10.3f}"
        )
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"threads": args.threads, "rows": rows}, handle, indent=2)


if __name__ == "__main__":
    main()
