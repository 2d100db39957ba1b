"""The trainer's typed settings: what :func:`~torchdh.agents.trainer.train_seeds` and its pieces read.

:meth:`TrainSettings.from_config` is the one place the trainer reads a composed config (conf/train.yaml);
the env, the sizes, the learner, the replay, the logs and the checkpoint all take the settings.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from omegaconf import OmegaConf

from torchdh.config import with_training_weather
from torchdh.envs import EnvSettings

__all__ = ["TrainSettings"]


@dataclass(frozen=True)
class TrainSettings:
    """What the trainer reads, typed. The values :class:`~torchdh.agents.plan.RunPlan` checks (whole numbers
    >= 1) are kept as composed, so that a wrong one is named there."""

    env: EnvSettings  # the training pool's env settings (``train.weather`` applied)
    model: str  # train.model: surrogate | physics, the model the agent learns in
    episodes: int  # train.episodes, rounded up to whole rounds of num_envs
    num_envs: int  # train.num_envs: B seasons per seed stepping together
    steps_per_batch: int  # train.steps_per_batch: collector steps per batch
    updates_per_frame: Any  # train.updates_per_frame (as composed; RunPlan checks it)
    checkpoint_every_rounds: Any  # train.checkpoint_every_rounds (as composed; RunPlan checks it)
    compile: bool  # train.compile
    agent: Any  # the agent node: ``agent._target_`` names its class, whose ``build`` reads the rest
    device: str  # device: cpu | cuda | cuda:N | mps
    seed: int  # the run's seed (``seed``)
    logger: Any = None  # the ``logger`` node (conf/logger), None: no logger
    #: the composed config, unresolved, as the checkpoint records it (a resume compares it with the saved one)
    checkpoint_config: Mapping[str, Any] | None = None

    @classmethod
    def from_config(cls, cfg: Any) -> TrainSettings:
        """The settings of a composed root config (conf/train.yaml)."""
        train = cfg.train
        return cls(
            env=EnvSettings.from_config(with_training_weather(cfg)),
            model=str(train.model),
            episodes=int(train.episodes),
            num_envs=int(train.num_envs),
            steps_per_batch=int(train.steps_per_batch),
            updates_per_frame=OmegaConf.select(cfg, "train.updates_per_frame"),
            checkpoint_every_rounds=OmegaConf.select(cfg, "train.checkpoint_every_rounds"),
            compile=bool(train.compile),
            agent=cfg.agent,
            device=str(cfg.device),
            seed=int(cfg.seed),
            logger=cfg.get("logger"),
            checkpoint_config=OmegaConf.to_container(cfg, resolve=False),
        )
