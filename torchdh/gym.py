"""Gymnasium adapter: the same environment for stable-baselines3 / CleanRL users.

    import gymnasium as gym
    import torchdh.envs  # registers the id
    env = gym.make("torchdh/DistrictHeating-v0", overrides=["agent=residual"])

One episode = one heating season (warm-up inside ``reset``, then ``env.control_hours``
steps, the last one ``truncated``). Observation: the flattened 24-hour history
``observation`` of the TorchRL environment (float32, ``(25 * F,)``); action:
``Discrete(len(env.action_offsets))`` = 13, the index into ``env.action_offsets``
(incremental or residual per ``agent.action_mode``); with a continuous agent
(``agent=ddpg|td3``) ``Box(min, max, (1,))`` of the grid's range, the offset in K. ``info`` carries the raw
``supply_temp``, ``indoor_temp``, ``outdoor_temp`` and ``return_temp`` of the new hour.

The TorchRL environment underneath has batch size 1; the config is composed from
``conf/train.yaml`` with ``overrides``, and the artifacts it needs (the surrogate for
``env.model=surrogate``, the fitted water curve) are prepared on construction, as an app
would (:func:`torchdh.artifacts.prepare`), unless ``artifacts`` are given. For speed a step
calls the same transform chain and base-env step that ``TransformedEnv.step`` calls
(``transform.inv`` -> ``base_env._step`` -> ``transform._step``) without the generic TorchRL
bookkeeping around them (spec checks, ``step_mdp``); ``fast=False`` goes through ``env.step``
instead (a test checks both agree).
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
    """Gymnasium view of :class:`~torchdh.envs.DistrictHeatingEnv` (B = 1; discrete actions, or the
    continuous offset of ``agent=ddpg|td3``).

    Args:
        overrides: Hydra overrides of ``conf/train.yaml`` (e.g. ``["env.model=physics", "agent=residual"]``).
        cfg: a composed config instead of ``overrides``.
        artifacts: the resolved artifacts (default: prepared from the config).
        fast: step the transforms and the base env directly (default) or via ``env.step``.
    """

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
