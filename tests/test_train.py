"""train.py end to end: results.json / results.md / figures, resume after a kill, sweeps + summarize."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import torch
from tensordict import TensorDict
from tiny import METRICS, TINY_RUN

from torchdh.agents import TrainSettings
from torchdh.config import compose_config

ROOT = Path(__file__).resolve().parents[1]
TINY = TINY_RUN
SMALL_TRAIN = ["train.num_envs=2", "train.episodes=4", "agent.learning_starts=20", "agent.target_update_interval=20"]
PNG = b"\x89PNG\r\n\x1a\n"


def _train_py(*args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    flags = [a for a in args if a.startswith("-")]  # Hydra flags (-m) before the overrides
    cmd = [sys.executable, str(ROOT / "train.py"), *flags, *TINY, *[a for a in args if not a.startswith("-")]]
    proc = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return proc


def test_train_py_writes_results_table_and_figures(tmp_path):
    out = tmp_path / "run"
    _train_py(*SMALL_TRAIN, "agent=residual", f"hydra.run.dir={out}")
    results = json.loads((out / "results.json").read_text())
    assert set(results["policies"]) == {"agent", "water_curve", "pid"}
    for per in results["policies"].values():
        assert set(per) == {"surrogate", "physics"}
        for row in per.values():
            assert set(row) >= METRICS and all(isinstance(row[k], float) for k in METRICS)
            assert 0 < row["mae"] < 10 and row["energy_kwh"] > 0
    assert results["train_frames"] == 4 * 48
    assert results["train_seconds"] > 0 and results["frames_per_second"] > 0
    assert results["agent"]["action_mode"] == "residual"
    table = (out / "results.md").read_text()
    assert "Agent 2 (residual)" in table and "| PID |" in table and "Energy gain" in table
    figures = sorted(p.name for p in out.glob("*.png"))
    assert {
        "fig_training_reward.png",
        "fig_supply_vs_outdoor_physics.png",
        "fig_indoor_physics.png",
        "fig_test_seasons.png",
    } <= set(figures)
    assert len(results["per_season"]["agent"]["physics"]["mae"]) == results["evaluation"]["num_seasons"] == 5
    for name in figures:
        assert (out / name).read_bytes()[:8] == PNG and (out / name).stat().st_size > 5000
    log = (out / "train_log.csv").read_text().splitlines()
    assert log[0].startswith("episode,round,frames,reward,loss,epsilon") and len(log) == 1 + 4
    # the saved agent is evaluated again through evaluate.py's loader hook
    ev = tmp_path / "eval"
    cmd = [
        sys.executable,
        str(ROOT / "evaluate.py"),
        *TINY,
        "evaluation.models=physics",
        "policies=[water_curve]",
        "+agents.agent.loader=torchdh.agents:load_policy",
        f"+agents.agent.checkpoint={out / 'agent.pt'}",
        f"hydra.run.dir={ev}",
    ]
    proc = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    again = json.loads((ev / "results.json").read_text())["policies"]["agent"]["physics"]
    assert again["mae"] == pytest.approx(results["policies"]["agent"]["physics"]["mae"], rel=1e-9)
    # a finished run re-evaluated on a user's weather file: resume=true skips the training, nothing is refitted
    from tests.test_weather import _write_epw
    from torchdh.weather import generate_seasons

    epw = tmp_path / "own.epw"
    _write_epw(epw, "Beijing", generate_seasons(["Beijing"], [7], n_hours=240), pd.Timestamp("2019-02-01"))
    fits = sorted((Path(os.environ["TORCHDH_CACHE"]) / "baselines").rglob("*.json"))
    proc = _train_py(
        *SMALL_TRAIN,
        "agent=residual",
        f"hydra.run.dir={out}",
        "resume=true",
        "evaluation.models=physics",
        "evaluation.weather=epw",
        f"evaluation.weather.files.Beijing={epw}",
        "evaluation.weather.n_hours=240",
        "evaluation.city=Beijing",
        "evaluation.num_seasons=1",
    )
    assert f"resuming {out} at frame {4 * 48:,}" in proc.stdout
    on_file = json.loads((out / "results.json").read_text())
    assert on_file["evaluation"]["weather"]["kind"] == "epw" and on_file["evaluation"]["city"] == "Beijing"
    assert set(on_file["policies"]) == {"agent", "water_curve", "pid"}
    assert on_file["train_seconds"] == results["train_seconds"]
    assert sorted((Path(os.environ["TORCHDH_CACHE"]) / "baselines").rglob("*.json")) == fits


def _small_cfg(*extra: str):
    return compose_config(
        [
            *TINY,
            "train.num_envs=2",
            "train.episodes=6",
            "agent.learning_starts=20",
            "agent.target_update_interval=25",
            *extra,
        ],
        config_name="train",
    )


def test_resume_continues_the_same_computation(tmp_path):
    from torchdh.agents import train
    from torchdh.artifacts import prepare

    cfg = _small_cfg()
    artifacts = prepare(cfg, backends=[str(cfg.train.model)], progress=False).env
    full = train(TrainSettings.from_config(cfg), tmp_path / "full", artifacts, progress=False)
    part = train(TrainSettings.from_config(cfg), tmp_path / "part", artifacts, progress=False, max_rounds=1)
    assert part.frames == 2 * 48 and not part.complete
    ckpt = torch.load(tmp_path / "part" / "checkpoint.pt", weights_only=False)
    assert ckpt["state"]["frames"] == 2 * 48
    resumed = train(TrainSettings.from_config(cfg), tmp_path / "part", artifacts, progress=False, resume=True)
    assert resumed.complete and resumed.frames == full.frames == 3 * 2 * 48
    assert resumed.agent.updates == full.agent.updates
    for a, b in zip(full.agent.loss.parameters(), resumed.agent.loss.parameters()):
        assert torch.equal(a, b)
    for a, b in zip(
        full.agent.loss.target_value_network_params.values(True, True),
        resumed.agent.loss.target_value_network_params.values(True, True),
    ):
        assert torch.equal(a, b)
    assert resumed.agent.exploration.value == full.agent.exploration.value
    assert [r["reward"] for r in resumed.log] == [r["reward"] for r in full.log]


def test_sweep_with_joblib_then_summarize(tmp_path):
    """A cost-aware sweep (heat pump, time-of-use, the price observed, squared comfort) and its summary."""
    sweep = tmp_path / "sweep"
    levers = ["reward=comfort_cost", "reward.comfort=squared", "plant=heat_pump", "tariff=time_of_use"]
    _train_py("-m", *SMALL_TRAIN, *levers, "env.price_hours=2", "seed=0,1", f"hydra.sweep.dir={sweep}")
    runs = sorted(p.parent.name for p in sweep.rglob("results.json"))
    assert runs == ["incremental-comfort_cost-multi_apartment-seed0", "incremental-comfort_cost-multi_apartment-seed1"]
    proc = subprocess.run(
        [sys.executable, str(ROOT / "summarize.py"), str(sweep)], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((sweep / "summary.json").read_text())
    group = summary["incremental, reward=comfort_cost, building=multi_apartment, plant=heat_pump, tariff=time_of_use"]
    assert sorted(group["seeds"]) == [0, 1]
    mae = group["policies"]["agent"]["physics"]["mae"]
    assert mae["n"] == 2 and len(mae["values"]) == 2
    assert mae["mean"] == pytest.approx(sum(mae["values"]) / 2)
    assert mae["ci95"] == pytest.approx(12.706 * abs(mae["values"][0] - mae["values"][1]) / 2, rel=1e-3)
    assert group["policies"]["water_curve"]["physics"]["energy_gain_pct"]["mean"] == 0.0
    # paired per season within each run: 2 seeds x the 5 test seasons
    cost = group["paired"]["agent"]["physics"]["water_curve"]["cost"]
    assert cost["n_seeds"] == 2 and cost["n_seasons"] == 5 and cost["ci95"] > 0
    assert group["paired"]["pid"]["physics"]["water_curve"]["cost"]["n_seeds"] == 2
    assert "saving_equal_comfort_pct" in group["paired"]["agent"]["physics"]["frontier"]
    text = (sweep / "summary.md").read_text()
    assert "nan" not in text and "| n/a |" in text  # a heat pump's CO2 saved (a district-heat metric) does not apply
    assert "+-" in proc.stdout and "Baseline (water curve)" in text and "Paired, physics" in text
    assert (sweep / "frontier_0_physics.png").read_bytes()[:8] == PNG
    run_dir = next(sweep.rglob("results.json")).parent
    assert (run_dir / "fig_frontier_physics.png").read_bytes()[:8] == PNG
    assert "nan" not in (run_dir / "results.md").read_text()


def test_submitit_local_launcher_runs_the_sweep(tmp_path):
    sweep = tmp_path / "sweep"
    _train_py(
        "-m",
        "hydra/launcher=slurm_local",
        *SMALL_TRAIN,
        "train.episodes=2",
        "evaluate=false",
        "figures=false",
        "seed=3",
        f"hydra.sweep.dir={sweep}",
    )
    summary = json.loads((sweep / "incremental-constant-multi_apartment-seed3" / "results.json").read_text())
    assert summary["train_frames"] == 2 * 48 and summary["seed"] == 3
    assert (sweep / "incremental-constant-multi_apartment-seed3" / "agent.pt").exists()


def test_a_resume_refuses_other_settings_and_restarts_the_logs_of_a_fresh_run(tmp_path):
    """Review, 2026-12-22: ``resume=true`` with ``agent.lr=0.05`` continued silently with the saved optimizer's
    rate and the new gamma; a run into a used folder appended to the logger's files (and a metric first logged
    after the checkpoint got its rows twice); a checkpoint from a GPU did not resume on the CPU."""
    from omegaconf import open_dict

    from torchdh.agents import train
    from torchdh.artifacts import prepare

    cfg = _small_cfg()
    artifacts = prepare(cfg, backends=[str(cfg.train.model)], progress=False).env
    part = tmp_path / "part"
    train(TrainSettings.from_config(cfg), part, artifacts, progress=False, max_rounds=1)
    with pytest.raises(ValueError, match=r"other settings \(agent.lr: 0.001 -> 0.05\)"):
        train(TrainSettings.from_config(_small_cfg("agent.lr=0.05")), part, artifacts, progress=False, resume=True)
    # a checkpoint written on an accelerator (its device RNG state kept) resumes on the CPU
    ckpt = torch.load(part / "checkpoint.pt", weights_only=False)
    ckpt["state"].update(accelerator_rng=torch.get_rng_state(), accelerator_type="cuda")
    torch.save(ckpt, part / "checkpoint.pt")
    evaluated_otherwise = _small_cfg()
    with open_dict(evaluated_otherwise):
        evaluated_otherwise.evaluation.num_seasons = 2  # what happens after training may change
        evaluated_otherwise.train.max_rounds = 5  # and a time box (train.py's +train.max_rounds)
    resumed = train(TrainSettings.from_config(evaluated_otherwise), part, artifacts, progress=False, resume=True)
    assert resumed.complete
    again = train(TrainSettings.from_config(cfg), part, artifacts, progress=False)  # a fresh run into the same folder
    scalars = part / "logs" / "train" / "scalars"
    for path in scalars.rglob("*.csv"):
        steps = [line.split(",")[0] for line in path.read_text().splitlines()]
        assert steps == sorted(set(steps), key=float), (path.name, steps)  # one row per round, no run's twice
    assert len((scalars / "train" / "reward_mean.csv").read_text().splitlines()) == len(again.log) // 2


def test_a_new_agent_from_one_file_and_one_yaml_trains_and_is_saved(tmp_path, monkeypatch):
    """docs/extending.md's worked agent: HalfLifeDQN (tests/extensions/half_life_dqn.py and conf/agent/half_life.yaml)
    is built from ``agent._target_``: its epsilon halves every half-life; its agent.pt loads back through the target."""
    from torchdh.agents import load_agent_file, load_policy

    extensions = ROOT / "tests" / "extensions"
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(extensions), os.environ.get("PYTHONPATH", "")])}
    cmd = [
        sys.executable, str(ROOT / "train.py"), f"hydra.searchpath=[file://{extensions / 'conf'}]", *TINY, *SMALL_TRAIN,
        "agent=half_life", "evaluate=false", "figures=false", f"hydra.run.dir={out}",
    ]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    log = pd.read_csv(out / "train_log.csv")
    half_life = round(0.1 * 4 * 48)  # agent.exploration.half_life of the run's frames
    expected = 0.1 + 0.9 * 0.5 ** (log["frames"] / half_life)  # eps_end + (eps_init - eps_end) / 2^(frames / h)
    assert log["epsilon"].tolist() == pytest.approx(expected.tolist(), rel=1e-6)
    monkeypatch.syspath_prepend(str(extensions))
    saved = load_agent_file(out / "agent.pt")
    assert saved["agent"]["_target_"] == "half_life_dqn.HalfLifeDQN"
    observation = torch.randn(3, saved["obs_dim"])
    action = load_policy(out / "agent.pt")(TensorDict({"observation": observation}, [3]))["action"]
    assert action.shape[0] == 3 and torch.all(action.sum(-1) == 1)  # greedy one-hot actions
