"""The benchmark scripts run against the current API (their timings are not tested: scripts, not timed tests)."""

from __future__ import annotations

import json
import os
import runpy
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_bench_env_runs_on_both_backends_and_the_pso(tmp_path):
    out = tmp_path / "bench.json"
    cmd = [
        sys.executable,
        "benchmarks/bench_env.py",
        "--steps",
        "3",
        "--batches",
        "1",
        "--pso",
        "short",
        "--json",
        str(out),
    ]
    proc = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = json.loads(out.read_text())
    assert {"surrogate_B1", "physics_B1", "gym_surrogate_steps_per_s", "pso"} <= set(results)
    assert results["physics_B1"]["torchrl_steps_per_s"] > 0 and results["pso"]["evaluations"] == 3
    assert results["surrogate_B1"]["step_loop_steps_per_s"] > 0
    assert results["surrogate_B1"]["base_step_loop_steps_per_s"] > 0


def test_bench_mpc_times_every_solver_and_the_torchrl_rollout(tmp_path):
    from tiny import TINY_RUN

    out = tmp_path / "mpc.json"
    tiny = [o for o in TINY_RUN if not o.startswith(("progress", "evaluation."))]
    cmd = [sys.executable, "benchmarks/bench_mpc.py", "--seasons", "2", "--hours", "3", "--json", str(out), *tiny,
           *[f"baselines.{n}.horizon=6" for n in ("mpc", "mpc_oracle")], "baselines.mpc.mppi.samples=8"]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(out.read_text())
    assert set(report["policies"]) == {"mpc:gradient", "mpc:mppi", "mpc_oracle:gradient", "mpc_oracle:mppi"}
    for row in report["policies"].values():
        assert row["replans"] == 3 and row["seconds_per_replan"] > 0
    assert report["rollout_seconds_per_planned_hour"]["rows"] == 16


def test_bench_seeds_reports_every_k(tmp_path):
    from tiny import TINY_RUN

    out = tmp_path / "seeds.json"
    tiny = [o for o in TINY_RUN if not o.startswith(("progress", "evaluation."))]
    cmd = [sys.executable, "benchmarks/bench_seeds.py", "--seeds", "1,2", "--repeats", "1", "--json", str(out), *tiny,
           "train.num_envs=2", "agent.learning_starts=20"]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(out.read_text())
    assert set(report["frames_per_second"]) == {"1", "2"}
    assert report["runs"]["2"]["frames"] == 2 * report["runs"]["1"]["frames"] == 2 * 2 * 48
    assert report["runs"]["2"]["updates_per_seed"] == report["runs"]["1"]["updates_per_seed"] > 0
    assert report["repeats"] == 1 and report["all_runs"] == {k: [v] for k, v in report["frames_per_second"].items()}
    assert report["last_round_frames_per_second"]["2"] > 0
    # the most stacking could give: K t1 / (t1 + (K - 1) a), a the arithmetic of a frame's updates (none before
    # learning_starts), from the reported K = 1 speed, FLOPs, updates and core speed
    t1 = 1 / report["frames_per_second"]["1"]
    arithmetic = report["runs"]["1"]["flops_per_seed_update"] / (report["core_gflops"] * 1e9)
    assert report["arithmetic_us_per_seed_update"] == round(arithmetic * 1e6, 1) > 0
    updates_per_frame = report["runs"]["1"]["updates_per_seed"] / report["runs"]["1"]["frames"]
    assert report["updates_per_frame"] == round(updates_per_frame, 4) < 1  # 20 learning-start frames of 96
    a = arithmetic * updates_per_frame
    assert report["speedup_bound"] == {"1": 1.0, "2": round(2 * t1 / (t1 + a), 2)}


def test_bench_seeds_stands_each_k_by_its_median_run():
    """--repeats: the run of median speed stands for each K, the slower of two (a drifting machine's fast pass
    does not flatter one K)."""
    median_runs = runpy.run_path(str(ROOT / "benchmarks" / "bench_seeds.py"))["median_runs"]
    runs = {
        1: [{"frames_per_second": 90.0, "id": "a"}, {"frames_per_second": 80.0, "id": "b"}],
        2: [
            {"frames_per_second": 5.0, "id": "c"},
            {"frames_per_second": 7.0, "id": "d"},
            {"frames_per_second": 6.0, "id": "e"},
        ],
    }
    assert {k: r["id"] for k, r in median_runs(runs).items()} == {1: "b", 2: "e"}


