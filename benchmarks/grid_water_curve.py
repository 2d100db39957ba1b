"""Grid search of the linear water curve Ts = clip(alpha + beta To, 20, 50) on one test season.

Every (alpha, beta) pair of the grid is one row of a single batched environment (the detailed
building by default), warming up under its own curve, so the whole grid is one rollout.
Prints the best curve by MAE of Tin - target (and by the PSO's cost, sum of |Tin - target|),
with std, energy and discomfort as ``torchdh.metrics`` compute them for ``evaluate.py``.

    python benchmarks/grid_water_curve.py                            # 15 x 15, Yuncheng, season 2e9, physics
    python benchmarks/grid_water_curve.py --alpha 28 36 17 --beta -1.6 -0.6 21 --json grid.json
    python benchmarks/grid_water_curve.py --seed 2000000001 --backend surrogate

The grid scores curves on the test season itself: an upper bound on what a linear curve can
do there, not a fair baseline (the fitted curve never sees Yuncheng).
"""

from __future__ import annotations

import argparse
import time

import torch
from tqdm import tqdm

from torchdh import metrics
from torchdh.baselines import WaterCurvePolicy
from torchdh.config import compose_config
from torchdh.constants import EVALUATION_SEED_BASE
from torchdh.envs import EnvArtifacts, EnvSettings, make_env, supply_temp_bounds


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--alpha",
        type=float,
        nargs=3,
        default=[24.0, 38.0, 15],
        metavar=("LOW", "HIGH", "N"),
        help="alpha grid, C (Ts at To = 0 C): low, high, number of points (default 24 38 15)",
    )
    parser.add_argument(
        "--beta",
        type=float,
        nargs=3,
        default=[-1.8, -0.4, 15],
        metavar=("LOW", "HIGH", "N"),
        help="beta grid, K/K: low, high, number of points (default -1.8 -0.4 15)",
    )
    parser.add_argument("--city", default="Yuncheng", help="season's city (default the test city Yuncheng)")
    parser.add_argument(
        "--seed",
        type=int,
        default=EVALUATION_SEED_BASE,
        help=f"season's weather seed (default {EVALUATION_SEED_BASE}, the first test season)",
    )
    parser.add_argument(
        "--backend",
        default="physics",
        choices=["physics", "surrogate"],
        help="physics (detailed building, default) or surrogate (needs the cached surrogate)",
    )
    parser.add_argument("--overrides", nargs="*", default=[], help="extra Hydra overrides of conf/evaluate.yaml")
    parser.add_argument("--json", default=None, help="write the whole grid and the best curves to this file")
    return parser.parse_args(argv)


def grid(low: float, high: float, n: float) -> torch.Tensor:
    if int(n) < 1:
        raise ValueError(f"a grid needs at least one point, got {n}")
    return torch.linspace(low, high, int(n))


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(1)
    cfg = compose_config(["env.water_curve=[30.0,-1.0]", *args.overrides])
    artifacts = EnvArtifacts()  # the physics backend needs none
    if args.backend == "surrogate":
        from torchdh.artifacts import prepare

        artifacts = prepare(cfg, backends=["surrogate"]).env
    alphas, betas = grid(*args.alpha), grid(*args.beta)
    curves = torch.cartesian_prod(alphas, betas)  # [N, 2], row i = (alpha, beta)
    n = curves.shape[0]
    low, high = supply_temp_bounds(cfg.env)
    env = make_env(
        EnvSettings.from_config(cfg),
        artifacts,
        backend=args.backend,
        action_mode="absolute",
        batch_size=n,
        cities=[args.city] * n,
        seeds=[args.seed] * n,
        sampling="cycle",
        water_curve=curves,
        history=False,
    )
    policy = WaterCurvePolicy(curves[:, 0], curves[:, 1], low, high)
    hours = env.base_env.control_hours
    start = time.perf_counter()
    with torch.no_grad(), tqdm(total=hours, desc=f"{n} curves, {args.backend}", unit="h") as bar:
        # the evaluation's rollout (torchdh.evaluation), with a progress bar
        rollout = env.rollout(
            hours, policy, break_when_any_done=False, auto_reset=True, callback=lambda *_: bar.update(1)
        )
        bar.update(hours - bar.n)  # the last step calls no callback
    seconds = time.perf_counter() - start
    mae = metrics.mae(rollout)
    cost = -rollout["next", "reward"].sum(dim=(-2, -1)).double()
    rows = {
        "alpha": curves[:, 0].tolist(),
        "beta": curves[:, 1].tolist(),
        "mae": mae.tolist(),
        "std": metrics.error_std(rollout).tolist(),
        "energy_kwh": metrics.energy_kwh(rollout, env.base_env.mass_flow).tolist(),
        "discomfort_kh": metrics.thermal_discomfort_kh(
            rollout, float(cfg.evaluation.comfort_band.below), float(cfg.evaluation.comfort_band.above)
        ).tolist(),
        "cost_kh": cost.tolist(),
    }

    def row(i: int) -> dict:
        return {k: round(float(v[i]), 4) for k, v in rows.items()}

    best_mae, best_cost = int(mae.argmin()), int(cost.argmin())
    edge = [
        len(axis) > 1 and float(curves[best_mae, i]) in (float(axis[0]), float(axis[-1]))
        for i, axis in enumerate((alphas, betas))
    ]
    out = {
        "city": args.city,
        "seed": args.seed,
        "backend": args.backend,
        "n_curves": n,
        "seconds": round(seconds, 1),
        "best_by_mae": row(best_mae),
        "best_by_cost": row(best_cost),
        "best_on_grid_edge": any(edge),
        "grid": rows,
    }
    print(f"{n} curves on {args.city} season {args.seed} ({args.backend}) in {seconds:.0f} s")
    for label, i in (("best by MAE", best_mae), ("best by cost", best_cost)):
        r = row(i)
        print(
            f"{label}: alpha {r['alpha']:.2f} C, beta {r['beta']:.3f} -> MAE {r['mae']:.3f} C, std {r['std']:.3f} C, "
            f"energy {r['energy_kwh']:.0f} kWh, discomfort {r['discomfort_kh']:.1f} K h/zone"
        )
    if any(edge):
        print("warning: the best curve lies on the grid's edge; widen --alpha/--beta")
    if args.json:
        from torchdh.utils.io import atomic_write_json

        atomic_write_json(args.json, out)
    return out


if __name__ == "__main__":
    main()
