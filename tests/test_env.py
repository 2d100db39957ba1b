"""The district-heating environment: specs, physics consistency, episodes, resets, transforms.

Short seasons (48 controlled hours after the paper's 119 warm-up hours, 240-hour weather)
keep the suite fast; the surrogate backend uses a tiny surrogate fitted on a tiny dataset
(its quality does not matter here, only the plumbing).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tiny import TINY_SURROGATE
from torchrl.envs.utils import check_env_specs

from torchdh.artifacts import prepare
from torchdh.baselines import WaterCurvePolicy
from torchdh.config import compose_config
from torchdh.envs import SETPOINT_KEY, EnvSettings, MissingArtifactError, make_env
from torchdh.supply import limit_setpoint

CONTROL = 48
WARMUP = 119
CURVE = (38.0, -0.6)
SHORT = [
    "weather.n_hours=240",
    f"env.control_hours={CONTROL}",
    f"env.warmup_hours={WARMUP}",
    f"env.water_curve=[{CURVE[0]},{CURVE[1]}]",
    "env.seasons.seeds_per_city=1",
]


def config(*extra: str):
    return compose_config([*SHORT, *TINY_SURROGATE, *extra])


def artifacts(cfg, backend: str):
    """The artifact stage for ``backend`` (the tiny surrogate, fitted once per session)."""
    return prepare(cfg, backends=[backend], progress=False).env


@pytest.fixture(scope="module")
def cfg():
    return config()


@pytest.mark.parametrize("backend", ["physics", "surrogate"])
@pytest.mark.parametrize("mode", ["incremental", "residual", "absolute"])
@pytest.mark.parametrize("reward", ["constant", "two_level"])
@pytest.mark.parametrize("building", ["multi_apartment", "single_apartment"])
def test_check_env_specs_every_combination(building, reward, mode, backend):
    extra: list[str] = []
    cfg = config(f"building={building}", f"reward={reward}", *extra)
    env = make_env(
        EnvSettings.from_config(cfg), artifacts(cfg, backend), backend=backend, action_mode=mode, batch_size=2
    )
    check_env_specs(env, seed=0)
    n_rooms = 11 if building == "multi_apartment" else 1
    assert env.observation_spec["indoor_temp"].shape == (2, n_rooms)
    frame = 1 + 1 + 2 + n_rooms  # To, Ts, hour sin/cos, Tin
    assert env.observation_spec["observation"].shape == (2, 25 * frame)
    if mode == "absolute":
        assert env.action_key == SETPOINT_KEY
    else:
        assert env.action_spec.shape == (2, len(cfg.env.action_offsets)) == (2, 13)


def test_an_incremental_agents_rows_may_warm_up_on_their_own_curves(cfg):
    curves = torch.tensor([[38.0, -0.6], [42.0, -0.9]])
    env = make_env(
        EnvSettings.from_config(cfg), backend="physics", action_mode="incremental", batch_size=2, water_curve=curves
    )
    check_env_specs(env, seed=0)
    with pytest.raises(ValueError, match="a residual agent needs one water curve"):
        make_env(
            EnvSettings.from_config(cfg), backend="physics", action_mode="residual", batch_size=2, water_curve=curves
        )


def test_config_boundaries_name_the_key():
    with pytest.raises(ValueError, match=r"env.history.hours must be >= 0"):
        make_env(EnvSettings.from_config(config("env.history.hours=-1")), backend="physics", batch_size=1)
    with pytest.raises(ValueError, match=r"batch_size must be >= 1 .*train.num_envs"):
        make_env(EnvSettings.from_config(config()), backend="physics", batch_size=0)


def test_physics_env_reproduces_building_simulation(cfg):
    """Stepping the env hour by hour equals BuildingModel.simulate on the applied Ts series."""
    env = make_env(
        EnvSettings.from_config(cfg), backend="physics", action_mode="incremental", batch_size=2, sampling="cycle"
    )
    roll = env.rollout(CONTROL, break_when_any_done=False)  # random offsets
    base = env.base_env
    weather = base.weather_pool[base.season_index]  # [2, T]
    to = weather["outdoor_temp"][:, :WARMUP]
    warm_ts = (CURVE[0] + CURVE[1] * to).clamp(20.0, 50.0)
    ts = torch.cat([warm_ts, roll["next", "supply_temp"][..., 0]], 1)
    model = base.backend.model
    sim = model.simulate(weather, ts, base.mass_flow)
    torch.testing.assert_close(roll["next", "indoor_temp"], sim["indoor_temp"][:, WARMUP:], atol=2e-4, rtol=0)
    torch.testing.assert_close(roll["next", "return_temp"][..., 0], sim["return_temp"][:, WARMUP:], atol=2e-4, rtol=0)
    # the observed outdoor temperature is the controlled hour's
    torch.testing.assert_close(roll["outdoor_temp"][..., 0], weather["outdoor_temp"][:, WARMUP:])


@pytest.mark.parametrize("backend", ["physics", "surrogate"])
def test_episode_is_one_season_and_ends_truncated(cfg, backend):
    env = make_env(
        EnvSettings.from_config(cfg),
        artifacts(cfg, backend),
        backend=backend,
        action_mode="absolute",
        batch_size=2,
        history=False,
    )
    policy = WaterCurvePolicy(*CURVE, 20.0, 50.0)
    roll = env.rollout(2 * CONTROL, policy, break_when_any_done=False)
    truncated = roll["next", "truncated"][..., 0]
    assert truncated[:, CONTROL - 1].all() and truncated[:, -1].all()
    assert truncated.sum() == 2 * 2
    assert not roll["next", "terminated"].any()
    assert torch.equal(roll["next", "done"], roll["next", "truncated"])
    hours = roll["season_hour"][..., 0]
    assert (hours[:, 0] == WARMUP).all() and (hours[:, CONTROL] == WARMUP).all()  # auto-reset
    assert (hours[:, CONTROL - 1] == WARMUP + CONTROL - 1).all()
    clock = roll["next", "hour_of_day"][:, :CONTROL, 0]  # the clock runs on at the season's end
    assert torch.equal(clock[:, 1:], (clock[:, :-1] + 1) % 24)
    # stepping past the end without a reset is an error that says what to do
    td = env.reset()
    for _ in range(CONTROL):
        td = env.step(policy(td))
        td = env.step_mdp(td)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(policy(td))


def test_partial_reset_keeps_other_rows(cfg):
    env = make_env(EnvSettings.from_config(cfg), backend="physics", action_mode="incremental", batch_size=3, seed=3)
    td = env.reset()
    for _ in range(5):
        td = env.step_mdp(env.step(env.rand_action(td)))
    before = td.clone()
    reset = torch.tensor([[False], [True], [False]])
    td.set("_reset", reset)
    after = env.reset(td)
    keep = torch.tensor([0, 2])
    for key in ("indoor_temp", "supply_temp", "observation", "season_hour"):
        torch.testing.assert_close(after[key][keep], before[key][keep])
    assert int(after["season_hour"][1]) == WARMUP
    assert int(after["season_hour"][0]) == WARMUP + 5
    # the reset row's history is its own warm-up, not a copy of the reset frame
    frames = after["observation"][1].reshape(25, -1)
    assert not torch.allclose(frames[0], frames[-1])
    # and the next step still works for every row
    nxt = env.step(env.rand_action(after))["next"]
    assert nxt["season_hour"][:, 0].tolist() == [WARMUP + 6, WARMUP + 1, WARMUP + 6]


def test_incremental_and_residual_actions(cfg):
    offsets = torch.tensor(list(cfg.env.action_offsets))
    eye = torch.eye(13, dtype=torch.int64)
    env = make_env(EnvSettings.from_config(cfg), backend="physics", action_mode="incremental", batch_size=2)
    td = env.reset()
    for k in [12, 0, 6, 9]:
        prev = td["supply_temp"].clone()
        td.set("action", eye[[k, 3]])
        out = env.step(td)
        expected = (prev + offsets[[k, 3]].unsqueeze(-1)).clamp(20, 50)
        torch.testing.assert_close(out["next", "supply_temp"], expected)
        assert torch.equal(out["action"], eye[[k, 3]])  # stored data keeps the agent's action
        td = env.step_mdp(out)
    for _ in range(12):  # +3 K per hour saturates at the upper bound
        td.set("action", eye[[12, 12]])
        td = env.step_mdp(env.step(td))
    assert torch.equal(td["supply_temp"], torch.full((2, 1), 50.0))

    env = make_env(EnvSettings.from_config(cfg), backend="physics", action_mode="residual", batch_size=2)
    td = env.reset()
    for k in [0, 12, 5]:  # -3 K then +3 K off the curve: the substation's 4 K/h ramp holds the jump
        td.set("action", eye[[k, k]])
        out = env.step(td)
        wanted = CURVE[0] + CURVE[1] * td["outdoor_temp"] + offsets[k]
        expected = limit_setpoint(wanted, td["supply_temp"], 20.0, 50.0, float(cfg.substation.max_ramp))
        torch.testing.assert_close(out["next", "supply_temp"], expected)
        td = env.step_mdp(out)


def test_history_holds_present_and_past_24_hours(cfg):
    env = make_env(EnvSettings.from_config(cfg), backend="physics", action_mode="incremental", batch_size=2)
    td = env.reset()
    scaling = cfg.env.scaling

    def frame(d):
        ang = d["hour_of_day"] * 2 * math.pi / 24
        return torch.cat(
            [
                (d["outdoor_temp"] - scaling.outdoor_temp.loc) / scaling.outdoor_temp.scale,
                (d["supply_temp"] - scaling.supply_temp.loc) / scaling.supply_temp.scale,
                torch.sin(ang),
                torch.cos(ang),
                (d["indoor_temp"] - scaling.indoor_temp.loc) / scaling.indoor_temp.scale,
            ],
            -1,
        )

    F = frame(td).shape[-1]
    obs = td["observation"].reshape(2, 25, F)
    torch.testing.assert_close(obs[:, -1], frame(td))
    warm = env.base_env.warmup_observations  # [2, 119], last = reset observation
    for lag in range(1, 25):
        torch.testing.assert_close(obs[:, -1 - lag], frame(warm[:, -1 - lag]))
    for _ in range(3):
        out = env.step(env.rand_action(td))
        new = out["next", "observation"].reshape(2, 25, F)
        torch.testing.assert_close(new[:, :-1], obs[:, 1:])
        torch.testing.assert_close(new[:, -1], frame(out["next"]))
        td, obs = env.step_mdp(out), new


def test_two_level_reward(cfg):
    cfg2 = config("reward=two_level")
    env = make_env(
        EnvSettings.from_config(cfg2), backend="physics", action_mode="absolute", batch_size=1, history=False
    )
    roll = env.rollout(CONTROL, WaterCurvePolicy(*CURVE, 20.0, 50.0), break_when_any_done=False)
    nxt = roll["next"]
    hour = nxt["hour_of_day"][..., 0]
    target = nxt["target_temp"][..., 0]
    day = (hour >= cfg2.reward.day_start_hour) & (hour < cfg2.reward.day_end_hour)
    assert torch.equal(target, torch.where(day, torch.tensor(18.0), torch.tensor(17.0)))
    assert day.any() and (~day).any()
    expected = -(nxt["indoor_temp"] - target.unsqueeze(-1)).abs().sum(-1)
    torch.testing.assert_close(nxt["reward"][..., 0], expected)


def test_weather_pool_cities_and_sampling(cfg):
    from torchdh.weather import TRAIN_CITIES

    env = make_env(
        EnvSettings.from_config(cfg), backend="physics", action_mode="absolute", batch_size=4, history=False, seed=7
    )
    assert env.base_env.weather_pool.batch_size[0] == len(TRAIN_CITIES)  # one seed per city here
    draws = []
    for _ in range(3):
        env.reset()
        draws.append(env.base_env.season_index)
    env2 = make_env(
        EnvSettings.from_config(cfg), backend="physics", action_mode="absolute", batch_size=4, history=False, seed=7
    )
    draws2 = []
    for _ in range(3):
        env2.reset()
        draws2.append(env2.base_env.season_index)
    assert all(torch.equal(a, b) for a, b in zip(draws, draws2))  # seeded
    assert len({tuple(d.tolist()) for d in draws}) > 1  # redrawn per episode
    cyc = make_env(
        EnvSettings.from_config(cfg),
        backend="physics",
        action_mode="absolute",
        batch_size=9,
        history=False,
        sampling="cycle",
    )
    cyc.reset()
    assert cyc.base_env.season_index.tolist() == [b % 7 for b in range(9)]
    test = make_env(
        EnvSettings.from_config(cfg),
        backend="physics",
        action_mode="absolute",
        batch_size=1,
        history=False,
        cities="test",
        seeds=[2_000_000_000],
    )
    assert test.base_env.weather_pool.batch_size[0] == 1


def test_config_errors_say_what_to_do(cfg):
    with pytest.raises(ValueError, match="control_hours"):
        make_env(EnvSettings.from_config(config("env.control_hours=500")), backend="physics")
    with pytest.raises(ValueError, match="action_mode"):
        make_env(EnvSettings.from_config(cfg), backend="physics", action_mode="sideways")
    with pytest.raises(ValueError, match="unknown cities"):
        make_env(EnvSettings.from_config(cfg), backend="physics", cities=["Atlantis"])
    with pytest.raises(ValueError, match="scaling.supply_temp.scale must be > 0"):
        make_env(EnvSettings.from_config(config("env.scaling.supply_temp.scale=0")), backend="physics")


def test_fixed_scaling_scales_values_and_bounds(cfg):
    """FixedScaling (torchrl ObservationNorm per key): (x - loc) / scale, bounds included."""
    env = make_env(EnvSettings.from_config(cfg), backend="physics", batch_size=1)
    s = cfg.env.scaling.supply_temp
    spec = env.observation_spec["supply_temp_scaled"]
    low, high = (cfg.env.supply_temp_min - s.loc) / s.scale, (cfg.env.supply_temp_max - s.loc) / s.scale
    assert spec.space.low.item() == pytest.approx(low) and spec.space.high.item() == pytest.approx(high)
    td = env.reset()
    torch.testing.assert_close(td["supply_temp_scaled"], (td["supply_temp"] - s.loc) / s.scale)


def test_a_reset_leaves_the_last_steps_observation_alone(cfg):
    """The env's reset writes the new season's observation into fresh tensors: the final step's
    returned observation (which a collector or a rollout keeps) is not overwritten."""
    env = make_env(EnvSettings.from_config(cfg), backend="physics", action_mode="incremental", batch_size=2, seed=1)
    td = env.reset()
    for _ in range(3):
        td = env.step_mdp(env.step(env.rand_action(td)))
    kept = {k: td[k] for k in ("indoor_temp", "outdoor_temp", "supply_temp", "season_hour")}
    copies = {k: v.clone() for k, v in kept.items()}
    env.reset(td.set("_reset", torch.tensor([[True], [True]])))
    for key, value in kept.items():
        assert torch.equal(value, copies[key]), key


@pytest.mark.parametrize("agent", ["residual", "td3"])
def test_gymnasium_adapter_passes_env_checker(agent):
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    from torchdh.envs import GYM_ID

    overrides = [*SHORT, "env.model=physics", f"agent={agent}"]
    env = gymnasium.make(GYM_ID, overrides=overrides)
    check_env(env.unwrapped, skip_render_check=True)
    if agent == "td3":  # the continuous offset, K
        assert env.action_space == gymnasium.spaces.Box(-3.0, 3.0, shape=(1,), dtype=np.float32)
    else:
        assert env.action_space == gymnasium.spaces.Discrete(13)
    obs, info = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape == (25 * 15,) and obs.dtype.name == "float32"
    steps, truncated, total = 0, False, 0.0
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert not terminated
        total += reward
        steps += 1
    assert steps == CONTROL and total < 0 and 20.0 <= info["supply_temp"] <= 50.0


def test_gymnasium_fast_path_equals_torchrl_step():
    from torchdh.gym import DistrictHeatingGymEnv

    overrides = [*SHORT, "env.model=physics", "agent=incremental"]
    fast, slow = DistrictHeatingGymEnv(overrides, fast=True), DistrictHeatingGymEnv(overrides, fast=False)
    a, _ = fast.reset(seed=5)
    b, _ = slow.reset(seed=5)
    assert (a == b).all()
    actions = torch.randint(13, (CONTROL,), generator=torch.Generator().manual_seed(0)).tolist()
    for k in actions:
        ra, rb = fast.step(k), slow.step(k)
        assert (ra[0] == rb[0]).all() and ra[1:4] == rb[1:4]
        assert ra[4]["supply_temp"] == rb[4]["supply_temp"]
    assert ra[3]  # truncated at the season end on both paths


def test_make_env_never_fits_an_artifact(cfg):
    """An unresolved artifact raises an error naming the stage to call, instead of fitting."""
    with pytest.raises(MissingArtifactError, match=r"torchdh\.artifacts\.prepare"):
        make_env(EnvSettings.from_config(cfg), backend="surrogate", action_mode="absolute", batch_size=1)
    with pytest.raises(MissingArtifactError, match="water curve"):
        make_env(EnvSettings.from_config(config("env.water_curve=fitted")), backend="physics", batch_size=1)


def test_action_mode_comes_from_the_composed_agent():
    """One place for the action mode: agent.action_mode (conf/agent); no agent -> absolute."""
    train_cfg = compose_config([*SHORT, "agent=residual"], config_name="train")
    assert "action_mode" not in train_cfg.env
    env = make_env(EnvSettings.from_config(train_cfg), backend="physics", batch_size=1)
    assert env.transform[-1].mode == "residual"
    assert make_env(EnvSettings.from_config(config()), backend="physics", batch_size=1).action_key == SETPOINT_KEY


def test_env_settings_are_the_one_reader_of_the_config():
    """EnvSettings.from_config reads the env node, the groups and the agent; make_env converts a composed config
    itself, and a replaced setting is what the env runs."""
    from dataclasses import replace

    cfg = compose_config([*SHORT, "agent=td3", "forecast=low"], config_name="train")
    settings = EnvSettings.from_config(cfg)
    assert (settings.action_mode, settings.action_space, settings.observe_forecast) == ("residual", "continuous", False)
    assert settings.water_curve == CURVE and settings.warmup_hours == WARMUP and settings.forecast_horizon > 0
    assert settings.reward["terms"]["comfort"]["_target_"] == "torchdh.envs.transforms.ComfortTerm"
    typed, converted = (make_env(s, backend="physics", batch_size=2, seed=1) for s in (settings, cfg))
    rollouts = []
    for env in (typed, converted):
        torch.manual_seed(0)  # the same random actions
        rollouts.append(env.rollout(5, break_when_any_done=False))
    a, b = rollouts
    assert all(torch.equal(a[k], b[k]) for k in a.keys(True, True))
    shorter = make_env(replace(settings, control_hours=12), backend="physics", batch_size=1)
    assert shorter.base_env.control_hours == 12


def test_history_takes_the_warmup_from_the_reset_data_not_from_its_parent():
    """History owns its state: the warm-up frames come in the reset TensorDict, and it consumes them."""
    from tensordict import TensorDict

    from torchdh.envs import History

    hist = History(["x"], hours=3)  # no parent, no frame transform
    reset = TensorDict(
        {
            "x": torch.tensor([[5.0], [6.0]]),
            "warmup": TensorDict({"x": torch.arange(8.0).reshape(2, 4, 1)}, batch_size=[2, 4]),
        },
        batch_size=[2],
    )
    out = hist._reset(TensorDict({}, batch_size=[2]), reset)
    assert "warmup" not in out.keys()
    assert out["observation"].tolist() == [[1.0, 2.0, 3.0, 5.0], [5.0, 6.0, 7.0, 6.0]]
    # without warm-up data the reset frame is repeated
    plain = hist._reset(TensorDict({}, batch_size=[2]), TensorDict({"x": torch.tensor([[5.0], [6.0]])}, batch_size=[2]))
    assert plain["observation"].tolist() == [[5.0] * 4, [6.0] * 4]


def test_reset_output_carries_no_warmup_entry(cfg):
    env = make_env(EnvSettings.from_config(cfg), backend="physics", action_mode="incremental", batch_size=2)
    assert env.base_env.warmup_history == 24
    assert "warmup" not in env.reset().keys()
    assert (
        make_env(EnvSettings.from_config(cfg), backend="physics", batch_size=1, history=False).base_env.warmup_history
        == 0
    )


def test_randomize_weather_changes_the_training_pool_only():
    from torchdh.envs.factory import make_weather_pool

    plain, randomised = config(), config("randomize=weather")
    train_pool = {"cities": None, "seeds": None}
    envs = [
        make_env(
            EnvSettings.from_config(c),
            backend="physics",
            action_mode="absolute",
            batch_size=7,
            sampling="cycle",
            **train_pool,
        )
        for c in (plain, randomised)
    ]
    temps = [e.base_env.weather_pool["outdoor_temp"] for e in envs]
    assert temps[0].shape == temps[1].shape and not torch.equal(temps[0], temps[1])
    # explicit seasons (the evaluation's, the baseline fits') are the calibrated generator's
    test = [
        make_env(
            EnvSettings.from_config(c),
            backend="physics",
            action_mode="absolute",
            batch_size=1,
            cities="test",
            seeds=[2_000_000_000],
        )
        for c in (plain, randomised)
    ]
    assert torch.equal(test[0].base_env.weather_pool["outdoor_temp"], test[1].base_env.weather_pool["outdoor_temp"])
    with pytest.raises(ValueError, match="randomize.temp_scale must be > 0"):
        make_weather_pool(plain.weather, ["Harbin"], [0], {"temp_scale": [0.0, 1.0]})


def test_heating_end_rule_finds_the_first_warm_run_after_the_warm_up():
    from tensordict import TensorDict

    from torchdh.envs import heating_end_hours

    days = 12
    daily = torch.tensor(
        [
            [9, 9, 0, 0, 0, 0, 6, 6, 6, 0, 0, 0],  # warm during the warm-up (days 0-1), then days 6-8
            [0] * days,  # never warm: heated all season
            [0, 0, 0, 6, 6, 0, 6, 6, 6, 6, 0, 0],  # a 2-day spell, then days 6-8
        ],
        dtype=torch.float32,
    )
    pool = TensorDict(
        outdoor_temp=daily.repeat_interleave(24, dim=1),
        hour_of_day=(torch.arange(days * 24) % 24).float().expand(3, -1),
        batch_size=[3, days * 24],
    )
    ends = heating_end_hours(pool, warmup_hours=30, threshold=5.0, days=3)
    assert ends.tolist() == [24 * 9, days * 24, 24 * 9]
    # a warm day right after a warm-up of whole days counts (the warm-up's last day is (W - 1) // 24)
    one_day = torch.zeros(1, days)
    one_day[0, [2, 5]] = 6.0
    single = TensorDict(
        outdoor_temp=one_day.repeat_interleave(24, dim=1),
        hour_of_day=(torch.arange(days * 24) % 24).float().expand(1, -1),
        batch_size=[1, days * 24],
    )
    for warmup_hours, end in [(47, 72), (48, 72), (49, 144)]:
        assert heating_end_hours(single, warmup_hours, 5.0, 1).tolist() == [end], warmup_hours
    with pytest.raises(ValueError, match="start at midnight"):
        heating_end_hours(pool[:, 1:], 30, 5.0, 3)


def test_after_the_heating_end_no_reward_and_no_metric_counts_the_hours():
    from torchdh import metrics
    from torchdh.plant import Plant, make_tariff
    from torchdh.plant.accounting import season_bills
    from torchdh.utils.io import to_plain
    from torchdh.weather import season_start_time

    # a low threshold so that, in these short seasons, some of Yuncheng's end inside the controlled hours
    over = ["env.heating_end.rule=outdoor", "env.heating_end.threshold=-3", "env.heating_end.days=2", "plant=heat_pump"]
    cfg = config(*over)
    seeds = list(range(2_000_000_000, 2_000_000_008))
    env = make_env(
        EnvSettings.from_config(cfg),
        backend="physics",
        action_mode="absolute",
        batch_size=8,
        cities="test",
        seeds=seeds,
        sampling="cycle",
    )
    ends = env.base_env.heating_end_hours
    heated_steps = (ends - WARMUP).clamp(max=CONTROL)
    assert 0 < int(heated_steps.min()) < CONTROL  # some seasons end inside the window
    policy = WaterCurvePolicy(*CURVE, 20.0, 50.0)
    with torch.no_grad():
        rollout = env.rollout(CONTROL, policy, break_when_any_done=False)
    heated = rollout["next", "heated"].squeeze(-1)
    assert heated.sum(-1).tolist() == heated_steps.tolist()
    assert bool((rollout["next", "reward"][~heated] == 0).all()) and bool((rollout["next", "reward"][heated] < 0).all())
    start = season_start_time(cfg.weather) + __import__("datetime").timedelta(hours=WARMUP)
    plant, tariff = Plant.from_config(to_plain(cfg.plant)), make_tariff(to_plain(cfg.tariff))
    bills = season_bills(rollout, env.base_env.mass_flow, plant, tariff, start)
    flow = float(cfg.env.mass_flow)
    for b, k in enumerate(heated_steps.tolist()):  # each season's metrics = those of its heated prefix
        row = rollout[b : b + 1, :k].exclude(("next", "heated"))
        for name in ("mae", "error_std", "mean_error", "median_error"):
            want = getattr(metrics, name)(row)
            torch.testing.assert_close(getattr(metrics, name)(rollout[b : b + 1]), want, msg=name)
        torch.testing.assert_close(metrics.energy_kwh(rollout[b : b + 1], flow), metrics.energy_kwh(row, flow))
        torch.testing.assert_close(
            metrics.thermal_discomfort_kh(rollout[b : b + 1]), metrics.thermal_discomfort_kh(row)
        )
        torch.testing.assert_close(metrics.hours_at_bound(rollout[b : b + 1], 20.0), metrics.hours_at_bound(row, 20.0))
        prefix = season_bills(row, flow, plant, tariff, start)
        for key, value in prefix.items():
            torch.testing.assert_close(bills[key][b : b + 1], value, msg=key)
    with pytest.raises(ValueError, match="heating_end.rule must be one of"):
        make_env(EnvSettings.from_config(config("env.heating_end.rule=calendar")), backend="physics", batch_size=1)


@pytest.mark.parametrize("limit_ramp", [True, False])
def test_the_env_holds_every_policys_setpoint_to_the_substations_ramp(limit_ramp):
    """``substation.limit_ramp`` (on by default): an absolute policy jumping between the bounds moves the applied
    supply temperature by ``substation.max_ramp`` K an hour at most, as the deployed shield would; off: it jumps."""
    cfg = config(f"substation.limit_ramp={str(limit_ramp).lower()}")
    settings = EnvSettings.from_config(cfg)
    assert settings.max_ramp == (4.0 if limit_ramp else None)
    env = make_env(settings, backend="physics", action_mode="absolute", batch_size=2, sampling="cycle")
    td = env.reset()
    applied = [td["supply_temp"][:, 0]]
    for k in range(12):
        td[SETPOINT_KEY] = torch.full((2, 1), 50.0 if k % 6 < 3 else 20.0)
        td = env.step(td)["next"]
        applied.append(td["supply_temp"][:, 0])
    steps = torch.diff(torch.stack(applied, 1), dim=1).abs()
    if limit_ramp:
        assert float(steps.max()) == pytest.approx(4.0, abs=1e-5)
    else:
        assert float(steps.max()) == pytest.approx(30.0, abs=1e-5)  # 50 -> 20 C in one hour


def test_the_ramp_is_checked_where_the_env_is_built():
    with pytest.raises(ValueError, match="max_ramp must be > 0"):
        from tensordict import TensorDict

        from torchdh.envs import DistrictHeatingEnv

        limits = {"supply_temp_min": 20.0, "supply_temp_max": 50.0, "warmup_hours": 1, "control_hours": 1}
        pool = TensorDict(batch_size=[1, 10])
        DistrictHeatingEnv(None, pool, batch_size=1, mass_flow=1.0, water_curve=CURVE, max_ramp=-4.0, **limits)
