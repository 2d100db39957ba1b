"""One DQN gradient update for K seeds: the single-seed DQNAgent vs StackedDQN, eager vs compiled.

    python benchmarks/bench_update.py --seeds 1,2,4,8 --json outputs/bench_update.json
    python benchmarks/bench_update.py --seeds 4 --compile     # also the compiled stacked update (train.compile)
    python benchmarks/bench_update.py --seeds 1 --actor-critic  # also DDPG / TD3: lean vs TorchRL's loss
    python benchmarks/bench_update.py --run --repeats 3 env.control_hours=500   # whole training runs, K = 1

The paper's network (375 -> 64 -> 64 -> 13, ReLU), batch 32, Huber loss, clipping at 10, fused
Adam: the update ``train.py`` runs once per frame. Timed on random batches (the replay is not
part of it) with ``torch.set_num_threads(1)``, the fastest of ``--repeats`` blocks of ``--iters``
updates. Reported per K: microseconds per update (all K seeds), per seed-update, and the time of
its matrix products alone (forward online and target, backward), which is the floor that stacking
cannot remove, and that arithmetic's time at
this core's peak (the update's FLOPs, counted by ``torch.utils.flop_counter``, over a 512^3
sgemm's GFLOP/s): no kernel does K seeds' products faster. K = 1 runs
``DQNAgent.update`` (and, as ``us_per_update_stacked``, the K = 1 stacked update); K > 1
``StackedDQN.update``.

``--actor-critic``: one update of ``agent=ddpg`` and ``agent=td3`` (actor and critic 375 -> 64 ->
64 -> 1, batch 64, the configs' defaults; TD3's actor every second update), through the lean
path and through TorchRL's ``DDPGLoss`` / ``TD3Loss`` methods and ``SoftUpdate``
(``agent.loss_impl=torchrl``); and the target update alone, ``SoftUpdate.step()`` against the
lean path's one ``torchdh.fastpaths.lerp_`` (``torch._foreach_lerp_``) over the same tensors.

``--run``: whole short training runs of one seed (``python train.py``'s loop: collector, env, replay,
updates; set-up excluded, a compile included) with each update path: ``eager`` (``DQNAgent.update``,
autograd: the default), ``stacked`` (``StackedDQN`` at K = 1, autograd: what ``train.seeds`` runs) and
``compiled`` (``train.compile=true``). Each run in a fresh process on one thread, the three
alternating ``--repeats`` times; reported: the median frames/s of each (whole run, and the last round:
with two rounds or more, the steady state without the compile) and its ratio to ``eager``. Trailing
arguments are Hydra overrides of ``conf/train.yaml`` (default: two rounds of ``train.num_envs`` seasons).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
OBS, ACTIONS, BATCH = 375, 13, 32


def _learner(n_seeds: int, compiled: bool, stacked: bool = False):
    from torchdh.agents import DQNAgent, StackedDQN
    from torchdh.config import compose_config

    cfg = compose_config([], config_name="train")
    agents = []
    for seed in range(n_seeds):
        torch.manual_seed(seed)
        agents.append(DQNAgent.build(cfg.agent, OBS, ACTIONS, 10**6, seed=seed))
    if n_seeds == 1 and not (compiled or stacked):
        return agents[0]
    return StackedDQN(agents, list(range(n_seeds)), compile=compiled)


def _batch(n_seeds: int, stacked: bool) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(0)
    shape = (n_seeds, BATCH) if stacked else (BATCH,)
    return (
        torch.randn(*shape, OBS, generator=g),
        torch.randint(ACTIONS, (*shape, 1), generator=g),
        torch.randn(*shape, 1, generator=g),
        torch.randn(*shape, OBS, generator=g),
        torch.rand(*shape, 1, generator=g) < 0.1,
    )


def _time_update(learner, batch, iters: int, repeats: int) -> float:
    return _time(lambda: learner.update(batch), iters, repeats)


def _time(fn, iters: int, repeats: int) -> float:
    for _ in range(20):
        fn()
    blocks = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(iters):
            fn()
        blocks.append((time.perf_counter() - start) / iters)
    return min(blocks) * 1e6  # the fastest block: a busy machine only adds time


def update_flops(agent_cfg, obs_dim: int, n_actions: int) -> int:
    """Floating-point operations of one seed's DQN update (matrix products: forward online and
    target, the backward), counted by ``torch.utils.flop_counter`` on the stacked
    update with K = 1 of this agent config (network, batch size, double DQN; ``agent.loss_impl``
    does not change the products, so the count uses the lean loss the stacked path needs)."""
    from omegaconf import OmegaConf
    from torch.utils.flop_counter import FlopCounterMode

    from torchdh.agents import DQNAgent, StackedDQN

    agent_cfg = OmegaConf.merge(agent_cfg, {"loss_impl": "lean"})
    learner = StackedDQN([DQNAgent.build(agent_cfg, obs_dim, n_actions, 10**3, seed=0)], [0])
    n = int(agent_cfg.batch_size)
    batch = (
        torch.zeros(1, n, obs_dim),
        torch.zeros(1, n, 1, dtype=torch.long),
        torch.zeros(1, n, 1),
        torch.zeros(1, n, obs_dim),
        torch.zeros(1, n, 1, dtype=torch.bool),
    )
    with FlopCounterMode(display=False) as counter:
        learner.update(batch)
    return int(counter.get_total_flops())


def core_gflops(size: int = 512, iters: int = 20, repeats: int = 5) -> float:
    """This core's float32 matrix-product throughput (GFLOP/s): the fastest block of ``size``^3
    products on the current thread count. A large product runs near the core's peak, so
    ``flops / core_gflops`` is a lower bound on any kernel's time for that arithmetic."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    return 2 * size**3 / _time(lambda: a @ b, iters, repeats) / 1e3


