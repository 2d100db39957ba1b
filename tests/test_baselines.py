"""Baselines: the batched PSO, the water-curve and PID policies, fitting and caching."""

from __future__ import annotations

import json

import pytest
import torch
from tensordict import TensorDict
from tiny import TINY_SURROGATE

from torchdh.artifacts import baseline_cache_path, load_or_fit_baseline, prepare
from torchdh.baselines import (
    PIDPolicy,
    WaterCurvePolicy,
    episode_cost,
    make_controller,
    particle_swarm,
)
from torchdh.config import compose_config
from torchdh.envs import SETPOINT_KEY, EnvArtifacts, EnvSettings, MissingArtifactError, make_env

NONE = EnvArtifacts()  # no surrogate, no fitted curve: these tests run on the physics backend
CONTROL = 48
CURVE = (38.0, -0.6)
SHORT = [
    "weather.n_hours=240",
    f"env.control_hours={CONTROL}",
    f"env.water_curve=[{CURVE[0]},{CURVE[1]}]",
    "env.seasons.seeds_per_city=1",
    "baselines.water_curve.seasons.cities=[Beijing,Harbin,Chengdu]",
    "baselines.water_curve.pso.n_particles=6",
    "baselines.water_curve.pso.n_iterations=4",
    "baselines.pid.seasons.cities=[Beijing,Harbin,Chengdu]",
    "baselines.pid.pso.n_particles=5",
    "baselines.pid.pso.n_iterations=3",
]


@pytest.fixture(scope="module")
def cfg():
    return compose_config(SHORT)


def test_pso_minimises_a_batched_function_reproducibly():
    target = torch.tensor([1.5, -0.7], dtype=torch.float64)
    calls = []

    def cost(x):  # a shifted Rosenbrock-like valley, evaluated for the whole swarm at once
        calls.append(x.shape[0])
        return ((x - target) ** 2).sum(-1) + 5 * ((x[:, 1] - target[1]) - (x[:, 0] - target[0]) ** 2) ** 2

    kw = dict(n_particles=24, n_iterations=60, seed=3, progress=False)
    res = particle_swarm(cost, [-5.0, -5.0], [5.0, 5.0], **kw)
    torch.testing.assert_close(res.best_position, target, atol=2e-2, rtol=0)
    assert res.best_cost < 1e-3
    assert all(b <= a for a, b in zip(res.history, res.history[1:]))  # best never worsens
    assert len(res.history) == 61 and set(calls) == {24}
    again = particle_swarm(cost, [-5.0, -5.0], [5.0, 5.0], **kw)
    assert torch.equal(again.best_position, res.best_position)
    # bounds are respected even when the optimum lies outside the box
    boxed = particle_swarm(cost, [2.0, -5.0], [5.0, 5.0], **kw)
    assert boxed.best_position[0] >= 2.0 and abs(boxed.best_position[0] - 2.0) < 0.05
    with pytest.raises(ValueError, match="upper > lower"):
        particle_swarm(cost, [1.0, 0.0], [0.0, 1.0], n_particles=4, n_iterations=1, progress=False)


def test_water_curve_policy_clips_and_batches():
    td = TensorDict(outdoor_temp=torch.tensor([[-30.0], [0.0], [10.0], [40.0]]), batch_size=[4])
    out = WaterCurvePolicy(35.0, -1.0, 20.0, 50.0)(td.clone())[SETPOINT_KEY]
    assert out[:, 0].tolist() == [50.0, 35.0, 25.0, 20.0]
    per_row = WaterCurvePolicy(torch.tensor([30.0, 30.0, 40.0, 40.0]), torch.zeros(4), 20.0, 50.0)(td.clone())
    assert per_row[SETPOINT_KEY][:, 0].tolist() == [30.0, 30.0, 40.0, 40.0]


