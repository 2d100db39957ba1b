"""The DQN agent from TorchRL's pieces (paper, appendix "DQN hyperparameters").

``QValueActor`` over a ``torchrl.modules.MLP`` (``observation`` -> K action values) writing the one-hot
``action`` the env's ``OffsetAction`` reads; :class:`SeededEGreedy` exploration (epsilon annealed linearly
over ``exploration.fraction`` of the frames); ``DQNLoss`` with a TD(0) target from a target network copied
every ``target_update_interval`` updates by ``HardUpdate``; Adam, optional gradient-norm clipping.

``agent.loss_impl``: ``torchrl`` runs ``DQNLoss.forward`` on a TensorDict sample; ``lean`` (default) computes
the same loss on the sample's tensors with the parameters ``DQNLoss`` owns (a test checks both agree).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import torch
import torch.nn.functional as F
from omegaconf import MISSING
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torch import nn
from torchrl.data import OneHot
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import MLP, EGreedyModule, QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, ValueEstimators

from torchdh import fastpaths
from torchdh.agents.interface import Agent, AgentConfig

__all__ = [
    "DQNAgent", "SeededEGreedy", "SeededStreams", "make_mlp", "mlp_forward", "stream_seed", "td_prediction_and_target",
    "ACTIVATIONS",
]  # fmt: skip

ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}
_ACTIVATION_FN = {"relu": torch.relu, "tanh": torch.tanh, "elu": F.elu}
_DISTANCES = {"l2": F.mse_loss, "l1": F.l1_loss, "smooth_l1": F.smooth_l1_loss}
LOSS_IMPLS = ("lean", "torchrl")


def make_mlp(in_features: int, out_features: int, num_cells: Sequence[int] = (64, 64), activation: str = "relu") -> MLP:
    """``torchrl.modules.MLP`` ``in_features -> num_cells -> out_features`` with ``agent.network.activation``."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"agent.network.activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
    return MLP(
        in_features=int(in_features),
        out_features=int(out_features),
        num_cells=[int(c) for c in num_cells],
        activation_class=ACTIVATIONS[activation],
    )


def mlp_forward(x: torch.Tensor, params: Sequence[torch.Tensor], activation: Callable) -> torch.Tensor:
    """An MLP's forward on its parameter tensors ``[W, b]`` per layer (``nn.Linear`` layout, the
    activation between layers). Parameters with a leading axis ``[C, out, in]`` (C stacked
    networks, as TD3Loss keeps its critics) take ``x`` [C, n, in] as one batched matmul per layer."""
    last = len(params) - 2
    for i in range(0, len(params), 2):
        weight, bias = params[i], params[i + 1]
        if weight.dim() == 2:
            x = F.linear(x, weight, bias)
        else:
            x = torch.baddbmm(bias.unsqueeze(-2), x, weight.transpose(-1, -2))
        if i < last:
            x = activation(x)
    return x