def _matmul_floor(n_seeds: int, iters: int, repeats: int) -> float:
    """The update's matrix products alone: 3 layers forward (online, target), backward of the online."""
    from torchdh.agents.stacked import stacked_q_values

    sizes = [(OBS, 64), (64, 64), (64, ACTIONS)]
    online = [t for i, o in sizes for t in (torch.randn(n_seeds, i, o) * 0.05, torch.zeros(n_seeds, o))]
    online = [t.requires_grad_() for t in online]
    target = [t.detach().clone() for t in online]
    x, _, _, x_next, _ = _batch(n_seeds, True)

    def products() -> None:
        with torch.no_grad():
            stacked_q_values(x_next, target, torch.relu)
        out = stacked_q_values(x, online, torch.relu)
        torch.autograd.grad(out.sum(), online)

    return _time(products, iters, repeats)


def _actor_critic_rows(iters: int, repeats: int) -> dict[str, dict[str, float]]:
    from tensordict import TensorDict
    from torchrl.data import Bounded

    from torchdh import fastpaths
    from torchdh.agents import ActorCriticAgent
    from torchdh.config import compose_config

    g = torch.Generator().manual_seed(0)
    n = 64
    batch = TensorDict(
        {
            "observation": torch.randn(n, OBS, generator=g),
            "action": torch.rand(n, 1, generator=g) * 6 - 3,
            "next": TensorDict(
                {
                    "observation": torch.randn(n, OBS, generator=g),
                    "reward": -torch.rand(n, 1, generator=g) * 10,
                    "done": torch.zeros(n, 1, dtype=torch.bool),
                    "terminated": torch.zeros(n, 1, dtype=torch.bool),
                },
                [n],
            ),
        },
        [n],
    )
    rows = {}
    for algorithm in ("ddpg", "td3"):
        row = {}
        for impl in ("lean", "torchrl"):
            agent_cfg = compose_config([f"agent={algorithm}", f"agent.loss_impl={impl}"], config_name="train").agent
            torch.manual_seed(0)
            agent = ActorCriticAgent.build(agent_cfg, OBS, Bounded(-3.0, 3.0, shape=(1,)), 10**6)
            row[f"us_per_update_{impl}"] = _time(lambda a=agent: a.update(batch.clone()), iters, repeats)
        targets, sources = agent._actor_target + agent._critic_target, agent._actor + agent._critic
        weight = 1 - agent.target_updater.eps

        def lerp(targets=targets, sources=sources, weight=weight) -> None:
            fastpaths.lerp_(targets, sources, weight)

        row["us_soft_update_torchrl"] = _time(agent.target_updater.step, iters, repeats)
        row["us_soft_update_lean"] = _time(lerp, iters, repeats)
        rows[algorithm] = {key: round(v, 1) for key, v in row.items()}
        print(
            f"{algorithm}: {row['us_per_update_lean']:.0f} us per update (lean), "
            f"{row['us_per_update_torchrl']:.0f} through TorchRL's loss methods; target update "
            f"{row['us_soft_update_lean']:.0f} us (lean) vs {row['us_soft_update_torchrl']:.0f} (SoftUpdate.step)",
            flush=True,
        )
    return rows


RUN_VARIANTS = ("eager", "stacked", "compiled")


def run_worker(variant: str, overrides: list[str]) -> dict:
    """One seed's training run with the ``variant`` update (``RUN_VARIANTS``): frames/s and updates."""
    import tempfile

    from torchdh.agents import TrainSettings, train_seeds
    from torchdh.artifacts import prepare
    from torchdh.config import compose_config

    torch.set_num_threads(1)
    probe = compose_config(overrides, config_name="train")
    extra = ["train.compile=true"] if variant == "compiled" else []
    episodes = (
        []
        if any(o.startswith("train.episodes=") for o in overrides)
        else [f"train.episodes={2 * probe.train.num_envs}"]
    )
    cfg = compose_config([*episodes, *overrides, *extra, "progress=false"], config_name="train")
    artifacts = prepare(cfg, backends=[str(cfg.train.model)], progress=False).env
    with tempfile.TemporaryDirectory() as tmp:
        (result,) = train_seeds(
            TrainSettings.from_config(cfg), tmp, artifacts, [int(cfg.seed)], progress=False, stacked=variant != "eager"
        )
    return {
        "frames_per_second": round(result.frames / result.seconds, 1),
        "last_round_frames_per_second": round(float(result.log[-1]["frames_per_second"]), 1),
        "frames": result.frames,
        "updates": result.agent.updates,
        "seconds": round(result.seconds, 2),
    }


