"""Speed of the MPC baselines (torchdh.baselines.mpc) on this machine, one run, one core.

    python benchmarks/bench_mpc.py                          # 5 test seasons, 48 re-plans, every solver and model
    python benchmarks/bench_mpc.py --hours 1883 --only mpc:gradient --json mpc.json   # a whole season batch
    python benchmarks/bench_mpc.py --seasons 5 --hours 48 baselines.mpc.horizon=48 forecast.horizon=48

Hydra overrides of ``conf/evaluate.yaml`` follow the flags (``forecast=perfect`` is composed unless
one is given); the artifacts (surrogate, water curve) are prepared, or read from the cache, first.
For each ``model:solver`` (``mpc`` plans on the surrogate, ``mpc_oracle`` on the building), the
policy runs ``--hours`` hours of ``--seasons`` test seasons batched (one re-plan per hour for all
of them together) on the physics backend, and the report gives the seconds per re-plan (the
policy's own planning time: model update, weather, solver) and the wall time of the rollout.

Why the planners are not TorchRL's ``CEMPlanner`` / ``MPPIPlanner``: they step a TorchRL env
through ``env.rollout`` once per planned hour. ``rollout_seconds_per_planned_hour`` measures that
on our surrogate env (``DistrictHeatingEnv``, surrogate backend, B x samples rows) against the
planner's tensor rollout of the same rows (``SurrogatePredictor.predict``, all hours in one LSTM call).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import torch

from torchdh.artifacts import prepare
from torchdh.baselines import make_controller
from torchdh.baselines.mpc import SurrogatePredictor
from torchdh.config import compose_config
from torchdh.envs import EnvSettings, make_env, make_weather_pool
from torchdh.supply import SETPOINT_KEY
from torchdh.utils.io import atomic_write_text

COMBINATIONS = ("mpc:gradient", "mpc:mppi", "mpc_oracle:gradient", "mpc_oracle:mppi")


def _seasons(cfg: Any, count: int) -> tuple[list[str], list[int]]:
    return [str(cfg.evaluation.city)] * count, [int(cfg.evaluation.seed) + i for i in range(count)]


def time_policy(
    overrides: list[str], artifacts: Any, name: str, solver: str, seasons: int, hours: int
) -> dict[str, float]:
    """``hours`` re-plans of baseline ``name`` with ``solver`` on ``seasons`` test seasons (physics backend)."""
    cfg = compose_config([*overrides, f"baselines.{name}.solver={solver}", f"env.control_hours={hours}"])
    cities, seeds = _seasons(cfg, seasons)
    env = make_env(
        EnvSettings.from_config(cfg),
        artifacts.env,
        backend="physics",
        action_mode="absolute",
        batch_size=seasons,
        cities=cities,
        seeds=seeds,
        sampling="cycle",
        history=False,
    )
    policy = make_controller(cfg, name).policy(
        env, {"name": name}, cfg=cfg, artifacts=artifacts.env, seasons=(cities, seeds)
    )
    start = time.perf_counter()
    with torch.no_grad():
        rollout = env.rollout(hours, policy, break_when_any_done=False)
    wall = time.perf_counter() - start
    mae = float((rollout["next", "indoor_temp"] - rollout["next", "target_temp"]).abs().mean())
    return {
        "seconds_per_replan": policy.plan_seconds / policy.plans,
        "replans": policy.plans,
        "rollout_seconds": wall,
        "mae": mae,
    }


def time_rollouts(
    cfg: Any, artifacts: Any, seasons: int, samples: int, horizon: int, repeats: int = 3
) -> dict[str, float]:
    """Seconds per planned hour of B x samples rows: TorchRL ``env.rollout`` vs the planner's tensor rollout."""
    from torchdh.envs.factory import resolve_mass_flow
    from torchdh.surrogate import load_surrogate

    rows = seasons * samples
    cities, seeds = _seasons(cfg, seasons)
    env = make_env(
        EnvSettings.from_config(cfg),
        artifacts.env,
        backend="surrogate",
        action_mode="absolute",
        batch_size=rows,
        cities=cities,
        seeds=seeds,
        sampling="cycle",
        history=False,
    )
    actions = torch.full((rows, 1), 35.0)

    def policy(tensordict):
        return tensordict.set(SETPOINT_KEY, actions)

    best_env = float("inf")
    for _ in range(repeats):
        td = env.reset()  # the env holds its state (one reason TorchRL's planners cannot run on it as is)
        start = time.perf_counter()
        with torch.no_grad():
            env.rollout(horizon, policy, auto_reset=False, tensordict=td, break_when_any_done=False)
        best_env = min(best_env, (time.perf_counter() - start) / horizon)
    flow = resolve_mass_flow(EnvSettings.from_config(cfg))  # env.mass_flow, or a network's design flow
    predictor = SurrogatePredictor(load_surrogate(artifacts.surrogate_path), flow)
    pool = make_weather_pool(cfg.weather, cities, seeds)
    weather = {k: pool[k][:, 200 : 200 + horizon] for k in pool.keys()}
    context = predictor.context(weather)
    state = torch.zeros(seasons, predictor.state_size)
    plans = torch.full((seasons, samples, horizon), 35.0)
    best_tensor = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        with torch.no_grad():
            predictor.predict(state, context, plans)
        best_tensor = min(best_tensor, (time.perf_counter() - start) / horizon)
    return {
        "rows": rows,
        "torchrl_env_rollout": best_env,
        "planner_tensor_rollout": best_tensor,
        "ratio": best_env / best_tensor,
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seasons", type=int, default=5, help="test seasons planned together (batch)")
    parser.add_argument("--hours", type=int, default=48, help="re-plans (controlled hours) per timing")
    parser.add_argument(
        "--only", default=",".join(COMBINATIONS), help=f"comma-separated model:solver pairs of {COMBINATIONS}"
    )
    parser.add_argument("--json", type=Path, default=None, help="write the report here")
    args, overrides = parser.parse_known_args(argv)
    torch.set_num_threads(1)
    if not any(o.startswith("forecast=") for o in overrides):
        overrides = ["forecast=perfect", *overrides]
    overrides = [*overrides, "progress=false"]
    cfg = compose_config(overrides)
    artifacts = prepare(cfg, backends=["physics"], baselines=["water_curve", "mpc"], progress=False)
    report: dict[str, Any] = {
        "seasons": args.seasons,
        "hours": args.hours,
        "horizon": int(cfg.baselines.mpc.horizon),
        "overrides": overrides,
        "torch_threads": torch.get_num_threads(),
        "policies": {},
    }
    pairs = [p for p in args.only.split(",") if p]
    unknown = [p for p in pairs if p not in COMBINATIONS]
    if unknown:
        parser.error(f"--only: unknown pairs {unknown}; known: {COMBINATIONS}")
    for pair in pairs:
        name, solver = pair.split(":")
        report["policies"][pair] = time_policy(overrides, artifacts, name, solver, args.seasons, args.hours)
        r = report["policies"][pair]
        print(f"{pair}: {r['seconds_per_replan'] * 1000:.1f} ms per re-plan of {args.seasons} seasons, "
              f"{r['rollout_seconds']:.1f} s for {args.hours} h, MAE {r['mae']:.3f} K", flush=True)  # fmt: skip
    report["rollout_seconds_per_planned_hour"] = time_rollouts(
        cfg, artifacts, args.seasons, int(cfg.baselines.mpc.mppi.samples), int(cfg.baselines.mpc.horizon)
    )
    r = report["rollout_seconds_per_planned_hour"]
    print(f"{r['rows']} rows, per planned hour: TorchRL env.rollout {r['torchrl_env_rollout'] * 1000:.2f} ms, "
          f"planner tensor rollout {r['planner_tensor_rollout'] * 1000:.3f} ms ({r['ratio']:.0f}x)")  # fmt: skip
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(report, indent=2) + "\n")
    return report


if __name__ == "__main__":
    main()
