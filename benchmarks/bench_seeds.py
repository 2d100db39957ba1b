"""Training throughput of K seeds in one process (``train.seeds``), side by side for several K.

    python benchmarks/bench_seeds.py --seeds 1,2,4,8 --json outputs/bench_seeds.json
    python benchmarks/bench_seeds.py --seeds 1,2,4,8 --repeats 2   # alternating passes, medians (a drifting machine)
    python benchmarks/bench_seeds.py --seeds 1,4 --rounds 1 env.control_hours=500   # shorter
    python benchmarks/bench_seeds.py --seeds 1,2,4,8 train.compile=true   # the compiled update (K = 1 stacked)
    python benchmarks/bench_seeds.py --seeds 1,8,64 device=cuda --json outputs/bench_seeds_gpu.json  # on a GPU

Each K trains seeds ``0..K-1`` together (:func:`torchdh.agents.train_seeds`: one env of
``K x train.num_envs`` rows, one stacked update per frame for all K seeds) for ``--rounds``
rounds of ``train.num_envs`` episodes each (default: one round of the paper's 1,883-hour
seasons, 20 per seed), in a fresh worker process with ``torch.set_num_threads(1)``: one
core. Reported per K: the aggregate training frames/s (all seeds' frames, one update per
frame per seed, over the training loop: collector, env, replay and updates; set-up
excluded) and that of the last round alone (with ``--rounds`` >= 2: the steady state, without the
first round's compiling), the ratio to K = 1 measured in the same run, the worker's peak RSS and the replay's
bytes per seed (at this run's capacity and at the paper's 564,900-transition one). Also the most
stacking can give on this core (``speedup_bound``, with K = 1 in the list): each extra seed costs at
least its update's matrix-product arithmetic (counted FLOPs at the core's measured 512^3 sgemm speed)
even if its env rows, replay and acting were free, so K seeds reach at most K t1 / (t1 + (K - 1) a). K = 1 is
the single-seed trainer (DQNAgent), not the stacked path. Artifacts (surrogate, water curve)
come from the cache (``$TORCHDH_CACHE``; the first run fits them). With ``device=cuda`` the
training runs on the GPU (env, surrogate, replay, update; ``device`` of conf/train.yaml) and the
GPU's peak allocated memory is reported too. With ``train.compile=true`` the compile time (the
first update) is inside the timed loop: it is paid once per run. Writes
``{"frames_per_second": {"1": ..., ...}, ...}`` to ``--json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAPER_FRAMES = 300 * 1883
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_update import core_gflops, update_flops  # noqa: E402


def speedup_bound(n_seeds: int, seconds_per_frame_one_seed: float, arithmetic_seconds_per_update: float) -> float:
    """The most K stacked seeds can gain over one: K x t1 / (t1 + (K - 1) x a), where t1 is one
    seed's measured time per frame (env, replay, acting, update: everything) and a one update's
    matrix-product arithmetic at the core's peak. It assumes every extra seed costs only that
    arithmetic (its env rows, replay, acting and the rest of its update free): an upper bound."""
    t1, a = seconds_per_frame_one_seed, arithmetic_seconds_per_update
    return n_seeds * t1 / (t1 + (n_seeds - 1) * a)


def median_runs(runs: dict[int, list[dict]]) -> dict[int, dict]:
    """The run of median ``frames_per_second`` for each K (all its fields: memory, replay); the lower middle one
    for an even count of runs (with ``--repeats 2``: the slower)."""
    return {k: sorted(r, key=lambda run: run["frames_per_second"])[(len(r) - 1) // 2] for k, r in runs.items()}


def worker(n_seeds: int, rounds: int, overrides: list[str]) -> dict:
    import torch

    from torchdh.agents import FrameReplayBuffer, TrainSettings, history_shape, make_train_env, train_seeds
    from torchdh.artifacts import prepare
    from torchdh.config import compose_config

    torch.set_num_threads(1)
    probe = compose_config(overrides, config_name="train")
    num_envs = int(probe.train.num_envs)
    cfg = compose_config([*overrides, f"train.episodes={rounds * num_envs}", "progress=false"], config_name="train")
    artifacts = prepare(cfg, backends=[str(cfg.train.model)], progress=False).env
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    with tempfile.TemporaryDirectory() as tmp:
        results = train_seeds(TrainSettings.from_config(cfg), tmp, artifacts, list(range(n_seeds)), progress=False)
    frames = sum(r.frames for r in results)
    seconds = results[0].seconds
    # the last round's speed (the trainer logs each round's frames/s of one seed): with --rounds >= 2 the
    # steady state, without the first round's compile (train.compile) and warm-up
    last_round = n_seeds * float(results[0].log[-1]["frames_per_second"]) if results[0].log else float("nan")
    peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # before the paper-size buffer below
    device = torch.device(str(cfg.device))
    gpu_peak = torch.cuda.max_memory_allocated(device) / 2**20 if device.type == "cuda" else None
    env = make_train_env(TrainSettings.from_config(cfg), artifacts)
    H, F = history_shape(env)
    n_actions = int(env.full_action_spec["action"].shape[-1])
    obs_dim = int(env.observation_spec["observation"].shape[-1])
    flops = update_flops(cfg.agent, obs_dim, n_actions) if str(cfg.agent.algorithm) == "dqn" else None
    paper_replay = FrameReplayBuffer(
        PAPER_FRAMES,
        n_envs=num_envs,
        frame_dim=F,
        history=H,
        n_actions=n_actions,
        min_episode_steps=int(env.base_env.control_hours),
    ).nbytes
    return {
        "seeds": n_seeds,
        "frames": frames,
        "seconds": round(seconds, 2),
        "frames_per_second": round(frames / seconds, 1),
        "last_round_frames_per_second": round(last_round, 1),
        "updates_per_seed": results[0].agent.updates,
        "device": str(device),
        "peak_rss_mb": round(peak_rss, 1),
        **({"gpu_peak_allocated_mb": round(gpu_peak, 1)} if gpu_peak is not None else {}),
        "rss_after_setup_mb": round(rss_before, 1),
        "replay_mb_per_seed": round(results[0].replay_bytes / 2**20, 1),
        "paper_replay_mb_per_seed": round(paper_replay / 2**20, 1),
        "flops_per_seed_update": flops,
        "core_gflops": round(core_gflops(), 1) if flops is not None else None,  # after the run, same process
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="1,2,4,8", help="the K values to run, comma-separated")
    parser.add_argument("--rounds", type=int, default=1, help="rounds of train.num_envs episodes per seed")
    parser.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="run the K list this many times, alternating (K1, K2, ..., K1, K2, ...); report the medians "
        "(the lower middle run for an even count: with --repeats 2 the slower run), so that a machine whose "
        "speed drifts slows every K alike",
    )
    parser.add_argument("--json", default=str(ROOT / "outputs" / "bench_seeds.json"))
    parser.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of conf/train.yaml")
    args = parser.parse_args()
    if args.worker is not None:
        print(json.dumps(worker(args.worker, args.rounds, args.overrides)))
        return
    ks = [int(k) for k in args.seeds.split(",")]
    if not ks or min(ks) < 1:
        raise SystemExit(f"--seeds needs positive counts, got {args.seeds!r}")
    if args.repeats < 1:
        raise SystemExit(f"--repeats must be >= 1, got {args.repeats}")
    runs: dict[int, list[dict]] = {k: [] for k in ks}
    for repeat in range(args.repeats):
        for k in ks:
            cmd = [sys.executable, __file__, "--worker", str(k), "--rounds", str(args.rounds), *args.overrides]
            proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=dict(os.environ))
            if proc.returncode:
                raise SystemExit(f"K={k} failed:\n{proc.stderr[-3000:]}")
            run = json.loads(proc.stdout.strip().splitlines()[-1])
            runs[k].append(run)
            fps, base = run["frames_per_second"], runs[ks[0]][repeat]["frames_per_second"]
            gpu = run.get("gpu_peak_allocated_mb")
            print(
                f"[{repeat}] K={k}: {fps:,.0f} frames/s aggregate ({fps / base:.2f}x K={ks[0]}; last round "
                f"{run['last_round_frames_per_second']:,.0f}) on {run['device']}, "
                f"peak RSS {run['peak_rss_mb']:.0f} MB{'' if gpu is None else f', GPU peak {gpu:.0f} MB'}, "
                f"replay {run['replay_mb_per_seed']:.0f} MB per seed",
                flush=True,
            )
    rows = median_runs(runs)
    if args.repeats > 1:
        for k in ks:
            fps = rows[k]["frames_per_second"]
            print(f"median K={k}: {fps:,.0f} frames/s ({fps / rows[ks[0]]['frames_per_second']:.2f}x K={ks[0]})")
    # what stacking could give at best on this core (speedup_bound), from K = 1's time per frame and the
    # median core speed of all runs
    speeds = sorted(r["core_gflops"] for v in runs.values() for r in v if r["core_gflops"] is not None)
    gflops = speeds[(len(speeds) - 1) // 2] if speeds else None
    arithmetic, bound = None, {}
    if gflops is not None and 1 in rows:  # a DQN agent (the stacked path's)
        arithmetic = rows[1]["flops_per_seed_update"] / (gflops * 1e9)
        t1 = 1 / rows[1]["frames_per_second"]
        # per frame: the updates a frame gets (train.updates_per_frame, none before agent.learning_starts)
        per_frame = arithmetic * rows[1]["updates_per_seed"] / rows[1]["frames"]
        bound = {str(k): round(speedup_bound(k, t1, per_frame), 2) for k in ks}
        print(
            f"one seed-update is {rows[1]['flops_per_seed_update'] / 1e6:.2f} MFLOP = {arithmetic * 1e6:.0f} us at "
            f"this core's {gflops:.0f} GFLOP/s: stacking gives at most "
            + ", ".join(f"{b}x at K={k}" for k, b in bound.items()),
            flush=True,
        )
    out = {
        "frames_per_second": {str(k): r["frames_per_second"] for k, r in rows.items()},
        "last_round_frames_per_second": {str(k): r["last_round_frames_per_second"] for k, r in rows.items()},
        "speedup_vs_first": {
            str(k): round(r["frames_per_second"] / rows[ks[0]]["frames_per_second"], 2) for k, r in rows.items()
        },
        "runs": {str(k): r for k, r in rows.items()},
        "speedup_bound": bound,
        "arithmetic_us_per_seed_update": None if arithmetic is None else round(arithmetic * 1e6, 1),
        "updates_per_frame": round(rows[ks[0]]["updates_per_seed"] / (rows[ks[0]]["frames"] / ks[0]), 4),
        "core_gflops": gflops,
        "all_runs": {str(k): [r["frames_per_second"] for r in v] for k, v in runs.items()},
        "repeats": args.repeats,
        "rounds": args.rounds,
        "overrides": args.overrides,
        "machine": {"python": platform.python_version(), "processor": platform.processor(), "threads": 1},
    }
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
