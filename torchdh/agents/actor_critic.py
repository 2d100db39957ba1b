"""Continuous-action agents from TorchRL's objectives: DDPG (the paper's suggestion) and TD3.

The action is the supply temperature's offset ``a`` [*B, 1] K within the action grid's range, applied by the
env's ``OffsetAction(continuous=True)``. Actor: an MLP then ``TanhModule`` onto the spec's bounds; critic:
``ValueOperator`` over an MLP of ``(observation, action)``; loss: ``DDPGLoss`` or ``TD3Loss`` (two critics,
target smoothing ``policy_noise`` / ``noise_clip`` K, the actor every ``policy_delay`` critic updates) with a
TD(0) estimator; targets: ``SoftUpdate`` (``tau``); exploration: :class:`SeededGaussianNoise`, sigma (K)
annealed over ``fraction`` of the frames; Adam for the actor and the critic(s). ``agent.loss_impl``: as for the DQN
(``lean``, the default, computes the TorchRL loss's losses on the sample's tensors with the parameters it owns).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import torch
from omegaconf import MISSING
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import Bounded
from torchrl.modules import AdditiveGaussianModule, TanhModule, ValueOperator
from torchrl.objectives import DDPGLoss, SoftUpdate, TD3Loss, ValueEstimators
from torchrl.objectives.utils import distance_loss

from torchdh import fastpaths
from torchdh.agents.dqn import (
    _ACTIVATION_FN,
    LOSS_IMPLS,
    SeededStreams,
    annealed,
    grad_clip_norm,
    make_mlp,
    mlp_forward,
    stream_seed,
)
from torchdh.agents.interface import Agent, AgentConfig, action_bounds

__all__ = ["ActorCriticAgent", "LeanActorCriticLosses", "SeededGaussianNoise", "make_actor", "CONTINUOUS_ALGORITHMS"]

#: agent.algorithm values this module trains (conf/agent/ddpg.yaml, td3.yaml)
CONTINUOUS_ALGORITHMS = ("ddpg", "td3")


def make_actor(
    obs_dim: int, spec: Bounded, num_cells: Sequence[int] = (64, 64), activation: str = "relu"
) -> TensorDictSequential:
    """The deterministic actor ``observation`` -> ``action`` in ``[spec.low, spec.high]`` (K)."""
    mlp = make_mlp(obs_dim, spec.shape[-1], num_cells, activation)
    return TensorDictSequential(
        TensorDictModule(mlp, in_keys=["observation"], out_keys=["action_param"]),
        TanhModule(in_keys=["action_param"], out_keys=["action"], spec=spec),
    )


class SeededGaussianNoise(SeededStreams, AdditiveGaussianModule):
    """``AdditiveGaussianModule`` whose noise comes from a seeded (CPU, checkpointed) generator.

    ``action += sigma * N(0, 1)``, projected onto the spec's bounds; sigma (K) annealed by :meth:`anneal`.
    ``seeds``: one stream per equal block of rows (the K seeds of a vectorised run), so a seed explores the same
    alone or in a group.
    """

    def __init__(self, spec: Bounded, *, seeds: Sequence[int], **kwargs: Any):
        super().__init__(spec, **kwargs)
        self.generators = [torch.Generator().manual_seed(stream_seed(s, "exploration")) for s in seeds]

    @property
    def value(self) -> float:
        """Sigma now (K, the noise's standard deviation)."""
        return float(self.sigma)

    def anneal(self, frames: int) -> None:
        """Sigma (K) after ``frames`` frames."""
        self.sigma.copy_(annealed(self.sigma_init, self.sigma_end, self.annealing_num_steps, frames))

    def _add_noise(self, action: torch.Tensor) -> torch.Tensor:
        rows = action.reshape(-1, action.shape[-1]).shape[0]
        if rows % len(self.generators):
            raise ValueError(f"{rows} rows do not split into {len(self.generators)} exploration streams")
        block = (rows // len(self.generators), action.shape[-1])
        noise = torch.cat([torch.randn(block, generator=g) for g in self.generators]).reshape(action.shape)
        noise = noise.to(device=action.device, dtype=action.dtype)
        return self.spec[self.action_key].project(action + self.mean + self.std * self.sigma * noise)


@dataclass
class SigmaSchedule:
    sigma_init: float = MISSING  # K
    sigma_end: float = MISSING  # K
    fraction: float = MISSING  # of the run's frames


@dataclass
class ActorCriticConfig(AgentConfig):
    """``conf/agent/ddpg.yaml`` and ``td3.yaml``."""

    actor_lr: float = MISSING
    critic_lr: float = MISSING
    tau: float = MISSING  # soft target update
    policy_delay: int = MISSING  # critic updates per actor update
    policy_noise: float | None = None  # K, TD3's target smoothing
    noise_clip: float | None = None  # K
    exploration: SigmaSchedule = field(default_factory=SigmaSchedule)


def _check_settings(agent_cfg: Mapping[str, Any]) -> None:
    """Refuse DDPG / TD3 settings outside the ranges the update assumes, naming the key (before anything is built)."""
    algorithm, gamma, tau = str(agent_cfg["algorithm"]), float(agent_cfg["gamma"]), float(agent_cfg["tau"])
    if algorithm not in CONTINUOUS_ALGORITHMS:
        raise ValueError(f"agent.algorithm must be one of {CONTINUOUS_ALGORITHMS}, got {algorithm!r}")
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"agent.gamma must be in (0, 1), got {gamma}")
    if not 0.0 < tau <= 1.0:
        raise ValueError(f"agent.tau must be in (0, 1], got {tau}")
    if int(agent_cfg["policy_delay"]) < 1:
        raise ValueError(f"agent.policy_delay must be >= 1 critic update, got {agent_cfg['policy_delay']}")
    if str(agent_cfg["loss_impl"]) not in LOSS_IMPLS:
        raise ValueError(f"agent.loss_impl must be one of {LOSS_IMPLS}, got {agent_cfg['loss_impl']!r}")


def _make_loss(agent_cfg: Mapping[str, Any], actor: Any, critic: Any, action_spec: Bounded) -> tuple[Any, Any]:
    """TorchRL's DDPG or TD3 loss over ``actor`` and ``critic`` (with their delayed targets), and its critic
    parameters (one Q network for DDPG, two for TD3)."""
    loss_function = str(agent_cfg["loss_function"])
    if str(agent_cfg["algorithm"]) == "ddpg":
        loss = DDPGLoss(actor, critic, loss_function=loss_function, delay_actor=True, delay_value=True)
        return loss, loss.value_network_params
    loss = TD3Loss(
        actor,
        critic,
        action_spec=action_spec,
        num_qvalue_nets=2,
        policy_noise=float(agent_cfg["policy_noise"]),
        noise_clip=float(agent_cfg["noise_clip"]),
        loss_function=loss_function,
        delay_actor=True,
        delay_qvalue=True,
    )
    return loss, loss.qvalue_network_params


class LeanActorCriticLosses:
    """DDPG's and TD3's actor and losses on plain tensors (``loss_impl=lean``), of one agent or of K stacked seeds (a
    leading seed axis gives one loss per seed). The class gives ``_q(observation, action, params) -> [..., C, n, 1]``
    (C critics), the activation ``_act``, the action range ``_low``, ``_high`` and the parameter lists ``_actor``,
    ``_actor_target``, ``_critic``, ``_critic_target``; ``_smoothing`` is TD3's ``(policy_noise, noise_clip)`` (K),
    None for DDPG."""

    gamma: float
    loss_function: str
    _smoothing: tuple[float, float] | None
    _act: Any
    _low: torch.Tensor
    _high: torch.Tensor
    _actor: list[torch.Tensor]
    _actor_target: list[torch.Tensor]
    _critic: list[torch.Tensor]
    _critic_target: list[torch.Tensor]
    actor_optimizer: torch.optim.Optimizer
    critic_optimizer: torch.optim.Optimizer
    exploration: SeededGaussianNoise
    updates: int

    def _policy(self, observation: torch.Tensor, params: Sequence[torch.Tensor]) -> torch.Tensor:
        """The actor's action [..., n, 1] (K), TanhModule's map onto [low, high]; ``params`` in ``nn.Linear``'s
        layout, with a leading seed axis for K stacked actors (:func:`mlp_forward`)."""
        squashed = mlp_forward(observation, params, self._act).tanh()
        return self._low + (self._high - self._low) * (squashed + 1) / 2

    def lean_value_loss(self, observation, action, reward, next_observation, terminated) -> torch.Tensor:
        """The TorchRL loss's critic loss: TD(0) target from the target actor (TD3: plus the clipped smoothing noise,
        drawn first as TD3Loss does) and the target critic(s) (TD3: the smaller), each critic's distance to it
        (TD3: summed over the two), averaged over the batch."""
        noise = None
        if self._smoothing is not None:
            std, clip = self._smoothing
            # drawn from the CPU generator (checkpointed; on the CPU the same draws as randn_like)
            noise = torch.randn(action.shape, dtype=action.dtype).to(action.device)
            noise = (noise * std).clamp(-clip, clip)
        with torch.no_grad():
            next_action = self._policy(next_observation, self._actor_target)
            if noise is not None:
                next_action = torch.maximum(torch.minimum(next_action + noise, self._high), self._low)
            next_q = self._q(next_observation, next_action, self._critic_target).min(-3).values  # [..., n, 1]
            target = reward + self.gamma * (~terminated).to(reward.dtype) * next_q
        pred = self._q(observation, action, self._critic).squeeze(-1)  # [..., C, n]
        distance = distance_loss(pred, target.squeeze(-1).unsqueeze(-2).expand_as(pred), self.loss_function)
        return distance.sum(-2).mean(-1)

    def lean_actor_loss(self, observation: torch.Tensor) -> torch.Tensor:
        """``-Q(s, actor(s))`` averaged over the batch (TD3: the first critic), critic parameters detached."""
        critic = [p.detach() for p in self._critic]
        q = self._q(observation, self._policy(observation, self._actor), critic)
        return -q[..., 0, :, :].mean((-2, -1))

    def _schedule_state(self) -> dict[str, Any]:
        """The optimisers', the exploration's and the update counter's part of a checkpoint."""
        return {
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "exploration": self.exploration.state_dict(),
            "exploration_rng": self.exploration.generator_states(),
            "updates": self.updates,
        }

    def _load_schedule_state(self, state: Mapping[str, Any]) -> None:
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.exploration.load_state_dict(state["exploration"])
        self.exploration.set_generator_states(state["exploration_rng"])
        self.updates = int(state["updates"])


@dataclass
class ActorCriticAgent(LeanActorCriticLosses, Agent):
    """The trainable pieces; ``policy`` explores (for the collector), ``actor`` is deterministic."""

    action_space: ClassVar[str] = "continuous"
    config_schema: ClassVar[type] = ActorCriticConfig
    stacked_learner: ClassVar[str | None] = "torchdh.agents.stacked.StackedActorCritic"

    actor: TensorDictSequential
    exploration: SeededGaussianNoise
    policy: TensorDictSequential
    loss: DDPGLoss | TD3Loss
    target_updater: SoftUpdate
    actor_optimizer: torch.optim.Optimizer
    critic_optimizer: torch.optim.Optimizer
    algorithm: str
    grad_clip: float | None
    gamma: float
    policy_delay: int = 1
    loss_impl: str = "lean"
    activation: str = "relu"
    updates: int = 0

    @classmethod
    def build(
        cls,
        agent_cfg: Mapping[str, Any],
        obs_dim: int,
        action_spec: Bounded,
        total_frames: int,
        seed: int = 0,
        device: torch.device | str = "cpu",
    ) -> ActorCriticAgent:
        """From ``cfg.agent``; ``action_spec`` the unbatched ``Bounded`` action (K). The networks are
        initialised from the global (CPU) RNG, then moved to ``device``."""
        _check_settings(agent_cfg)
        algorithm = str(agent_cfg["algorithm"])
        net = agent_cfg["network"]
        cells, activation = tuple(net["num_cells"]), str(net["activation"])
        action_dim = int(action_spec.shape[-1])
        actor = make_actor(obs_dim, action_spec, cells, activation).to(device)
        critic = ValueOperator(
            make_mlp(obs_dim + action_dim, 1, cells, activation), in_keys=["observation", "action"]
        ).to(device)
        gamma = float(agent_cfg["gamma"])
        loss, critic_params = _make_loss(agent_cfg, actor, critic, action_spec)
        loss.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
        target_updater = SoftUpdate(loss, tau=float(agent_cfg["tau"]))
        expl = agent_cfg["exploration"]
        exploration = SeededGaussianNoise(
            action_spec,
            seeds=[seed],
            sigma_init=float(expl["sigma_init"]),
            sigma_end=float(expl["sigma_end"]),
            annealing_num_steps=max(1, int(round(float(expl["fraction"]) * total_frames))),
            device=device,
        )
        # fused: one kernel for all parameters (the default on CPU is a per-tensor loop)
        actor_params = list(loss.actor_network_params.values(True, True))
        actor_optimizer = torch.optim.Adam(actor_params, lr=float(agent_cfg["actor_lr"]), fused=True)
        critic_lr = float(agent_cfg["critic_lr"])
        critic_optimizer = torch.optim.Adam(list(critic_params.values(True, True)), lr=critic_lr, fused=True)
        agent = cls(
            actor, exploration, TensorDictSequential(actor, exploration), loss, target_updater, actor_optimizer,
            critic_optimizer, algorithm, grad_clip_norm(agent_cfg.get("grad_clip")), gamma,
            policy_delay=int(agent_cfg["policy_delay"]), loss_impl=str(agent_cfg["loss_impl"]), activation=activation,
        )  # fmt: skip
        agent._bind_parameters()
        return agent

    def _bind_parameters(self) -> None:
        """The TorchRL loss's online and target tensors, in layer order, for the lean path."""
        loss = self.loss
        actor_names = [n for n, _ in self.actor.named_parameters()]
        critic = loss.value_network if self.algorithm == "ddpg" else loss.qvalue_network
        critic_names = [n for n, _ in critic.named_parameters()]
        if self.algorithm == "ddpg":
            critic_online, critic_target = loss.value_network_params, loss.target_value_network_params
        else:
            critic_online, critic_target = loss.qvalue_network_params, loss.target_qvalue_network_params
        flat = [t.flatten_keys(".") for t in (loss.actor_network_params, loss.target_actor_network_params)]
        self._actor, self._actor_target = ([td[n] for n in actor_names] for td in flat)
        flat = [t.flatten_keys(".") for t in (critic_online, critic_target)]
        self._critic, self._critic_target = ([td[n] for n in critic_names] for td in flat)
        bounds = self.exploration.spec["action"].space
        self._low, self._high = bounds.low, bounds.high
        self._act = _ACTIVATION_FN[self.activation]
        self.loss_function = loss.loss_function
        td3 = self.algorithm == "td3"
        self._smoothing = (float(loss.policy_noise), float(loss.noise_clip)) if td3 else None

    def saved(self) -> dict[str, Any]:
        """The actor's weights and its action range (K)."""
        low, high = action_bounds(self.exploration.spec["action"])
        return {"actor": self.actor.state_dict(), "action_low": low, "action_high": high}

    @classmethod
    def load_actor(cls, saved: Mapping[str, Any]) -> TensorDictSequential:
        spec = Bounded(saved["action_low"], saved["action_high"], shape=(saved["n_actions"],), dtype=torch.float32)
        net = saved["network"]
        actor = make_actor(saved["obs_dim"], spec, tuple(net["num_cells"]), str(net["activation"]))
        actor.load_state_dict(saved["actor"])
        return actor

    def _q(self, observation: torch.Tensor, action: torch.Tensor, params: list[torch.Tensor]) -> torch.Tensor:
        """Q(s, a) [C, n, 1]: DDPG's one critic, TD3's C = 2 stacked critics."""
        x = torch.cat([observation, action], -1)
        if params[0].dim() == 3:
            x = x.expand(params[0].shape[0], *x.shape)
        q = mlp_forward(x, params, self._act)
        return q if q.dim() == 3 else q.unsqueeze(0)

    def _value_loss(self, batch: TensorDictBase | tuple[torch.Tensor, ...]) -> torch.Tensor:
        if isinstance(batch, tuple):
            return self.lean_value_loss(*batch)
        fn = self.loss.loss_value if self.algorithm == "ddpg" else self.loss.value_loss
        return fn(batch)[0]

    def _actor_loss(self, batch: TensorDictBase | tuple[torch.Tensor, ...]) -> torch.Tensor:
        if isinstance(batch, tuple):
            return self.lean_actor_loss(batch[0])
        fn = self.loss.loss_actor if self.algorithm == "ddpg" else self.loss.actor_loss
        return fn(batch)[0]

    def _step(self, optimizer: torch.optim.Optimizer, params: list[torch.Tensor], loss: torch.Tensor) -> None:
        for p in params:
            p.grad = None
        loss.backward()
        if self.grad_clip is not None:
            fastpaths.clip_grad_norm_(params, self.grad_clip)
        fastpaths.adam_step(optimizer, params)

    def update(self, batch: TensorDictBase | tuple[torch.Tensor, ...]) -> torch.Tensor:
        """One critic step and, every ``policy_delay`` updates, one actor step and the soft target update;
        the critic's loss. ``batch``: the replay's TensorDict sample (the lean path too unless
        ``loss_impl=torchrl``), or the tuple ``(observation, action, reward, next_observation, terminated)``."""
        if not isinstance(batch, tuple) and self.loss_impl == "lean":
            nxt = batch["next"]
            batch = (batch["observation"], batch["action"], nxt["reward"], nxt["observation"], nxt["terminated"])
        self.updates += 1
        value_loss = self._value_loss(batch)
        self._step(self.critic_optimizer, self._critic, value_loss)
        if self.updates % self.policy_delay == 0:  # the actor on the critic just updated (TorchRL's TD3 example)
            self._step(self.actor_optimizer, self._actor, self._actor_loss(batch))
            if self.loss_impl == "lean":  # SoftUpdate's p_target.lerp_(p_source, 1 - eps), all tensors at once
                weight = 1 - self.target_updater.eps
                fastpaths.lerp_(self._actor_target + self._critic_target, self._actor + self._critic, weight)
            else:
                self.target_updater.step()
        return value_loss.detach()

    def state_dict(self) -> dict[str, Any]:
        return {"loss": self.loss.state_dict(), **self._schedule_state()}  # the loss: actor, critic(s), targets

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.loss.load_state_dict(state["loss"])
        self._load_schedule_state(state)
        self._bind_parameters()