def test_pid_anti_windup_and_derivative():
    pid = PIDPolicy(2.0, 0.5, 1.0, low=20.0, high=50.0, curve=(45.0, 0.0))
    td = TensorDict(
        indoor_temp=torch.full((2, 3), 15.0),  # 3 K too cold
        target_temp=torch.full((2, 1), 18.0),
        outdoor_temp=torch.zeros(2, 1),
        pid_integral=torch.tensor([[0.0], [10.0]]),
        pid_prev_error=torch.zeros(2, 1),
        pid_started=torch.tensor([[0.0], [1.0]]),
        batch_size=[2],
    )
    out = pid(td.clone())
    # row 0: 45 + 2*3 + 0.5*3 (+ no derivative on the first step) = 52.5 -> saturated, integral frozen
    assert out["pid_integral"][0, 0] == 0.0 and out[SETPOINT_KEY][0, 0] == 50.0
    assert out["pid_integral"][1, 0] == 10.0  # also saturated with a positive error: frozen
    # a negative error while saturated high unwinds the integral
    td2 = td.clone()
    td2["indoor_temp"] = torch.full((2, 3), 19.0)
    td2["pid_started"] = torch.ones(2, 1)
    td2["pid_prev_error"] = torch.full((2, 1), -1.0)
    out2 = pid(td2)
    assert out2["pid_integral"][:, 0].tolist() == [-1.0, 9.0]
    # 45 + 2*(-1) + 0.5*9 + 1*(0) = 47.5
    assert out2[SETPOINT_KEY][1, 0] == pytest.approx(47.5)
    with pytest.raises(ValueError, match="feed-forward"):
        PIDPolicy(1.0, 0.0, 0.0, low=20.0, high=50.0)


def test_zero_gain_pid_is_the_water_curve(cfg):
    """The PID state travels through the env (primer, partial resets) and zero gains = the curve."""
    curve_env = make_env(
        EnvSettings.from_config(cfg),
        backend="physics",
        action_mode="absolute",
        batch_size=2,
        history=False,
        sampling="cycle",
    )
    curve_roll = curve_env.rollout(CONTROL, WaterCurvePolicy(*CURVE, 20.0, 50.0), break_when_any_done=False)
    pid_env = make_env(
        EnvSettings.from_config(cfg),
        backend="physics",
        action_mode="absolute",
        batch_size=2,
        history=False,
        sampling="cycle",
    )
    pid_env.append_transform(PIDPolicy.primer())
    zero = PIDPolicy(0.0, 0.0, 0.0, low=20.0, high=50.0, curve=CURVE)
    pid_roll = pid_env.rollout(CONTROL, zero, break_when_any_done=False)
    torch.testing.assert_close(pid_roll["next", "supply_temp"], curve_roll["next", "supply_temp"])
    # the policy writes its updated state in place: after the first hour the integral is the
    # first error alone (zeroed at reset)
    err0 = pid_roll["target_temp"][:, 0] - pid_roll["indoor_temp"][:, 0].mean(-1, keepdim=True)
    torch.testing.assert_close(pid_roll["pid_integral"][:, 0], err0)
    # with gains the integral accumulates the error of the mean room temperature
    kp_env = make_env(
        EnvSettings.from_config(cfg),
        backend="physics",
        action_mode="absolute",
        batch_size=2,
        history=False,
        sampling="cycle",
    )
    kp_env.append_transform(PIDPolicy.primer())
    roll = kp_env.rollout(
        CONTROL, PIDPolicy(1.0, 0.1, 0.0, low=20.0, high=50.0, curve=CURVE), break_when_any_done=False
    )
    err = roll["target_temp"] - roll["indoor_temp"].mean(-1, keepdim=True)
    torch.testing.assert_close(roll["pid_integral"], err.cumsum(1), atol=1e-4, rtol=0)
    assert (roll["next", "supply_temp"] != curve_roll["next", "supply_temp"]).any()


