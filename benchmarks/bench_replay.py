"""Replay memory, add and sample time at the paper's run: torchdh's FrameReplayBuffer against TorchRL's fair
alternative, single frames + ``CatFrames`` as a replay-buffer transform + ``SliceSampler``.

    python benchmarks/bench_replay.py                  # the paper's run: 300 seasons x 1,883 h = 564,900 transitions
    python benchmarks/bench_replay.py --stacked        # also the stacked-observation buffer (the old comparison)
    python benchmarks/bench_replay.py --episodes 40 --episode-steps 200 --calls 50   # a quick look

Shapes (paper, multi-apartment state): B = 20 seasons stepping together (``train.num_envs``), episodes of 1,883
controlled hours (``env.control_hours``), 300 episodes (``train.episodes``: 15 rounds of 20), observation = 25 frames
(History: 24 past hours + now) of F = 15 features (375 floats), 13 actions; the replay holds the whole run
(``agent.buffer_size`` 1e6 is capped at the run's frames, so it never wraps).

The two buffers, filled with the same transitions (the frames of a random walk, so that the observation of step s
really is frames s..s+24, the first 24 of step 0 being the episode's warm-up hours, as History builds it):

- ``torchdh``: ``FrameReplayBuffer`` (what train.py uses): per transition the newest frame of the observation and of
  the next one, a uint8 action, reward, flags, the step and the episode's slot; the H warm-up frames of each episode
  in a prefix store; a sample re-stacks the H + 1 (and next) frames in one gather.
- ``torchrl``: ``ReplayBuffer(LazyTensorStorage(ndim=2))``, a ``[rows, B]`` storage of single frames (``frame``,
  ``("next", "frame")``) with the collector's action (one-hot int64), reward, done, terminated, one column per
  env, each column its episodes back to back; the sampler and transform from ``CatFrames(N=25, in_keys=["frame"],
  out_keys=["observation"]).make_rb_transform_and_sampler``: ``SliceSampler(slice_len=25, end_key=("next",
  "done"), cache_values=True)`` draws 25-row slices, CatFrames stacks ``observation`` and ``("next",
  "observation")`` over each and the last row of each slice is the sample. History's warm-up frames (not
  CatFrames' "same" padding) are kept by writing each episode's 24 warm-up frames as rows of their own before its
  step 0 (they can only end a slice's first 24 rows, never be a sample), so a slice of 25 rows ending at step s is
  exactly step s's observation, for every s >= 0. ``TensorDictReplayBuffer`` cannot take this transform (it
  fails to write the 25 x 32 slice indices into the 32-row sample), hence ``ReplayBuffer``.
- ``torchrl_tuned``: the same storage and slices, one CatFrames per key (the recipe's single CatFrames over both
  keys rebuilds the next stack from the first with boolean masks over every window of every slice, 5-10x slower).
- ``--stacked``: ``TensorDictReplayBuffer(LazyTensorStorage)`` of the stacked observations (the straw man of the
  old 73 vs 1,680 MiB claim).

A check asserts that, for TorchRL's sampled transitions, both buffers return the same observation, next
observation, action, reward, done and terminated, and that both equal the environment's stacked observation
(History's frames of the walk, warm-up frames included). Timed, interleaved in one process, 1 torch thread (as
training), each call on its own (medians over ``--calls`` calls):

- add: one collector batch ([B, 1], 20 frames, what the trainer adds per step) over the last round of 1,883
  steps (the earlier rounds are written in chunks of 100 steps, untimed); the round's total is their sum;
- a draw of 32 (one update's batch) and of 640 (the trainer's draw per collector batch: B = 20 updates x 32), as a
  TensorDict with DQNLoss's keys (``sample``) and, for ours, as the tensors the lean update reads
  (``sample_tensors``); TorchRL with its boundary cache warm, and (tuned) with ``cache_values=False``, the
  sampler's default, which finds the episodes' boundaries in the whole storage at every draw;
- the training step's draw: ``sample(640)`` right after an add (every ``--cycle-every`` steps of the last round),
  where TorchRL's boundary cache has just been invalidated (tuned only: a second TorchRL draw would find the
  boundaries cached).

Also the share of the draws that fall in the episodes in progress (SliceSampler draws an episode uniformly, then a
slice in it, so a short episode in progress weighs as much as a whole one; ours draws transitions uniformly).
Writes ``outputs/bench_replay.json``.
"""

