"""Config values out of range fail at the boundary, naming the key (review findings of 2026-12-22)."""

from __future__ import annotations

import pytest

from torchdh.agents import TrainSettings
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
    from torchdh.evaluation import EvaluationSettings, _frontier, evaluation_seeds

    with pytest.raises(ValueError, match="evaluation.seed=1000000000: seeds below 2000000000"):
        evaluation_seeds(compose_config(["evaluation.seed=1000000000"]))
    no_frontier = EvaluationSettings.from_config(compose_config(["evaluation.frontier.shifts=null"]))
    assert _frontier(no_frontier, None, "physics") is None
    monkeypatch.setenv("TORCHDH_CACHE", str(tmp_path))
    assert compose_config([]).paths.cache_dir == str(tmp_path)  # resolvable outside a Hydra run


def test_a_run_of_no_episodes_is_refused():
    from test_agents import SMALL, compose

    from torchdh.agents import make_train_env
    from torchdh.agents.plan import RunPlan
    from torchdh.envs import EnvArtifacts

    cfg = compose("train", [*SMALL, "train.episodes=0"])
    with pytest.raises(ValueError, match="train.episodes and train.steps_per_batch must be >= 1"):
        RunPlan.from_env(TrainSettings.from_config(cfg), make_train_env(TrainSettings.from_config(cfg), EnvArtifacts()))


@pytest.mark.parametrize("agent", ["incremental", "td3"])
def test_a_negative_gradient_clip_is_refused(agent):
    """``agent.grad_clip=-10`` multiplied the gradients by a negative factor: the loss climbed (review, 2026-12-22)."""
    from torchrl.data import Bounded

    from torchdh.agents import ActorCriticAgent, DQNAgent

    cfg = compose_config([f"agent={agent}", "agent.grad_clip=-10"], config_name="train")
    with pytest.raises(ValueError, match="agent.grad_clip must be >= 0"):
        if agent == "td3":
            ActorCriticAgent.build(cfg.agent, 8, Bounded(-3.0, 3.0, shape=(1,)), 1000)
        else:
            DQNAgent.build(cfg.agent, 8, 4, 1000)


@pytest.mark.parametrize(
    "override",
    [
        "train.updates_per_frame=0",
        "train.updates_per_frame=0.5",
        "train.checkpoint_every_rounds=0",
        "agent.batch_size=0",
    ],
)
def test_training_counts_must_be_whole_numbers_of_at_least_one(override):
    """0 or 0.5 updates per frame and a batch of 0 crashed inside torch.cat at the first update; a checkpoint every
    0 rounds with a ZeroDivisionError after a whole round (review, 2026-12-22)."""
    from test_agents import SMALL, compose

    from torchdh.agents import make_train_env
    from torchdh.agents.plan import RunPlan
    from torchdh.envs import EnvArtifacts

    key = override.split("=")[0]
    with pytest.raises(ValueError, match=f"{key}(: Value '0.5'| must be a whole number >= 1)"):  # 0.5: at compose
        cfg = compose("train", [*SMALL, override])
        RunPlan.from_env(TrainSettings.from_config(cfg), make_train_env(TrainSettings.from_config(cfg), EnvArtifacts()))


def test_an_agent_named_like_a_baseline_and_epw_copies_of_one_season_are_refused(tmp_path):
    """An agent called ``water_curve`` replaced the baseline's rollout (and the energy gain's reference); with
    ``weather=epw`` the 20 test seasons were copies of one, with an interval of 0 (review, 2026-12-22)."""
    from torchdh.artifacts import Artifacts
    from torchdh.envs import EnvArtifacts
    from torchdh.evaluation import EvaluationSettings, evaluation_seeds, run_evaluation

    cfg = compose_config(["policies=[water_curve]"])
    fit = {"water_curve": {"alpha": 40.0, "beta": -1.0}}
    with pytest.raises(ValueError, match=r"agent names \['water_curve'\] are taken by a baseline"):
        run_evaluation(
            EvaluationSettings.from_config(cfg),
            Artifacts(EnvArtifacts(), baselines=fit),
            extra={"water_curve": object()},
        )
    epw = compose_config(["weather=epw"])  # the files are read later; the seeds are refused first
    with pytest.raises(ValueError, match="copies of one season"):
        evaluation_seeds(epw)
    assert evaluation_seeds(compose_config(["weather=epw", "evaluation.num_seasons=1"])) == [2000000000]
