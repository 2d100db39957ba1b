"""Nothing non-finite is published: a diverged training stops, NaN weights are never written or run, a NaN rollout
is never reported, and non-finite or out-of-range settings are refused when the config is composed."""

from __future__ import annotations

import pytest
import torch
from tensordict.nn import TensorDictModuleBase
from tiny import TINY_PHYSICS_TRAIN, TINY_RUN

from torchdh.agents import DQNAgent, TrainSettings, load_policy, save_agent, train
from torchdh.artifacts import prepare
from torchdh.config import ConfigError, compose_config
from torchdh.envs import EnvArtifacts
from torchdh.evaluation import AgentSpec, EvaluationSettings, evaluation_backends, evaluation_policies, run_evaluation


def test_a_diverging_training_stops_naming_the_round_and_writes_no_checkpoint(tmp_path):
    """A huge learning rate: the loss turns NaN in the first round (before, it trained on and saved NaN weights)."""
    cfg = compose_config([*TINY_PHYSICS_TRAIN, "agent.lr=1e30", "agent.grad_clip=null"], config_name="train")
    with pytest.raises(FloatingPointError, match=r"training diverged in round 1 .*agent\.lr"):
        train(TrainSettings.from_config(cfg), tmp_path, EnvArtifacts(), progress=False)
    assert not (tmp_path / "checkpoint.pt").exists() and not (tmp_path / "agent.pt").exists()


def test_nan_weights_are_never_saved_nor_run(tmp_path):
    cfg = compose_config([], config_name="train")
    agent = DQNAgent.build(cfg.agent, 8, 13, 1000)
    good = save_agent(agent, tmp_path / "good.pt", cfg.agent, 8, 13)
    with torch.no_grad():
        next(iter(agent.actor.parameters())).fill_(float("nan"))
    with pytest.raises(ValueError, match="not finite .*bad.pt is not written"):
        save_agent(agent, tmp_path / "bad.pt", cfg.agent, 8, 13)
    assert not (tmp_path / "bad.pt").exists()
    blob = torch.load(good, weights_only=False)  # an agent file damaged after it was written
    next(v for v in blob["actor"].values() if v.is_floating_point()).fill_(float("nan"))
    torch.save(blob, tmp_path / "nan.pt")
    with pytest.raises(ValueError, match="non-finite weights .*cannot act"):
        load_policy(tmp_path / "nan.pt")


class NaNOffset(TensorDictModuleBase):
    """A continuous 'agent' whose offset is NaN every hour (what a NaN network acts)."""

    in_keys, out_keys = ["observation"], ["action"]

    def forward(self, td):
        td.set("action", torch.full((*td.batch_size, 1), float("nan")))
        return td


def test_a_nan_rollout_is_refused_not_reported():
    """Before, a NaN policy's row was published (an 87.68 % energy gain from NaN weights); the surrogate passes NaN
    on where the detailed building refuses it."""
    overrides = ["evaluation.models=surrogate", "policies=[water_curve]", "evaluation.num_seasons=2"]
    cfg = compose_config([*TINY_RUN, *overrides])
    artifacts = prepare(cfg, backends=evaluation_backends(cfg), baselines=evaluation_policies(cfg))
    nan_agent = AgentSpec("residual", lambda env: NaNOffset(), action_space="continuous")
    with pytest.raises(FloatingPointError, match="nan_agent on the surrogate model gave a non-finite mae"):
        run_evaluation(EvaluationSettings.from_config(cfg), artifacts, extra={"nan_agent": nan_agent})


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["reward=comfort_cost", "reward.cost_weight=nan"], "reward.cost_weight=nan: it must be finite and >= 0"),
        (["reward=comfort_cost", "reward.cost_weight=1e400"], "reward.cost_weight=inf"),
        (["+reward.terms.comfort.weight=-1"], "reward.terms.comfort.weight=-1"),
        (["substation.max_ramp=-4"], "substation.max_ramp=-4: it must be a finite ramp > 0"),
        (["substation.supply_temp_min=60"], "supply_temp_min=60 must lie below"),
        (["agent.lr=0"], "agent.lr=0: it must be finite and > 0"),
        (["agent=td3", "agent.actor_lr=nan"], "agent.actor_lr=nan"),
    ],
)
def test_non_finite_and_out_of_range_settings_are_refused_when_composed(overrides, message):
    """Before, a NaN cost weight trained to NaN weights and a -4 K/h ramp built supply temperatures of -929 C."""
    with pytest.raises(ConfigError, match=message.replace("+", r"\+").replace(".", r"\.")):
        compose_config(overrides, config_name="train")
