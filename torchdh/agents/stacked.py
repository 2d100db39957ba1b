"""K DQN agents trained as one: parameters stacked along a leading seed axis (``train.seeds``).

The per-update cost of the paper's 2 x 64 Q-network on 32 samples is almost all per-call
overhead (the arithmetic is microseconds), paid again by every seed that trains in its own
process. :class:`StackedDQN` holds the K seeds' online and target parameters as ``[K, ...]``
tensors and runs one update for all of them: batched matmuls (``torch.baddbmm``) for the K
networks, the K losses summed (each seed's gradient is its own loss's: the seeds share no
parameter), each seed's gradient clipped by its own norm, and one fused Adam step over the
stacked tensors (Adam is elementwise: a per-seed Adam).

Each seed keeps what makes it that seed: its network is initialised as a single-seed run's
(``torch.manual_seed(seed)`` then :meth:`DQNAgent.build`), it explores from its own stream
(:class:`~torchdh.agents.dqn.SeededEGreedy`, block k of the rows), samples its own replay
block from its own generator (:class:`~torchdh.agents.replay.FrameReplayBuffer` with K
seeds) and draws its own seasons (the env's per-block season generators). The target copy
schedule (every ``target_update_interval`` updates) is every seed's.

What differs from K single-seed runs (float rounding only, never data): the env's surrogate
runs on ``K x B`` rows instead of B, the networks as batched matmuls, and the fused Adam
processes each tensor's vector tail in scalar code (which elements fall in the tail depends
on the tensor's length); the kernels for different shapes round some results differently
(a season's return agrees to ~1e-7 relative). So for K > 1 a seed's run leaves its
single-seed run's in the last bits and then diverges within its seed spread: the same in
distribution, not bitwise. With K = 1 the stacked path is bit-identical to the single-seed
trainer (``tests/test_train_seeds.py``): the weights are stored transposed (``[K, in, out]``,
so that their gradients need no copy) but acting and the gradient norms use ``nn.Linear``'s
layout, whose kernels round as the single network's do.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.data import OneHot
from torchrl.modules import QValueModule

from torchdh import fastpaths
from torchdh.agents.dqn import _ACTIVATION_FN, _DISTANCES, DQNAgent, SeededEGreedy, td_prediction_and_target

__all__ = ["StackedDQN", "StackedQValueActor", "stacked_dqn_gradients", "stacked_q_values"]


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


# d activation / d pre-activation from (pre-activation z, activation a), as autograd's backward computes it
_ACTIVATION_GRADS = {
    "relu": lambda z, a: a > 0,
    "tanh": lambda z, a: 1 - a * a,
    "elu": lambda z, a: torch.where(z > 0, torch.ones_like(z), torch.exp(z)),
}
# d distance(pred, target) / d pred, elementwise, from diff = pred - target
_DISTANCE_GRADS = {
    "smooth_l1": lambda diff: diff.clamp(-1.0, 1.0),  # Huber with beta = 1 (DQNLoss's)
    "l2": lambda diff: 2 * diff,
    "l1": lambda diff: torch.sign(diff),
}


def stacked_dqn_gradients(
    online: Sequence[torch.Tensor],
    target_params: Sequence[torch.Tensor],
    observation: torch.Tensor,
    action: torch.Tensor,
    reward: torch.Tensor,
    next_observation: torch.Tensor,
    terminated: torch.Tensor,
    *,
    gamma: float,
    double_dqn: bool,
    activation: str,
    loss_function: str,
    max_norm: float | None = None,
) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """The K seeds' DQN losses [K] and their gradients w.r.t. ``online`` (each seed's loss's own),
    with the backward of the K MLPs written out: no autograd graph.

    The same loss as :meth:`StackedDQN.losses` (the TD(0) pair of :func:`td_prediction_and_target`,
    ``distance(pred, target)`` averaged over the n samples) and the same gradients as its
    ``backward()``, from the same kernels (``tests/test_agents.py`` checks them equal). Tensors are
    ``[K, n, ...]``; ``online``/``target_params`` are :class:`StackedDQN`'s ``[K, in, out]`` weights
    and ``[K, out]`` biases. ``max_norm``: each seed's gradients clipped to that 2-norm (in their
    storage order). Pure tensor code, so ``torch.compile`` can fuse it (``train.compile``).
    """
    act = _ACTIVATION_FN[activation]
    n_layers = len(online) // 2
    inputs, pre = [observation], []  # each layer's input, and each hidden layer's pre-activation
    x = observation
    for i in range(n_layers):
        x = torch.baddbmm(online[2 * i + 1].unsqueeze(1), x, online[2 * i])
        if i < n_layers - 1:
            pre.append(x)
            x = act(x)
            inputs.append(x)
    q = x
    pred = q.gather(-1, action).squeeze(-1)
    next_q = stacked_q_values(next_observation, target_params, act)
    if double_dqn:
        best = stacked_q_values(next_observation, online, act).argmax(-1, keepdim=True)
        next_value = next_q.gather(-1, best)
    else:
        next_value = next_q.max(-1, keepdim=True).values
    target = (reward + gamma * (~terminated).to(reward.dtype) * next_value).squeeze(-1)
    losses = _DISTANCES[loss_function](pred, target, reduction="none").mean(-1)
    # backward: d(sum_k loss_k)/d pred = distance'(pred - target) / n (the mean over the n samples)
    d_pred = _DISTANCE_GRADS[loss_function](pred - target) * (1.0 / pred.shape[-1])
    d_out = torch.zeros_like(q).scatter_(-1, action, d_pred.unsqueeze(-1))
    grads: list[torch.Tensor] = [torch.empty(0)] * len(online)
    for i in range(n_layers - 1, -1, -1):
        grads[2 * i] = torch.bmm(inputs[i].transpose(1, 2), d_out)
        grads[2 * i + 1] = d_out.sum(1)
        if i > 0:
            d_in = torch.bmm(d_out, online[2 * i].transpose(1, 2))
            d_out = d_in * _ACTIVATION_GRADS[activation](pre[i - 1], inputs[i])
    if max_norm is not None:
        scale = _clip_scale(grads, max_norm)
        grads = [g * scale.view(-1, *[1] * (g.dim() - 1)) for g in grads]
    return losses, grads


def _clip_scale(grads: Sequence[torch.Tensor], max_norm: float) -> torch.Tensor:
    """Per-seed factor [K] that brings each seed's gradients to a 2-norm of at most ``max_norm``."""
    K = grads[0].shape[0]
    norms = torch.stack([torch.linalg.vector_norm(g.reshape(K, -1), dim=1) for g in grads])  # [P, K]
    return (max_norm / (torch.linalg.vector_norm(norms, dim=0) + 1e-6)).clamp(max=1.0)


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
    """K :class:`DQNAgent` s (``agents``, one per seed, built alike) trained by one update.

    ``update`` takes tensors with a leading seed axis ``[K, n, ...]`` (the replay's K blocks)
    and returns the K losses; :meth:`write_back` copies the stacked parameters into the
    per-seed agents (to save them as single-seed runs save theirs).
    """

    def __init__(self, agents: Sequence[DQNAgent], seeds: Sequence[int], compile: bool = False):
        if len(agents) != len(seeds) or not agents:
            raise ValueError(f"need one agent per seed, got {len(agents)} agents for {len(seeds)} seeds")
        first = agents[0]
        if first.loss_impl != "lean":
            raise ValueError("train.seeds trains the agents with the lean loss: set agent.loss_impl=lean")
        self.agents = list(agents)
        self.online = [t.requires_grad_() for t in _stack([a._online for a in agents])]
        self.target = _stack([a._target for a in agents])
        group = first.optimizer.param_groups[0]
        self.optimizer = torch.optim.Adam(
            self.online, lr=group["lr"], betas=group["betas"], eps=group["eps"], fused=True
        )
        expl = first.exploration
        self.exploration = SeededEGreedy(
            OneHot(first.n_actions),
            seeds=seeds,
            eps_init=float(expl.eps_init),
            eps_end=float(expl.eps_end),
            annealing_num_steps=int(expl.annealing_num_steps),
        ).to(first.exploration.eps.device)
        self.actor = StackedQValueActor(self.online, _ACTIVATION_FN[first.activation])
        greedy = QValueModule(spec=OneHot(first.n_actions), action_value_key="action_value")
        self.policy = TensorDictSequential(self.actor, greedy, self.exploration)
        self.grad_clip = first.grad_clip
        self.gamma = first.gamma
        self.double_dqn = bool(first.loss.double_dqn)
        self.distance = _DISTANCES[first.loss.loss_function]
        self.activation = _ACTIVATION_FN[first.activation]
        self.target_update_interval = first.target_update_interval
        self.updates = 0
        self.compiled = bool(compile)
        gradients = functools.partial(
            stacked_dqn_gradients,
            gamma=self.gamma,
            double_dqn=self.double_dqn,
            activation=first.activation,
            loss_function=str(first.loss.loss_function),
            max_norm=self.grad_clip if self.compiled else None,
        )
        # compiled: inductor fuses the elementwise work and the clipping into few kernels
        self._gradients = torch.compile(gradients, fullgraph=True, dynamic=False) if self.compiled else gradients

    @property
    def n_seeds(self) -> int:
        return len(self.agents)

    @property
    def epsilon(self) -> float:
        return float(self.exploration.eps)

    def losses(
        self,
        observation: torch.Tensor,
        action: torch.Tensor,
        reward: torch.Tensor,
        next_observation: torch.Tensor,
        terminated: torch.Tensor,
    ) -> torch.Tensor:
        """The K seeds' DQN losses [K] (:meth:`DQNAgent.lean_loss` of each, on [K, n, ...] tensors)."""
        pred, target = td_prediction_and_target(
            self._q, self.online, self.target, self.gamma, self.double_dqn,
            observation, action, reward, next_observation, terminated,
        )  # fmt: skip
        return self.distance(pred, target, reduction="none").mean(-1)

    def _q(self, x: torch.Tensor, params: list[torch.Tensor]) -> torch.Tensor:
        return stacked_q_values(x, params, self.activation)

    def update(self, batch: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """One gradient step of every seed and the target schedule; the K losses.

        The gradients come from :func:`stacked_dqn_gradients` (the backward written out, no
        autograd graph), clipped per seed, then one fused Adam step."""
        with torch.no_grad():
            losses, grads = self._gradients(self.online, self.target, *batch)
            for p, g in zip(self.online, grads):
                p.grad = g
            if self.grad_clip is not None and not self.compiled:
                self._clip_per_seed(self.grad_clip)
        fastpaths.adam_step(self.optimizer, self.online)
        self.updates += 1
        if self.updates % self.target_update_interval == 0:
            with torch.no_grad():
                torch._foreach_copy_(self.target, [p.detach() for p in self.online])
        return losses

    def _clip_per_seed(self, max_norm: float) -> None:
        """Each seed's gradients scaled to a 2-norm of at most ``max_norm`` (clip_grad_norm_ per seed)."""
        K = self.n_seeds
        grads = [p.grad for p in self.online]
        if K == 1:  # the norm summed in nn.Linear's element order ([out, in]): the single-seed run's rounding
            grads_in_order = [g.transpose(1, 2) if g.dim() == 3 else g for g in grads]
        else:  # float rounding only: no transposed copy
            grads_in_order = grads
        scale = _clip_scale(grads_in_order, max_norm)
        for g in grads:
            g.mul_(scale.view(K, *[1] * (g.dim() - 1)))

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

    # ------------------------------------------------------------------ checkpoint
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
        with torch.no_grad():
            torch._foreach_copy_(self.online, list(state["online"]))
            torch._foreach_copy_(self.target, list(state["target"]))
        self.optimizer.load_state_dict(state["optimizer"])
        self.exploration.load_state_dict(state["exploration"])
        self.exploration.set_generator_states(state["exploration_rng"])
        self.updates = int(state["updates"])
