"""K agents trained as one: parameters stacked along a leading seed axis (``train.seeds``).

:class:`StackedDQN` holds the K seeds' online and target parameters as ``[K, ...]`` tensors and runs one
update for all: batched matmuls, the K losses summed (the seeds share no parameter), each seed's gradient
clipped by its own norm, one fused Adam step. Each seed keeps its own initialisation, exploration stream,
replay block and season draws. For K > 1 the kernels round differently than K single-seed runs (the same
in distribution, not bitwise); with K = 1 it is bit-identical to the single-seed trainer: the weights are
stored transposed (``[K, in, out]``) but acting and the gradient norms use ``nn.Linear``'s layout.
``train.compile=true`` hands the loss, its gradients (``torch.func.grad``) and the clipping to
``torch.compile`` as one graph.

:class:`StackedActorCritic` does the same for DDPG and TD3 (:mod:`torchdh.agents.actor_critic`): the actors
``[K, out, in]``, the critics ``[K x C, out, in]`` (C = 2 twin critics for TD3), one critic and one actor
Adam step for all seeds; the same update as K single-seed agents to float rounding (batched matmuls).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.data import OneHot
from torchrl.modules import QValueModule

from torchdh import fastpaths
from torchdh.agents.actor_critic import ActorCriticAgent, LeanActorCriticLosses, SeededGaussianNoise
from torchdh.agents.dqn import (
    _ACTIVATION_FN,
    _DISTANCES,
    DQNAgent,
    SeededEGreedy,
    mlp_forward,
    td_prediction_and_target,
)
from torchdh.agents.replay import FrameReplayBuffer

__all__ = ["StackedActorCritic", "StackedDQN", "StackedQValueActor", "stacked_q_values"]


def stacked_q_values(x: torch.Tensor, params: Sequence[torch.Tensor], activation: Any) -> torch.Tensor:
    """K MLPs at once: ``x`` [K, n, in], ``params`` (transposed weight [K, in, out], bias [K, out])
    per layer. The weights are stored transposed so that their gradients come out contiguous
    (``AccumulateGrad`` then keeps them instead of copying)."""
    last = len(params) - 2
    for i in range(0, len(params), 2):
        x = torch.baddbmm(params[i + 1].unsqueeze(1), x, params[i])
        if i < last:
            x = activation(x)
    return x


def _clip_per_seed(
    grads: Sequence[torch.Tensor], max_norm: float, n_seeds: int | None = None, transposed: bool = True
) -> list[torch.Tensor]:
    """Each seed's gradients scaled to a 2-norm of at most ``max_norm`` (``clip_grad_norm_`` per seed); a
    gradient's leading axis holds ``n_seeds`` equal seed-major blocks (default: one row per seed). ``transposed``:
    the weights are stored ``[K, in, out]`` (:class:`StackedDQN`)."""
    K = grads[0].shape[0] if n_seeds is None else int(n_seeds)
    if K == 1 and transposed:  # the norm summed in nn.Linear's element order ([out, in]): the single run's rounding
        in_order = [g.transpose(1, 2) if g.dim() == 3 else g for g in grads]
    else:  # float rounding only: no transposed copy
        in_order = grads
    norms = torch.stack([torch.linalg.vector_norm(g.reshape(K, -1), dim=1) for g in in_order])  # [P, K]
    scale = (max_norm / (torch.linalg.vector_norm(norms, dim=0) + 1e-6)).clamp(max=1.0)
    return [g * scale.repeat_interleave(g.shape[0] // K).view(-1, *[1] * (g.dim() - 1)) for g in grads]


def _seed_minibatches(
    replay: FrameReplayBuffer, n_seeds: int, n_updates: int, batch_size: int
) -> list[tuple[torch.Tensor, ...]]:
    """``n_updates`` minibatches of ``[K, batch_size, ...]`` tensors from one draw of the replay's K blocks."""
    tensors = replay.sample_tensors(n_updates * batch_size)[:5]  # [K * m, ...] seed-major
    parts = [t.view(n_seeds, -1, *t.shape[1:]).split(batch_size, dim=1) for t in tensors]
    return [tuple(p[u] for p in parts) for u in range(n_updates)]


