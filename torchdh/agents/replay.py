"""A compact replay buffer for history observations: single frames in, ``H + 1``-frame stacks out.

The env's ``observation`` is ``H + 1`` frames of ``F`` features (History transform, oldest first).
:class:`FrameReplayBuffer` stores per transition the newest frame of ``observation`` and of the next one,
the action (uint8 index, or float32 values), reward, ``done`` / ``terminated``, the episode step and the
episode's slot in a *prefix* store of the ``H`` warm-up frames before step 0, and re-stacks the frames at
sample time. The collector writes the ``B`` envs in lock step (env ``b`` at step ``t`` at position
``t * B + b``), so step ``s - k`` of an env is ``k * B`` positions back; transitions whose history the ring
overwrote are never sampled (:meth:`FrameReplayBuffer._valid`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F_
from tensordict import TensorDict, TensorDictBase

__all__ = ["FrameReplayBuffer"]


class FrameReplayBuffer:
    """Uniform replay of transitions with history observations re-stacked at sample time.

    Args:
        capacity: transitions kept (paper: 1e6), FIFO.
        n_envs: B, the environments the collector steps together (rows of every extend).
        frame_dim: F, features per frame.
        history: H, past frames in an observation (``observation`` has ``(H + 1) * F`` features).
        n_actions: K, size of the one-hot action (discrete), or of the action vector (continuous).
        continuous: the action is a float vector [n_actions] (DDPG, TD3), stored as is.
        min_episode_steps: the shortest episode (sizes the prefix store), >= 1.
        seed: seed of the sampling generator, or one per equal block of environments (the K seeds of a vectorised
            run: each block's ring is ``capacity / K``, whole steps of its ``n_envs / K`` environments, so seed k
            draws what a single-seed buffer would).
        device: where the storage lives (``train.device``); the sampling generators stay on the CPU.
    """

    def __init__(
        self,
        capacity: int,
        *,
        n_envs: int,
        frame_dim: int,
        history: int,
        n_actions: int,
        min_episode_steps: int,
        seed: int | Sequence[int] = 0,
        device: torch.device | str = "cpu",
        continuous: bool = False,
    ):
        seeds = [int(x) for x in seed] if isinstance(seed, Sequence) else [int(seed)]
        groups = len(seeds)
        if groups < 1 or n_envs % groups or capacity % groups:
            raise ValueError(f"{groups} seeds cannot split {n_envs} environments / capacity {capacity} evenly")
        if groups > 1 and (capacity // groups) % (n_envs // groups):
            raise ValueError(
                f"each seed's ring ({capacity // groups}) must hold whole steps of its {n_envs // groups} environments"
            )
        if capacity < n_envs:
            raise ValueError(f"replay capacity {capacity} is smaller than one batch of {n_envs} environments")
        if not continuous and n_actions > 255:
            raise ValueError(f"at most 255 actions fit the uint8 action store, got {n_actions}")
        self.capacity, self.n_envs, self.frame_dim = int(capacity), int(n_envs), int(frame_dim)
        self.history, self.n_actions, self.continuous = int(history), int(n_actions), bool(continuous)
        self.device = dev = torch.device(device)
        # the episodes that can hold stored transitions, plus one in progress per env
        self.n_slots = math.ceil(self.capacity / max(1, int(min_episode_steps))) + 2 * self.n_envs + 1
        C, Fd, H = self.capacity, self.frame_dim, self.history
        # one frame store, so that a sample is one gather: frame ring | next-frame ring | prefixes
        self._frames = torch.zeros(2 * C + self.n_slots * H, Fd, device=dev)
        self.frame = self._frames[:C]
        self.next_frame = self._frames[C : 2 * C]
        if self.continuous:
            self.action = torch.zeros(C, self.n_actions, dtype=torch.float32, device=dev)
        else:
            self.action = torch.zeros(C, dtype=torch.uint8, device=dev)
        self.reward = torch.zeros(C, dtype=torch.float32, device=dev)
        self.done = torch.zeros(C, dtype=torch.bool, device=dev)
        self.terminated = torch.zeros(C, dtype=torch.bool, device=dev)
        self.step = torch.zeros(C, dtype=torch.int32, device=dev)
        self.slot = torch.zeros(C, dtype=torch.int32, device=dev)
        self.prefix = self._frames[2 * C :].view(self.n_slots, H, Fd)
        self.env_slot = torch.full((self.n_envs,), -1, dtype=torch.int64, device=dev)  # slot of each env's episode
        self.written = 0  # transitions ever written (the ring's write head is written % capacity)
        self.episodes = 0  # episodes ever started (slot = episodes % n_slots)
        self.groups = groups
        # CPU generators (their states are checkpointed); the drawn indices move to the storage's device
        self.generators = [torch.Generator().manual_seed(x) for x in seeds]
        k = torch.arange(H + 1, device=dev)  # window position, 0 = oldest
        self._step_offset = k - H  # step of window frame k = s - H + k
        self._ring_lag = (H - k) * self.n_envs  # its write index = g - (H - k) B (lock step)

    def __len__(self) -> int:
        return min(self.written, self.capacity)

    @property
    def nbytes(self) -> int:
        """Bytes held by the storage (allocated up front)."""
        tensors = (self._frames, self.action, self.reward, self.done, self.terminated, self.step, self.slot)
        return sum(t.numel() * t.element_size() for t in tensors)

    def extend(self, data: TensorDictBase, step: torch.Tensor) -> None:
        """Add a collector batch ``data`` [B, T] (or [B]); ``step`` [B, T] is each row's step
        in its episode (0 at the reset observation)."""
        if data.batch_dims == 1:
            data, step = data.unsqueeze(1), step.reshape(-1, 1)
        B, T = data.batch_size
        if B != self.n_envs:
            raise ValueError(f"the replay buffer was built for {self.n_envs} environments, got a batch of {B}")
        Fd, W = self.frame_dim, (self.history + 1) * self.frame_dim
        obs = data["observation"]
        if obs.shape[-1] != W:
            raise ValueError(f"observation has {obs.shape[-1]} features, expected (H+1) x F = {W}")
        step = step.reshape(B, T).to(torch.int64)
        if self.written + B * T > self.capacity and self.capacity < (self.history + 1) * B:
            raise ValueError(
                f"a replay of {self.capacity} transitions cannot wrap around with {B} environments and {self.history} "
                f"past frames: after it wraps, a transition's history is overwritten before it can be sampled; "
                f"give it at least (history + 1) x n_envs = {(self.history + 1) * B}"
            )
        for t in range(T):  # T is the steps per collector batch (1 by default): a short loop
            s = step[:, t]
            starts = (s == 0).nonzero().squeeze(-1)
            if starts.numel():
                slots = (self.episodes + torch.arange(starts.numel(), device=self.device)) % self.n_slots
                self.episodes += int(starts.numel())
                self.env_slot[starts] = slots
                past = obs[starts, t, : W - Fd].reshape(-1, self.history, Fd)
                self.prefix[slots] = past
            if (self.env_slot < 0).any():
                raise ValueError("the first transition of every environment must be an episode start (step 0)")
            pos = (self.written + torch.arange(B, device=self.device)) % self.capacity
            self.frame[pos] = obs[:, t, W - Fd :]
            self.next_frame[pos] = data["next", "observation"][:, t, W - Fd :]
            action = data["action"][:, t]
            self.action[pos] = action.to(torch.float32) if self.continuous else action.argmax(-1).to(torch.uint8)
            self.reward[pos] = data["next", "reward"][:, t].reshape(B)
            self.done[pos] = data["next", "done"][:, t].reshape(B)
            self.terminated[pos] = data["next", "terminated"][:, t].reshape(B)
            self.step[pos] = s.to(torch.int32)
            self.slot[pos] = self.env_slot.to(torch.int32)
            self.written += B

    def _valid(self, g: torch.Tensor) -> torch.Tensor:
        """Transitions (global write indices ``g``) whose whole history is still stored."""
        s = self.step[g % self.capacity].to(torch.int64)
        oldest = g - s.clamp(max=self.history) * self.n_envs
        return oldest >= self.written - self.capacity

    def sample_indices(self, n: int) -> torch.Tensor:
        """``n`` global write indices drawn uniformly among the sampleable transitions; with K
        seeds, ``n`` of each seed's own (``[K * n]``, seed-major), from each seed's generator."""
        if self.written == 0:
            raise RuntimeError("the replay buffer is empty")
        K = self.groups
        per_seed = self.n_envs // K
        written, capacity = self.written // K, self.capacity // K  # one seed's (lock step)
        low = max(0, written - capacity)
        span = written - low
        out: list[torch.Tensor] = []
        for k, generator in enumerate(self.generators):  # K draws per replay sample, not per row
            drawn: list[torch.Tensor] = []
            kept = 0
            while kept < n:  # rejection of the few oldest transitions that lost their history
                # seed k's own write index
                g = (low + torch.randint(span, (2 * n,), generator=generator)).to(self.device)
                if K > 1:  # -> the shared buffer's: step, then row k * B_seed + b
                    g = torch.div(g, per_seed, rounding_mode="floor") * self.n_envs + k * per_seed + g % per_seed
                if self.written > self.capacity:
                    g = g[self._valid(g)]
                drawn.append(g)
                kept += g.numel()
            out.append((drawn[0] if len(drawn) == 1 else torch.cat(drawn))[:n])
        return out[0] if K == 1 else torch.cat(out)

    def gather_tensors(self, g: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """``(observation, action_index [n,1], reward [n,1], next_observation, terminated [n,1], done [n,1])``
        of the transitions at global indices ``g`` [n] (a continuous action: its [n, n_actions] float32 values),
        one gather of ``H + 2`` frames each (ring, or before step ``H`` the episode's prefix, and the next frame).
        """
        H, C = self.history, self.capacity
        i = g % C
        v = self.step[i].to(torch.int64).unsqueeze(1) + self._step_offset  # step of each window frame [n, H+1]
        ring = (g.unsqueeze(1) - self._ring_lag) % C
        prefix = (2 * C + H + self.slot[i].to(torch.int64) * H).unsqueeze(1) + v  # slot's row v + H (v < 0)
        index = torch.cat([torch.where(v >= 0, ring, prefix), (C + i).unsqueeze(1)], 1)  # [n, H+2]
        n = g.numel()
        frames = self._frames.index_select(0, index.view(-1)).view(n, H + 2, self.frame_dim)
        return (
            frames[:, : H + 1].reshape(n, -1),
            self.action[i] if self.continuous else self.action[i].to(torch.int64).unsqueeze(-1),
            self.reward[i].unsqueeze(-1),
            frames[:, 1:].reshape(n, -1),
            self.terminated[i].unsqueeze(-1),
            self.done[i].unsqueeze(-1),
        )

    def gather(self, g: torch.Tensor) -> TensorDict:
        """The transitions at global indices ``g`` [n] as a TensorDict with TorchRL's loss keys
        (``action`` one-hot for DQNLoss, the float action for DDPGLoss / TD3Loss)."""
        obs, action, reward, next_obs, terminated, done = self.gather_tensors(g)
        n = g.numel()
        return TensorDict(
            {
                "observation": obs,
                "action": action if self.continuous else F_.one_hot(action.squeeze(-1), self.n_actions),
                "next": TensorDict(
                    {"observation": next_obs, "reward": reward, "done": done, "terminated": terminated},
                    batch_size=[n],
                ),
            },
            batch_size=[n],
        )

    def sample(self, n: int) -> TensorDict:
        """``n`` transitions drawn uniformly (with replacement), as a TensorDict."""
        return self.gather(self.sample_indices(n))

    def sample_tensors(self, n: int) -> tuple[torch.Tensor, ...]:
        """``n`` transitions drawn uniformly (with replacement), as :meth:`gather_tensors`."""
        return self.gather_tensors(self.sample_indices(n))

    def _config(self) -> dict[str, int]:
        """The sizes a checkpoint must match to be loaded into this buffer."""
        keys = ("capacity", "n_envs", "frame_dim", "history", "n_actions", "n_slots", "groups", "continuous")
        return {k: getattr(self, k) for k in keys}

    def state_dict(self) -> dict:
        """The filled part of the storage, the counters and the sampling RNG."""
        n = len(self)
        return {
            "config": self._config(),
            "written": self.written,
            "episodes": self.episodes,
            "env_slot": self.env_slot.clone(),
            "generators": [g.get_state() for g in self.generators],
            "prefix": self.prefix.clone(),
            **{k: getattr(self, k)[:n].clone() for k in _COLUMNS},
        }

    def load_state_dict(self, state: dict) -> None:
        mine = self._config()
        saved = {"continuous": False, **state["config"]}  # checkpoints before continuous actions
        if saved != mine:
            raise ValueError(f"replay buffer checkpoint is for {saved}, this buffer is {mine}")
        self.written, self.episodes = int(state["written"]), int(state["episodes"])
        self.env_slot.copy_(state["env_slot"])
        for generator, rng_state in zip(self.generators, state["generators"]):
            generator.set_state(rng_state)
        self.prefix.copy_(state["prefix"])
        n = len(self)
        for k in _COLUMNS:
            getattr(self, k)[:n] = state[k]


_COLUMNS = ("frame", "next_frame", "action", "reward", "done", "terminated", "step", "slot")
