"""Speed of the surrogate vs the detailed building model on the same seasons (CPU).

For each batch size B, one season (2002 h) of B weather series with random commands (as the
dataset draws them) is run through:

- ``detailed_simulate``: :meth:`BuildingModel.simulate` (whole season, inputs known ahead);
- ``detailed_step``: :meth:`BuildingModel.step` hour by hour (the environment's physics backend);
- ``surrogate_step``: :meth:`Surrogate.step` hour by hour, carrying the LSTM state (the
  environment's surrogate backend: the agent picks each hour's supply temperature);
- ``surrogate_sequence``: :meth:`Surrogate.predict_sequence`, the same streaming computation
  in one call (inputs known ahead, like ``simulate``).

Ratios > 1 mean the surrogate is faster. Best of ``repeats`` timings, seconds per season batch.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch

from torchdh.surrogate.model import Surrogate


def _best(fn: Callable[[], Any], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def benchmark_inputs(cfg: Mapping[str, Any], batch: int, seed: int = 0) -> tuple[Any, torch.Tensor, torch.Tensor]:
    """(weather [B, T], supply_temp [B, T], mass_flow [B]) drawn like the dataset's seasons."""
    from torchdh.data import EVALUATION_SEED_BASE, draw_commands, supply_commands
    from torchdh.weather import TRAIN_CITIES, load_weather

    cities = [TRAIN_CITIES[i % len(TRAIN_CITIES)] for i in range(batch)]
    weather = load_weather(cfg["weather"], cities, [EVALUATION_SEED_BASE + 500_000 + seed + i for i in range(batch)])
    gen = torch.Generator().manual_seed(seed)
    draws = draw_commands(
        cfg["dataset"]["command"], batch, int(weather.batch_size[1]), gen, float(cfg["building"]["nominal_mass_flow"])
    )
    supply = supply_commands(cfg["dataset"]["command"], draws, weather["outdoor_temp"])
    return weather, supply, draws.mass_flow


@torch.no_grad()
def speed_comparison(
    surrogate: Surrogate, cfg: Mapping[str, Any], batch_sizes: Sequence[int] = (1, 64), repeats: int = 3
) -> dict[str, Any]:
    """Seconds per season batch of the detailed model and the surrogate, and their ratios.

    ``cfg`` holds the ``building``, ``weather`` and ``dataset`` groups.
    """
    from torchdh.building import BuildingModel

    building = BuildingModel.from_config(cfg["building"])
    surrogate = surrogate.eval()
    out: dict[str, Any] = {"num_threads": torch.get_num_threads(), "repeats": repeats}
    for batch in batch_sizes:
        weather, supply, mass_flow = benchmark_inputs(cfg, batch)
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

        times = {name: _best(fn, repeats) for name, fn in [
            ("detailed_simulate", detailed_simulate), ("detailed_step", detailed_step),
            ("surrogate_step", surrogate_step), ("surrogate_sequence", surrogate_sequence),
        ]}
        out[f"B{batch}"] = {
            "batch": batch, "hours": hours,
            **{f"{k}_s": round(v, 4) for k, v in times.items()},
            "ratio_simulate_vs_surrogate_step": round(times["detailed_simulate"] / times["surrogate_step"], 3),
            "ratio_step_vs_surrogate_step": round(times["detailed_step"] / times["surrogate_step"], 3),
            "ratio_simulate_vs_surrogate_sequence": round(times["detailed_simulate"] / times["surrogate_sequence"], 3),
        }
    return out