def test_bench_update_times_single_and_stacked(tmp_path):
    out = tmp_path / "update.json"
    # the fastest of 3 blocks of 20
    cmd = [sys.executable, "benchmarks/bench_update.py", "--seeds", "1,2", "--iters", "20", "--repeats", "3",
           "--actor-critic", "--json", str(out)]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(out.read_text())
    rows = report["updates"]
    # both timings reported (their order is a measurement, not a test: a loaded machine inverted it once)
    assert set(rows) == {"1", "2"} and all(r["us_per_update"] > 0 and r["us_matmul_floor"] > 0 for r in rows.values())
    # the paper's 375 -> 64 -> 64 -> 13 net on 32 samples: forward online and target and the weight
    # gradients (3 x 2n sum(in x out)), the input gradients of the two upper layers (2n (64x64 + 64x13))
    n, layers = 32, [(375, 64), (64, 64), (64, 13)]
    flops = 3 * 2 * n * sum(i * o for i, o in layers) + 2 * n * sum(i * o for i, o in layers[1:])
    assert report["flops_per_seed_update"] == flops == 5_869_568
    assert all(0 < r["us_arithmetic"] < r["us_per_update"] for r in rows.values())
    assert set(report["actor_critic"]) == {"ddpg", "td3"}
    for row in report["actor_critic"].values():
        assert row["us_per_update_lean"] > 0 and row["us_per_update_torchrl"] > 0
        assert row["us_soft_update_lean"] > 0 and row["us_soft_update_torchrl"] > 0


def test_bench_replay_matches_torchrl_catframes_and_measures_both(tmp_path):
    out = tmp_path / "replay.json"
    # 2 rounds of 4 envs x 30 steps: episodes shorter than History's 24 + 1 frames stack across the warm-up rows
    cmd = [sys.executable, "benchmarks/bench_replay.py", "--episodes", "8", "--num-envs", "4", "--episode-steps", "30",
           "--calls", "3", "--cycle-every", "10", "--check", "200", "--json", str(out)]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(out.read_text())
    run = report["run"]
    assert run["transitions"] == 2 * 4 * 30 and run["torchrl_rows"] == 2 * 4 * (24 + 30)  # + the warm-up rows
    # the same transitions from both TorchRL variants and ours, steps in the warm-up window included
    assert report["check"]["transitions"] == 2 * 200 and report["check"]["within_warmup"] > 0
    by_key = report["bytes_by_key"]
    assert report["bytes"] == {k: sum(v.values()) for k, v in by_key.items()}
    assert by_key["torchrl"]["frame"] == by_key["torchrl"]["next/frame"] == run["torchrl_rows"] * 15 * 4
    assert by_key["torchdh"]["frame"] == by_key["torchdh"]["next_frame"] == run["transitions"] * 15 * 4
    assert {"torchrl.sample(32)", "torchrl_tuned.sample(32)", "torchdh.sample(32)", "torchdh.sample(128)"} <= set(
        report["sample_us"]
    )
    assert all(row["median"] > 0 for row in report["sample_us"].values())
    assert report["extend_us"]["torchdh.extend"]["n"] == report["extend_us"]["torchrl.extend"]["n"] == 30


def test_bench_cache_check_times_every_artifact_with_a_manifest_and_refuses_a_damaged_one(tmp_path):
    from torchdh.utils.io import atomic_dir, atomic_write_json

    cache = tmp_path / "cache"
    with atomic_dir(cache / "datasets" / "k1", manifest=True) as tmp:
        (tmp / "chunk0.bin").write_bytes(b"\x01" * 300_000)
        (tmp / "meta.json").write_text("{}")
    atomic_write_json(cache / "baselines" / "pid" / "k2.json", {"kp": 1.0}, manifest=True)
    (cache / "unmanaged.bin").write_bytes(b"\x00" * 10)  # no manifest: not an artifact
    out = tmp_path / "cache.json"
    cmd = [sys.executable, "benchmarks/bench_cache_check.py", "--cache", str(cache), "--repeats", "1",
           "--json", str(out)]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = {Path(r["artifact"]).relative_to(cache).as_posix(): r for r in json.loads(out.read_text())}
    assert set(rows) == {"datasets/k1", "baselines/pid/k2.json"}
    assert rows["datasets/k1"]["size_mb"] == (300_000 + 2) / 1e6
    assert all(r["check_ms"] > 0 and r["read_ms"] > 0 for r in rows.values())
    (cache / "datasets" / "k1" / "chunk0.bin").write_bytes(b"\x01" * 10)  # truncated
    proc = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0 and "datasets/k1" in proc.stderr and "intact" in proc.stderr
