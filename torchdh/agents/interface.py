"""What the trainer needs from an agent: :class:`Agent` (built from ``agent._target_``) and :class:`Learner`.

The trainer builds one agent per seed with ``get_class(cfg.agent._target_).build(...)``, runs ``policy`` in
the collector, anneals ``exploration`` by the frame count, draws ``minibatches`` from the replay for
``update`` and checkpoints ``state_dict``; ``agent.pt`` holds ``saved()``, and :meth:`Agent.load_actor`
rebuilds the greedy policy from it (docs/extending.md, "An agent").
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import torch
from omegaconf import MISSING
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import TensorSpec

if TYPE_CHECKING:
    from torchdh.agents.replay import FrameReplayBuffer

__all__ = ["Agent", "AgentConfig", "Batch", "Exploration", "Learner", "NetworkConfig", "action_bounds"]


def action_bounds(spec: TensorSpec) -> tuple[float, float]:
    """``(low, high)`` of a ``Bounded`` continuous action spec over its entries, K."""
    return float(spec.space.low.min()), float(spec.space.high.max())


@dataclass
class NetworkConfig:
    num_cells: list[int] = field(default_factory=lambda: [64, 64])  # hidden layer widths
    activation: str = "relu"


@dataclass
class AgentConfig:
    """The keys every agent's ``agent`` node has (``conf/agent/``); an agent's own schema extends it
    (``torchdh.config.check_config`` refuses other keys and wrong types)."""

    _target_: str = MISSING
    name: str = MISSING
    algorithm: str = MISSING  # a label (and DDPG / TD3's choice of loss)
    action_space: str = MISSING  # discrete | continuous
    action_mode: str = MISSING  # incremental | residual
    observe_forecast: bool = False
    buffer_size: int = MISSING  # transitions
    batch_size: int = MISSING  # transitions per update
    gamma: float = MISSING
    learning_starts: int = MISSING  # frames before the first update
    loss_function: str = MISSING
    grad_clip: float | None = None  # max gradient norm
    loss_impl: str = MISSING  # lean | torchrl
    network: NetworkConfig = field(default_factory=NetworkConfig)
    exploration: Any = None  # the agent's own schedule (its schema's type)


#: a minibatch as ``update`` takes it: a TensorDict (``loss_impl=torchrl``), or the tensors
#: ``(observation, action, reward, next_observation, terminated)`` (``loss_impl=lean``)
Batch = TensorDictBase | tuple[torch.Tensor, ...]


class Exploration(Protocol):
    """The exploring module at the end of an agent's ``policy`` and its schedule."""

    @property
    def value(self) -> float:
        """The schedule's value now: epsilon (a probability) of epsilon-greedy, sigma (K) of Gaussian noise."""

    def anneal(self, frames: int) -> None:
        """Set the value for ``frames`` frames collected (per seed)."""

    def generator_states(self) -> list[torch.Tensor]:
        """Its seeded generators' states (one per seed stream), for checkpoints."""

    def set_generator_states(self, states: Sequence[torch.Tensor]) -> None: ...


class Learner(Protocol):
    """What the training loop drives: an :class:`Agent`, or K of them trained as one (StackedDQN)."""

    policy: TensorDictModuleBase  # the exploring policy the collector runs
    exploration: Exploration

    def minibatches(self, replay: FrameReplayBuffer, n_updates: int, batch_size: int) -> list[Any]:
        """``n_updates`` minibatches of ``batch_size`` from one replay draw, as ``update`` takes them."""

    def update(self, batch: Any) -> torch.Tensor:
        """One gradient step (and the target schedule); the loss ([K] for K stacked seeds)."""

    def state_dict(self) -> dict[str, Any]:
        """Everything training changes (networks, targets, optimisers, exploration and its RNGs, counters)."""

    def load_state_dict(self, state: Mapping[str, Any]) -> None: ...

    def write_back(self) -> list[Agent]:
        """The trained agents, one per seed (what ``agent.pt`` saves)."""


class Agent(abc.ABC):
    """An off-policy agent the trainer builds from ``agent._target_``: a :class:`Learner` of one seed.

    Subclasses set ``actor`` (greedy, saved in ``agent.pt``), ``policy`` (``actor`` then ``exploration``),
    ``exploration`` and ``loss_impl`` (``lean`` | ``torchrl``: the form of :data:`Batch`).
    """

    action_space: ClassVar[str]  # "discrete" (a one-hot action) | "continuous" (offsets in K)
    #: The dataclass of its ``agent`` node (an :class:`AgentConfig`): a subclass with keys of its own extends it.
    config_schema: ClassVar[type] = AgentConfig
    #: The import path of the :class:`Learner` that trains K seeds of this class as one, built as
    #: ``Learner(agents, seeds, compile=...)``; for the declaring class only (not a subclass). None: one seed a process.
    stacked_learner: ClassVar[str | None] = None
    actor: TensorDictModuleBase
    policy: TensorDictModuleBase
    exploration: Exploration
    loss_impl: str

    @classmethod
    @abc.abstractmethod
    def build(
        cls,
        agent_cfg: Mapping[str, Any],
        obs_dim: int,
        action_spec: TensorSpec,
        total_frames: int,
        seed: int = 0,
        device: torch.device | str = "cpu",
    ) -> Agent:
        """From ``cfg.agent``: ``action_spec`` is the env's unbatched action (OneHot or Bounded, K),
        ``total_frames`` (per seed) sizes the exploration schedule, ``seed`` its stream. The networks
        are initialised from the global RNG (the trainer seeds it with ``torch.manual_seed(seed)``)."""

    @abc.abstractmethod
    def update(self, batch: Batch) -> torch.Tensor: ...

    @abc.abstractmethod
    def state_dict(self) -> dict[str, Any]: ...

    @abc.abstractmethod
    def load_state_dict(self, state: Mapping[str, Any]) -> None: ...

    @classmethod
    @abc.abstractmethod
    def load_actor(cls, saved: Mapping[str, Any]) -> TensorDictModuleBase:
        """The greedy policy, its weights loaded, from an ``agent.pt`` mapping (:meth:`saved` plus ``obs_dim``,
        ``n_actions`` and ``network``: ``num_cells``, ``activation``)."""

    def saved(self) -> dict[str, Any]:
        """What ``agent.pt`` holds beyond the sizes and the config: the actor's weights (and what rebuilds it)."""
        return {"actor": self.actor.state_dict()}

    def minibatches(self, replay: FrameReplayBuffer, n_updates: int, batch_size: int) -> list[Batch]:
        if self.loss_impl == "lean":  # plain tensors, split into minibatches
            parts = [t.split(batch_size) for t in replay.sample_tensors(n_updates * batch_size)[:5]]
            return [tuple(p[u] for p in parts) for u in range(n_updates)]
        sample = replay.sample(n_updates * batch_size)  # TensorDict minibatches for TorchRL's loss
        return [sample[u * batch_size : (u + 1) * batch_size] for u in range(n_updates)]

    def write_back(self) -> list[Agent]:
        return [self]
