"""Gymnasium adapter: the same environment for stable-baselines3 / CleanRL users.

    import gymnasium as gym
    import torchdh.envs  # registers the id
    env = gym.make("torchdh/DistrictHeating-v0", overrides=["agent=residual"])

One episode = one heating season (``env.control_hours`` steps, the last ``truncated``). Observation: the
TorchRL env's flattened history ``observation`` (float32); action: ``Discrete(len(env.action_offsets))``, or
with a continuous agent ``Box(min, max, (1,))`` K. ``info`` holds the new hour's raw temperatures. The
TorchRL env underneath has batch size 1, its config ``conf/train.yaml`` with ``overrides``, its artifacts
prepared on construction unless given; ``fast=True`` steps the transforms and the base env directly.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces

from torchdh.artifacts import prepare
from torchdh.config import compose_config
from torchdh.envs import EnvArtifacts, EnvSettings, action_offsets, make_env

__all__ = ["DistrictHeatingGymEnv"]


class DistrictHeatingGymEnv(gymnasium.Env):
    """Gymnasium view of :class:`~torchdh.envs.DistrictHeatingEnv` (B = 1) from Hydra ``overrides`` of
    ``conf/train.yaml`` or a composed ``cfg``; ``artifacts`` default: prepared from the config."""

    metadata = {"render_modes": []}

    def __init__(
        self, overrides: Sequence[str] = (), cfg: Any = None, artifacts: EnvArtifacts | None = None, fast: bool = True
    ):
        super().__init__()
        torch.set_num_threads(1)
        self.cfg = cfg if cfg is not None else compose_config(overrides, config_name="train")
        settings = EnvSettings.from_config(self.cfg)
        if settings.action_mode == "absolute":
            raise ValueError(
                "the Gymnasium adapter exposes the discrete agent actions: compose an agent "
                "(agent=incremental or agent=residual)"
            )
        if artifacts is None:
            artifacts = prepare(self.cfg, backends=[str(self.cfg.env.model)]).env
        self.env = make_env(settings, artifacts, batch_size=1)
        offsets = action_offsets(self.cfg.env)
        self.continuous = settings.action_space == "continuous"
        self.n_actions = 1 if self.continuous else len(offsets)
        obs_dim = int(self.env.observation_spec["observation"].shape[-1])
        if self.continuous:
            self.action_space = spaces.Box(min(offsets), max(offsets), shape=(1,), dtype=np.float32)
        else:
            self.action_space = spaces.Discrete(self.n_actions)
        # scaled features are O(1); the bound only keeps checkers happy (|x| = 100 is e.g. Tin = 218 C)
        self.observation_space = spaces.Box(-100.0, 100.0, shape=(obs_dim,), dtype=np.float32)
        self._eye = torch.eye(self.n_actions, dtype=torch.int64)
        self._td = None
        self.fast = bool(fast)

    def _obs(self, td) -> np.ndarray:
        return td["observation"][0].numpy().astype(np.float32, copy=True)

    @staticmethod
    def _info(td) -> dict[str, Any]:
        return {
            "supply_temp": float(td["supply_temp"][0, 0]),
            "outdoor_temp": float(td["outdoor_temp"][0, 0]),
            "return_temp": float(td["return_temp"][0, 0]),
            "indoor_temp": td["indoor_temp"][0].numpy().copy(),
            "season_hour": int(td["season_hour"][0, 0]),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.env.set_seed(int(seed))
        self._td = self.env.reset()
        return self._obs(self._td), self._info(self._td)

    def step(self, action: int | np.ndarray):
        if self._td is None:
            raise RuntimeError("call reset() before step()")
        if self.continuous:
            offset = np.asarray(action, dtype=np.float32).reshape(-1)
            if offset.shape != (1,) or not np.isfinite(offset).all():
                raise ValueError(f"action must be one finite offset in K, got {action!r}")
            self._td.set("action", torch.from_numpy(offset).reshape(1, 1))
        else:
            index = int(action)
            if not 0 <= index < self.n_actions:
                raise ValueError(f"action must be in 0..{self.n_actions - 1}, got {action}")
            self._td.set("action", self._eye[index].unsqueeze(0))
        if self.fast:
            td_in = self.env.transform.inv(self._td)
            nxt = self.env.base_env._step(td_in)
            nxt = self.env.transform._step(td_in, nxt)
        else:
            nxt = self.env.step(self._td)["next"]
        reward = float(nxt["reward"][0, 0])
        terminated = bool(nxt["terminated"][0, 0])
        truncated = bool(nxt["truncated"][0, 0])
        obs, info = self._obs(nxt), self._info(nxt)
        self._td = nxt if not (terminated or truncated) else None
        return obs, reward, terminated, truncated, info
