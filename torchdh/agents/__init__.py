"""DQN agents (paper: Agent 1 ``incremental``, Agent 2 ``residual``) and their training.

- :class:`DQNAgent`: QValueActor over a 2 x 64 MLP, SeededEGreedy (EGreedyModule), DQNLoss, HardUpdate, Adam.
- :class:`ActorCriticAgent`: continuous offsets (``agent=ddpg|td3``): DDPGLoss / TD3Loss, SoftUpdate,
  Gaussian exploration (AdditiveGaussianModule).
- :class:`FrameReplayBuffer`: single frames stored, 24-hour observations re-stacked at sample time.
- :func:`train`: the collector loop with checkpoints / resume (``python train.py``);
  :func:`train_seeds` / :class:`StackedDQN`: K seeds in one process, vectorised (``train.seeds``);
  :func:`make_logger`: the ``logger`` config group's ``torchrl.record.loggers`` logger.
- :func:`load_policy`: a saved ``agent.pt`` as a greedy TorchRL policy (evaluate.py's loader).
- Reports of a run or a sweep (tables, figures, summaries) live in :mod:`torchdh.reports`.
"""

from torchdh.agents.actor_critic import ActorCriticAgent
from torchdh.agents.dqn import DQNAgent, make_q_network
from torchdh.agents.policy import (
    agent_action_space,
    env_action_mode,
    load_agent_file,
    load_policy,
    save_agent,
    saved_action_mode,
    saved_action_space,
)
from torchdh.agents.replay import FrameReplayBuffer
from torchdh.agents.stacked import StackedDQN
from torchdh.agents.trainer import (
    AGENT_FILE,
    TrainResult,
    history_shape,
    make_logger,
    make_train_env,
    seed_run_dirs,
    train,
    train_seeds,
)

__all__ = [
    "AGENT_FILE",
    "ActorCriticAgent",
    "agent_action_space",
    "DQNAgent",
    "FrameReplayBuffer",
    "TrainResult",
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
