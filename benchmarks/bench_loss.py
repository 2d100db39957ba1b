"""DQN update speed: the lean update vs TorchRL's ``DQNLoss.forward`` path, with and without ``torch.compile``.

    python benchmarks/bench_loss.py                    # paper network (2 x 64), 32-sample batches
    python benchmarks/bench_loss.py --updates 2000 --repeats 5

One update = loss forward + backward + gradient clipping (10) + Adam step + the target-copy
schedule (every 200 updates), i.e. ``DQNAgent.update`` as the trainer calls it, on batches of
32 transitions with the multi-apartment shapes (observation 375 = 25 x 15, 13 actions),
drawn from a fixed pool (so the replay's cost is not timed). Variants:

- ``lean``: ``agent.loss_impl=lean`` (the default): the loss on plain tensors;
- ``torchrl``: ``agent.loss_impl=torchrl``: ``DQNLoss.forward`` on a TensorDict;
- ``torchrl+compile(loss)``: the same with ``torch.compile(DQNLoss)`` (forward and, through
  AOTAutograd, backward compiled; the optimiser step eager);
- ``torchrl+compile(update)``: the whole ``DQNAgent.update`` compiled (loss, backward, clip, Adam);
- ``lean+compile(update)``: the lean update compiled, for comparison.

Compile times are reported apart; a variant whose compile fails is reported with its error.
Times are medians of ``--repeats`` blocks, the variants interleaved, 1 torch thread. Writes ``outputs/bench_loss.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
import traceback
from pathlib import Path

import torch
from tensordict import TensorDict

ROOT = Path(__file__).resolve().parents[1]
OBS, K, BATCH = 375, 13, 32


def batches(n: int, seed: int = 0) -> list[TensorDict]:
    g = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(n):
        obs = torch.randn(BATCH, OBS, generator=g)
        out.append(
            TensorDict(
                {
                    "observation": obs,
                    "action": torch.nn.functional.one_hot(torch.randint(K, (BATCH,), generator=g), K),
                    "next": {
                        "observation": torch.randn(BATCH, OBS, generator=g),
                        "reward": -obs[:, :1].abs(),
                        "done": torch.zeros(BATCH, 1, dtype=torch.bool),
                        "terminated": torch.zeros(BATCH, 1, dtype=torch.bool),
                    },
                },
                [BATCH],
            )
        )
    return out


def make_agent(loss_impl: str):
    from torchdh.agents import DQNAgent
    from torchdh.agents.dqn import _td_to_tensors
    from torchdh.config import compose_config

    cfg = compose_config([f"agent.loss_impl={loss_impl}"], config_name="train")
    torch.manual_seed(0)
    agent = DQNAgent.build(cfg.agent, OBS, K, total_frames=10**6)
    return agent, _td_to_tensors


def variant(name: str, pool: list[TensorDict]):
    """(update function, its inputs) for the variant ``name``."""
    impl = "lean" if name.startswith("lean") else "torchrl"
    agent, to_tensors = make_agent(impl)
    inputs = [to_tensors(td) for td in pool] if impl == "lean" else pool
    if name == "torchrl+compile(loss)":
        agent.loss = torch.compile(agent.loss)
        return agent.update, inputs
    if name.endswith("compile(update)"):
        return torch.compile(agent.update), inputs
    return agent.update, inputs


def warm_up(update, inputs) -> float:
    """Seconds of the first 3 updates (compile + warm-up)."""
    start = time.perf_counter()
    for u in range(3):
        update(inputs[u % len(inputs)])
    return time.perf_counter() - start


def updates_per_second(update, inputs, n_updates: int) -> float:
    start = time.perf_counter()
    for u in range(n_updates):
        update(inputs[u % len(inputs)])
    return n_updates / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=1000, help="updates per timed block")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--variants",
        nargs="*",
        default=["lean", "torchrl", "torchrl+compile(loss)", "torchrl+compile(update)", "lean+compile(update)"],
    )
    parser.add_argument("--out", default=str(ROOT / "outputs" / "bench_loss.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    pool = batches(64)
    results: dict[str, dict] = {}
    ready = {}
    for name in args.variants:  # build and compile all first, then time them in interleaved blocks
        try:
            update, inputs = variant(name, pool)
            results[name] = {"first_3_updates_s": warm_up(update, inputs), "blocks": []}
            ready[name] = (update, inputs)
            print(f"{name}: ready (first 3 updates {results[name]['first_3_updates_s']:.1f} s)", flush=True)
        except Exception as err:  # a failed compile is a result too
            results[name] = {
                "error": f"{type(err).__name__}: {err}"[:2000],
                "traceback": traceback.format_exc()[-4000:],
            }
            print(f"{name}: FAILED {type(err).__name__}: {str(err)[:300]}", flush=True)
    for _ in range(args.repeats):  # a busy machine slows every variant alike
        for name, (update, inputs) in ready.items():
            results[name]["blocks"].append(updates_per_second(update, inputs, args.updates))
    for name in ready:
        results[name]["updates_per_s"] = statistics.median(results[name]["blocks"])
    report = {
        "machine": f"{platform.processor() or platform.machine()}, 1 torch thread, torch {torch.__version__}",
        "batch": BATCH,
        "observation": OBS,
        "actions": K,
        "network": [64, 64],
        "results": results,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    lean = results.get("lean", {}).get("updates_per_s")
    print(
        f"\n| update (batch {BATCH}, 2 x 64) | updates/s (median of {args.repeats} x {args.updates}) "
        "| vs lean | first 3 updates |"
    )
    print("|---|---|---|---|")
    for name, r in results.items():
        if "error" in r:
            print(f"| {name} | failed: {r['error'][:80]} | | |")
        else:
            ratio = f"{r['updates_per_s'] / lean:.2f}x" if lean else ""
            print(f"| {name} | {r['updates_per_s']:,.0f} | {ratio} | {r['first_3_updates_s']:.1f} s |")
    print(f"\nwritten to {args.out}")


if __name__ == "__main__":
    main()
