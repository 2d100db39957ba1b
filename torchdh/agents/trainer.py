"""The DQN training loop: collector -> frame replay -> one DQNLoss update per frame.

``B = train.num_envs`` seasons step together (one batched environment); every collector
batch holds ``B x train.steps_per_batch`` frames and is followed by as many gradient
updates (``train.updates_per_frame`` = 1: the paper's schedule), drawn from one replay
sample. All B episodes start and end together, so training runs in *rounds* of B episodes;
``train.episodes`` is rounded up to whole rounds.

Checkpoints (``<run>/checkpoint.pt``, atomic) are written at round ends, every
``train.checkpoint_every_rounds`` rounds, and hold the whole training state: network,
target, optimiser, epsilon, target-update counter, replay buffer, RNG states (global,
replay, the environment's season draws) and the logs. ``resume=true`` continues from it;
the continuation is the same computation as an uninterrupted run.
"""

from __future__ import annotations

import csv
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from tqdm.auto import tqdm

from torchdh.agents.dqn import DQNAgent
from torchdh.agents.replay import FrameReplayBuffer
from torchdh.utils.io import atomic_torch_save, to_plain

__all__ = ["TrainResult", "train", "history_shape", "make_train_env", "CHECKPOINT", "AGENT_FILE"]

CHECKPOINT = "checkpoint.pt"
AGENT_FILE = "agent.pt"
LOG_FILE = "train_log.csv"
LOG_COLUMNS = ("episode", "round", "frames", "reward", "loss", "epsilon", "frames_per_second", "elapsed_s")


@dataclass
class TrainResult:
    agent: DQNAgent
    frames: int
    seconds: float  # training wall time over all sessions (resumes included)
    log: list[dict[str, float]] = field(default_factory=list)
    obs_dim: int = 0
    n_actions: int = 0
    complete: bool = True
    replay_bytes: int = 0

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else float("nan")


def history_shape(env: Any) -> tuple[int, int]:
    """``(H, F)`` of the env's History transform: past frames and features per frame."""
    from torchdh.envs.transforms import History

    transforms = getattr(env.transform, "transforms", [env.transform])
    hist = [t for t in transforms if isinstance(t, History)]
    if not hist:
        raise ValueError("the training environment has no History transform (make_env(..., history=True))")
    width = int(env.observation_spec["observation"].shape[-1])
    n_frames = hist[0].n_frames
    if width % n_frames:
        raise ValueError(f"observation width {width} is not a multiple of {n_frames} frames")
    return n_frames - 1, width // n_frames


def make_train_env(cfg: Any, artifacts: Any = None, seed: int | None = None) -> Any:
    """The training environment: ``train.backend``, the agent's action mode, ``train.num_envs``
    rows, the training cities (``env.seasons``: never the test city). ``artifacts``: the
    :class:`torchdh.envs.EnvArtifacts` the artifact stage prepared (surrogate, water curve)."""
    from torchdh.envs import EnvArtifacts, make_env
    from torchdh.weather import TEST_CITY

    env = make_env(
        cfg,
        artifacts if artifacts is not None else EnvArtifacts(),
        backend=str(cfg.train.backend),
        action_mode=str(cfg.agent.action_mode),
        batch_size=int(cfg.train.num_envs),
        seed=int(cfg.seed if seed is None else seed),
    )
    pool_cities = to_plain(cfg.env.seasons.cities)
    if pool_cities == "test" or pool_cities == TEST_CITY or (isinstance(pool_cities, list) and TEST_CITY in pool_cities):
        raise ValueError(f"env.seasons.cities={pool_cities!r} includes the test city {TEST_CITY}: train on 'train'")
    return env


def _env_rng(env: Any) -> torch.Generator | None:
    return getattr(env.base_env, "season_generator", None)