from __future__ import annotations

import argparse
import atexit
import json
import math
import platform
import shutil
import statistics
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import torch
import torch.nn.functional as F_
from tensordict import TensorDict, TensorDictBase

ROOT = Path(__file__).resolve().parents[1]
H, F, K = 24, 15, 13  # History's past hours, features per frame, actions (multi-apartment env)
NUM_ENVS, EPISODE, EPISODES, BATCH = 20, 1883, 300, 32
CHUNK = 100  # steps per untimed fill chunk
CHECKED_KEYS = ("observation", "action", ("next", "observation"), ("next", "reward"), ("next", "done"))


def round_data(rnd: int, n_envs: int, steps: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Round ``rnd``'s seasons: the walk's frames [B, H + T + 1, F] (frames 0..H-1: the warm-up hours; step s sees
    frames s..s+H, its next observation s+1..s+H+1), the action index [B, T] and the reward [B, T]."""
    g = torch.Generator().manual_seed(seed * 100_003 + rnd)
    walk = torch.randn(n_envs, H + steps + 1, F, generator=g).cumsum(1) * 0.1
    return walk, torch.randint(K, (n_envs, steps), generator=g), torch.randn(n_envs, steps, generator=g)


def collector_batch(round_: tuple[torch.Tensor, ...], s0: int, T: int) -> tuple[TensorDict, torch.Tensor]:
    """Steps s0..s0+T-1 of every env as the collector hands them to the trainer ([B, T], stacked observations), and
    each row's step in its episode."""
    walk, action, reward = round_
    n_envs, steps = action.shape
    s = torch.arange(s0, s0 + T)
    window = s[:, None] + torch.arange(H + 1)
    last = (s == steps - 1).expand(n_envs, T).unsqueeze(-1)
    data = TensorDict(
        {
            "observation": walk[:, window].reshape(n_envs, T, -1),
            "action": F_.one_hot(action[:, s0 : s0 + T], K),
            "next": TensorDict(
                {
                    "observation": walk[:, window + 1].reshape(n_envs, T, -1),
                    "reward": reward[:, s0 : s0 + T, None],
                    "done": last,
                    "terminated": torch.zeros_like(last),
                },
                [n_envs, T],
            ),
        },
        [n_envs, T],
    )
    return data, s.expand(n_envs, T)


def single_frames(data: TensorDictBase, steps: torch.Tensor) -> TensorDict:
    """The collector batch [B, T] as TorchRL's rows: the newest frame of ``observation`` and of the next one, the
    action, reward and flags. An episode start (the envs step in lock step: all of them at once, at t = 0) is
    preceded by its H warm-up frames (from the reset observation), rows of their own: zero action and reward, not
    done, each one's next frame the one after it."""
    obs, next_obs = data["observation"], data["next", "observation"]
    rows = TensorDict(
        {
            "frame": obs[..., -F:],
            "action": data["action"],
            "next": TensorDict(
                {
                    "frame": next_obs[..., -F:],
                    "reward": data["next", "reward"],
                    "done": data["next", "done"],
                    "terminated": data["next", "terminated"],
                },
                data.batch_size,
            ),
        },
        data.batch_size,
    )
    starts = steps == 0
    if not bool(starts.any()):
        return rows
    if not bool(starts[:, 0].all()) or bool(starts[:, 1:].any()):
        raise ValueError("this layout needs the envs in lock step, episodes starting at the batch's first step")
    n = obs.shape[0]
    past = obs[:, 0, : H * F].reshape(n, H, F)
    done = torch.zeros(n, H, 1, dtype=torch.bool)
    warm = TensorDict(
        {
            "frame": past,
            "action": torch.zeros(n, H, K, dtype=data["action"].dtype),
            "next": TensorDict(
                {
                    "frame": torch.cat([past[:, 1:], obs[:, :1, -F:]], 1),
                    "reward": torch.zeros(n, H, 1),
                    "done": done,
                    "terminated": done.clone(),
                },
                [n, H],
            ),
        },
        [n, H],
    )
    return torch.cat([warm, rows], 1)


def torchrl_buffer(n_rows: int, n_envs: int, memmap: bool):
    """TorchRL's recipe: CatFrames' replay transform and SliceSampler over a [rows, B] single-frame storage."""
    from torchrl.data import LazyMemmapStorage, LazyTensorStorage, ReplayBuffer
    from torchrl.envs import CatFrames

    cat = CatFrames(N=H + 1, dim=-1, in_keys=["frame"], out_keys=["observation"], done_key="done", reset_key="_reset")
    transform, sampler = cat.make_rb_transform_and_sampler(
        BATCH, end_key=("next", "done"), truncated_key=None, init_key=None, cache_values=True
    )
    if memmap:
        scratch = tempfile.mkdtemp(prefix="bench_replay_")
        atexit.register(shutil.rmtree, scratch, ignore_errors=True)
        storage = LazyMemmapStorage(n_rows * n_envs, ndim=2, scratch_dir=scratch)
    else:
        storage = LazyTensorStorage(n_rows * n_envs, ndim=2)
    return ReplayBuffer(storage=storage, sampler=sampler, transform=transform)


def torchrl_tuned(storage):
    """The same storage and slices with one CatFrames per key: CatFrames given ``frame`` and ``("next", "frame")``
    together (the recipe) rebuilds the next stack from the first one with boolean masks over every window of every
    slice; apart, each is one unfold (the same samples here, as a slice never crosses an episode)."""
    from torchrl.data import ReplayBuffer, SliceSampler
    from torchrl.envs import CatFrames, Compose

    N = H + 1
    sampler = SliceSampler(slice_len=N, end_key=("next", "done"), truncated_key=None, init_key=None, cache_values=True)
    sampler._batch_size_multiplier = N  # as make_rb_transform_and_sampler: sample(n) draws n slices
    frames = {"dim": -1, "done_key": "done", "reset_key": "_reset"}
    transform = Compose(
        lambda td: td.reshape(-1, N),
        CatFrames(N, in_keys=["frame"], out_keys=["observation"], **frames),
        CatFrames(N, in_keys=[("next", "frame")], out_keys=[("next", "observation")], **frames),
        lambda td: td[:, -1],
    )
    return ReplayBuffer(storage=storage, sampler=sampler, transform=transform)


def bytes_by_key(td: TensorDictBase) -> dict[str, int]:
    keys = td.keys(True, True)
    return {"/".join((k,) if isinstance(k, str) else k): td.get(k).numel() * td.get(k).element_size() for k in keys}


def ours_bytes_by_key(ours) -> dict[str, int]:
    names = ("frame", "next_frame", "prefix", "action", "reward", "done", "terminated", "step", "slot")
    out = {k: getattr(ours, k).numel() * getattr(ours, k).element_size() for k in names}
    assert sum(out.values()) == ours.nbytes, (out, ours.nbytes)
    return out


def stats(us: list[float]) -> dict[str, float]:
    q = statistics.quantiles(us, n=4) if len(us) > 1 else [us[0]] * 3
    return {"median": round(statistics.median(us), 1), "p25": round(q[0], 1), "p75": round(q[2], 1), "n": len(us)}


def interleaved(fns: dict[str, Callable[[], object]], calls: int) -> dict[str, list[float]]:
    """Microseconds of each call: the functions take turns call by call, in a rotating order."""
    names = list(fns)
    for name in names:  # warm-up
        fns[name]()
    out: dict[str, list[float]] = {name: [] for name in names}
    for i in range(calls):
        r = i % len(names)
        for name in names[r:] + names[:r]:
            start = time.perf_counter()
            fns[name]()
            out[name].append((time.perf_counter() - start) * 1e6)
    return out


def check_same(ours, torchrl: dict, stacked, n_envs: int, steps: int, n: int, seed: int) -> dict[str, int]:
    """Each TorchRL buffer's sampled transitions: the same as ours (and the stacked buffer's) for the same
    transitions, and equal to History's observation of the walk (warm-up frames included)."""
    checked = {"transitions": 0, "within_warmup": 0, "episode_ends": 0}
    for theirs in torchrl.values():
        sample, info = theirs.sample(n, return_info=True)
        row, col = (i.reshape(n, H + 1)[:, -1] for i in info["index"])  # each slice's last row is the sample
        rnd, s = row // (H + steps), row % (H + steps) - H
        assert bool((s >= 0).all()), "a sample ended on a warm-up row"
        g = (rnd * steps + s) * n_envs + col  # ours: time-major global write index
        mine = _check_ours(ours, g, rnd, col, s, stacked, n_envs, steps, seed)
        for key in (*CHECKED_KEYS, ("next", "terminated")):
            assert torch.equal(mine[key], sample[key]), key
        checked["transitions"] += n
        checked["within_warmup"] += int((s < H).sum())
        checked["episode_ends"] += int((s == steps - 1).sum())
    return checked


def _check_ours(ours, g, rnd, col, s, stacked, n_envs: int, steps: int, seed: int) -> TensorDict:
    mine = ours.gather(g)
    if stacked is not None:
        straw = stacked.storage[g]
        for key in CHECKED_KEYS:
            assert torch.equal(mine[key], straw[key].to(mine[key].dtype)), key
    window = torch.arange(H + 1)
    for r in rnd.unique().tolist():
        walk, action, reward = round_data(r, n_envs, steps, seed)
        m = rnd == r
        b, t = col[m], s[m]
        assert torch.equal(mine["observation"][m], walk[b[:, None], t[:, None] + window].flatten(1))
        assert torch.equal(mine["next", "observation"][m], walk[b[:, None], t[:, None] + window + 1].flatten(1))
        assert torch.equal(mine["action"][m], F_.one_hot(action[b, t], K))
        assert torch.equal(mine["next", "reward"][m], reward[b, t, None])
    return mine


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=EPISODES, help="rounded up to whole rounds of --num-envs")
    parser.add_argument("--episode-steps", type=int, default=EPISODE, help="controlled hours per episode")
    parser.add_argument("--num-envs", type=int, default=NUM_ENVS)
    parser.add_argument("--calls", type=int, default=300, help="timed calls of each draw of 32 (of 640: a tenth)")
    parser.add_argument("--cycle-every", type=int, default=20, help="an add + the draw of 640 timed every N steps")
    parser.add_argument("--check", type=int, default=2000, help="transitions compared between the buffers")
    parser.add_argument("--memmap", action="store_true", help="TorchRL's LazyMemmapStorage in place of LazyTensor")
    parser.add_argument("--stacked", action="store_true", help="also the stacked-observation buffer (1.7 GB)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", "--out", dest="json", default=str(ROOT / "outputs" / "bench_replay.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    warnings.filterwarnings("ignore", message="The last dimension of the tensordict should be marked as 'time'")
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchdh.agents import FrameReplayBuffer

    B, T = args.num_envs, args.episode_steps
    big = B * BATCH  # the trainer's draw per collector batch of B frames (1 update per frame): 640
    rounds = math.ceil(args.episodes / B)
    capacity = rounds * B * T
    ours = FrameReplayBuffer(capacity, n_envs=B, frame_dim=F, history=H, n_actions=K, min_episode_steps=T)
    theirs = torchrl_buffer(rounds * (H + T), B, args.memmap)
    stacked = TensorDictReplayBuffer(storage=LazyTensorStorage(capacity)) if args.stacked else None

    def add_stacked(data: TensorDict) -> None:
        if stacked is not None:
            stacked.extend(data.transpose(0, 1).reshape(-1))  # time-major, like ours

    fill_start = time.perf_counter()
    for rnd in range(rounds - 1):  # untimed, in chunks
        round_ = round_data(rnd, B, T, args.seed)
        for s0 in range(0, T, CHUNK):
            data, steps = collector_batch(round_, s0, min(CHUNK, T - s0))
            ours.extend(data, steps)
            theirs.extend(single_frames(data, steps))
            add_stacked(data)
    fill_s = time.perf_counter() - fill_start

    tuned = torchrl_tuned(theirs.storage)
    torchrl = {"torchrl": theirs, "torchrl_tuned": tuned}

    # the last round, step by step as the trainer adds it; every --cycle-every steps, the draw that follows
    add = {"torchdh.extend": [], "torchrl.extend": [], "torchrl.single_frames": [], "stacked.extend": []}
    cycle = {f"torchdh.sample_tensors({big})": [], f"torchdh.sample({big})": [], f"torchrl_tuned.sample({big})": []}
    share = {"torchdh": [], "torchrl": [], "uniform": []}
    round_ = round_data(rounds - 1, B, T, args.seed)
    last = (rounds - 1) * (H + T)  # TorchRL's first row of the round in progress
    for s in range(T):
        data, steps = collector_batch(round_, s, 1)
        for side in ("ours", "theirs") if s % 2 == 0 else ("theirs", "ours"):
            start = time.perf_counter()
            if side == "ours":
                ours.extend(data, steps)
                add["torchdh.extend"].append((time.perf_counter() - start) * 1e6)
                continue
            rows = single_frames(data, steps)
            mid = time.perf_counter()
            theirs.extend(rows)
            add["torchrl.single_frames"].append((mid - start) * 1e6)
            add["torchrl.extend"].append((time.perf_counter() - start) * 1e6)
        if stacked is not None:
            start = time.perf_counter()
            add_stacked(data)
            add["stacked.extend"].append((time.perf_counter() - start) * 1e6)
        if s % args.cycle_every == args.cycle_every - 1:  # the first TorchRL draw after the add rebuilds its cache
            for name in cycle if s % 2 == 0 else reversed(cycle):
                start = time.perf_counter()
                if name == f"torchrl_tuned.sample({big})":
                    _, info = tuned.sample(big, return_info=True)
                elif name == f"torchdh.sample({big})":
                    ours.sample(big)
                else:
                    ours.sample_tensors(big)
                cycle[name].append((time.perf_counter() - start) * 1e6)
            share["torchrl"].append(float((info["index"][0].view(big, H + 1)[:, -1] >= last).float().mean()))
            share["torchdh"].append(float((ours.sample_indices(big) >= (rounds - 1) * B * T).float().mean()))
            share["uniform"].append((s + 1) * B / ours.written)
    assert len(ours) == capacity and len(theirs) == rounds * (H + T) * B

    check = check_same(ours, torchrl, stacked, B, T, args.check, args.seed)

    def uncached(rb, n: int):
        rb.sampler.cache_values = False  # SliceSampler's default: the boundaries recomputed at every draw
        try:
            return rb.sample(n)
        finally:
            rb.sampler.cache_values = True

    times: dict[str, dict[str, float]] = {}
    for n, calls in ((BATCH, args.calls), (big, max(3, args.calls // 10))):
        fns = {
            f"torchdh.sample_tensors({n})": lambda n=n: ours.sample_tensors(n),
            f"torchdh.sample({n})": lambda n=n: ours.sample(n),
            f"torchrl.sample({n})": lambda n=n: theirs.sample(n),
            f"torchrl_tuned.sample({n})": lambda n=n: tuned.sample(n),
            f"torchrl_tuned.sample({n}), cache_values=False": lambda n=n: uncached(tuned, n),
        }
        if stacked is not None:
            fns[f"stacked.sample({n})"] = lambda n=n: stacked.sample(n)
        times.update({k: stats(v) for k, v in interleaved(fns, calls).items()})

    mem = {"torchdh": ours_bytes_by_key(ours), "torchrl": bytes_by_key(theirs.storage._storage)}
    if stacked is not None:
        mem["stacked"] = bytes_by_key(stacked.storage._storage)
    total = {k: sum(v.values()) for k, v in mem.items()}
    # not a buffer of its own: TorchRL's measured bytes with the one-hot int64 action replaced by a uint8 index
    # (1 B per row, as ours; a transform would one-hot it at sample time)
    compact = total["torchrl"] - mem["torchrl"]["action"] + rounds * (H + T) * B
    add_stats = {k: stats(v) for k, v in add.items() if v}
    round_s = {k: round(sum(v) / 1e6, 3) for k, v in add.items() if v and k != "torchrl.single_frames"}
    cycle_stats = {k: stats(v) for k, v in cycle.items() if v}
    med = {k: v["median"] for k, v in {**times, **add_stats}.items()}
    ratios = {
        "memory torchrl / torchdh": total["torchrl"] / total["torchdh"],
        "memory torchrl with a uint8 action / torchdh": compact / total["torchdh"],
        "extend([B,1]) torchrl / torchdh": med["torchrl.extend"] / med["torchdh.extend"],
        "round torchrl / torchdh": round_s["torchrl.extend"] / round_s["torchdh.extend"],
    }
    for n in (BATCH, big):
        for name in ("torchrl", "torchrl_tuned", "torchrl_tuned.sample({n}), cache_values=False"):
            key = name.format(n=n) if "{" in name else f"{name}.sample({n})"
            ratios[f"{key} / torchdh.sample({n})"] = med[key] / med[f"torchdh.sample({n})"]
        ratios[f"torchrl_tuned.sample({n}) / torchdh.sample_tensors({n})"] = (
            med[f"torchrl_tuned.sample({n})"] / med[f"torchdh.sample_tensors({n})"]
        )
    if cycle_stats:
        after = {k: v["median"] for k, v in cycle_stats.items()}
        ratios[f"after an add: torchrl_tuned.sample({big}) / torchdh.sample({big})"] = (
            after[f"torchrl_tuned.sample({big})"] / after[f"torchdh.sample({big})"]
        )
    if stacked is not None:
        ratios["memory stacked / torchdh"] = total["stacked"] / total["torchdh"]
    results = {
        "run": {
            "episodes": rounds * B,
            "rounds": rounds,
            "num_envs": B,
            "episode_steps": T,
            "history": H,
            "frame_dim": F,
            "n_actions": K,
            "transitions": capacity,
            "torchrl_rows": rounds * (H + T) * B,
            "storage": "LazyMemmapStorage" if args.memmap else "LazyTensorStorage",
        },  # fmt: skip
        "bytes": total,
        "bytes_torchrl_uint8_action": compact,
        "bytes_by_key": mem,
        "extend_us": add_stats,
        "round_s": round_s,
        "sample_us": times,
        "sample_after_extend_us": cycle_stats,
        "in_progress_share": {
            k: {"first": round(v[0], 4), "mean": round(statistics.mean(v), 4)} for k, v in share.items() if v
        },
        "ratios": {k: round(v, 2) for k, v in ratios.items()},
        "check": check,
        "fill_s": round(fill_s, 1),
        "machine": f"{platform.processor() or platform.machine()}, 1 torch thread, torch {torch.__version__}",
    }
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(results, indent=2) + "\n")

    mb = 2**20
    print(f"\n{capacity:,} transitions ({rounds * B} episodes x {T} steps, B={B}, H={H}, F={F}, K={K})")
    print(f"check: {check['transitions']} transitions identical ({check['within_warmup']} with warm-up frames)")
    print("\n| buffer | memory | per transition |\n|---|---|---|")
    for name, n_bytes in total.items():
        print(f"| {name} | {n_bytes / mb:,.1f} MiB | {n_bytes / capacity:.0f} B |")
    print(f"| torchrl, uint8 action (computed) | {compact / mb:,.1f} MiB | {compact / capacity:.0f} B |")
    print("\n| call | median us (p25-p75) |\n|---|---|")
    for name, row in {**add_stats, **times}.items():
        print(f"| {name} | {row['median']:,.0f} ({row['p25']:,.0f}-{row['p75']:,.0f}) |")
    for name, row in cycle_stats.items():
        print(f"| {name} right after an add | {row['median']:,.0f} ({row['p25']:,.0f}-{row['p75']:,.0f}) |")
    print(f"\nround of {T} adds (s): {round_s}")
    print(f"share of draws in the episodes in progress: {results['in_progress_share']}")
    print("\n| ratio | |\n|---|---|")
    for name, value in results["ratios"].items():
        print(f"| {name} | {value:.2f} |")
    print(f"\nwritten to {args.json}")


if __name__ == "__main__":
    main()
