"""The DQN agent from TorchRL's pieces (paper, appendix "DQN hyperparameters").

- Q-network: ``torchrl.modules.MLP`` (``observation`` -> K action values, 2 x 64 hidden units)
  inside a ``QValueActor`` that writes the one-hot ``action`` the env's ``OffsetAction`` reads.
- Exploration: ``EGreedyModule``, epsilon annealed linearly from ``eps_init`` to ``eps_end``
  over ``exploration_fraction`` of the training frames (``step(frames)`` per collected batch).
- Loss: ``DQNLoss`` with a delayed (target) copy of the network and a TD(0) target with
  ``gamma``; the target is copied from the online network every ``target_update_interval``
  gradient updates by ``HardUpdate``.
- Optimiser: Adam (``lr``), optional gradient-norm clipping.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torch import nn
from torchrl.data import OneHot
from torchrl.modules import MLP, EGreedyModule, QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, ValueEstimators

__all__ = ["DQNAgent", "make_q_network", "ACTIVATIONS"]

ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}


def make_q_network(obs_dim: int, n_actions: int, num_cells: tuple[int, ...] = (64, 64), activation: str = "relu") -> MLP:
    """MLP ``obs_dim -> num_cells -> n_actions`` (action values, one per discrete action)."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"agent.network.activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
    return MLP(in_features=int(obs_dim), out_features=int(n_actions), num_cells=[int(c) for c in num_cells],
               activation_class=ACTIVATIONS[activation])


@dataclass
class DQNAgent:
    """The trainable pieces; ``policy`` explores (for the collector), ``actor`` is greedy."""

    actor: QValueActor
    exploration: EGreedyModule
    policy: TensorDictSequential
    loss: DQNLoss
    target_updater: HardUpdate
    optimizer: torch.optim.Optimizer
    grad_clip: float | None
    updates: int = 0

    @classmethod
    def build(cls, agent_cfg: Mapping[str, Any], obs_dim: int, n_actions: int, total_frames: int) -> DQNAgent:
        """From ``cfg.agent`` (conf/agent/*.yaml); ``total_frames`` sets the epsilon schedule."""
        net_cfg = agent_cfg["network"]
        spec = OneHot(int(n_actions))  # unbatched: the actor and EGreedy serve any batch size
        mlp = make_q_network(obs_dim, n_actions, tuple(net_cfg["num_cells"]), str(net_cfg["activation"]))
        actor = QValueActor(mlp, in_keys=["observation"], spec=spec)
        expl_cfg = agent_cfg["exploration"]
        anneal = max(1, int(round(float(expl_cfg["fraction"]) * total_frames)))
        exploration = EGreedyModule(spec, eps_init=float(expl_cfg["eps_init"]), eps_end=float(expl_cfg["eps_end"]),
                                    annealing_num_steps=anneal)
        policy = TensorDictSequential(actor, exploration)
        loss = DQNLoss(actor, loss_function=str(agent_cfg["loss_function"]), delay_value=True,
                       double_dqn=bool(agent_cfg.get("double_dqn", False)))
        loss.make_value_estimator(ValueEstimators.TD0, gamma=float(agent_cfg["gamma"]))
        interval = int(agent_cfg["target_update_interval"])
        if interval < 1:
            raise ValueError(f"agent.target_update_interval must be >= 1 update, got {interval}")
        # HardUpdate copies on the (k+1)-th step() after the last copy: k = interval - 1
        target_updater = HardUpdate(loss, value_network_update_interval=interval - 1)
        optimizer = torch.optim.Adam(loss.parameters(), lr=float(agent_cfg["lr"]))
        clip = agent_cfg.get("grad_clip")
        return cls(actor, exploration, policy, loss, target_updater, optimizer, None if clip in (None, 0) else float(clip))

    @property
    def epsilon(self) -> float:
        return float(self.exploration.eps)

    def update(self, batch: TensorDictBase) -> torch.Tensor:
        """One gradient step on ``batch`` (DQNLoss keys) and the target-network schedule; the loss."""
        loss = self.loss(batch)["loss"]
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(self._params, self.grad_clip)
        self.optimizer.step()
        self.target_updater.step()
        self.updates += 1
        return loss.detach()

    @property
    def _params(self) -> list[torch.Tensor]:
        return [p for g in self.optimizer.param_groups for p in g["params"]]

    # ------------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict[str, Any]:
        return {
            "loss": self.loss.state_dict(),  # online and target parameters
            "optimizer": self.optimizer.state_dict(),
            "exploration": self.exploration.state_dict(),
            "target_updater": self.target_updater.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.exploration.load_state_dict(state["exploration"])
        self.target_updater.load_state_dict(state["target_updater"])
        self.updates = int(state["updates"])
