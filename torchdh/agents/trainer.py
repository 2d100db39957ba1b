"""The training loop: collector -> frame replay -> ``train.updates_per_frame`` loss updates per frame.

``B = train.num_envs`` seasons step together; every collector batch of ``B x train.steps_per_batch`` frames
is followed by as many updates, drawn from one replay sample. All B episodes start and end together, so
training runs in *rounds* of B episodes; at a round's end the episodes are logged and, every
``train.checkpoint_every_rounds`` rounds, the training state is checkpointed (``resume=true`` continues it).
"""

from __future__ import annotations

import copy
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

from torchdh.agents.checkpoint import CHECKPOINT, restore, restore_global_rngs, rng_states, save_checkpoint
from torchdh.agents.interface import Agent, Learner
from torchdh.agents.plan import RunPlan
from torchdh.agents.replay import FrameReplayBuffer
from torchdh.agents.seeds import build_learner, make_replay, seed_run_dirs
from torchdh.agents.settings import TrainSettings
from torchdh.agents.train_env import make_train_env
from torchdh.agents.train_log import TrainLog, make_logger
from torchdh.config import resolve_device
from torchdh.envs import EnvArtifacts

__all__ = ["TrainResult", "TrainSettings", "train", "train_seeds"]


@dataclass
class TrainResult:
    agent: Agent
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


def train(
    settings: TrainSettings,
    run_dir: str | os.PathLike,
    artifacts: EnvArtifacts,
    *,
    resume: bool = False,
    progress: bool = True,
    max_rounds: int | None = None,
) -> TrainResult:
    """Train the agent ``settings.agent`` (seed ``settings.seed``) in ``run_dir``; ``resume``: continue from
    ``run_dir/checkpoint.pt`` when it exists; ``max_rounds``: stop after this many rounds of this session (the
    run is then incomplete, ``resume=True`` continues it)."""
    return train_seeds(
        settings, run_dir, artifacts, [settings.seed], resume=resume, progress=progress, max_rounds=max_rounds
    )[0]


def train_seeds(
    settings: TrainSettings,
    run_dir: str | os.PathLike,
    artifacts: EnvArtifacts,
    seeds: Sequence[int],
    *,
    resume: bool = False,
    progress: bool = True,
    max_rounds: int | None = None,
    stacked: bool | None = None,
) -> list[TrainResult]:
    """Train one agent per seed in one process; one result each. K > 1 seeds train vectorised
    (:mod:`torchdh.agents.seeds`) with one checkpoint, each seed's logs in :func:`seed_run_dirs`. ``stacked``:
    stack even one seed (default: K > 1 or ``train.compile``)."""
    from torchrl.collectors import Collector

    seeds = [int(s) for s in seeds]
    if len(set(seeds)) != len(seeds) or not seeds:
        raise ValueError(f"train.seeds must be distinct seeds, got {seeds}")
    run_dir, device = Path(run_dir), resolve_device(settings.device)
    env = make_train_env(settings, artifacts, seeds if len(seeds) > 1 else seeds[0])
    plan = RunPlan.from_env(settings, env, len(seeds))
    learner, _ = build_learner(settings, plan, seeds, stacked)  # leaves the RNG at the last seed's
    replay = make_replay(settings, plan, seeds)
    state = restore(run_dir / CHECKPOINT, resume, plan, learner, replay, env, seeds, settings.checkpoint_config)
    logs = []
    for d, rows, saved in zip(seed_run_dirs(run_dir, seeds), state["log"], state.get("logger") or [None] * len(seeds)):
        d.mkdir(parents=True, exist_ok=True)
        logs.append(TrainLog(d, rows, make_logger(settings.logger, d, saved)))
    frames, seconds = int(state["frames"]), float(state["seconds"])
    if frames < plan.total_frames:
        exploration_rng = learner.exploration.generator_states()  # the collector's set-up may act once
        collector = Collector(
            env,
            learner.policy,
            frames_per_batch=len(seeds) * plan.num_envs * plan.steps_per_batch,
            total_frames=len(seeds) * (plan.total_frames - frames),
            device=env.device,
            storing_device=env.device,
            auto_register_policy_transforms=False,
            track_traj_ids=False,
            return_same_td=True,
        )
        restore_global_rngs(state, device)  # after the collector's reset: the same draws as the uninterrupted run
        learner.exploration.set_generator_states(exploration_rng)
        frames, seconds = _loop(
            settings, plan, env, collector, learner, replay, logs, state, run_dir, progress, max_rounds
        )
        collector.shutdown()
    for log in logs:
        log.close()
    per_seed_bytes = replay.nbytes // len(seeds)
    return [
        TrainResult(
            agent, frames, seconds, log.rows, plan.obs_dim, plan.n_actions, frames >= plan.total_frames, per_seed_bytes
        )
        for agent, log in zip(learner.write_back(), logs)
    ]


