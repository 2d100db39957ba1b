"""The agents (paper: DQN Agent 1 ``incremental``, Agent 2 ``residual``; DDPG, TD3) and their training.

- :class:`Agent`: what the trainer needs from an agent (:mod:`torchdh.agents.interface`); the class
  ``agent._target_`` names is the one trained.
- :class:`DQNAgent`: QValueActor over a 2 x 64 MLP, SeededEGreedy (EGreedyModule), DQNLoss, HardUpdate, Adam.
- :class:`ActorCriticAgent`: continuous offsets (``agent=ddpg|td3``): DDPGLoss / TD3Loss, SoftUpdate,
  Gaussian exploration (AdditiveGaussianModule).
- :class:`FrameReplayBuffer`: single frames stored, 24-hour observations re-stacked at sample time.
- :func:`train`: the collector loop (``python train.py``; :mod:`torchdh.agents.trainer`) on
  :class:`TrainSettings` (``TrainSettings.from_config(cfg)``), its checkpoints
  (:mod:`torchdh.agents.checkpoint`) and logs (:func:`make_logger`, :mod:`torchdh.agents.train_log`);
  :func:`train_seeds` / :class:`StackedDQN`: K seeds in one process, vectorised (``train.seeds``,
  :mod:`torchdh.agents.seeds`).
- :func:`load_policy`: a saved ``agent.pt`` as a greedy TorchRL policy (evaluate.py's loader).
- Reports of a run or a sweep (tables, figures, summaries) live in :mod:`torchdh.reports`.
"""

from torchdh.agents.actor_critic import ActorCriticAgent
from torchdh.agents.dqn import DQNAgent, make_q_network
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
from torchdh.agents.seeds import seed_run_dirs
from torchdh.agents.settings import TrainSettings
from torchdh.agents.stacked import StackedDQN
from torchdh.agents.train_env import history_shape, make_train_env
from torchdh.agents.train_log import make_logger
from torchdh.agents.trainer import TrainResult, train, train_seeds

__all__ = [
    "AGENT_FILE",
    "ActorCriticAgent",
    "Agent",
    "agent_action_space",
    "DQNAgent",
    "FrameReplayBuffer",
    "TrainResult",
    "TrainSettings",
    "env_action_mode",
    "history_shape",
    "load_agent_file",
    "load_policy",
    "make_logger",
    "make_q_network",
    "make_train_env",
    "save_agent",
    "saved_action_mode",
    "saved_action_space",
    "seed_run_dirs",
    "StackedDQN",
    "train",
    "train_seeds",
]