def stream_seed(seed: int, stream: str) -> int:
    """A 63-bit seed for the named random stream of run ``seed`` (distinct streams, not seed + k)."""
    digest = hashlib.sha256(f"torchdh:{int(seed)}:{stream}".encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


class SeededStreams:
    """The checkpointed states of an exploration module's seeded CPU ``generators`` (one per seed stream)."""

    generators: list[torch.Generator]

    def generator_states(self) -> list[torch.Tensor]:
        return [g.get_state() for g in self.generators]

    def set_generator_states(self, states: Sequence[torch.Tensor]) -> None:
        if len(states) != len(self.generators):
            raise ValueError(f"{len(states)} exploration RNG states for {len(self.generators)} streams")
        for g, state in zip(self.generators, states):
            g.set_state(state)


class SeededEGreedy(SeededStreams, EGreedyModule):
    """``EGreedyModule`` whose coin flips and random actions come from seeded generators.

    ``seeds``: one stream per equal block of rows (the K seeds of a vectorised run), so a seed explores the
    same alone or in a group. Epsilon is annealed by :meth:`anneal` from the frame count in closed form.
    """

    def __init__(self, spec: OneHot, *, seeds: Sequence[int], **kwargs: Any):
        super().__init__(spec, **kwargs)
        self.generators = [torch.Generator().manual_seed(stream_seed(s, "exploration")) for s in seeds]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if exploration_type() not in (ExplorationType.RANDOM, None):
            return tensordict
        action = tensordict.get(self.action_key)
        n_actions = action.shape[-1]
        rows = action.reshape(-1, n_actions).shape[0]
        if rows % len(self.generators):
            raise ValueError(f"{rows} rows do not split into {len(self.generators)} exploration streams")
        block = rows // len(self.generators)
        # CPU generators (checkpointed states); the draws move to the action's device
        coin = torch.cat([torch.rand(block, generator=g) for g in self.generators]).to(action.device)
        pick = torch.cat([torch.randint(n_actions, (block,), generator=g) for g in self.generators]).to(action.device)
        explore = (coin < self.eps).reshape(*action.shape[:-1], 1)
        random_action = F.one_hot(pick, n_actions).to(action.dtype).reshape(action.shape)
        tensordict.set(self.action_key, torch.where(explore, random_action, action))
        return tensordict

    @property
    def value(self) -> float:
        """Epsilon now (the probability of a random action)."""
        return float(self.eps)

    def anneal(self, frames: int) -> None:
        """Epsilon after ``frames`` frames (per seed), linear over ``annealing_num_steps`` frames."""
        self.eps.copy_(annealed(self.eps_init, self.eps_end, self.annealing_num_steps, frames))


def grad_clip_norm(clip: float | None) -> float | None:
    """``agent.grad_clip``: the max gradient norm, None for none (``null`` or 0); negative is refused."""
    if clip is not None and float(clip) < 0:
        raise ValueError(f"agent.grad_clip must be >= 0 (0 or null: no clipping), got {clip}")
    return None if clip in (None, 0) else float(clip)


def annealed(start: torch.Tensor, end: torch.Tensor, frames_to_end: int, frames: int) -> torch.Tensor:
    """An exploration schedule after ``frames`` frames: linear ``start -> end``, then ``end`` (float64 math)."""
    share = min(1.0, int(frames) / int(frames_to_end))
    value = start.double() + (end.double() - start.double()) * share
    return value.to(start.dtype)


def td_prediction_and_target(
    q: Callable[[torch.Tensor, list[torch.Tensor]], torch.Tensor],
    online: list[torch.Tensor],
    target_params: list[torch.Tensor],
    gamma: float,
    double_dqn: bool,
    observation: torch.Tensor,
    action: torch.Tensor,
    reward: torch.Tensor,
    next_observation: torch.Tensor,
    terminated: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """DQNLoss's TD(0) pair: Q(s, a) and (no gradient) r + gamma (1 - terminated) max_a' Q_target(s', a')
    (double DQN: the online argmax), any leading batch shape; ``q(x, params)`` evaluates the network(s)."""
    pred = q(observation, online).gather(-1, action).squeeze(-1)
    with torch.no_grad():
        next_q = q(next_observation, target_params)
        if double_dqn:
            best = q(next_observation, online).argmax(-1, keepdim=True)
            next_value = next_q.gather(-1, best)
        else:
            next_value = next_q.max(-1, keepdim=True).values
        target = (reward + gamma * (~terminated).to(reward.dtype) * next_value).squeeze(-1)
    return pred, target


@dataclass
class EpsilonSchedule:
    eps_init: float = MISSING
    eps_end: float = MISSING
    fraction: float = MISSING  # of the run's frames


@dataclass
class DQNConfig(AgentConfig):
    """``conf/agent/_dqn_base.yaml`` and the options on it (``incremental``, ``residual``)."""

    lr: float = MISSING  # Adam
    target_update_interval: int = MISSING  # updates between hard target copies
    double_dqn: bool = False
    exploration: EpsilonSchedule = field(default_factory=EpsilonSchedule)


def _check_settings(agent_cfg: Mapping[str, Any]) -> None:
    """Refuse DQN settings outside the ranges the update assumes, naming the key (before anything is built)."""
    gamma, expl = float(agent_cfg["gamma"]), agent_cfg["exploration"]
    eps, fraction = {k: float(expl[k]) for k in ("eps_init", "eps_end")}, float(expl["fraction"])
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"agent.gamma must be in (0, 1), got {gamma}")
    if not all(0.0 <= v <= 1.0 for v in eps.values()) or not 0.0 < fraction <= 1.0:
        raise ValueError(
            "agent.exploration: eps_init and eps_end must lie in [0, 1] and fraction in (0, 1], got "
            f"{eps['eps_init']}, {eps['eps_end']}, {fraction}"
        )
    if int(agent_cfg["target_update_interval"]) < 1:
        raise ValueError(f"agent.target_update_interval must be >= 1 update, got {agent_cfg['target_update_interval']}")
    if str(agent_cfg["loss_impl"]) not in LOSS_IMPLS:
        raise ValueError(f"agent.loss_impl must be one of {LOSS_IMPLS}, got {agent_cfg['loss_impl']!r}")
    if str(agent_cfg["loss_function"]) not in _DISTANCES:
        raise ValueError(f"agent.loss_function must be one of {sorted(_DISTANCES)}, got {agent_cfg['loss_function']!r}")


@dataclass
class DQNAgent(Agent):
    """The trainable pieces; ``policy`` explores (for the collector), ``actor`` is greedy."""

    action_space: ClassVar[str] = "discrete"
    config_schema: ClassVar[type] = DQNConfig
    stacked_learner: ClassVar[str | None] = "torchdh.agents.stacked.StackedDQN"

    actor: QValueActor
    exploration: SeededEGreedy
    policy: TensorDictSequential
    loss: DQNLoss
    target_updater: HardUpdate
    optimizer: torch.optim.Optimizer
    grad_clip: float | None
    gamma: float
    loss_impl: str = "lean"
    activation: str = "relu"
    target_update_interval: int = 200
    updates: int = 0

    @classmethod
    def build(
        cls,
        agent_cfg: Mapping[str, Any],
        obs_dim: int,
        n_actions: int | OneHot,
        total_frames: int,
        seed: int = 0,
        device: torch.device | str = "cpu",
    ) -> DQNAgent:
        """From ``cfg.agent``; ``n_actions`` the one-hot action spec or its size. The network is initialised
        from the global (CPU) RNG, then moved to ``device``: the same weights on any device."""
        _check_settings(agent_cfg)
        if isinstance(n_actions, OneHot):
            n_actions = int(n_actions.space.n)
        net_cfg = agent_cfg["network"]
        spec = OneHot(int(n_actions))  # unbatched: the actor and EGreedy serve any batch size
        mlp = make_mlp(obs_dim, n_actions, tuple(net_cfg["num_cells"]), str(net_cfg["activation"])).to(device)
        actor = QValueActor(mlp, in_keys=["observation"], spec=spec)
        expl = agent_cfg["exploration"]
        gamma, anneal = float(agent_cfg["gamma"]), max(1, int(round(float(expl["fraction"]) * total_frames)))
        eps = {"eps_init": float(expl["eps_init"]), "eps_end": float(expl["eps_end"])}
        exploration = SeededEGreedy(spec, seeds=[seed], **eps, annealing_num_steps=anneal).to(device)
        double = bool(agent_cfg["double_dqn"])
        loss = DQNLoss(actor, loss_function=str(agent_cfg["loss_function"]), delay_value=True, double_dqn=double)
        loss.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
        # interval 0: every step() copies; the agent calls it every `target_update_interval` updates
        target_updater = HardUpdate(loss, value_network_update_interval=0)
        # fused: one kernel for all parameters (the default on CPU is a per-tensor Python loop)
        optimizer = torch.optim.Adam(loss.parameters(), lr=float(agent_cfg["lr"]), fused=True)
        policy, grad_clip = TensorDictSequential(actor, exploration), grad_clip_norm(agent_cfg.get("grad_clip"))
        agent = cls(
            actor, exploration, policy, loss, target_updater, optimizer, grad_clip, gamma=gamma,
            loss_impl=str(agent_cfg["loss_impl"]), activation=str(net_cfg["activation"]),
            target_update_interval=int(agent_cfg["target_update_interval"]),
        )  # fmt: skip
        agent._bind_parameters()
        return agent

    def _bind_parameters(self) -> None:
        """The online and target tensors of DQNLoss, in layer order, for the lean path."""
        names = [n for n, _ in self.actor.named_parameters()]
        online = self.loss.value_network_params.flatten_keys(".")
        target = self.loss.target_value_network_params.flatten_keys(".")
        self._online = [online[n] for n in names]
        self._target = [target[n] for n in names]
        self._act = _ACTIVATION_FN[self.activation]
        self._distance = _DISTANCES[self.loss.loss_function]

    def _q(self, x: torch.Tensor, params: list[torch.Tensor]) -> torch.Tensor:
        return mlp_forward(x, params, self._act)

    def lean_loss(
        self,
        observation: torch.Tensor,
        action: torch.Tensor,
        reward: torch.Tensor,
        next_observation: torch.Tensor,
        terminated: torch.Tensor,
    ) -> torch.Tensor:
        """DQNLoss's loss on plain tensors: observations [n, obs_dim], ``action`` [n, 1] int64 index,
        ``reward`` [n, 1], ``terminated`` [n, 1] bool."""
        pred, target = td_prediction_and_target(
            self._q, self._online, self._target, self.gamma, bool(self.loss.double_dqn),
            observation, action, reward, next_observation, terminated,
        )  # fmt: skip
        return self._distance(pred, target, reduction="mean")

    def update(self, batch: TensorDictBase | tuple[torch.Tensor, ...]) -> torch.Tensor:
        """One gradient step and the target schedule; the loss. ``batch``: a TensorDict with DQNLoss's keys,
        or the tuple ``(observation, action_index [n,1], reward, next_observation, terminated)``."""
        if isinstance(batch, tuple):
            loss = self.lean_loss(*batch)
        elif self.loss_impl == "lean":
            loss = self.lean_loss(*_td_to_tensors(batch))
        else:
            loss = self.loss(batch)["loss"]
        for p in self._online:
            p.grad = None
        loss.backward()
        if self.grad_clip is not None:
            fastpaths.clip_grad_norm_(self._online, self.grad_clip)
        self._adam_step()
        self.updates += 1
        if self.updates % self.target_update_interval == 0:
            self.target_updater.step()  # HardUpdate with interval 0: copy now
        return loss.detach()

    def _adam_step(self) -> None:
        """``optimizer.step()``, through :func:`torchdh.fastpaths.adam_step`."""
        fastpaths.adam_step(self.optimizer, self._online)

    @property
    def n_actions(self) -> int:
        return int(self._online[-1].shape[-1])  # the output layer's bias: one value per action

    @classmethod
    def load_actor(cls, saved: Mapping[str, Any]) -> QValueActor:
        net = saved["network"]
        mlp = make_mlp(saved["obs_dim"], saved["n_actions"], tuple(net["num_cells"]), str(net["activation"]))
        actor = QValueActor(mlp, in_keys=["observation"], spec=OneHot(saved["n_actions"]))
        actor.load_state_dict(saved["actor"])
        return actor

    def state_dict(self) -> dict[str, Any]:
        return {
            "loss": self.loss.state_dict(),  # online and target parameters
            "optimizer": self.optimizer.state_dict(),
            "exploration": self.exploration.state_dict(),
            "exploration_rng": self.exploration.generator_states(),
            "target_updater": self.target_updater.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.exploration.load_state_dict(state["exploration"])
        self.exploration.set_generator_states(state["exploration_rng"])
        self.target_updater.load_state_dict(state["target_updater"])
        self.updates = int(state["updates"])
        self._bind_parameters()


def _td_to_tensors(td: TensorDictBase) -> tuple[torch.Tensor, ...]:
    nxt = td["next"]
    index = td["action"].argmax(-1, keepdim=True)  # one-hot -> index
    return td["observation"], index, nxt["reward"], nxt["observation"], nxt["terminated"]