@torch.no_grad()
def _copy(dst: Sequence[torch.Tensor], src: Sequence[torch.Tensor]) -> None:
    for d, t in zip(dst, src):
        d.copy_(t)


def _stack(per_seed: Sequence[Sequence[torch.Tensor]]) -> list[torch.Tensor]:
    """Per-seed layer tensors (weight [out, in], bias [out], ...) -> stacked ``[K, in, out]`` / ``[K, out]``."""
    stacked = []
    for layer in zip(*per_seed):
        t = torch.stack([p.detach() for p in layer])
        stacked.append(t.transpose(1, 2).contiguous() if t.dim() == 3 else t.clone())
    return stacked


def _seed_view(t: torch.Tensor, k: int) -> torch.Tensor:
    """Seed k's tensor in ``nn.Linear``'s layout (weight [out, in], bias [out])."""
    return t[k].t() if t.dim() == 3 else t[k]


class StackedQValueActor(TensorDictModuleBase):
    """Action values of K stacked Q-networks for K equal blocks of rows (``observation``
    [K * B, obs] -> ``action_value`` [K * B, A]); TorchRL's ``QValueModule`` picks the action."""

    def __init__(self, params: Sequence[torch.Tensor], activation: Any):
        super().__init__()
        self.in_keys = ["observation"]
        self.out_keys = ["action_value"]
        self.params = list(params)
        self.activation = activation

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        observation = tensordict.get("observation")
        K = self.params[0].shape[0]
        with torch.no_grad():
            # acting runs a few rows per seed: MKL's small-row kernel rounds a contiguous [in, out]
            # weight differently than nn.Linear's [out, in] one, so act on nn.Linear's layout
            # (a copy of K small matrices per step) and stay bit-identical to the single-seed run
            params = [p.transpose(1, 2).contiguous().transpose(1, 2) if p.dim() == 3 else p for p in self.params]
            values = stacked_q_values(observation.reshape(K, -1, observation.shape[-1]), params, self.activation)
        values = values.reshape(*observation.shape[:-1], values.shape[-1])
        tensordict.set("action_value", values)
        return tensordict


