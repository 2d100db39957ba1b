"""Config values out of range fail at the boundary, naming the key (review findings of 2026-12-22)."""

from __future__ import annotations

import pytest

from torchdh.config import compose_config


@pytest.mark.parametrize(
    "override, message",
    [
        ("agent.gamma=1.5", "agent.gamma must be in"),
        ("agent.exploration.eps_end=-0.5", "eps_init and eps_end must lie in"),
        ("agent.exploration.fraction=-0.1", "fraction in"),
    ],
)
def test_dqn_hyperparameters_out_of_range_are_refused(override, message):
    from torchdh.agents import DQNAgent

    cfg = compose_config([override], config_name="train")
    with pytest.raises(ValueError, match=message):
        DQNAgent.build(cfg.agent, 8, 4, 1000)


def test_evaluation_seeds_below_the_reserved_range_and_a_null_frontier(monkeypatch, tmp_path):
    from torchdh.evaluation import _frontier, evaluation_seeds

    with pytest.raises(ValueError, match="evaluation.seed=1000000000: seeds below 2000000000"):
        evaluation_seeds(compose_config(["evaluation.seed=1000000000"]))
    assert _frontier(compose_config(["evaluation.frontier.shifts=null"]), None, "physics") is None
    monkeypatch.setenv("TORCHDH_CACHE", str(tmp_path))
    assert compose_config([]).paths.cache_dir == str(tmp_path)  # resolvable outside a Hydra run


def test_a_run_of_no_episodes_is_refused():
    from test_agents import SMALL, compose

    from torchdh.agents import make_train_env
    from torchdh.agents.trainer import _Plan
    from torchdh.envs import EnvArtifacts

    cfg = compose("train", [*SMALL, "train.episodes=0"])
    with pytest.raises(ValueError, match="train.episodes and train.steps_per_batch must be >= 1"):
        _Plan.from_env(cfg, make_train_env(cfg, EnvArtifacts()))
