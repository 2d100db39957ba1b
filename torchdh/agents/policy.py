"""Saved agents: ``agent.pt`` (the greedy Q-network and what it needs) and its loader.

``load_policy(path, env=..., cfg=...)`` is the loader ``evaluate.py`` calls
(``+agents.agent.loader=torchdh.agents:load_policy +agents.agent.checkpoint=RUN/agent.pt``).
The file records the agent's action mode (:func:`saved_action_mode`); ``load_policy`` refuses
an environment built for another mode (a residual network's actions read as increments would
silently control something else).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch
from torchrl.data import OneHot
from torchrl.modules import QValueActor

from torchdh.agents.dqn import DQNAgent, make_q_network
from torchdh.utils.io import atomic_torch_save, to_plain

__all__ = ["save_agent", "load_policy", "load_agent_file", "saved_action_mode", "env_action_mode"]


def save_agent(agent: DQNAgent, path: str | os.PathLike, agent_cfg: Any, obs_dim: int, n_actions: int) -> Path:
    plain = to_plain(agent_cfg)
    return atomic_torch_save(
        {
            "format": "torchdh-dqn-1",
            "actor": agent.actor.state_dict(),
            "obs_dim": int(obs_dim),
            "n_actions": int(n_actions),
            "action_mode": str(plain["action_mode"]),
            "network": plain["network"],
            "agent": plain,
        },
        path,
    )


def load_agent_file(path: str | os.PathLike) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no saved agent at {path} (train.py writes RUN_DIR/agent.pt)")
    blob = torch.load(path, weights_only=False, map_location="cpu")
    if blob.get("format") != "torchdh-dqn-1":
        raise ValueError(f"{path} is not a torchdh DQN agent file (format {blob.get('format')!r})")
    return blob


def saved_action_mode(path: str | os.PathLike) -> str:
    """The action mode (``incremental`` | ``residual``) the agent saved at ``path`` was trained with."""
    return str(load_agent_file(path)["action_mode"])


def env_action_mode(env: Any) -> str:
    """The action mode of a torchdh env: its ``OffsetAction``'s mode, or ``absolute`` without one."""
    from torchdh.envs.transforms import OffsetAction

    transform = getattr(env, "transform", None)
    transforms = getattr(transform, "transforms", [transform] if transform is not None else [])
    modes = [t.mode for t in transforms if isinstance(t, OffsetAction)]
    return modes[0] if modes else "absolute"


def load_policy(path: str | os.PathLike, env: Any = None, cfg: Any = None) -> QValueActor:
    """The greedy policy (``QValueActor``: ``observation`` -> one-hot ``action``) saved at ``path``.

    With ``env``, checks that it runs the action mode the agent was trained with (the one saved
    in the file) and that its observation and action sizes match the network's; raises
    ``ValueError`` otherwise. ``cfg`` is accepted for evaluate.py's loader protocol and unused.
    """
    blob = load_agent_file(path)
    mlp = make_q_network(
        blob["obs_dim"], blob["n_actions"], tuple(blob["network"]["num_cells"]), str(blob["network"]["activation"])
    )
    actor = QValueActor(mlp, in_keys=["observation"], spec=OneHot(blob["n_actions"]))
    actor.load_state_dict(blob["actor"])
    actor.eval()
    if env is not None:
        saved, given = str(blob["action_mode"]), env_action_mode(env)
        if saved != given:
            raise ValueError(
                f"agent {path} was trained with action_mode={saved!r}, the env it is evaluated in runs "
                f"action_mode={given!r}: build the env with action_mode={saved!r} (evaluate.py: "
                f"+agents.<name>.action_mode={saved}, or torchdh.agents.saved_action_mode(path))"
            )
        obs = int(env.observation_spec["observation"].shape[-1])
        act = int(env.full_action_spec["action"].shape[-1])
        if (obs, act) != (blob["obs_dim"], blob["n_actions"]):
            raise ValueError(
                f"agent {path} expects observation {blob['obs_dim']} / {blob['n_actions']} actions, the env has "
                f"{obs} / {act}: evaluate with the env config the agent was trained with"
            )
    return actor
