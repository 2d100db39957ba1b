"""Replay memory and sample time: torchdh's FrameReplayBuffer vs TorchRL's
``TensorDictReplayBuffer(LazyTensorStorage)`` holding the stacked observations, at the paper's shapes.

    python benchmarks/bench_replay.py                          # 564,900 transitions (the paper's run)
    python benchmarks/bench_replay.py --capacity 100000 --repeats 3

Shapes (paper, multi-apartment state): B = 20 seasons in lock step, episodes of 1,883 steps,
observation = 25 frames (24 past hours + now) of F = 15 features (375 floats), 13 actions.
Both buffers are filled with the same transitions (the frames of a random walk, so that the
observation of step s really is frames s-24..s); a check asserts that both return the same
transitions for the same indices. Timed: a draw of 32 (one update's batch) and of 640 (the
trainer's draw for one collector batch of 20 frames: 20 updates x 32), as a TensorDict
(``sample``: DQNLoss's keys) and, for ours, as the tensors the lean update reads
(``sample_tensors``). Times are medians over ``--repeats`` blocks of ``--iters`` draws, with
``torch.set_num_threads(1)`` as in training. Writes ``outputs/bench_replay.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import torch
from tensordict import TensorDict
from tqdm.auto import tqdm

ROOT = Path(__file__).resolve().parents[1]
B, H, F, K, EPISODE = 20, 24, 15, 13, 1883


def episode_chunks(n_transitions: int, chunk: int = 100, seed: int = 0):
    """Collector-like batches [B, T]: observation / next observation / action / reward / flags / step."""
    g = torch.Generator().manual_seed(seed)
    written = 0
    while written < n_transitions:
        walk = torch.randn(B, H + EPISODE + 1, F, generator=g).cumsum(1) * 0.1  # warm-up + episode + next
        for s0 in range(0, EPISODE, chunk):
            T = min(chunk, EPISODE - s0, (n_transitions - written) // B)
            if T <= 0:
                return
            steps = torch.arange(s0, s0 + T)
            window = steps[:, None] + torch.arange(H + 1)  # frames of step s: walk[s .. s + H]
            obs = walk[:, window].reshape(B, T, -1)
            next_obs = walk[:, window + 1].reshape(B, T, -1)
            last = (steps == EPISODE - 1).expand(B, T).unsqueeze(-1)
            data = TensorDict(
                {
                    "observation": obs,
                    "action": torch.nn.functional.one_hot(torch.randint(K, (B, T), generator=g), K),
                    "next": TensorDict(
                        {
                            "observation": next_obs,
                            "reward": torch.randn(B, T, 1, generator=g),
                            "done": last,
                            "terminated": torch.zeros_like(last),
                        },
                        [B, T],
                    ),
                },
                [B, T],
            )
            yield data, steps.expand(B, T)
            written += B * T


def tensor_bytes(td: TensorDict) -> int:
    return sum(t.numel() * t.element_size() for t in td.values(True, True))


def timed(fn, iters: int, repeats: int) -> float:
    """Median microseconds per call."""
    fn()
    blocks = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(iters):
            fn()
        blocks.append((time.perf_counter() - start) / iters * 1e6)
    return statistics.median(blocks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--capacity", type=int, default=300 * EPISODE, help="transitions (paper run: 564,900)")
    parser.add_argument("--iters", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", default=str(ROOT / "outputs" / "bench_replay.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchdh.agents import FrameReplayBuffer

    capacity = args.capacity - args.capacity % B
    ours = FrameReplayBuffer(capacity, n_envs=B, frame_dim=F, history=H, n_actions=K, min_episode_steps=EPISODE)
    theirs = TensorDictReplayBuffer(storage=LazyTensorStorage(capacity))
    for data, steps in tqdm(episode_chunks(capacity), total=capacity // (B * 100) + 1, desc="fill", unit="chunk"):
        ours.extend(data, steps)
        theirs.extend(data.transpose(0, 1).reshape(-1))  # time-major, like ours
    assert len(ours) == len(theirs) == capacity
    # the same transitions at the same (global) indices
    check = torch.randint(capacity, (2000,))
    mine, stored = ours.gather(check), theirs.storage[check]
    for key in ("observation", ("next", "observation"), ("next", "reward"), ("next", "done")):
        assert torch.equal(mine[key], stored[key].to(mine[key].dtype)), key
    assert torch.equal(mine["action"], stored["action"].long())

    ours_bytes = ours.nbytes
    theirs_bytes = tensor_bytes(theirs.storage._storage)
    results = {"capacity": capacity, "bytes": {"torchdh_frame": ours_bytes, "torchrl_lazy_tensor": theirs_bytes}}
    times = {}
    for n in (32, 640):
        times[f"torchdh.sample_tensors({n})"] = timed(lambda n=n: ours.sample_tensors(n), args.iters, args.repeats)
        times[f"torchdh.sample({n})"] = timed(lambda n=n: ours.sample(n), args.iters, args.repeats)
        times[f"torchrl.sample({n})"] = timed(lambda n=n: theirs.sample(n), args.iters, args.repeats)
    results["sample_us"] = times
    results["machine"] = f"{platform.processor() or platform.machine()}, 1 torch thread, torch {torch.__version__}"
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")

    mb = 2**20
    print(f"\n{capacity:,} transitions (B={B}, H={H}, F={F}, K={K})")
    print("| buffer | memory | per transition |\n|---|---|---|")
    print(f"| FrameReplayBuffer (torchdh) | {ours_bytes / mb:,.0f} MiB | {ours_bytes / capacity:.0f} B |")
    print(
        f"| TensorDictReplayBuffer(LazyTensorStorage) | {theirs_bytes / mb:,.0f} MiB "
        f"| {theirs_bytes / capacity:.0f} B |"
    )
    print(f"\n| draw | time (us, median of {args.repeats} x {args.iters}) |\n|---|---|")
    for name, us in times.items():
        print(f"| {name} | {us:,.0f} |")
    print(f"\nwritten to {args.out}")


if __name__ == "__main__":
    main()
