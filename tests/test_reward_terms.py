"""Reward terms (torchdh.envs.transforms.RewardTerm): a term added in the config changes the env's reward and the
MPC's objective alike, a non-term is refused, and docs/extending.md's worked example runs through evaluate.py."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from tiny import TINY_RUN, TINY_SEASONS
from torchrl.envs.utils import check_env_specs

from torchdh.artifacts import prepare
from torchdh.baselines import make_controller
from torchdh.config import compose_config
from torchdh.envs import EnvSettings, make_env
from torchdh.envs.transforms import Hour, RewardTerm

ROOT = Path(__file__).resolve().parents[1]
SEEDS = [2_000_000_000, 2_000_000_001]
ORACLE = ["forecast=perfect", "baselines.mpc_oracle.horizon=12", "baselines.mpc_oracle.gradient.iterations=5"]
BASE = [*TINY_SEASONS, "progress=false", *ORACLE, "plant=heat_pump", "tariff=time_of_use", "reward=comfort_cost"]


class WarmReturn(RewardTerm):
    """K of mean return temperature above ``limit`` C (a district wants its water back cold)."""

    key = "warm_return"

    def __init__(self, limit: float, weight: float = 1.0):
        super().__init__(weight)
        self.limit = float(limit)

    def penalty(self, hour: Hour) -> torch.Tensor:
        return (hour.return_temp - self.limit).clamp(min=0.0)


TERM = [f"+reward.terms.warm_return._target_={__name__}.WarmReturn", "+reward.terms.warm_return.limit=25.0"]


def _env(cfg):
    return make_env(
        EnvSettings.from_config(cfg),
        backend="physics",
        action_mode="absolute",
        batch_size=len(SEEDS),
        cities="test",
        seeds=SEEDS,
        sampling="cycle",
        history=False,
    )


def _oracle(cfg, env):
    """The MPC oracle of ``cfg`` (its reward read from ``cfg``) on ``env`` (which gets its primer)."""
    artifacts = prepare(cfg, backends=["physics"], progress=False)
    record = {"name": "mpc_oracle", "alpha": 38.0, "beta": -0.6}  # the water curve: env.water_curve
    seasons = (["Yuncheng"] * len(SEEDS), SEEDS)
    return make_controller(cfg, "mpc_oracle").policy(env, record, cfg=cfg, artifacts=artifacts.env, seasons=seasons)


def _rollout(env, policy):
    with torch.no_grad():
        return env.rollout(env.base_env.control_hours, policy, break_when_any_done=False)


def _objective(policy, rollout, t):
    """The planner's objective at hour ``t`` of ``rollout`` (the model's state then), a function of the plans."""
    td, B = rollout[:, t], rollout.batch_size[0]
    rows, hour = policy.weather.rows(td["season_id"].reshape(-1)), td["season_hour"].reshape(-1)
    scored = hour.unsqueeze(-1) + torch.arange(policy.horizon) < policy.weather.end_hours[rows].unsqueeze(-1)
    return policy._objective(
        rollout["next", "mpc_model_state"][:, t].to(policy.predictor.dtype),
        policy._horizon_weather(td, rows, hour),
        torch.zeros(B, policy.predictor.n_rooms + 1),
        td["hour_of_day"].reshape(B, 1),
        scored,
    )


def test_a_term_added_in_the_config_changes_the_envs_reward_and_the_mpcs_objective_alike():
    """One trajectory (the plain config's oracle) scored by the env and by the planner's objective, with and
    without the added term: both move by the term's -weight x penalty of the same hours."""
    weight = 0.5
    plain, added = compose_config(BASE), compose_config([*BASE, *TERM, f"+reward.terms.warm_return.weight={weight}"])
    env_plain, env_added = _env(plain), _env(added)
    check_env_specs(env_added)
    policy = _oracle(plain, env_plain)
    rollout = _rollout(env_plain, policy)
    scored = _rollout(env_added, _oracle(plain, env_added))  # the same planner, so the same trajectory
    assert torch.equal(scored["next", "supply_temp"], rollout["next", "supply_temp"])
    penalty = (scored["next", "return_temp"] - 25.0).clamp(min=0.0)
    assert float(penalty.sum()) > 1.0  # the term bites on these hours
    torch.testing.assert_close(scored["next", "warm_return"], penalty)
    env_change = scored["next", "reward"] - rollout["next", "reward"]
    torch.testing.assert_close(env_change, -weight * penalty)

    planner_added = _oracle(added, _env(added))  # the planner of the config with the term
    t, H = 10, policy.horizon
    applied = rollout["next", "supply_temp"][:, t : t + H, 0].to(policy.predictor.dtype).unsqueeze(1)
    before = _objective(policy, rollout, t)(applied)[:, 0]
    after = _objective(planner_added, rollout, t)(applied)[:, 0]
    torch.testing.assert_close(after - before, env_change[:, t : t + H, 0].double().sum(-1), rtol=1e-6, atol=1e-4)
    torch.testing.assert_close(after, scored["next", "reward"][:, t : t + H, 0].double().sum(-1), rtol=1e-6, atol=1e-3)


def test_a_target_that_is_not_a_reward_term_is_refused():
    with pytest.raises(TypeError, match="reward.terms.bad: .* not a torchdh.envs.transforms.RewardTerm"):
        _env(compose_config([*TINY_SEASONS, "+reward.terms.bad._target_=collections.OrderedDict"]))
    with pytest.raises(ValueError, match="the reward has no terms"):
        _env(compose_config([*TINY_SEASONS, "~reward.terms.comfort"]))


def _example_files(section: str = "A reward term") -> dict[str, str]:
    """The code blocks of docs/extending.md's ``section``, by the file name each block's first line states."""
    text = (ROOT / "docs" / "extending.md").read_text()
    body = text.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```(?:python|yaml)\n# (\S+)\n(.*?)```", body, flags=re.S)
    return {name: f"# {name}\n{code}" for name, code in blocks}


def test_the_docs_reward_term_example_runs_through_evaluate_py(tmp_path):
    """docs/extending.md, 'A reward term': its Python file and its YAML, selected on evaluate.py's command line."""
    files = _example_files()
    assert set(files) == {"supply_cap.py", "conf/reward/supply_cap.yaml"}
    for name, code in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(code)
    out = tmp_path / "run"
    cmd = [sys.executable, "evaluate.py", *TINY_RUN, "evaluation.num_seasons=2", "evaluation.frontier.shifts=null",
           "policies=[water_curve]", f"hydra.searchpath=[file://{tmp_path / 'conf'}]", "reward=supply_cap",
           f"hydra.run.dir={out}"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads((out / "results.json").read_text())["reward"] == "supply_cap"
    term = OmegaConf.load(tmp_path / "conf/reward/supply_cap.yaml").terms.supply_cap
    season = torch.load(out / "rollouts" / "water_curve-physics.pt")  # the first test season, hour by hour
    comfort = -(season["indoor_temp"] - season["target_temp"].unsqueeze(-1)).abs().sum(-1)
    cap = (season["supply_temp"] - float(term.limit)).clamp(min=0.0)
    assert float(cap.sum()) > 0  # the cap bites on this season
    torch.testing.assert_close(season["reward"], comfort - float(term.weight) * cap)
