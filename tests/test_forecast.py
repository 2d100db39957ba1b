"""Weather forecasts (conf/forecast, torchdh.envs.forecast): the truth ahead, BOPTEST's error growth, one
forecast per (season, hour) whatever the policy."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tiny import TINY_SURROGATE
from torchrl.envs.utils import check_env_specs

from torchdh.baselines import WaterCurvePolicy
from torchdh.config import compose_config
from torchdh.envs import make_env, make_weather_pool
from torchdh.envs.forecast import GhiError, TemperatureError, forecast_from_config
from torchdh.utils.random import uniforms

SHORT = ["weather.n_hours=240", "env.control_hours=48", "env.baseline_curve=[38.0,-0.6]", *TINY_SURROGATE]
SEEDS = [2_000_000_000, 2_000_000_001, 2_000_000_002]


def _env(level: str):
    cfg = compose_config([*SHORT, f"forecast={level}"])
    env = make_env(cfg, backend="physics", action_mode="absolute", batch_size=3, cities="test", seeds=SEEDS,
                   sampling="cycle")  # fmt: skip
    return cfg, env


def test_a_perfect_forecast_is_the_next_hours_truth():
    cfg, env = _env("perfect")
    check_env_specs(env)
    assert "outdoor_temp_ahead" not in env.observation_spec.keys()  # the truth never reaches a policy
    with torch.no_grad():
        rollout = env.rollout(10, WaterCurvePolicy(38.0, -0.6, 20.0, 50.0), break_when_any_done=False)
    pool = make_weather_pool(cfg, ["Yuncheng"] * 3, SEEDS)
    hour = rollout["season_hour"][:, :, 0]  # [B, T], the decision hour t
    ahead = hour.unsqueeze(-1) + torch.arange(1, 25)  # t+1 .. t+24
    want_t = torch.stack([pool["outdoor_temp"][b][ahead[b]] for b in range(3)])
    want_g = torch.stack([pool["ghi"][b][ahead[b]] for b in range(3)])
    torch.testing.assert_close(rollout["forecast_outdoor_temp"], want_t)
    torch.testing.assert_close(rollout["forecast_ghi"], want_g)
    assert "outdoor_temp_ahead" not in rollout.keys() and "ghi_ahead" not in rollout.keys()


@pytest.mark.parametrize(
    ("level", "sd"),
    [("low", (0.60, 0.89, 1.01)), ("medium", (1.20, 1.47, 1.62)), ("high", (1.50, 1.88, 2.19))],
)
def test_the_temperature_error_grows_with_lead_time_as_boptest_calibrated(level, sd):
    node = compose_config([f"forecast={level}"]).forecast
    model = forecast_from_config(node).temperature
    keys = np.arange(40_000, dtype=np.uint64) * np.uint64(7919)
    error = model.sample(uniforms(keys, 11, 24))
    for lead, want in zip((0, 6, 23), sd):  # lead index 23: the 24th hour ahead
        assert error[:, lead].std() == pytest.approx(want, rel=0.03), lead


def test_every_policy_sees_the_same_forecast_and_the_ghi_keeps_its_band():
    _, env = _env("medium")
    rollouts = []
    for alpha in (34.0, 42.0):  # two policies: different supply, the same forecasts
        env.set_seed(0)
        with torch.no_grad():
            rollouts.append(env.rollout(12, WaterCurvePolicy(alpha, -0.6, 20.0, 50.0), break_when_any_done=False))
    a, b = rollouts
    assert not torch.equal(a["next", "supply_temp"], b["next", "supply_temp"])
    torch.testing.assert_close(a["forecast_outdoor_temp"], b["forecast_outdoor_temp"])
    torch.testing.assert_close(a["forecast_ghi"], b["forecast_ghi"])
    _, perfect = _env("perfect")
    with torch.no_grad():
        truth = perfect.rollout(12, WaterCurvePolicy(34.0, -0.6, 20.0, 50.0), break_when_any_done=False)
    error = truth["forecast_outdoor_temp"] - a["forecast_outdoor_temp"]
    assert 0.5 < float(error.std()) < 3.0  # a forecast with error, not the truth
    true_ghi, ghi = truth["forecast_ghi"], a["forecast_ghi"]
    assert bool((ghi[true_ghi == 0] == 0).all())  # night stays night
    assert bool((ghi >= 0.2 * true_ghi - 1e-4).all()) and bool((ghi <= 2.0 * true_ghi + 1e-4).all())


def test_bad_forecast_configs_are_refused():
    with pytest.raises(ValueError, match="unknown variable"):
        forecast_from_config({"horizon": 24, "error": {"humidity": {}}})
    with pytest.raises(ValueError, match="forecast.error.outdoor_temp needs"):
        forecast_from_config({"horizon": 24, "error": {"outdoor_temp": {"F0": 0.0}}})
    with pytest.raises(ValueError, match="<= 48 h"):
        forecast_from_config({"horizon": 72, "error": {"outdoor_temp": {"F0": 0, "K0": 1, "F": 0.9, "K": 1, "mu": 0}}})
    assert forecast_from_config({"horizon": 0}) is None
    ghi_only = {"horizon": 6, "error": {"ghi": dict(ag0=0, bg0=1, phi=0.5, ag=0, bg=1)}}
    assert isinstance(forecast_from_config(ghi_only).ghi, GhiError)
    assert TemperatureError(0, 1, 0.9, 1, 0) == TemperatureError(0.0, 1.0, 0.9, 1.0, 0.0)
