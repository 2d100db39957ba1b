"""K seeds in one process (``train.seeds=[0,1,2]``): the seeds' agents, replay and folders.

The K seeds' envs are one env of ``K x B`` rows, their agents one stacked learner, their replays one buffer
of K blocks; each seed's folder is ``RUN/seed<k>/`` (one seed: the run folder), the one checkpoint
``RUN/checkpoint.pt``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import torch
from hydra.utils import get_class

from torchdh.agents.dqn import stream_seed
from torchdh.agents.interface import Agent, Learner
from torchdh.agents.plan import RunPlan
from torchdh.agents.replay import FrameReplayBuffer
from torchdh.config import resolve_device

if TYPE_CHECKING:
    from torchdh.agents.settings import TrainSettings

__all__ = ["build_learner", "make_replay", "seed_run_dirs", "stacked_learner_of"]


def seed_run_dirs(run_dir: str | os.PathLike, seeds: Sequence[int]) -> list[Path]:
    """Each seed's run folder: ``run_dir`` itself for one seed, ``run_dir/seed<k>`` for several."""
    run_dir = Path(run_dir)
    return [run_dir] if len(seeds) == 1 else [run_dir / f"seed{int(s)}" for s in seeds]


def build_learner(
    settings: TrainSettings, plan: RunPlan, seeds: Sequence[int], stacked: bool | None = None
) -> tuple[Learner, list[Agent]]:
    """The learner and the per-seed agents (class ``agent._target_``): one agent, or the K seeds' stacked
    (``stacked=True`` or ``train.compile`` stacks even one). Seed k's network is initialised as its single-seed
    run's (``torch.manual_seed(seed)`` then ``build``)."""
    acfg = settings.agent
    cls: type[Agent] = get_class(str(acfg._target_))
    if cls.action_space != plan.action_space:
        raise ValueError(
            f"agent={acfg.name} ({cls.__name__}) needs a {cls.action_space} action: "
            f"set agent.action_space={cls.action_space} (conf/agent/{acfg.name}.yaml states it)"
        )
    device = resolve_device(settings.device)
    agents = []
    for seed in seeds:
        torch.manual_seed(int(seed))
        agents.append(cls.build(acfg, plan.obs_dim, plan.action_spec(device), plan.total_frames, int(seed), device))
    compiled = settings.compile
    stack = (len(agents) > 1 or compiled) if stacked is None else bool(stacked)
    target = stacked_learner_of(str(acfg._target_), stack, compiled)
    if target is None:
        return agents[0], agents
    return get_class(target)(agents, seeds, compile=compiled), agents


def stacked_learner_of(agent_target: str, stack: bool, compile: bool = False) -> str | None:
    """The learner class (``package.Class``) that trains the seeds of agent class ``agent_target`` together when
    ``stack`` (several ``train.seeds``, or ``train.compile``), else None; refuses a class that declares none, and
    ``compile`` for a learner that cannot compile its update (its ``compiles``). train.py asks before its fits, so a
    wrong choice fails in seconds, not after them."""
    if not stack:
        return None
    cls: type[Agent] = get_class(agent_target)
    target = cls.__dict__.get("stacked_learner")  # declared by this class itself, not inherited
    if target is None:
        raise ValueError(
            f"{cls.__name__} declares no stacked_learner: train.seeds (vectorised seeds) and train.compile need one; "
            "train this agent one seed per process (python train.py -m agent=NAME seed=0,1,2)"
        )
    if compile and not getattr(get_class(target), "compiles", False):
        raise ValueError(
            f"train.compile: {cls.__name__}'s stacked learner {target} does not compile its update; "
            "set train.compile=false (train.seeds trains its seeds together eagerly)"
        )
    return target


def make_replay(settings: TrainSettings, plan: RunPlan, seeds: Sequence[int]) -> FrameReplayBuffer:
    """The replay of the K seeds' blocks: ``agent.buffer_size`` transitions per seed, never more than
    the run fills, whole steps of the B envs; seed k samples its block from ``stream_seed(k, "replay")``."""
    acfg = settings.agent
    capacity = min(int(acfg.buffer_size), plan.total_frames)
    capacity = max(plan.num_envs, capacity - capacity % plan.num_envs)
    if capacity < plan.total_frames and capacity < (plan.history + 1) * plan.num_envs:
        raise ValueError(
            f"agent.buffer_size={acfg.buffer_size} is too small for train.num_envs={plan.num_envs} and "
            f"{plan.history} past hours: a replay that wraps around must hold (history + 1) x num_envs = "
            f"{(plan.history + 1) * plan.num_envs} transitions, or sampled transitions lose their history"
        )
    return FrameReplayBuffer(
        capacity * len(seeds),
        n_envs=plan.num_envs * len(seeds),
        frame_dim=plan.frame_dim,
        history=plan.history,
        n_actions=plan.n_actions,
        min_episode_steps=plan.episode_steps,
        seed=[stream_seed(int(s), "replay") for s in seeds],  # apart from the season draws and the network
        device=resolve_device(settings.device),
        continuous=plan.action_space == "continuous",
    )