def _loop(
    settings: TrainSettings,
    plan: RunPlan,
    env: Any,
    collector: Any,
    learner: Learner,
    replay: FrameReplayBuffer,
    logs: list[TrainLog],
    state: dict[str, Any],
    run_dir: Path,
    progress: bool,
    max_rounds: int | None,
) -> tuple[int, float]:
    """Collect, store, learn; at a round's end log its episodes and checkpoint. The frames (per seed) and the
    training seconds (a complete run's as its last checkpoint records them)."""
    K, batch_size, learning_starts = plan.n_seeds, int(settings.agent.batch_size), int(settings.agent.learning_starts)
    updates_per_frame, checkpoint_every = int(settings.updates_per_frame), int(settings.checkpoint_every_rounds)
    frames, rounds, losses = int(state["frames"]), 0, []  # rounds of this session; losses of the round ([K] each)
    clock = _Clock(float(state["seconds"]), frames)
    bar = tqdm(total=K * plan.total_frames, initial=K * frames, unit="frame", disable=not progress, smoothing=0.05)
    env_rng = rng_states(env)  # the season RNGs before each batch (its auto-reset draws the next round's seasons)
    for data in collector:
        replay.extend(data, data["step_count"])
        n = data.numel() // K  # each seed's frames
        frames += n
        learner.exploration.anneal(frames)
        if frames >= learning_starts:
            batches = learner.minibatches(replay, n * updates_per_frame, batch_size)
            losses += [learner.update(batch) for batch in batches]
        bar.update(data.numel())
        done = data["next", "done"][:, -1, 0]
        if bool(done.any()):  # the round's B episodes (of every seed) ended
            if not bool(done.all()):
                raise RuntimeError("the environments fell out of lock step (episodes of unequal length)")
            state["round"], rounds = state["round"] + 1, rounds + 1
            elapsed, fps = clock.end_round(frames)
            returns = data["next", "episode_reward"][:, -1, 0].double().view(K, plan.num_envs)  # RewardSum
            _check_finite(losses, state["round"], frames, state["seeds"])
            loss = torch.stack(losses).reshape(len(losses), -1).mean(0) if losses else torch.full((K,), float("nan"))
            row = dict(frames=frames, epsilon=learner.exploration.value, frames_per_second=fps, elapsed_s=elapsed)
            for k, log in enumerate(logs):
                log.add_round(state["round"], returns[k].tolist(), loss=float(loss[k]), **row)
            bar.set_postfix(round=state["round"], reward=f"{returns.mean():.0f}", loss=f"{float(loss.mean()):.3g}")
            losses = []
            last, stop = frames >= plan.total_frames, max_rounds is not None and rounds >= max_rounds
            if last or stop or state["round"] % checkpoint_every == 0:
                loggers = [None if log.logger is None else copy.deepcopy(log.logger.state_dict()) for log in logs]
                state.update(frames=frames, seconds=elapsed, log=[x.rows for x in logs], env_rng=env_rng)
                state["logger"] = loggers
                save_checkpoint(run_dir / CHECKPOINT, settings, plan, learner, replay, state)
            if stop and not last:
                break
        env_rng = rng_states(env)
    bar.close()
    return frames, float(state["seconds"]) if frames >= plan.total_frames else clock.elapsed()


def _check_finite(losses: list[torch.Tensor], round_: int, frames: int, seeds: list[int]) -> None:
    """Stop at the end of the round whose updates gave a non-finite loss, naming the first (no checkpoint of the
    round is written: ``resume=true`` restarts from the last good one)."""
    if not losses:
        return
    stacked = torch.stack(losses).reshape(len(losses), -1)  # [updates, K]
    bad = ~torch.isfinite(stacked)
    if bool(bad.any()):
        update, k = (int(i) for i in bad.nonzero()[0])
        raise FloatingPointError(
            f"training diverged in round {round_} (frames <= {frames} per seed): update {update} of the round gave a "
            f"{float(stacked[update, k])} loss (seed {seeds[k]}); check the reward's scale and weights "
            "(reward.cost_weight, reward.terms.*.weight), agent.lr and agent.grad_clip. The round's checkpoint is "
            "not written and no agent.pt: resume=true restarts from the last good round"
        )


class _Clock:
    """Training seconds over all sessions (``before``: the earlier ones') and each round's frames per second."""

    def __init__(self, before: float, frames: int):
        self.before, self.start = before, time.perf_counter()
        self.round_start, self.round_frames = self.start, frames

    def elapsed(self) -> float:
        return self.before + time.perf_counter() - self.start

    def end_round(self, frames: int) -> tuple[float, float]:
        """The seconds so far and the round's frames per second (one seed's)."""
        now = time.perf_counter()
        fps = (frames - self.round_frames) / max(now - self.round_start, 1e-9)
        self.round_start, self.round_frames = now, frames
        return self.before + now - self.start, fps