class _Log:
    """Per-episode CSV (and TensorBoard when installed) log, rewritten consistently on resume."""

    def __init__(self, run_dir: Path, rows: list[dict[str, float]]):
        self.path = run_dir / LOG_FILE
        self.rows = list(rows)
        with open(self.path, "w", newline="") as fh:  # the checkpoint's rows: drop what came after it
            writer = csv.DictWriter(fh, fieldnames=LOG_COLUMNS)
            writer.writeheader()
            writer.writerows(self.rows)
        self.tb = None
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(log_dir=str(run_dir / "tensorboard"))
        except Exception:  # tensorboard not installed
            self.tb = None

    def add(self, rows: list[dict[str, float]]) -> None:
        self.rows += rows
        with open(self.path, "a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=LOG_COLUMNS).writerows(rows)
        if self.tb is not None:
            for row in rows:
                for key in ("reward", "loss", "epsilon", "frames_per_second"):
                    self.tb.add_scalar(f"train/{key}", row[key], int(row["frames"]))
            self.tb.flush()


def train(cfg: Any, run_dir: str | os.PathLike, artifacts: Any = None, *, resume: bool = False, progress: bool = True,
          max_rounds: int | None = None) -> TrainResult:
    """Train a DQN agent from the composed ``cfg`` (conf/train.yaml) in ``run_dir``.

    Args:
        resume: continue from ``run_dir/checkpoint.pt`` when it exists (else start afresh).
        max_rounds: stop after this many rounds *of this session* (tests, time-boxed jobs);
            the run is then incomplete and ``resume=True`` continues it.
    """
    from torchrl.collectors import Collector

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    tcfg = cfg.train
    seed = int(cfg.seed)
    env = make_train_env(cfg, artifacts, seed)
    torch.manual_seed(seed)
    base = env.base_env
    B = int(tcfg.num_envs)
    steps_per_batch = int(tcfg.steps_per_batch)
    episode_steps = int(base.control_hours)
    if episode_steps % steps_per_batch:
        raise ValueError(f"train.steps_per_batch={steps_per_batch} must divide the episode's {episode_steps} steps")
    rounds = math.ceil(int(tcfg.episodes) / B)
    total_frames = rounds * B * episode_steps
    H, Fd = history_shape(env)
    n_actions = int(env.full_action_spec["action"].shape[-1])
    agent = DQNAgent.build(cfg.agent, (H + 1) * Fd, n_actions, total_frames)
    acfg = cfg.agent
    capacity = min(int(acfg.buffer_size), total_frames)  # never more than the run can fill
    replay = FrameReplayBuffer(
        capacity, n_envs=B, frame_dim=Fd, history=H, n_actions=n_actions, min_episode_steps=episode_steps,
        frame_dtype=getattr(torch, str(acfg["replay_dtype"])), seed=seed,
    )
    batch_size = int(acfg.batch_size)
    learning_starts = int(acfg.learning_starts)
    updates_per_frame = int(tcfg.updates_per_frame)

    state = {"frames": 0, "round": 0, "seconds": 0.0, "log": [], "env_rng": None}
    ckpt_path = run_dir / CHECKPOINT
    if resume and ckpt_path.exists():
        ckpt = torch.load(ckpt_path, weights_only=False)
        if ckpt["total_frames"] != total_frames:
            raise ValueError(f"{ckpt_path} is for a run of {ckpt['total_frames']} frames, this config has "
                             f"{total_frames}: resume with the same config")
        agent.load_state_dict(ckpt["agent"])
        replay.load_state_dict(ckpt["replay"])
        state = ckpt["state"]
        if state["env_rng"] is not None and _env_rng(env) is not None:
            _env_rng(env).set_state(state["env_rng"])
        print(f"resuming {run_dir} at frame {state['frames']:,} (round {state['round']}/{rounds})", flush=True)
    elif resume:
        print(f"resume=true but no {ckpt_path}: starting afresh")
    log = _Log(run_dir, state["log"])
    remaining = total_frames - state["frames"]
    if remaining <= 0:
        return TrainResult(agent, state["frames"], state["seconds"], log.rows, (H + 1) * Fd, n_actions, True, replay.nbytes)

    env_rng = _env_rng(env)
    collector = Collector(env, agent.policy, frames_per_batch=B * steps_per_batch, total_frames=remaining,
                          device="cpu", storing_device="cpu", auto_register_policy_transforms=False)
    if "torch_rng" in state:  # after the collector's reset: the same draws as the uninterrupted run
        torch.set_rng_state(state["torch_rng"])
    warmup = int(base.warmup_hours)
    frames = state["frames"]
    episode_return = torch.zeros(B, dtype=torch.float64)
    round_losses: list[torch.Tensor] = []
    session_start = time.perf_counter()
    seconds_before = float(state["seconds"])
    round_start, round_frames0 = session_start, frames
    bar = tqdm(total=total_frames, initial=frames, unit="frame", disable=not progress, desc="train", smoothing=0.05)
    rounds_this_session = 0
    rng_before = env_rng.get_state() if env_rng is not None else None
    for data in collector:
        step = data["season_hour"] - warmup
        replay.extend(data, step)
        n = data.numel()
        frames += n
        agent.exploration.step(n)
        episode_return += data["next", "reward"].sum(dim=(1, 2)).double()
        if frames >= learning_starts:
            n_updates = n * updates_per_frame
            if agent.loss_impl == "lean":  # one draw for the batch's updates, split into minibatches
                parts = [t.split(batch_size) for t in replay.sample_tensors(n_updates * batch_size)[:5]]
                for u in range(n_updates):
                    round_losses.append(agent.update(tuple(p[u] for p in parts)))
            else:
                sample = replay.sample(n_updates * batch_size)
                for u in range(n_updates):
                    round_losses.append(agent.update(sample[u * batch_size:(u + 1) * batch_size]))
        bar.update(n)
        done = data["next", "done"][:, -1, 0]
        if bool(done.any()):
            if not bool(done.all()):
                raise RuntimeError("the environments fell out of lock step (episodes of unequal length)")
            state["round"] += 1
            rounds_this_session += 1
            now = time.perf_counter()
            fps = (frames - round_frames0) / max(now - round_start, 1e-9)
            loss = float(torch.stack(round_losses).mean()) if round_losses else float("nan")
            elapsed = seconds_before + now - session_start
            first_episode = (state["round"] - 1) * B
            rows = [
                {"episode": first_episode + b + 1, "round": state["round"], "frames": frames,
                 "reward": float(episode_return[b]), "loss": loss, "epsilon": agent.epsilon,
                 "frames_per_second": fps, "elapsed_s": elapsed}
                for b in range(B)
            ]
            log.add(rows)
            bar.set_postfix(episode=first_episode + B, reward=f"{episode_return.mean():.0f}", eps=f"{agent.epsilon:.2f}",
                            loss=f"{loss:.3g}")
            episode_return.zero_()
            round_losses = []
            round_start, round_frames0 = now, frames
            last = frames >= total_frames
            stop = max_rounds is not None and rounds_this_session >= max_rounds
            if last or stop or state["round"] % int(tcfg.checkpoint_every_rounds) == 0:
                state.update(frames=frames, seconds=elapsed, log=log.rows, env_rng=rng_before,
                             torch_rng=torch.get_rng_state())
                atomic_torch_save({"agent": agent.state_dict(), "replay": replay.state_dict(), "state": state,
                                   "total_frames": total_frames, "config": OmegaConf.to_container(cfg, resolve=False)}, ckpt_path)
            if stop and not last:
                break
        rng_before = env_rng.get_state() if env_rng is not None else None
    bar.close()
    collector.shutdown()
    complete = frames >= total_frames
    # a complete run reports the time to the end of its last round, as its checkpoint records it
    # (so that re-evaluating it with resume=true reports the same training time)
    seconds = float(state["seconds"]) if complete else seconds_before + time.perf_counter() - session_start
    return TrainResult(agent, frames, seconds, log.rows, (H + 1) * Fd, n_actions, complete, replay.nbytes)