class StackedDQN:
    """K :class:`DQNAgent` s (one per seed, built alike) trained by one update of ``[K, n, ...]`` tensors (the
    replay's K blocks); :meth:`write_back` copies the stacked parameters into the per-seed agents."""

    compiles = True  # train.compile: the loss, its gradients and the clipping in one inductor graph

    def __init__(self, agents: Sequence[DQNAgent], seeds: Sequence[int], compile: bool = False):
        if len(agents) != len(seeds) or not agents:
            raise ValueError(f"need one agent per seed, got {len(agents)} agents for {len(seeds)} seeds")
        first = agents[0]
        if first.loss_impl != "lean":
            raise ValueError(
                "train.seeds and train.compile train the stacked lean update: set agent.loss_impl=lean "
                "(or train one seed per process with train.compile=false)"
            )
        self.agents = list(agents)
        self.online = [t.requires_grad_() for t in _stack([a._online for a in agents])]
        self.target = _stack([a._target for a in agents])
        group = first.optimizer.param_groups[0]
        self.optimizer = torch.optim.Adam(
            self.online, lr=group["lr"], betas=group["betas"], eps=group["eps"], fused=True
        )
        expl = first.exploration
        schedule = {"eps_init": float(expl.eps_init), "eps_end": float(expl.eps_end)}
        steps = int(expl.annealing_num_steps)
        self.exploration = SeededEGreedy(OneHot(first.n_actions), seeds=seeds, **schedule, annealing_num_steps=steps)
        self.exploration.to(expl.eps.device)
        self.actor = StackedQValueActor(self.online, _ACTIVATION_FN[first.activation])
        greedy = QValueModule(spec=OneHot(first.n_actions), action_value_key="action_value")
        self.policy = TensorDictSequential(self.actor, greedy, self.exploration)
        self.grad_clip, self.gamma, self.double_dqn = first.grad_clip, first.gamma, bool(first.loss.double_dqn)
        self.distance, self.activation = _DISTANCES[first.loss.loss_function], _ACTIVATION_FN[first.activation]
        self.target_update_interval, self.updates, self.compiled = first.target_update_interval, 0, bool(compile)
        # compiled: the loss, its gradients and the clipping in one inductor graph
        self._compiled_gradients = torch.compile(self._gradients, fullgraph=True, dynamic=False) if compile else None

    @property
    def n_seeds(self) -> int:
        return len(self.agents)

    def losses(
        self,
        observation: torch.Tensor,
        action: torch.Tensor,
        reward: torch.Tensor,
        next_observation: torch.Tensor,
        terminated: torch.Tensor,
        online: Sequence[torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """The K seeds' DQN losses [K] (:meth:`DQNAgent.lean_loss` of each, on [K, n, ...] tensors) of the
        ``online`` parameters (default: :attr:`online`)."""
        pred, target = td_prediction_and_target(
            self._q, list(self.online if online is None else online), self.target, self.gamma, self.double_dqn,
            observation, action, reward, next_observation, terminated,
        )  # fmt: skip
        return self.distance(pred, target, reduction="none").mean(-1)

    def _gradients(self, online: Sequence[torch.Tensor], *batch: torch.Tensor) -> tuple[torch.Tensor, list]:
        """The K losses and each seed's (clipped) gradients w.r.t. ``online``, as a pure function
        (``torch.func.grad``): what ``train.compile`` hands to ``torch.compile``."""

        def total(params: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, torch.Tensor]:
            losses = self.losses(*batch, online=params)
            return losses.sum(), losses  # the seeds share no parameter: each gradient is its own loss's

        grads, losses = torch.func.grad(total, has_aux=True)(tuple(online))
        grads = list(grads)
        return losses, grads if self.grad_clip is None else _clip_per_seed(grads, self.grad_clip)

    def _q(self, x: torch.Tensor, params: list[torch.Tensor]) -> torch.Tensor:
        return stacked_q_values(x, params, self.activation)

    def minibatches(self, replay: FrameReplayBuffer, n_updates: int, batch_size: int) -> list[tuple[torch.Tensor, ...]]:
        """``n_updates`` minibatches of ``[K, batch_size, ...]`` tensors from one draw of the replay's K blocks."""
        return _seed_minibatches(replay, self.n_seeds, n_updates, batch_size)

    def update(self, batch: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """One gradient step of every seed (autograd, or the compiled :meth:`_gradients`) and the target
        schedule; the K losses."""
        if self.compiled:
            with torch.no_grad():
                losses, grads = self._compiled_gradients([p.detach() for p in self.online], *batch)
        else:
            losses = self.losses(*batch)
            for p in self.online:
                p.grad = None
            losses.sum().backward()
            losses, grads = losses.detach(), [p.grad for p in self.online]
            if self.grad_clip is not None:
                with torch.no_grad():
                    grads = _clip_per_seed(grads, self.grad_clip)
        for p, g in zip(self.online, grads):
            p.grad = g
        fastpaths.adam_step(self.optimizer, self.online)
        self.updates += 1
        if self.updates % self.target_update_interval == 0:
            _copy(self.target, self.online)
        return losses

    def write_back(self) -> list[DQNAgent]:
        """The per-seed agents holding their seed's online and target parameters now."""
        with torch.no_grad():
            for k, agent in enumerate(self.agents):
                for p, stacked in zip(agent._online, self.online):
                    p.copy_(_seed_view(stacked, k))
                for p, stacked in zip(agent._target, self.target):
                    p.copy_(_seed_view(stacked, k))
                agent.exploration.eps.copy_(self.exploration.eps)
                agent.updates = self.updates
        return self.agents

    def state_dict(self) -> dict[str, Any]:
        return {
            "online": [p.detach().clone() for p in self.online],
            "target": [p.clone() for p in self.target],
            "optimizer": self.optimizer.state_dict(),
            "exploration": self.exploration.state_dict(),
            "exploration_rng": self.exploration.generator_states(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        _copy(self.online, state["online"])
        _copy(self.target, state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.exploration.load_state_dict(state["exploration"])
        self.exploration.set_generator_states(state["exploration_rng"])
        self.updates = int(state["updates"])


class StackedActor(TensorDictModuleBase):
    """K stacked deterministic actors for K equal blocks of rows (``observation`` [K * B, obs] -> ``action``
    [K * B, 1] K); :class:`~torchdh.agents.actor_critic.SeededGaussianNoise` after it explores."""

    def __init__(self, learner: StackedActorCritic):
        super().__init__()
        self.in_keys, self.out_keys = ["observation"], ["action"]
        self.learner = learner

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        observation = tensordict.get("observation")
        K = self.learner.n_seeds
        with torch.no_grad():
            action = self.learner._policy(observation.reshape(K, -1, observation.shape[-1]), self.learner._actor)
        tensordict.set("action", action.reshape(*observation.shape[:-1], action.shape[-1]))
        return tensordict


class StackedActorCritic(LeanActorCriticLosses):
    """K :class:`~torchdh.agents.actor_critic.ActorCriticAgent` s (DDPG or TD3, one per seed, built alike) trained
    by one update of ``[K, n, ...]`` tensors (the replay's K blocks): each seed's critic loss and, every
    ``policy_delay`` updates, its actor loss and soft target update, as :meth:`ActorCriticAgent.update` computes
    them; :meth:`write_back` copies the stacked parameters into the per-seed agents."""

    compiles = False  # train.compile is refused (stacked_learner_of), not ignored

    def __init__(self, agents: Sequence[ActorCriticAgent], seeds: Sequence[int], compile: bool = False):
        if len(agents) != len(seeds) or not agents:
            raise ValueError(f"need one agent per seed, got {len(agents)} agents for {len(seeds)} seeds")
        if compile:
            raise ValueError(f"{type(self).__name__} does not compile its update: set train.compile=false")
        first = agents[0]
        if first.loss_impl != "lean":
            raise ValueError("train.seeds trains the stacked lean update: set agent.loss_impl=lean")
        self.agents = list(agents)
        self.algorithm, self.gamma, self.grad_clip = first.algorithm, first.gamma, first.grad_clip
        self.policy_delay, self.updates = first.policy_delay, 0
        self.n_critics = 2 if first.algorithm == "td3" else 1
        self._low, self._high, self._act = first._low, first._high, first._act
        self.loss_function, self._smoothing = first.loss_function, first._smoothing
        self._actor = [t.requires_grad_() for t in self._stack([a._actor for a in agents], 1)]
        self._actor_target = self._stack([a._actor_target for a in agents], 1)
        self._critic = [t.requires_grad_() for t in self._stack([a._critic for a in agents], self.n_critics)]
        self._critic_target = self._stack([a._critic_target for a in agents], self.n_critics)
        lr = [opt.param_groups[0]["lr"] for opt in (first.actor_optimizer, first.critic_optimizer)]
        self.actor_optimizer = torch.optim.Adam(self._actor, lr=lr[0], fused=True)
        self.critic_optimizer = torch.optim.Adam(self._critic, lr=lr[1], fused=True)
        expl = first.exploration
        self.exploration = SeededGaussianNoise(
            expl.spec["action"],
            seeds=seeds,
            sigma_init=float(expl.sigma_init),
            sigma_end=float(expl.sigma_end),
            annealing_num_steps=int(expl.annealing_num_steps),
            device=expl.sigma.device,
        )
        self.exploration.sigma.copy_(expl.sigma)
        self.soft_weight = 1 - first.target_updater.eps  # SoftUpdate's lerp weight, 1 - eps = tau
        self.policy = TensorDictSequential(StackedActor(self), self.exploration)

    @staticmethod
    def _stack(per_seed: Sequence[Sequence[torch.Tensor]], per_seed_nets: int) -> list[torch.Tensor]:
        """Per-seed layer tensors (``[C, out, in]`` / ``[C, out]`` for C stacked critics, else ``[out, in]`` /
        ``[out]``) -> ``[K x C, out, in]`` / ``[K x C, out]``, seed-major."""

        def rows(p: torch.Tensor) -> torch.Tensor:
            p = p.detach()
            return p if per_seed_nets > 1 else p.unsqueeze(0)

        return [torch.cat([rows(p) for p in layer]).clone() for layer in zip(*per_seed)]

    @property
    def n_seeds(self) -> int:
        return len(self.agents)

    def _q(self, observation: torch.Tensor, action: torch.Tensor, params: Sequence[torch.Tensor]) -> torch.Tensor:
        """Q(s, a) [K, C, n, 1] of each seed's C critics."""
        x = torch.cat([observation, action], -1)  # [K, n, obs + 1]
        K, n, width = x.shape
        x = x.unsqueeze(1).expand(K, self.n_critics, n, width).reshape(K * self.n_critics, n, width)
        return mlp_forward(x, params, self._act).view(K, self.n_critics, n, 1)

    def _step(self, optimizer: torch.optim.Optimizer, params: list[torch.Tensor], losses: torch.Tensor) -> None:
        for p in params:
            p.grad = None
        losses.sum().backward()  # the seeds share no parameter: each gradient is its own loss's
        if self.grad_clip is not None:
            with torch.no_grad():
                grads = _clip_per_seed([p.grad for p in params], self.grad_clip, self.n_seeds, transposed=False)
            for p, g in zip(params, grads):
                p.grad = g
        fastpaths.adam_step(optimizer, params)

    def minibatches(self, replay: FrameReplayBuffer, n_updates: int, batch_size: int) -> list[tuple[torch.Tensor, ...]]:
        """``n_updates`` minibatches of ``[K, batch_size, ...]`` tensors from one draw of the replay's K blocks."""
        return _seed_minibatches(replay, self.n_seeds, n_updates, batch_size)

    def update(self, batch: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """One critic step of every seed and, every ``policy_delay`` updates, one actor step and the soft target
        update; the K critic losses."""
        self.updates += 1
        value = self.lean_value_loss(*batch)  # [K]
        self._step(self.critic_optimizer, self._critic, value)
        if self.updates % self.policy_delay == 0:
            self._step(self.actor_optimizer, self._actor, self.lean_actor_loss(batch[0]))
            sources, targets = self._actor + self._critic, self._actor_target + self._critic_target
            fastpaths.lerp_(targets, sources, self.soft_weight)
        return value.detach()

    def write_back(self) -> list[ActorCriticAgent]:
        """The per-seed agents holding their seed's actor, critics and targets now."""
        C = self.n_critics
        with torch.no_grad():
            for k, agent in enumerate(self.agents):
                for mine, stacked in ((agent._actor, self._actor), (agent._actor_target, self._actor_target)):
                    for p, s in zip(mine, stacked):
                        p.copy_(s[k].reshape(p.shape))
                for mine, stacked in ((agent._critic, self._critic), (agent._critic_target, self._critic_target)):
                    for p, s in zip(mine, stacked):
                        p.copy_(s[k * C : (k + 1) * C].reshape(p.shape))
                agent.exploration.sigma.copy_(self.exploration.sigma)
                agent.updates = self.updates
        return self.agents

    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": [p.detach().clone() for p in self._actor],
            "actor_target": [p.clone() for p in self._actor_target],
            "critic": [p.detach().clone() for p in self._critic],
            "critic_target": [p.clone() for p in self._critic_target],
            **self._schedule_state(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        for key in ("actor", "actor_target", "critic", "critic_target"):
            _copy(getattr(self, f"_{key}"), state[key])
        self._load_schedule_state(state)
