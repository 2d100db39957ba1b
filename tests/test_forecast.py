"""Weather forecasts (conf/forecast, torchdh.envs.forecast): the truth ahead, BOPTEST's error growth, one
forecast per (season, hour) whatever the policy."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tiny import TINY_SEASONS
from torchrl.envs.utils import check_env_specs

from torchdh.baselines import WaterCurvePolicy
from torchdh.config import compose_config
from torchdh.envs import EnvSettings, make_env, make_weather_pool
from torchdh.envs.forecast import GhiError, TemperatureError, forecast_from_config
from torchdh.utils.random import uniforms

SHORT = TINY_SEASONS
SEEDS = [2_000_000_000, 2_000_000_001, 2_000_000_002]


def _env(level: str):
    cfg = compose_config([*SHORT, f"forecast={level}"])
    env = make_env(
        EnvSettings.from_config(cfg),
        backend="physics",
        action_mode="absolute",
        batch_size=3,
        cities="test",
        seeds=SEEDS,
        sampling="cycle",
    )
    return cfg, env


def test_a_perfect_forecast_is_the_next_hours_truth():
    cfg, env = _env("perfect")
    check_env_specs(env)
    assert "outdoor_temp_ahead" not in env.observation_spec.keys()  # the truth never reaches a policy
    with torch.no_grad():
        rollout = env.rollout(10, WaterCurvePolicy(38.0, -0.6, 20.0, 50.0), break_when_any_done=False)
    pool = make_weather_pool(cfg.weather, ["Yuncheng"] * 3, SEEDS)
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


def test_an_agent_observing_the_forecast_holds_its_summary_in_every_frame_warm_up_included():
    """``agent.observe_forecast``: the forecast outdoor temperature averaged over the leads (0, 6] and (6, 24] h
    and the mean GHI join each History frame, the warm-up frames of the reset observation included."""
    cfg = compose_config([*SHORT, "forecast=perfect", "agent.observe_forecast=true"], config_name="train")
    env = make_env(
        EnvSettings.from_config(cfg), backend="physics", batch_size=2, cities="test", seeds=SEEDS[:2], sampling="cycle"
    )
    check_env_specs(env)
    td = env.reset()
    for _ in range(3):
        td = env.rand_step(td)["next"]
    frames = td["observation"].reshape(2, 25, -1)  # 15 features of env.history.keys, then the 3 of the forecast
    assert frames.shape[-1] == 18
    pool = make_weather_pool(cfg.weather, ["Yuncheng"] * 2, SEEDS[:2])
    now = int(td["season_hour"][0, 0])
    for k in range(25):  # frame k: decision hour now - 24 + k; the forecast covers the hours after it
        hour = now - 24 + k
        outdoor = pool["outdoor_temp"][0]
        expected = torch.stack([outdoor[hour + 1 : hour + 7].mean(), outdoor[hour + 7 : hour + 25].mean()]) / 10.0
        assert torch.allclose(frames[0, k, 15:17], expected, atol=1e-5), k
        assert torch.allclose(frames[0, k, 17], pool["ghi"][0, hour + 1 : hour + 25].mean() / 300.0, atol=1e-5)
    with pytest.raises(ValueError, match="compose a forecast"):
        make_env(
            EnvSettings.from_config(compose_config([*SHORT, "agent.observe_forecast=true"], config_name="train")),
            backend="physics",
            batch_size=1,
            cities="test",
            seeds=SEEDS[:1],
        )


def test_a_forecast_observing_agent_trains_and_evaluate_py_rebuilds_its_observation(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    from tiny import TINY_RUN

    root = Path(__file__).resolve().parents[1]
    run, ev = tmp_path / "run", tmp_path / "eval"
    common = [*TINY_RUN, "evaluation.num_seasons=2", "forecast=medium", "evaluation.models=physics"]
    train = [sys.executable, "train.py", *common, "agent.observe_forecast=true", "train.num_envs=2", "train.episodes=2",
             "agent.learning_starts=20", "evaluate=false", f"hydra.run.dir={run}"]  # fmt: skip
    subprocess.run(train, cwd=root, check=True, capture_output=True)
    agent = ["+agents.agent.loader=torchdh.agents:load_policy", f"+agents.agent.checkpoint={run / 'agent.pt'}"]
    evaluate = [sys.executable, "evaluate.py", *common, "policies=[water_curve]", f"hydra.run.dir={ev}", *agent]
    subprocess.run(evaluate, cwd=root, check=True, capture_output=True)  # the observation is rebuilt from the file
    results = json.loads((ev / "results.json").read_text())
    assert results["policies"]["agent"]["physics"]["mae"] > 0
    # What evaluate.py read from the file: the agent observes the forecast, and the env it builds for it holds the
    # forecast's summary (not the truth's) after the 15 History features of each frame, in the file's order.
    from torchdh.agents import load_policy
    from torchdh.config import compose_config as compose
    from torchdh.evaluation import agents_from_config

    cfg = compose([*common, *agent], config_name="evaluate")
    spec = agents_from_config(cfg)["agent"]
    assert spec.observe_forecast
    one = {"backend": "physics", "action_mode": spec.action_mode, "batch_size": 1, "cities": "test",
           "seeds": SEEDS[:1], "sampling": "cycle", "water_curve": (38.0, -0.6)}  # fmt: skip
    env = make_env(EnvSettings.from_config(cfg), with_forecast=True, **one)
    td = env.reset()
    frame = td["observation"].reshape(25, -1)[-1]
    assert frame.shape == (18,)
    summary = torch.cat([td["forecast_outdoor_temp_mean"][0] / 10.0, td["forecast_ghi_mean"][0] / 300.0])
    assert torch.allclose(frame[15:], summary, atol=1e-6)
    pool = make_weather_pool(cfg.weather, ["Yuncheng"], SEEDS[:1])
    hour = int(td["season_hour"][0, 0])
    truth = pool["outdoor_temp"][0, hour + 1 : hour + 7].mean() / 10.0
    assert abs(float(frame[15]) - float(truth)) > 1e-4  # forecast=medium: its error, not the truth
    plain = make_env(EnvSettings.from_config(cfg), with_forecast=False, **one)
    assert torch.allclose(plain.reset()["observation"].reshape(25, -1)[-1], frame[:15], atol=1e-6)
    assert load_policy(str(run / "agent.pt"), env=env, cfg=cfg) is not None
    with pytest.raises(ValueError, match="expects observation"):  # the same file refuses an env without it
        load_policy(str(run / "agent.pt"), env=plain, cfg=cfg)