def test_fit_water_curve_is_batched_cached_and_consistent(cfg):
    path = baseline_cache_path(cfg, "water_curve", NONE)
    assert not path.exists()
    fit = load_or_fit_baseline(cfg, "water_curve", NONE, progress=False)
    assert path.exists() and json.loads(path.read_text())["alpha"] == fit["alpha"]
    b = cfg.baselines.water_curve.bounds
    assert b.alpha[0] <= fit["alpha"] <= b.alpha[1] and b.beta[0] <= fit["beta"] <= b.beta[1]
    hist = fit["cost_history"]
    assert len(hist) == 5 and all(y <= x for x, y in zip(hist, hist[1:]))
    # the reported cost is the cost of the reported curve, re-evaluated on its own
    env = make_env(
        EnvSettings.from_config(cfg),
        backend="physics",
        action_mode="absolute",
        batch_size=3,
        history=False,
        cities=["Beijing", "Harbin", "Chengdu"],
        seeds=[int(cfg.baselines.water_curve.seasons.seeds[0])],
        sampling="cycle",
        water_curve=(fit["alpha"], fit["beta"]),
    )
    policy = make_controller(cfg, "water_curve").policy(env, fit, cfg=cfg)
    assert float(episode_cost(env, policy).mean()) == pytest.approx(fit["cost"], rel=1e-5)
    # a far worse curve costs more
    bad = WaterCurvePolicy(50.0, 0.0, 20.0, 50.0)
    assert float(episode_cost(env, bad).mean()) > fit["cost"]
    # cached: the second call reads the file (same record, no refit)
    mtime = path.stat().st_mtime_ns
    assert load_or_fit_baseline(cfg, "water_curve", NONE) == json.loads(path.read_text())
    assert path.stat().st_mtime_ns == mtime
    # the fitted curve is what env.water_curve=fitted resolves to, once the artifact stage gave it
    fitted_cfg = compose_config([*SHORT, "env.water_curve=fitted"])
    with pytest.raises(MissingArtifactError, match="torchdh.artifacts.prepare"):
        make_env(EnvSettings.from_config(fitted_cfg), backend="physics", batch_size=1)  # never fits on its own
    artifacts = prepare(fitted_cfg, backends=["physics"], progress=False)
    assert artifacts.env.water_curve == (fit["alpha"], fit["beta"])
    fitted_env = make_env(EnvSettings.from_config(fitted_cfg), artifacts.env, backend="physics", batch_size=1)
    assert fitted_env.base_env.water_curve[0].tolist() == pytest.approx([fit["alpha"], fit["beta"]], rel=1e-6)


def test_fit_water_curve_is_seeded(cfg):
    one = compose_config([*SHORT, "baselines.water_curve.pso.n_iterations=1"])
    a = make_controller(one, "water_curve").fit(one, NONE, progress=False)
    b = make_controller(one, "water_curve").fit(one, NONE, progress=False)
    assert (a["alpha"], a["beta"], a["cost"]) == (b["alpha"], b["beta"], b["cost"])


def test_fitted_pid_is_not_worse_than_its_curve(cfg):
    curve = load_or_fit_baseline(cfg, "water_curve", NONE, progress=False)
    pid = prepare(cfg, backends=["physics"], baselines=["pid"], progress=False).baselines["pid"]
    assert (pid["alpha"], pid["beta"]) == (curve["alpha"], curve["beta"])
    assert pid["cost"] <= curve["cost"] + 1e-6  # the zero-gain particle is the curve itself
    assert pid["measurement"] == "mean"
    env = make_env(EnvSettings.from_config(cfg), backend="physics", action_mode="absolute", batch_size=1)
    n_transforms = len(env.transform)
    policy = make_controller(cfg, "pid").policy(env, pid, cfg=cfg)
    assert isinstance(policy, PIDPolicy) and len(env.transform) == n_transforms + 1  # its state primer


def test_water_curve_can_be_fitted_on_the_surrogate():
    cfg = compose_config(
        [*SHORT, *TINY_SURROGATE, "baselines.water_curve.model=surrogate", "baselines.water_curve.pso.n_iterations=1"]
    )
    with pytest.raises(MissingArtifactError, match="surrogate"):
        load_or_fit_baseline(cfg, "water_curve", NONE, progress=False)  # the surrogate is not fitted here
    artifacts = prepare(cfg, backends=[], baselines=["water_curve"], progress=False)
    assert artifacts.surrogate_path is not None and artifacts.surrogate_path.is_file()
    fit = artifacts.baselines["water_curve"]
    assert fit["model"] == "surrogate" and len(fit["cost_history"]) == 2
    physics = compose_config([*SHORT, *TINY_SURROGATE, "baselines.water_curve.pso.n_iterations=1"])
    assert baseline_cache_path(cfg, "water_curve", NONE) != baseline_cache_path(physics, "water_curve", NONE)
    # regression: the key covers the dataset the surrogate was fitted on (not only cfg.surrogate)
    other_data = compose_config(
        [
            *SHORT,
            *TINY_SURROGATE,
            "baselines.water_curve.model=surrogate",
            "baselines.water_curve.pso.n_iterations=1",
            "dataset.seed=1",
        ]
    )
    assert baseline_cache_path(cfg, "water_curve", NONE) != baseline_cache_path(other_data, "water_curve", NONE)


