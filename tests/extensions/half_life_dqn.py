"""A DQN agent whose epsilon decays by half-lives (exponentially) instead of linearly."""

from dataclasses import dataclass, field

from omegaconf import MISSING
from tensordict.nn import TensorDictSequential
from torchrl.data import OneHot

from torchdh.agents import DQNAgent
from torchdh.agents.dqn import DQNConfig, EpsilonSchedule, SeededEGreedy


class HalfLifeEGreedy(SeededEGreedy):
    """Epsilon-greedy whose epsilon halves its distance to ``eps_end`` every ``annealing_num_steps`` frames."""

    def anneal(self, frames: int) -> None:
        share = 0.5 ** (frames / self.annealing_num_steps)
        self.eps.copy_(self.eps_end + (self.eps_init - self.eps_end) * share)


@dataclass
class HalfLifeSchedule(EpsilonSchedule):
    half_life: float = MISSING  # share of the run's frames


@dataclass
class HalfLifeConfig(DQNConfig):
    """The agent node: DQN's keys, and the schedule's half-life (any other key is refused when composed)."""

    exploration: HalfLifeSchedule = field(default_factory=HalfLifeSchedule)


class HalfLifeDQN(DQNAgent):
    """:class:`DQNAgent` exploring with :class:`HalfLifeEGreedy`; ``agent.exploration.half_life``: a share of the
    run's frames."""

    config_schema = HalfLifeConfig

    @classmethod
    def build(cls, agent_cfg, obs_dim, n_actions, total_frames, seed=0, device="cpu"):
        agent = super().build(agent_cfg, obs_dim, n_actions, total_frames, seed, device)
        expl = agent_cfg["exploration"]
        agent.exploration = HalfLifeEGreedy(
            OneHot(agent.n_actions),
            seeds=[seed],
            eps_init=float(expl["eps_init"]),
            eps_end=float(expl["eps_end"]),
            annealing_num_steps=max(1, round(float(expl["half_life"]) * total_frames)),
        ).to(device)
        agent.policy = TensorDictSequential(agent.actor, agent.exploration)
        return agent
