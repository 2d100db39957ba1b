"""Speed of the LSTM surrogate vs the physics model it learnt (a building or a network), same seasons, CPU.

    python benchmarks/bench_surrogate.py                                  # the default config's cached surrogate
    python benchmarks/bench_surrogate.py --checkpoint <surrogate.pt> --batch-sizes 1 64 --repeats 3 --out bench.json
    python benchmarks/bench_surrogate.py dataset.n_series=30              # Hydra overrides of conf/fit_surrogate.yaml

Without ``--checkpoint`` it uses the surrogate of the (overridden) fit_surrogate config,
fitting it when missing; the overrides also give the building and the commands timed. For
each batch size B, one season (2002 h) of B weather series with random commands (as the
dataset draws them) is run through:

- ``detailed_simulate``: :meth:`BuildingModel.simulate` (whole season, inputs known ahead);
- ``detailed_step``: :meth:`BuildingModel.step` hour by hour (the environment's physics backend);
- ``surrogate_step``: :meth:`Surrogate.step` hour by hour, carrying the LSTM state (the
  environment's surrogate backend: the agent picks each hour's supply temperature);
- ``surrogate_sequence``: :meth:`Surrogate.predict_sequence`, the same streaming computation
  in one call (inputs known ahead, like ``simulate``).

Ratios > 1 mean the surrogate is faster. Best of ``repeats`` timings, seconds per season batch.
Speed depends on the surrogate's architecture, not on its weights.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from torchdh.building import PhysicsModel, make_physics_model
from torchdh.config import compose_config
from torchdh.constants import TRAINING_POOL_SEED_BASE
from torchdh.data import draw_commands, nominal_mass_flow, supply_commands
from torchdh.surrogate import Surrogate, load_surrogate
from torchdh.surrogate.api import load_or_fit_surrogate
from torchdh.utils.io import atomic_write_text
from torchdh.weather import TRAIN_CITIES, load_weather

#: Weather seeds of the timed seasons (any seeds would do for a timing: these are in the env's training pool).
BENCH_SEED_BASE = TRAINING_POOL_SEED_BASE + 500_000


def _best(fn: Callable[[], Any], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def benchmark_inputs(
    cfg: Mapping[str, Any], model: PhysicsModel, batch: int, seed: int = 0
) -> tuple[Any, torch.Tensor, torch.Tensor]:
    """(weather [B, T], supply_temp [B, T] in C, mass_flow [B] in kg/s) drawn like the dataset's seasons."""
    cities = [TRAIN_CITIES[i % len(TRAIN_CITIES)] for i in range(batch)]
    weather = load_weather(cfg["weather"], cities, [BENCH_SEED_BASE + seed + i for i in range(batch)])
    gen = torch.Generator().manual_seed(seed)
    command = cfg["dataset"]["command"]
    nominal = nominal_mass_flow(model, cfg["building"])
    draws = draw_commands(command, batch, int(weather.batch_size[1]), gen, nominal)
    return weather, supply_commands(command, draws, weather["outdoor_temp"]), draws.mass_flow


def _time_one_batch(
    building: PhysicsModel, surrogate: Surrogate, cfg: Mapping[str, Any], batch: int, repeats: int
) -> dict[str, Any]:
    """Best-of-``repeats`` seconds of the four ways to run one season of ``batch`` series, and their ratios."""
    weather, supply, mass_flow = benchmark_inputs(cfg, building, batch)
    hours = int(weather.batch_size[1])
    inputs = weather.clone()
    inputs["supply_temp"] = supply.to(torch.float32)
    inputs["mass_flow"] = mass_flow.to(torch.float32)[:, None].expand(batch, hours).clone()
    inputs = inputs.select(*surrogate.input_keys)
    per_hour = [inputs[:, t] for t in range(hours)]  # sliced once: the env holds each hour's TensorDict
    weather_hours = [weather[:, t] for t in range(hours)]

    def detailed_simulate() -> None:
        building.simulate(weather, supply, mass_flow)

    def detailed_step() -> None:
        state = building.initial_state(weather[:, :24], supply[:, :24], mass_flow)
        for t in range(hours):
            state, _ = building.step(state, weather_hours[t], supply[:, t], mass_flow)

    def surrogate_step() -> None:
        state = surrogate.initial_state(batch)
        for t in range(hours):
            _, state = surrogate.step(per_hour[t], state)

    def surrogate_sequence() -> None:
        surrogate.predict_sequence(inputs)

    runs = {
        "detailed_simulate": detailed_simulate,
        "detailed_step": detailed_step,
        "surrogate_step": surrogate_step,
        "surrogate_sequence": surrogate_sequence,
    }
    times = {name: _best(fn, repeats) for name, fn in runs.items()}
    # Four significant figures, not fixed decimals: a 0.19 ratio of two millisecond timings
    # rounded to 3 decimals would be off by 1 % from the seconds it is reported with.
    return {
        "batch": batch,
        "hours": hours,
        **{f"{k}_s": _significant(v) for k, v in times.items()},
        "ratio_simulate_vs_surrogate_step": _significant(times["detailed_simulate"] / times["surrogate_step"]),
        "ratio_step_vs_surrogate_step": _significant(times["detailed_step"] / times["surrogate_step"]),
        "ratio_simulate_vs_surrogate_sequence": _significant(times["detailed_simulate"] / times["surrogate_sequence"]),
    }


def _significant(value: float, digits: int = 4) -> float:
    """``value`` rounded to ``digits`` significant figures."""
    return float(f"{value:.{digits}g}")


@torch.no_grad()
def speed_comparison(
    surrogate: Surrogate, cfg: Mapping[str, Any], batch_sizes: Sequence[int] = (1, 64), repeats: int = 3
) -> dict[str, Any]:
    """Seconds per season batch of the detailed model and the surrogate, and their ratios, per batch size.

    ``cfg`` holds the ``building``, ``weather`` and ``dataset`` groups.
    """
    building = make_physics_model(cfg["building"])
    surrogate = surrogate.eval()
    out: dict[str, Any] = {"num_threads": torch.get_num_threads(), "repeats": repeats}
    for batch in batch_sizes:
        out[f"B{batch}"] = _time_one_batch(building, surrogate, cfg, batch, repeats)
    return out


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", help="surrogate.pt to time (default: the config's cached surrogate)")
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 64])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default="bench_surrogate.json")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of conf/fit_surrogate.yaml")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    cache = os.environ.get("TORCHDH_CACHE", str(Path.cwd() / ".cache" / "torchdh"))
    cfg = compose_config(
        config_name="fit_surrogate", overrides=[f"paths.cache_dir={cache}", *args.overrides]
    )  # no Hydra run to resolve the default
    path = args.checkpoint or load_or_fit_surrogate(cfg)
    result = {"checkpoint": str(path), **speed_comparison(load_surrogate(path), cfg, args.batch_sizes, args.repeats)}
    text = json.dumps(result, indent=2)
    atomic_write_text(args.out, text + "\n")
    print(text)
    return result


if __name__ == "__main__":
    main()
