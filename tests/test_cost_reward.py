"""reward=comfort_cost: the comfort reward minus the weighted bill of each hour (the evaluation's bill)."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from tests.tiny import TINY_RUN
from torchdh.artifacts import prepare
from torchdh.baselines import WaterCurvePolicy
from torchdh.config import compose_config
from torchdh.envs import EnvSettings, make_env
from torchdh.plant import Plant, make_tariff
from torchdh.plant.accounting import season_bills
from torchdh.utils.io import to_plain
from torchdh.weather import season_start_time

TOU = ["plant=heat_pump", "tariff=time_of_use"]


def _env(overrides):
    cfg = compose_config([*TINY_RUN, *overrides])
    artifacts = prepare(cfg, backends=["physics"], baselines=["water_curve"])
    env = make_env(
        EnvSettings.from_config(cfg),
        artifacts.env,
        backend="physics",
        batch_size=2,
        cities="test",
        seeds=[2_000_000_000],
        sampling="cycle",
    )
    return cfg, artifacts, env


def test_the_cost_term_is_the_evaluations_bill_hour_by_hour():
    cfg, artifacts, env = _env([*TOU, "reward=comfort_cost", "reward.cost_weight=2.0"])
    check_env_specs(env)
    _, _, comfort_env = _env(TOU)
    alpha, beta = artifacts.env.water_curve
    policy = WaterCurvePolicy(alpha, beta, 20.0, 50.0)
    with torch.no_grad():
        rollout = env.rollout(int(cfg.env.control_hours), policy, break_when_any_done=False)
        comfort = comfort_env.rollout(int(cfg.env.control_hours), policy, break_when_any_done=False)
    cost = rollout["next", "cost"]
    torch.testing.assert_close(rollout["next", "reward"], comfort["next", "reward"] - 2.0 * cost)
    start = season_start_time(cfg.weather).replace(hour=0) + __import__("datetime").timedelta(
        hours=int(cfg.env.warmup_hours)
    )
    bill = season_bills(
        rollout,
        env.base_env.mass_flow,
        Plant.from_config(to_plain(cfg.plant)),
        make_tariff(to_plain(cfg.tariff)),
        start,
    )
    torch.testing.assert_close(cost.double().sum((-2, -1)), bill["cost"], rtol=1e-5, atol=1e-4)
    assert bool((cost > 0).all())


def test_comfort_cost_refuses_an_hourly_tariff_and_a_bad_cost_key(tmp_path):
    with pytest.raises(ValueError, match="price by clock hour"):
        path = tmp_path / "p.csv"
        path.write_text("timestamp,price,carbon_intensity\n2019-02-01T00:00+08:00,0.3,0.5\n")
        _env(["plant=heat_pump", "tariff=hourly", f"tariff.path={path}", "reward=comfort_cost"])
    with pytest.raises(ValueError, match="reward.cost must be"):
        _env([*TOU, "reward=comfort_cost", "reward.cost=money"])


def test_squared_comfort_is_the_squared_error_of_the_same_hours():
    cfg, artifacts, env = _env(["reward.comfort=squared"])
    alpha, beta = artifacts.env.water_curve
    policy = WaterCurvePolicy(alpha, beta, 20.0, 50.0)
    with torch.no_grad():
        rollout = env.rollout(int(cfg.env.control_hours), policy, break_when_any_done=False)
    err = rollout["next", "indoor_temp"] - rollout["next", "target_temp"]
    torch.testing.assert_close(rollout["next", "reward"], -err.square().sum(-1, keepdim=True))
    with pytest.raises(ValueError, match="reward.comfort must be one of"):
        _env(["reward.comfort=cubic"])


def test_the_price_of_this_and_the_next_hours_joins_every_history_frame(tmp_path):
    hours = 3
    cfg, _, env = _env([*TOU, f"env.price_hours={hours}"])
    check_env_specs(env)
    _, _, plain = _env(TOU)
    width, plain_width = env.observation_spec["observation"].shape[-1], plain.observation_spec["observation"].shape[-1]
    frames = int(cfg.env.history.hours) + 1
    assert width == plain_width + hours * frames
    from torchdh.envs.factory import price_by_clock_hour

    by_hour = price_by_clock_hour(cfg.plant, cfg.tariff, "cost").float()
    assert by_hour.max() > by_hour.min()  # a time-of-use tariff: the price moves
    td = env.reset()
    rollout = env.rollout(30, env.rand_action, tensordict=td, break_when_any_done=False, auto_reset=False)
    hour = rollout["hour_of_day"].long()  # [B, T, 1]
    expected = by_hour[(hour + torch.arange(hours)) % 24]
    torch.testing.assert_close(rollout["price"], expected)
    # the frame's last `hours` features are the price; the warm-up frames at reset carry their own hours' prices
    obs = td["observation"].reshape(2, frames, -1)
    warmup_hours = (td["hour_of_day"].long() - torch.arange(frames - 1, -1, -1)) % 24  # [B, frames]
    torch.testing.assert_close(obs[..., -hours:], by_hour[(warmup_hours.unsqueeze(-1) + torch.arange(hours)) % 24])
    # billed on carbon (reward.cost=co2), the agent observes the carbon factor, not the money price
    cfg_co2, _, env_co2 = _env([*TOU, "reward=comfort_cost", "reward.cost=co2", "env.price_hours=1"])
    carbon = price_by_clock_hour(cfg_co2.plant, cfg_co2.tariff, "co2").float()
    assert not torch.equal(carbon, price_by_clock_hour(cfg_co2.plant, cfg_co2.tariff, "cost").float())
    td = env_co2.reset()
    torch.testing.assert_close(td["price"], carbon[td["hour_of_day"].long()])
    step = env_co2.rand_step(td)["next"]
    torch.testing.assert_close(step["price"], carbon[step["hour_of_day"].long()])
    path = tmp_path / "p.csv"
    path.write_text("timestamp,price,carbon_intensity\n2019-02-01T00:00+08:00,0.3,0.5\n")
    with pytest.raises(ValueError, match="price by clock hour"):
        _env(["plant=heat_pump", "tariff=hourly", f"tariff.path={path}", "env.price_hours=2"])
    with pytest.raises(ValueError, match="price_hours must lie in 1..24"):
        _env([*TOU, "env.price_hours=25"])
