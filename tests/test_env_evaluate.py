"""The evaluation protocol (torchdh.evaluation) and evaluate.py: baselines and agents on the test city."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tensordict.nn import TensorDictModuleBase
from tiny import METRICS, TINY_RUN

from torchdh import evaluation
from torchdh.artifacts import prepare
from torchdh.config import compose_config
from torchdh.reports.tables import results_table

ROOT = Path(__file__).resolve().parents[1]
TINY = TINY_RUN


class HoldSupply(TensorDictModuleBase):
    """An 'agent' for the incremental action space that always picks the 0 K offset."""

    def __init__(self, n_actions: int, zero_index: int):
        super().__init__()
        self.in_keys, self.out_keys = ["observation"], ["action"]
        self.action = torch.nn.functional.one_hot(torch.tensor(zero_index), n_actions).long()

    def forward(self, td):
        td.set("action", self.action.expand(*td.batch_size, -1).clone())
        return td


def test_evaluate_cli_writes_results_for_both_backends(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "evaluate.py"), "evaluation.models=both", f"hydra.run.dir={out}", *TINY,
           "progress=true"]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    assert set(results["policies"]) == {"water_curve", "pid"}
    for per in results["policies"].values():
        assert set(per) == {"surrogate", "physics"}
        for row in per.values():
            assert set(row) == METRICS and all(isinstance(v, float) for v in row.values())
            assert 0 < row["mae"] < 10 and row["energy_kwh"] > 0
    assert all(r["energy_gain_pct"] == 0.0 for r in results["policies"]["water_curve"].values())
    table = (out / "results.md").read_text()
    assert "| PID |" in table and "MAE Tin" in table and "CO2 saved" in table
    assert (out / "rollouts" / "pid-physics.pt").exists()
    assert "physics pid:" in proc.stderr and "/48" in proc.stderr  # a bar of the controlled hours per rollout


def _evaluate(cfg, extra=None):
    """The artifact stage, then the protocol, as evaluate.py runs them."""
    artifacts = prepare(
        cfg, backends=evaluation.evaluation_backends(cfg), baselines=evaluation.evaluation_policies(cfg)
    )
    return evaluation.run_evaluation(evaluation.EvaluationSettings.from_config(cfg), artifacts, extra=extra)


def test_agent_hook_in_process():
    cfg = compose_config([*TINY, "evaluation.models=physics", "policies=[water_curve]"])
    offsets = list(cfg.env.action_offsets)
    agent = evaluation.AgentSpec("incremental", lambda env: HoldSupply(len(offsets), offsets.index(0.0)))
    results = _evaluate(cfg, extra={"hold": agent})
    assert set(results["policies"]) == {"water_curve", "hold"}
    hold, curve = results["policies"]["hold"]["physics"], results["policies"]["water_curve"]["physics"]
    assert set(hold) == METRICS
    assert hold["energy_kwh"] != curve["energy_kwh"]  # a different policy did run
    # the gain is taken season by season against the curve's energy of the same season, then averaged
    seasons = results["per_season"]
    curve_e, hold_e = seasons["water_curve"]["physics"]["energy_kwh"], seasons["hold"]["physics"]["energy_kwh"]
    gains = [100 * (c - h) / c for c, h in zip(curve_e, hold_e)]
    assert len(gains) == cfg.evaluation.num_seasons
    assert abs(hold["energy_gain_pct"] - sum(gains) / len(gains)) < 1e-9


def test_several_test_seasons_batch_to_the_single_season_results():
    """num_seasons=3 runs seeds s, s+1, s+2 as one batch: each row equals its own one-season run."""
    base = [*TINY, "evaluation.models=physics", "policies=[water_curve,pid]"]
    cfg = compose_config([*base, "evaluation.num_seasons=3"])
    offsets = list(cfg.env.action_offsets)
    hold = {"hold": evaluation.AgentSpec("incremental", lambda env: HoldSupply(len(offsets), offsets.index(0.0)))}
    batched = _evaluate(cfg, extra=hold)
    seed = int(cfg.evaluation.seed)
    assert batched["evaluation"]["seeds"] == [seed, seed + 1, seed + 2]
    for i in (0, 2):
        single = _evaluate(
            compose_config([*base, f"evaluation.seed={seed + i}", "evaluation.num_seasons=1"]), extra=hold
        )
        for name in ("water_curve", "pid", "hold"):
            per_season = batched["per_season"][name]["physics"]
            for metric in METRICS:
                assert len(per_season[metric]) == 3
                assert per_season[metric][i] == pytest.approx(
                    single["policies"][name]["physics"][metric], rel=1e-6, abs=1e-6, nan_ok=True
                )
    for name, per in batched["policies"].items():
        for metric, value in per["physics"].items():
            mean = sum(batched["per_season"][name]["physics"][metric]) / 3
            assert value == pytest.approx(mean, rel=1e-9, abs=1e-9, nan_ok=True)
    maes = batched["per_season"]["water_curve"]["physics"]["mae"]
    assert len(set(maes)) == 3  # three different weather seasons did run
    assert "mean of 3 seasons" in results_table(batched)


def test_num_seasons_must_be_positive():
    with pytest.raises(ValueError, match="num_seasons"):
        evaluation.evaluation_seeds(compose_config([*TINY, "evaluation.num_seasons=0"]))


def test_the_reference_does_not_depend_on_the_order_of_policies():
    """Regression: policies=[pid,water_curve] crashed (energy_gain_pct(x, None)); the gain is always vs the curve."""
    base = [*TINY, "evaluation.models=physics", "evaluation.num_seasons=1"]
    listed_last = _evaluate(compose_config([*base, "policies=[pid,water_curve]"]))
    listed_first = _evaluate(compose_config([*base, "policies=[water_curve,pid]"]))
    for name in ("pid", "water_curve"):  # (a saving outside the curve's frontier is NaN, in both)
        first = listed_first["policies"][name]["physics"]
        assert listed_last["policies"][name]["physics"] == pytest.approx(first, rel=0, abs=0, nan_ok=True)
    assert listed_last["policies"]["water_curve"]["physics"]["energy_gain_pct"] == 0.0
    assert listed_last["policies"]["pid"]["physics"]["energy_gain_pct"] != 0.0
    # the reference runs even when not listed
    assert set(_evaluate(compose_config([*base, "policies=[pid]"]))["policies"]) == {"pid", "water_curve"}


def test_run_evaluation_refuses_artifacts_without_the_baselines_fits():
    cfg = compose_config([*TINY, "evaluation.models=physics", "env.water_curve=[40.0,-1.0]"])
    with pytest.raises(ValueError, match="prepare"):
        evaluation.run_evaluation(evaluation.EvaluationSettings.from_config(cfg), prepare(cfg, backends=["physics"]))


def test_evaluations_sharing_baseline_runs_roll_the_baselines_out_once(monkeypatch):
    """train.py's seeds share one ``baseline_runs``: the second agent's evaluation reuses the baselines' rollouts
    and the frontier (the same numbers as a fresh evaluation) and rolls out only its agent."""
    cfg = compose_config([*TINY, "evaluation.models=physics", "policies=[water_curve,pid]"])
    artifacts = prepare(cfg, backends=["physics"], baselines=evaluation.evaluation_policies(cfg))
    settings = evaluation.EvaluationSettings.from_config(cfg)
    offsets = list(cfg.env.action_offsets)
    agent = evaluation.AgentSpec("incremental", lambda env: HoldSupply(len(offsets), offsets.index(0.0)))
    rolled, rollout = [], evaluation._rollout
    monkeypatch.setattr(
        evaluation, "_rollout", lambda env, policy, *a: rolled.append(policy) or rollout(env, policy, *a)
    )
    shared: dict = {}
    first = evaluation.run_evaluation(settings, artifacts, extra={"agent": agent}, baseline_runs=shared)
    calls = len(rolled)  # water curve, PID, agent, the frontier
    second = evaluation.run_evaluation(settings, artifacts, extra={"agent": agent}, baseline_runs=shared)
    assert calls == 4 and len(rolled) == calls + 1  # the agent alone
    fresh = evaluation.run_evaluation(settings, artifacts, extra={"agent": agent})
    same = [json.dumps({k: r[k] for k in ("policies", "frontier")}, sort_keys=True) for r in (first, second, fresh)]
    assert same[0] == same[1] == same[2]  # NaN-aware (a saving the frontier does not reach is NaN)
