"""Training speed, side by side: torchdh's DQN loop vs stable-baselines3 DQN on the same env.

    pip install --no-deps stable-baselines3      # the `bench` extra, without replacing torch
    python benchmarks/bench_train.py             # default config (surrogate backend, cached artifacts)
    python benchmarks/bench_train.py --num-envs 1 --repeats 3   # the paper's protocol: one environment

Both sides collect the same frames (ours: one round of ``--num-envs`` seasons, ``--num-envs`` x
``env.control_hours`` frames; SB3 as many, unless ``--sb3-frames`` says otherwise) and run one
gradient update per frame after the same ``--learning-starts`` frames (SB3: ``train_freq=1,
gradient_steps=1``), so they do the same number of updates (reported: ``updates`` and
``updates_per_frame`` per side), with the paper's hyperparameters (lr 1e-3, batch 32, gamma 0.9, target copy every 200
updates, epsilon 1 -> 0.1 over 80 %, 2 x 64 ReLU MLP) and SB3's loss (Huber) and gradient
clipping (10), on the same environment (``train.model``, default the surrogate, and the training
pool's weather): ours with ``--num-envs`` seasons stepping together, SB3 through the Gymnasium adapter
(one season at a time). ``train.num_envs``, ``train.episodes``, ``agent.learning_starts`` and
``agent.loss_impl`` are this script's flags, not overrides.
Runs alternate (ours, SB3, ours, SB3, ...) so that a busy machine slows both alike; the
medians are reported with the ratio and the implied time of the paper's 564,900 frames.
Writes ``outputs/bench_train.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import torch

PAPER_FRAMES = 300 * 1883
ROOT = Path(__file__).resolve().parents[1]


def ours(overrides: list[str], num_envs: int, learning_starts: int, loss_impl: str) -> dict:
    import tempfile

    from torchdh.agents import TrainSettings, train
    from torchdh.artifacts import prepare
    from torchdh.config import compose_config

    cfg = compose_config(
        [
            *overrides,
            f"train.num_envs={num_envs}",
            f"train.episodes={num_envs}",
            f"agent.learning_starts={learning_starts}",
            f"agent.loss_impl={loss_impl}",
            "progress=false",
        ],
        config_name="train",
    )
    artifacts = prepare(cfg, backends=[str(cfg.train.model)], progress=False).env
    with tempfile.TemporaryDirectory() as tmp:
        result = train(TrainSettings.from_config(cfg), tmp, artifacts, progress=False)
    return {
        "frames": result.frames,
        "seconds": result.seconds,
        "fps": result.frames_per_second,
        "updates": result.agent.updates,
    }


#: Settings the flags set on both sides (an override of them would reach one side only).
FLAG_SETTINGS = ("train.num_envs", "train.episodes", "agent.learning_starts", "agent.loss_impl")


def sb3(overrides: list[str], frames: int, learning_starts: int, seed: int = 0) -> dict:
    from stable_baselines3 import DQN

    from torchdh.agents import env_action_mode
    from torchdh.config import compose_config, with_training_weather
    from torchdh.gym import DistrictHeatingGymEnv

    cfg = compose_config([*overrides, "progress=false"], config_name="train")
    # the env ours trains in: train.model (the adapter reads env.model) and the training pool's weather
    cfg = with_training_weather(compose_config([*overrides, "progress=false", f"env.model={cfg.train.model}"], "train"))
    mode = str(cfg.agent.action_mode)  # the one place the action mode is stated
    env = DistrictHeatingGymEnv(cfg=cfg)
    if env_action_mode(env.env) != mode:
        raise ValueError(
            f"the Gymnasium env runs action_mode={env_action_mode(env.env)!r}, "
            f"agent.action_mode={mode!r}: it must derive its mode from agent.action_mode"
        )
    a = cfg.agent
    model = DQN(
        "MlpPolicy",
        env,
        learning_rate=float(a.lr),
        buffer_size=frames + 1,
        batch_size=int(a.batch_size),
        gamma=float(a.gamma),
        train_freq=1,
        gradient_steps=1,
        target_update_interval=int(a.target_update_interval),
        exploration_fraction=float(a.exploration.fraction),
        exploration_initial_eps=float(a.exploration.eps_init),
        exploration_final_eps=float(a.exploration.eps_end),
        learning_starts=learning_starts,
        max_grad_norm=10.0,
        policy_kwargs={"net_arch": list(a.network.num_cells), "activation_fn": torch.nn.ReLU},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    start = time.perf_counter()
    model.learn(total_timesteps=frames)
    seconds = time.perf_counter() - start
    updates = int(model._n_updates)
    return {"frames": frames, "seconds": seconds, "fps": frames / seconds, "updates": updates}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of conf/train.yaml")
    parser.add_argument("--num-envs", type=int, default=10, help="ours: seasons stepping together (one round)")
    parser.add_argument(
        "--sb3-frames", type=int, default=None, help="SB3's frames (default: as many as ours, the same updates)"
    )
    parser.add_argument("--learning-starts", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--torchrl-loss", action="store_true", help="also time agent.loss_impl=torchrl")
    parser.add_argument("--out", default=str(ROOT / "outputs" / "bench_train.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    overrides = list(args.overrides)
    flagged = [o for o in overrides if o.lstrip("+~").split("=")[0] in FLAG_SETTINGS]
    if flagged:
        parser.error(f"{flagged}: set these with --num-envs / --learning-starts (both sides), not as overrides")
    from torchdh.config import compose_config

    hours = int(compose_config(overrides, config_name="train").env.control_hours)
    sb3_frames = args.num_envs * hours if args.sb3_frames is None else args.sb3_frames
    ours(overrides, 2, 10, "lean")  # warm the caches (surrogate, baselines, weather) outside the timings
    runs: dict[str, list[dict]] = {"torchdh": [], "sb3": [], "torchdh_torchrl_loss": []}
    for r in range(args.repeats):
        runs["torchdh"].append(ours(overrides, args.num_envs, args.learning_starts, "lean"))
        print(f"[{r}] torchdh: {runs['torchdh'][-1]['fps']:.0f} frames/s", flush=True)
        runs["sb3"].append(sb3(overrides, sb3_frames, args.learning_starts))
        print(f"[{r}] sb3:     {runs['sb3'][-1]['fps']:.0f} frames/s", flush=True)
        if args.torchrl_loss:
            runs["torchdh_torchrl_loss"].append(ours(overrides, args.num_envs, args.learning_starts, "torchrl"))
            fps = runs["torchdh_torchrl_loss"][-1]["fps"]
            print(f"[{r}] torchdh (DQNLoss.forward): {fps:.0f} frames/s", flush=True)
    for v in runs.values():
        for run in v:
            run["updates_per_frame"] = run["updates"] / run["frames"]
    med = {k: statistics.median(x["fps"] for x in v) for k, v in runs.items() if v}
    report = {
        "machine": f"{platform.processor() or platform.machine()}, {torch.get_num_threads()} torch thread(s)",
        "num_envs": args.num_envs,
        "overrides": overrides,
        "median_fps": med,
        "updates_per_frame": {k: v[0]["updates_per_frame"] for k, v in runs.items() if v},
        "ratio_torchdh_over_sb3": med["torchdh"] / med["sb3"],
        "paper_schedule_minutes": {k: PAPER_FRAMES / v / 60 for k, v in med.items()},
        "runs": runs,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"\n| | frames/s (median of {args.repeats}) | paper schedule (564,900 frames) |\n|---|---|---|")
    for k, v in med.items():
        print(f"| {k} | {v:.0f} | {PAPER_FRAMES / v / 60:.1f} min |")
    density = ", ".join(f"{k} {v:.3f}" for k, v in report["updates_per_frame"].items())
    print(f"\nratio torchdh / sb3: {report['ratio_torchdh_over_sb3']:.2f}x at updates per frame {density}")
    print(f"(written to {args.out})")


if __name__ == "__main__":
    main()