def test_pid_key_covers_the_warmup_curve_it_runs_under():
    """Regression: a PID with feedforward=constant was not keyed on the warm-up curve of its seasons."""
    a = compose_config([*SHORT, "baselines.pid.feedforward=constant"])
    b = compose_config([*SHORT, "baselines.pid.feedforward=constant", "env.water_curve=[42.0,-0.8]"])
    assert baseline_cache_path(a, "pid", NONE) != baseline_cache_path(b, "pid", NONE)
    # feedforward=water_curve: keyed on the fitted curve it trims
    c = compose_config(SHORT)
    assert baseline_cache_path(c, "pid", EnvArtifacts(water_curve=(40.0, -1.0))) != baseline_cache_path(
        c, "pid", EnvArtifacts(water_curve=(41.0, -1.0))
    )


def test_a_cost_reward_keys_its_fits_on_plant_and_tariff():
    """Regression: a fit under reward=comfort_cost was shared by every plant and tariff."""
    cost = ["reward=comfort_cost"]
    heat_pump = compose_config([*SHORT, *cost, "plant=heat_pump", "tariff=time_of_use"])
    boiler = compose_config([*SHORT, *cost, "plant=gas_boiler", "tariff=time_of_use"])
    flat = compose_config([*SHORT, *cost, "plant=heat_pump", "tariff=flat"])
    paths = {str(baseline_cache_path(c, "water_curve", NONE)) for c in (heat_pump, boiler, flat)}
    assert len(paths) == 3
    # a season that ends by rule is fitted on its heated hours
    ends = compose_config([*SHORT, "env.heating_end.rule=outdoor"])
    assert baseline_cache_path(ends, "water_curve", NONE) != baseline_cache_path(
        compose_config(SHORT), "water_curve", NONE
    )
    # a comfort-only reward is priced by nothing: the plant does not change its fit
    assert baseline_cache_path(compose_config([*SHORT, "plant=heat_pump"]), "water_curve", NONE) == baseline_cache_path(
        compose_config([*SHORT, "plant=gas_boiler"]), "water_curve", NONE
    )


def test_pid_without_feedforward_fits_its_bias_and_runs():
    cfg = compose_config([*SHORT, "baselines.pid.feedforward=constant"])
    fit = prepare(cfg, backends=["physics"], baselines=["pid"], progress=False).baselines["pid"]
    assert fit["feedforward"] == "constant" and "bias" in fit and "alpha" not in fit
    lo, hi = cfg.baselines.pid.bounds.bias
    assert lo <= fit["bias"] <= hi
    env = make_env(
        EnvSettings.from_config(cfg), backend="physics", action_mode="absolute", batch_size=2
    )  # SHORT's fixed warm-up curve
    policy = make_controller(cfg, "pid").policy(env, fit, cfg=cfg)
    rollout = env.rollout(CONTROL, policy, break_when_any_done=False)
    supply = rollout["next", "supply_temp"]
    assert torch.isfinite(rollout["next", "reward"]).all()
    assert (supply >= 20).all() and (supply <= 50).all()
    # it feeds back on the indoor error: not a constant supply temperature
    assert supply.std() > 0


@pytest.mark.parametrize("progress", [False, True])
def test_fit_progress_bar_follows_the_config(progress, capsys):
    """The PSO bar of a fit follows the root config's ``progress`` (train.py / evaluate.py flag)."""
    # progress is not part of the fit's cache key: each case gets its own swarm size, so both fit afresh
    cfg = compose_config(
        [
            *SHORT,
            "baselines.water_curve.pso.n_iterations=1",
            f"baselines.water_curve.pso.n_particles={3 + int(progress)}",
            f"progress={str(progress).lower()}",
        ]
    )
    assert not baseline_cache_path(cfg, "water_curve", NONE).exists()
    load_or_fit_baseline(cfg, "water_curve", NONE)
    assert ("PSO water_curve" in capsys.readouterr().err) is progress