def compare_runs(repeats: int, overrides: list[str]) -> dict:
    """``RUN_VARIANTS`` alternating ``repeats`` times, each run a fresh process; the medians and ratios."""
    runs: dict[str, list[dict]] = {v: [] for v in RUN_VARIANTS}
    for repeat in range(repeats):
        for variant in RUN_VARIANTS:
            cmd = [sys.executable, __file__, "--run-worker", variant, *overrides]
            proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=dict(os.environ))
            if proc.returncode:
                raise SystemExit(f"{variant} failed:\n{proc.stderr[-3000:]}")
            run = json.loads(proc.stdout.strip().splitlines()[-1])
            runs[variant].append(run)
            print(f"[{repeat}] {variant}: {run['frames_per_second']:,.0f} frames/s (last round "
                  f"{run['last_round_frames_per_second']:,.0f}), {run['updates']} updates", flush=True)  # fmt: skip
    out: dict = {"runs": runs, "repeats": repeats, "overrides": overrides}
    for key in ("frames_per_second", "last_round_frames_per_second"):
        median = {v: statistics.median(r[key] for r in rs) for v, rs in runs.items()}
        out[key] = median
        out[f"{key}_vs_eager"] = {v: round(m / median["eager"], 3) for v, m in median.items()}
        print(f"median {key}: " + ", ".join(f"{v} {m:,.0f} ({m / median['eager']:.2f}x)" for v, m in median.items()))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="1,2,4,8")
    parser.add_argument("--iters", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--compile", action="store_true", help="also time the compiled stacked update (train.compile)")
    parser.add_argument("--actor-critic", action="store_true", help="also time the DDPG / TD3 updates")
    parser.add_argument("--run", action="store_true", help="whole training runs of one seed per update path")
    parser.add_argument("--run-worker", choices=RUN_VARIANTS, help=argparse.SUPPRESS)
    parser.add_argument("--json", default=str(ROOT / "outputs" / "bench_update.json"))
    parser.add_argument("overrides", nargs="*", help="with --run: Hydra overrides of conf/train.yaml")
    args = parser.parse_args()
    if args.run_worker:
        print(json.dumps(run_worker(args.run_worker, args.overrides)))
        return
    if args.run:
        out = compare_runs(args.repeats, args.overrides)
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=2))
        print(f"wrote {path}")
        return
    torch.set_num_threads(1)
    rows = {}
    from torchdh.config import compose_config

    flops = update_flops(compose_config([], config_name="train").agent, OBS, ACTIONS)
    gflops = core_gflops()
    print(
        f"one seed's update: {flops / 1e6:.2f} MFLOP of matrix products; this core: {gflops:.1f} GFLOP/s "
        f"(512^3 sgemm) -> at least {flops / gflops / 1e3:.0f} us of arithmetic per seed-update",
        flush=True,
    )
    for k in (int(x) for x in args.seeds.split(",")):
        learner, batch = _learner(k, False), _batch(k, k > 1)
        row = {"us_per_update": _time_update(learner, batch, args.iters, args.repeats)}
        row["us_per_seed_update"] = row["us_per_update"] / k
        stacked, stacked_batch = _learner(k, False, stacked=True), _batch(k, True)
        if k == 1:  # train.py's K = 1 is DQNAgent.update; the stacked path is what train.compile builds on
            row["us_per_update_stacked"] = _time_update(stacked, stacked_batch, args.iters, args.repeats)
        row["us_matmul_floor"] = _matmul_floor(k, args.iters, args.repeats)
        row["us_arithmetic"] = k * flops / gflops / 1e3  # the products at the core's peak: no kernel does better
        if args.compile:
            compiled = _learner(k, True)
            start = time.perf_counter()
            compiled.update(stacked_batch)
            row["compile_seconds"] = time.perf_counter() - start
            row["us_per_update_compiled"] = _time_update(compiled, stacked_batch, args.iters, args.repeats)
        rows[str(k)] = {key: round(v, 1) for key, v in row.items()}
        extra = f", compiled {rows[str(k)]['us_per_update_compiled']:.0f} us" if args.compile else ""
        print(
            f"K={k}: {row['us_per_update']:.0f} us per update ({row['us_per_seed_update']:.0f} per seed; "
            f"matrix products alone {row['us_matmul_floor']:.0f}, their arithmetic at the core's peak "
            f"{row['us_arithmetic']:.0f}){extra}",
            flush=True,
        )
    out = {
        "updates": rows,
        "threads": 1,
        "flops_per_seed_update": flops,
        "core_gflops": round(gflops, 1),
    }
    if args.actor_critic:
        out["actor_critic"] = _actor_critic_rows(args.iters, args.repeats)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
