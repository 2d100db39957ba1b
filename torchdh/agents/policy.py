"""Saved agents: ``agent.pt`` (the greedy Q-network or a continuous agent's actor, the sizes, the agent's
config, whose ``_target_`` names the class that rebuilds the policy) and its loader.

``load_policy(path, env=..., cfg=...)`` is evaluate.py's loader; it refuses an env built for another action
mode or space than the file records.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from hydra.utils import get_class

from torchdh.agents.interface import Agent, action_bounds
from torchdh.utils.io import atomic_torch_save, load_torch_file, nonfinite_tensors, to_plain

__all__ = [
    "AGENT_FILE", "save_agent", "load_policy", "load_agent_file", "saved_action_mode", "saved_action_space",
    "agent_action_space", "env_action_mode", "AGENT_FORMATS",
]  # fmt: skip

AGENT_FILE = "agent.pt"
#: agent.pt's format by the agent's action space: a Q-network (one-hot actions), a deterministic actor (offsets)
AGENT_FORMATS = {"discrete": "torchdh-dqn-1", "continuous": "torchdh-actor-1"}
#: the agent class of a file written before the config recorded its ``_target_``
_LEGACY_TARGETS = {
    "torchdh-dqn-1": "torchdh.agents.dqn.DQNAgent",
    "torchdh-actor-1": "torchdh.agents.actor_critic.ActorCriticAgent",
}


def save_agent(agent: Agent, path: str | os.PathLike, agent_cfg: Any, obs_dim: int, n_actions: int) -> Path:
    """Write the greedy policy of ``agent`` (its actor, the sizes, the config) to ``path``, atomically; an actor
    with a non-finite weight is refused (nothing is written)."""
    bad = nonfinite_tensors(agent.saved())
    if bad:
        raise ValueError(
            f"the agent's weights {bad[:4]} are not finite (training diverged): {path} is not written; check the "
            "reward's scale and weights (reward.cost_weight, reward.terms.*.weight), agent.lr and agent.grad_clip"
        )
    plain = to_plain(agent_cfg)
    blob = {
        "format": AGENT_FORMATS[type(agent).action_space],
        **agent.saved(),
        "obs_dim": int(obs_dim),
        "n_actions": int(n_actions),
        "action_mode": str(plain["action_mode"]),
        "network": plain["network"],
        "agent": plain,
    }
    return atomic_torch_save(blob, path)


def load_agent_file(path: str | os.PathLike) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no saved agent at {path} (train.py writes RUN_DIR/agent.pt)")
    blob = load_torch_file(
        path, "agent file", "point to another agent.pt, or train again (train.py writes RUN_DIR/agent.pt)"
    )
    if blob.get("format") not in AGENT_FORMATS.values():
        raise ValueError(
            f"{path} is not a torchdh agent file (format {blob.get('format')!r}, "
            f"expected one of {tuple(AGENT_FORMATS.values())})"
        )
    return blob


def saved_action_mode(path: str | os.PathLike) -> str:
    """The action mode (``incremental`` | ``residual``) the agent saved at ``path`` was trained with."""
    return str(load_agent_file(path)["action_mode"])


def saved_action_space(path: str | os.PathLike) -> str:
    """The action space (``discrete`` | ``continuous``) of the agent saved at ``path``."""
    return agent_action_space(load_agent_file(path))


def agent_action_space(blob: dict[str, Any]) -> str:
    """The action space of a loaded agent file (:func:`load_agent_file`): its format says it."""
    return next(space for space, name in AGENT_FORMATS.items() if name == blob["format"])


def env_action_mode(env: Any) -> str:
    """The action mode of a torchdh env: its ``OffsetAction``'s mode, or ``absolute`` without one."""
    from torchdh.envs.transforms import OffsetAction

    transform = getattr(env, "transform", None)
    transforms = getattr(transform, "transforms", [transform] if transform is not None else [])
    modes = [t.mode for t in transforms if isinstance(t, OffsetAction)]
    return modes[0] if modes else "absolute"


def load_policy(path: str | os.PathLike, env: Any = None, cfg: Any = None) -> Any:
    """The greedy policy saved at ``path`` (a DQN's ``QValueActor``, or a continuous agent's actor).

    With ``env``, a ``ValueError`` unless it runs the saved action mode and space and the network's sizes;
    ``cfg`` is evaluate.py's loader protocol's, unused.
    """
    blob = load_agent_file(path)
    bad = nonfinite_tensors({k: v for k, v in blob.items() if k != "agent"})
    if bad:
        raise ValueError(f"agent {path} has non-finite weights {bad[:4]}: it cannot act; train it again")
    target = blob["agent"].get("_target_") or _LEGACY_TARGETS[blob["format"]]
    actor = get_class(target).load_actor(blob)
    actor.eval()
    if env is not None:
        saved, given = str(blob["action_mode"]), env_action_mode(env)
        if saved != given:
            raise ValueError(
                f"agent {path} was trained with action_mode={saved!r}, the env it is evaluated in runs "
                f"action_mode={given!r}: build the env with action_mode={saved!r} (evaluate.py: "
                f"+agents.<name>.action_mode={saved}, or torchdh.agents.saved_action_mode(path))"
            )
        action_spec = env.full_action_spec["action"]
        space = "continuous" if action_spec.dtype.is_floating_point else "discrete"
        if space != agent_action_space(blob):
            raise ValueError(
                f"agent {path} acts in a {agent_action_space(blob)} action space, the env's action is {space}: build "
                f"the env with action_space={agent_action_space(blob)!r} (torchdh.agents.saved_action_space(path))"
            )
        obs = int(env.observation_spec["observation"].shape[-1])
        act = int(action_spec.shape[-1])
        if (obs, act) != (blob["obs_dim"], blob["n_actions"]):
            raise ValueError(
                f"agent {path} expects observation {blob['obs_dim']} / {blob['n_actions']} actions, the env has "
                f"{obs} / {act}: evaluate with the env config the agent was trained with"
            )
        if space == "continuous":
            bounds = action_bounds(action_spec)
            if bounds != (blob["action_low"], blob["action_high"]):  # the env would clip the actor's offsets
                raise ValueError(
                    f"agent {path} acts on offsets in [{blob['action_low']}, {blob['action_high']}] K, the env's "
                    f"action range is [{bounds[0]}, {bounds[1]}] K: evaluate with the env.action_offsets it was "
                    "trained with"
                )
    return actor
