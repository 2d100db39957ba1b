"""What timing alone can earn: the fitted water curve raised in the cheap hours and lowered in the dear ones.

    python experiments/tou_curve.py --out DIR plant=heat_pump tariff=time_of_use reward=comfort_cost
    python experiments/tou_curve.py --out DIR --offsets 0.5,1,2,3 plant=heat_pump tariff=time_of_use

A time-of-use curve is ``Ts = clip(alpha + beta To + d s(h))`` with ``s(h) = +1`` in the hours
priced below the day's mean price, ``-1`` above it (0 at the mean; a flat tariff gives the plain
curve), ``alpha, beta`` the cached fit of the composed reward and ``d`` K each of ``--offsets``.
Every ``d`` runs as one more policy of the evaluation protocol (``torchdh.evaluation``), so its
saving at equal comfort is read off the same frontier as the curve's, the PID's and the
agents'. Writes ``results.json``, ``results.md`` and ``fig_frontier_<backend>.png`` into
``--out``; the remaining arguments are Hydra overrides of ``conf/evaluate.yaml``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from torchdh.artifacts import prepare
from torchdh.config import compose_config
from torchdh.envs import price_by_clock_hour, supply_temp_bounds
from torchdh.evaluation import (
    REFERENCE,
    AgentSpec,
    EvaluationSettings,
    evaluation_backends,
    evaluation_policies,
    run_evaluation,
)
from torchdh.reports.figures import write_figures
from torchdh.reports.tables import results_table
from torchdh.supply import SETPOINT_KEY
from torchdh.utils.io import atomic_write_json, atomic_write_text


class TimeOfUseCurve(TensorDictModuleBase):
    """``Ts = clip(alpha + beta To + offset[hour of day])``, C; ``offset_by_hour`` [24] K."""

    def __init__(self, alpha: float, beta: float, offset_by_hour: torch.Tensor, low: float, high: float):
        super().__init__()
        self.in_keys = ["outdoor_temp", "hour_of_day"]
        self.out_keys = [SETPOINT_KEY]
        self.alpha, self.beta, self.low, self.high = float(alpha), float(beta), float(low), float(high)
        self.offset_by_hour = torch.as_tensor(offset_by_hour, dtype=torch.float32)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        hour = tensordict["hour_of_day"].long() % 24
        raw = self.alpha + self.beta * tensordict["outdoor_temp"] + self.offset_by_hour[hour]
        tensordict.set(SETPOINT_KEY, raw.clamp(self.low, self.high))
        return tensordict


def price_signs(price_by_hour: torch.Tensor) -> torch.Tensor:
    """+1 in the hours cheaper than the day's mean price, -1 in the dearer ones, 0 at the mean; [24]."""
    price = torch.as_tensor(price_by_hour, dtype=torch.float64)
    return torch.sign(price.mean() - price).float()


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="folder for results.json, results.md and the figures")
    parser.add_argument("--offsets", default="0.5,1,2,3", help="d, K, comma-separated (default 0.5,1,2,3)")
    args, overrides = parser.parse_known_args(argv)
    try:
        args.offsets = [float(v) for v in args.offsets.split(",")]
    except ValueError:
        parser.error(f"--offsets must be comma-separated numbers (K), got {args.offsets!r}")
    if any(d <= 0 for d in args.offsets):
        parser.error(f"--offsets must be > 0 K, got {args.offsets}")
    torch.set_num_threads(1)
    cfg = compose_config(overrides)
    signs = price_signs(price_by_clock_hour(cfg.plant, cfg.tariff, "cost"))
    if not bool(signs.abs().sum()):  # refused before any fit or folder
        raise ValueError(f"tariff={cfg.tariff.kind} has one price all day: a time-of-use curve is the plain curve")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    artifacts = prepare(cfg, backends=evaluation_backends(cfg), baselines=evaluation_policies(cfg))
    alpha, beta = (float(artifacts.baselines[REFERENCE][k]) for k in ("alpha", "beta"))
    low, high = supply_temp_bounds(cfg.env)
    extra = {
        f"tou_curve_{d:g}K": AgentSpec("absolute", lambda env, d=d: TimeOfUseCurve(alpha, beta, d * signs, low, high))
        for d in args.offsets
    }
    results = run_evaluation(EvaluationSettings.from_config(cfg), artifacts, extra=extra, out_dir=out)
    results["tou_curve"] = {"alpha": alpha, "beta": beta, "offsets": list(args.offsets), "signs": signs.tolist()}
    atomic_write_json(out / "results.json", results)
    labels = {name: f"TOU curve +-{name.split('_')[-1]}" for name in extra}
    atomic_write_text(out / "results.md", results_table(results, labels))
    write_figures(out, [], policies=[REFERENCE, *evaluation_policies(cfg)[1:], *extra], labels=labels, results=results)
    print(results_table(results, labels))
    print(f"wrote {out / 'results.json'}")


if __name__ == "__main__":
    main()
