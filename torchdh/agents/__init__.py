"""The agents (paper: DQN Agent 1 ``incremental``, Agent 2 ``residual``; DDPG, TD3) and their training.

:class:`Agent` is what the trainer needs (the class ``agent._target_`` names is trained); :class:`DQNAgent`
and :class:`ActorCriticAgent` implement it; :class:`FrameReplayBuffer` re-stacks history observations at
sample time; :func:`train` / :func:`train_seeds` run the collector loop (``python train.py``), K seeds
vectorised by :class:`StackedDQN`; :func:`load_policy` loads a saved ``agent.pt`` (evaluate.py's loader).
"""

from torchdh.agents.actor_critic import ActorCriticAgent
from torchdh.agents.dqn import DQNAgent
from torchdh.agents.interface import Agent
from torchdh.agents.policy import (
    AGENT_FILE,
    agent_action_space,
    env_action_mode,
    load_agent_file,
    load_policy,
    save_agent,
    saved_action_mode,
    saved_action_space,
)
from torchdh.agents.replay import FrameReplayBuffer
from torchdh.agents.seeds import seed_run_dirs, stacked_learner_of
from torchdh.agents.settings import TrainSettings
from torchdh.agents.stacked import StackedDQN
from torchdh.agents.train_env import history_shape, make_train_env
from torchdh.agents.train_log import make_logger
from torchdh.agents.trainer import TrainResult, train, train_seeds

__all__ = [
    "AGENT_FILE", "ActorCriticAgent", "Agent", "agent_action_space", "DQNAgent", "FrameReplayBuffer", "TrainResult",
    "TrainSettings", "env_action_mode", "history_shape", "load_agent_file", "load_policy", "make_logger",
    "make_train_env", "save_agent", "saved_action_mode", "saved_action_space", "seed_run_dirs", "stacked_learner_of",
    "StackedDQN", "train",
    "train_seeds",
]  # fmt: skip
