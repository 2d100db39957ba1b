"""The run's sizes: B envs per seed in lock step, whole rounds of B episodes, the frame layout."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch
from omegaconf import OmegaConf
from torchrl.data import Bounded, OneHot, TensorSpec

from torchdh.agents.interface import action_bounds
from torchdh.agents.train_env import history_shape

if TYPE_CHECKING:
    from torchdh.agents.settings import TrainSettings

__all__ = ["RunPlan"]


@dataclass(frozen=True)
class RunPlan:
    """The run's sizes; frames are counted per seed (K seeds step ``K x B`` envs), ``train.episodes`` rounded
    up to whole rounds of ``num_envs`` episodes."""

    num_envs: int
    steps_per_batch: int
    episode_steps: int
    rounds: int
    history: int
    frame_dim: int
    n_actions: int
    n_seeds: int = 1
    action_bounds: tuple[float, float] | None = None  # a continuous action's [low, high] (K)

    @classmethod
    def from_env(cls, settings: TrainSettings, env: Any, n_seeds: int = 1) -> RunPlan:
        """The sizes of a run of ``n_seeds`` seeds on the training env ``env``."""
        num_envs, steps_per_batch = settings.num_envs, settings.steps_per_batch
        if settings.episodes < 1 or steps_per_batch < 1:
            raise ValueError(
                f"train.episodes and train.steps_per_batch must be >= 1, got {settings.episodes} and {steps_per_batch}"
            )
        for key, value in (
            ("train.updates_per_frame", settings.updates_per_frame),
            ("train.checkpoint_every_rounds", settings.checkpoint_every_rounds),
            ("agent.batch_size", OmegaConf.select(settings.agent, "batch_size")),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{key} must be a whole number >= 1, got {value!r}")
        episode_steps = int(env.base_env.control_hours)
        if episode_steps % steps_per_batch:
            raise ValueError(f"train.steps_per_batch={steps_per_batch} must divide the episode's {episode_steps} steps")
        H, F = history_shape(env)
        action_spec = env.full_action_spec["action"]
        bounds = action_bounds(action_spec) if action_spec.dtype.is_floating_point else None  # a continuous offset
        rounds = math.ceil(settings.episodes / num_envs)
        return cls(num_envs, steps_per_batch, episode_steps, rounds, H, F, int(action_spec.shape[-1]), n_seeds, bounds)

    @property
    def total_frames(self) -> int:
        return self.rounds * self.num_envs * self.episode_steps

    @property
    def obs_dim(self) -> int:
        return (self.history + 1) * self.frame_dim

    @property
    def action_space(self) -> str:
        return "discrete" if self.action_bounds is None else "continuous"

    def action_spec(self, device: torch.device | str = "cpu") -> TensorSpec:
        """The unbatched action an agent is built for: a one-hot over the offsets, or offsets in [low, high] K."""
        if self.action_bounds is None:
            return OneHot(self.n_actions)
        low, high = self.action_bounds
        return Bounded(low, high, shape=(self.n_actions,), dtype=torch.float32, device=device)
