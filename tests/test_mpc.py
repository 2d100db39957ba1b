"""Model-predictive control (torchdh.baselines.mpc): feasible plans, models that track the env, solvers that
find a known optimum, the oracle ahead of the curve, clear errors, and evaluate.py's mpc rows."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tiny import TINY_RUN, TINY_SEASONS

from torchdh.artifacts import prepare
from torchdh.baselines import make_controller
from torchdh.baselines.mpc import GradientSolver, MPPISolver, SurrogatePredictor, project_plan
from torchdh.building import BuildingModel
from torchdh.config import compose_config
from torchdh.envs import EnvSettings, make_env, supply_temp_bounds
from torchdh.surrogate import load_surrogate
from torchdh.utils.io import to_plain

ROOT = Path(__file__).resolve().parents[1]
SHORT = [*TINY_SEASONS, "progress=false"]
SEEDS = [2_000_000_000, 2_000_000_001]
#: Short plans and few steps: the plumbing and the invariants, not the tables' settings.
FAST = [
    f"baselines.{n}.{k}"
    for n in ("mpc", "mpc_oracle")
    for k in ("horizon=12", "gradient.iterations=5", "mppi.samples=16")
]


def _built(name: str, backend: str, overrides=(), seeds=SEEDS):
    """The baseline ``name`` on ``backend`` over the test seasons ``seeds``: (cfg, env, policy)."""
    cfg = compose_config([*SHORT, "forecast=perfect", *FAST, *overrides])
    planned_on = str(cfg.baselines[name].model) if name in cfg.baselines and "model" in cfg.baselines[name] else ""
    surrogate = backend == "surrogate" or planned_on == "surrogate"
    artifacts = prepare(cfg, backends=["surrogate"] if surrogate else [], progress=False)
    env = make_env(
        EnvSettings.from_config(cfg),
        artifacts.env,
        backend=backend,
        action_mode="absolute",
        batch_size=len(seeds),
        cities="test",
        seeds=seeds,
        sampling="cycle",
        history=False,
    )
    record = {"name": name, "alpha": 38.0, "beta": -0.6}  # the water curve: env.water_curve above
    seasons = (["Yuncheng"] * len(seeds), seeds)
    policy = make_controller(cfg, name).policy(env, record, cfg=cfg, artifacts=artifacts.env, seasons=seasons)
    return cfg, env, policy


def _run(name: str, backend: str, overrides=(), seeds=SEEDS):
    """The baseline ``name`` rolled out on ``backend`` over the test seasons ``seeds``: (cfg, policy, rollout)."""
    cfg, env, policy = _built(name, backend, overrides, seeds)
    with torch.no_grad():
        rollout = env.rollout(env.base_env.control_hours, policy, break_when_any_done=False)
    return cfg, policy, rollout


@settings(max_examples=60, deadline=None)
@given(
    plan=st.lists(st.floats(-20.0, 90.0), min_size=1, max_size=30),
    previous=st.floats(20.0, 50.0),
    ramp=st.floats(0.5, 10.0),
)
def test_a_projected_plan_keeps_the_range_and_the_ramp_and_a_feasible_one_is_kept(plan, previous, ramp):
    u = torch.tensor(plan, dtype=torch.float64)
    prev = torch.tensor(previous, dtype=torch.float64)
    out = project_plan(u, prev, 20.0, 50.0, ramp)
    assert bool(((out >= 20.0) & (out <= 50.0)).all())
    steps = torch.diff(out, prepend=prev.reshape(1)).abs()
    assert float(steps.max()) <= ramp + 1e-9
    assert torch.allclose(project_plan(out, prev, 20.0, 50.0, ramp), out, atol=1e-9)


def test_the_buildings_h_hour_prediction_is_h_steps():
    cfg = compose_config(SHORT)
    model = BuildingModel.from_config(to_plain(cfg.building))
    from torchdh.envs import make_weather_pool

    pool = make_weather_pool(cfg.weather, ["Yuncheng", "Harbin"], SEEDS)
    flow = torch.full((2,), 1.32, dtype=torch.float64)
    x0 = model.initial_state(pool[:, :24], torch.full((2, 24), 35.0), flow)
    supply = 30.0 + 10.0 * torch.rand(2, 12, dtype=torch.float64)
    final, out = model.predict(x0, pool[:, 24:36], supply, torch.tensor([1.32], dtype=torch.float64))
    per_row = model.predict(x0, pool[:, 24:36], supply, flow)  # one flow per row: the general path
    assert torch.allclose(per_row[0], final, atol=1e-9)
    assert torch.allclose(per_row[1]["indoor_temp"], out["indoor_temp"], atol=1e-9)
    x = x0
    for k in range(12):
        x, step = model.step(x, pool[:, 24 + k], supply[:, k], flow)
        assert torch.allclose(out["indoor_temp"][:, k].float(), step["indoor_temp"], atol=1e-5)
        assert torch.allclose(out["return_temp"][:, k].float(), step["return_temp"], atol=1e-5)
    assert torch.allclose(final, x, atol=1e-9)


def test_the_surrogate_planner_streams_like_the_surrogate():
    cfg = compose_config(SHORT)
    surrogate = load_surrogate(prepare(cfg, backends=["surrogate"], progress=False).surrogate_path)
    from torchdh.envs import make_weather_pool

    pool = make_weather_pool(cfg.weather, ["Yuncheng"], SEEDS[:1])
    predictor = SurrogatePredictor(surrogate, 1.32)
    weather = {k: pool[k][:, :10] for k in pool.keys()}
    supply = torch.linspace(30.0, 40.0, 10).reshape(1, 1, 10)
    indoor, back, final, _ = predictor.predict(
        predictor.initial(weather, supply[0]), predictor.context(weather), supply
    )
    state = surrogate.initial_state(1)
    for k in range(10):
        inputs = {key: pool[key][:, k] for key in surrogate.input_keys if key in pool.keys()}
        inputs.update(supply_temp=supply[0, :, k], mass_flow=torch.full((1,), 1.32))
        out, state = surrogate.step(inputs, state)
        assert torch.allclose(indoor[0, 0, k], out["indoor_temp"][0], atol=1e-4)
        assert torch.allclose(back[0, 0, k], out["return_temp"][0], atol=1e-4)
    h, c = state
    assert torch.allclose(final[0, 0], torch.stack([h.transpose(0, 1), c.transpose(0, 1)], 1).reshape(-1), atol=1e-4)


@pytest.mark.parametrize(("name", "backend"), [("mpc_oracle", "physics"), ("mpc", "surrogate")])
def test_the_planners_model_tracks_the_env_it_runs_on_and_its_plans_are_feasible(name, backend):
    """Planning on the very model the env steps (the oracle on the building, the MPC on the surrogate env), the
    planner's one-hour prediction equals what the env measures; the applied supply keeps the range and the ramp."""
    cfg, _, rollout = _run(name, backend)
    mismatch = rollout["next", "mpc_bias"][:, :-1]  # written at every decision: measured - predicted, last hour
    assert float(mismatch.abs().max()) < 1e-3
    supply = torch.cat([rollout["supply_temp"][:, :1], rollout["next", "supply_temp"]], 1)[..., 0]
    low, high = supply_temp_bounds(cfg.env)
    assert float(supply.min()) >= low - 1e-5 and float(supply.max()) <= high + 1e-5
    assert float(supply.diff(dim=1).abs().max()) <= float(cfg.substation.max_ramp) + 1e-4


def test_the_solvers_find_a_known_optimum_within_the_ramp():
    target = torch.tensor([[30.0, 32.0, 34.0, 36.0, 36.0, 35.0], [45.0, 41.0, 39.0, 38.0, 38.0, 38.0]])
    previous = torch.tensor([29.0, 46.0])

    def objective(plans):  # [B, S, H] -> [B, S]
        return -(plans - target.unsqueeze(1)).square().sum(-1).double()

    def project(p):
        return project_plan(p, previous.to(p.dtype), 20.0, 50.0, 4.0)

    initial = project(previous.unsqueeze(-1).expand(2, 6).clone())
    start = objective(initial.unsqueeze(1))[:, 0]
    gradient = GradientSolver(iterations=150, lr=0.5).plan(objective, initial, project)
    assert torch.allclose(gradient, target, atol=0.05)
    mppi = MPPISolver(samples=256, iterations=12, noise=1.0, temperature=0.2, seed=0).plan(objective, initial, project)
    assert float((mppi - target).abs().max()) < 0.6
    assert bool((objective(mppi.unsqueeze(1))[:, 0] > start).all())
    again = MPPISolver(samples=256, iterations=12, noise=1.0, temperature=0.2, seed=0).plan(objective, initial, project)
    assert torch.equal(mppi, again)  # seeded


def test_the_planners_objective_is_the_envs_reward_over_the_hours_the_env_rewards():
    """The objective of the applied supply over the next H hours equals the env's summed reward across the
    heating season's end (the env counts those hours 0; the planner summed them: it kept heating for hours no
    metric counts; review, 2026-12-22), and the planner stops where the episode does."""
    over = ["env.heating_end.rule=outdoor", "env.heating_end.threshold=-40", "env.heating_end.days=1"]
    cfg, policy, rollout = _run("mpc_oracle", "physics", over)
    t, H, B = 20, policy.horizon, rollout.batch_size[0]
    td = rollout[:, t]
    rows, hour = policy.weather.rows(td["season_id"].reshape(-1)), td["season_hour"].reshape(-1)
    scored = hour.unsqueeze(-1) + torch.arange(H) < policy.weather.end_hours[rows].unsqueeze(-1)
    assert scored[:, 0].all() and not bool(scored.all())  # the heating ends inside this horizon
    objective = policy._objective(
        rollout["next", "mpc_model_state"][:, t].to(policy.predictor.dtype),
        policy._horizon_weather(td, rows, hour),
        torch.zeros(B, policy.predictor.n_rooms + 1),
        td["hour_of_day"].reshape(B, 1),
        scored,
    )
    applied = rollout["next", "supply_temp"][:, t : t + H, 0].to(policy.predictor.dtype)
    env_reward = rollout["next", "reward"][:, t : t + H, 0].double().sum(-1)
    torch.testing.assert_close(objective(applied.unsqueeze(1))[:, 0], env_reward, rtol=1e-6, atol=1e-3)
    from torchdh.envs import make_weather_pool, scored_hours_end

    plain = compose_config([*SHORT, "forecast=perfect"])  # no heating end: the episode's end
    pool = make_weather_pool(plain.weather, ["Yuncheng"] * len(SEEDS), SEEDS)
    episode_end = int(plain.env.warmup_hours) + int(plain.env.control_hours)
    assert scored_hours_end(EnvSettings.from_config(plain), pool).tolist() == [episode_end] * len(SEEDS)
    assert bool((policy.weather.end_hours < episode_end).all())  # with it: the heating's end, earlier


def test_the_oracle_plans_the_district_network_with_its_valves_flow_in_the_bill():
    """On the network behind thermostatic valves, billed on a heat pump at time-of-use prices, the oracle's
    one-hour prediction is what the env measures, and its objective of the applied supply is the env's reward:
    the bill is read at the plant's flow the valves set (at the design flow it differs by several %)."""
    network = ["env=network", "network=small", "valves=thermostatic", "reward=comfort_cost", "plant=heat_pump"]
    network += [
        "tariff=time_of_use",
        "env.control_hours=8",
        "baselines.mpc_oracle.horizon=4",
        "env.water_curve=[75.0,-1.0]",
    ]
    cfg, policy, rollout = _run("mpc_oracle", "physics", network)
    assert float(rollout["next", "mpc_bias"][:, :-1].abs().max()) < 1e-3
    flow = rollout["next", "plant_flow"][..., 0]
    assert float((flow / flow[:, :1] - 1).abs().max()) > 1e-3  # the valves move the plant's flow
    t, H, B = 2, policy.horizon, rollout.batch_size[0]
    td = rollout[:, t]
    rows, hour = policy.weather.rows(td["season_id"].reshape(-1)), td["season_hour"].reshape(-1)
    objective = policy._objective(
        rollout["next", "mpc_model_state"][:, t].to(policy.predictor.dtype),
        policy._horizon_weather(td, rows, hour),
        torch.zeros(B, policy.predictor.n_rooms + 1),
        td["hour_of_day"].reshape(B, 1),
        torch.ones(B, H, dtype=torch.bool),
    )
    applied = rollout["next", "supply_temp"][:, t : t + H, 0].to(policy.predictor.dtype)
    env_reward = rollout["next", "reward"][:, t : t + H, 0].double().sum(-1)
    torch.testing.assert_close(objective(applied.unsqueeze(1))[:, 0], env_reward, rtol=1e-5, atol=1e-3)


def test_a_terminal_value_holds_the_plans_last_hour_past_the_horizon():
    """With ``terminal_hours=N`` the oracle's objective of an H-hour plan is its objective over H + N hours of the
    plan with its last hour held (on the true weather): a plan that drains the rooms in its last hours pays for the
    hours after its end. The forecast MPC holds it on the horizon's last hours repeated (it knows no further)."""
    _, held, rollout = _run("mpc_oracle", "physics", ["baselines.mpc_oracle.terminal_hours=6"], seeds=SEEDS[:1])
    _, longer, _ = _run("mpc_oracle", "physics", ["baselines.mpc_oracle.horizon=18"], seeds=SEEDS[:1])
    assert held.terminal_hours == 6 and held.horizon == 12 and longer.horizon == 18
    t, H = 20, held.horizon
    td = rollout[:, t]
    rows, hour = held.weather.rows(td["season_id"].reshape(-1)), td["season_hour"].reshape(-1)
    state = rollout["next", "mpc_model_state"][:, t].to(held.predictor.dtype)
    args = (torch.zeros(1, held.predictor.n_rooms + 1), td["hour_of_day"].reshape(1, 1), torch.ones(1, H + 6).bool())
    objective = held._objective(state, held._with_held_hours(held._horizon_weather(td, rows, hour), rows, hour), *args)
    reference = longer._objective(state, longer._horizon_weather(td, rows, hour), *args)
    plan = rollout["next", "supply_temp"][:, t : t + H, 0].to(held.predictor.dtype)
    plan = plan - torch.linspace(0.0, 8.0, H, dtype=plan.dtype)  # a plan that lets its last hours fall
    plan_held = torch.cat([plan, plan[:, -1:].expand(1, 6)], -1)
    torch.testing.assert_close(objective(plan.unsqueeze(1)), reference(plan_held.unsqueeze(1)), rtol=1e-9, atol=1e-9)
    horizon_only = torch.cat([torch.ones(1, H), torch.zeros(1, 6)], -1).bool()
    plain = longer._objective(state, longer._horizon_weather(td, rows, hour), *args[:2], horizon_only)
    assert float(objective(plan.unsqueeze(1)) - plain(plan_held.unsqueeze(1))) < -1.0  # the held hours cost comfort
    _, mpc, forecast_rollout = _run("mpc", "physics", ["baselines.mpc.terminal_hours=30"], seeds=SEEDS[:1])
    td = forecast_rollout[:, t]
    rows, hour = mpc.weather.rows(td["season_id"].reshape(-1)), td["season_hour"].reshape(-1)
    horizon = mpc._horizon_weather(td, rows, hour)
    extended = mpc._with_held_hours(horizon, rows, hour)["outdoor_temp"]
    assert extended.shape == (1, H + 30)
    torch.testing.assert_close(extended[:, H:], horizon["outdoor_temp"][:, torch.arange(30) % H])
    with pytest.raises(ValueError, match="terminal_hours must be >= 0"):
        _run("mpc_oracle", "physics", ["baselines.mpc_oracle.terminal_hours=-1"], seeds=SEEDS[:1])


def test_mppi_plans_a_season_alike_whatever_else_is_in_the_batch():
    """MPPI's perturbations were one generator's block over the batch: season 0's supply moved by up to 4.3 K
    with the number of test seasons (review, 2026-12-22); they are now counter-based per season and hour."""
    mppi = ["baselines.mpc_oracle.solver=mppi"]
    alone = _run("mpc_oracle", "physics", mppi, seeds=SEEDS[:1])[2]
    together = _run("mpc_oracle", "physics", mppi, seeds=SEEDS)[2]
    assert torch.equal(alone["next", "supply_temp"][0], together["next", "supply_temp"][0])


def test_the_oracle_tracks_the_target_better_than_the_water_curve_it_starts_from():
    """On the same test seasons the oracle (the building itself, the true weather) tracks 18 C better than the
    curve its warm-up runs, with either solver."""
    _, _, curve = _run("water_curve", "physics")
    curve_mae = float((curve["next", "indoor_temp"] - 18.0).abs().mean())
    for solver in ("gradient", "mppi"):
        _, policy, oracle = _run("mpc_oracle", "physics", [f"baselines.mpc_oracle.solver={solver}"])
        assert float((oracle["next", "indoor_temp"] - 18.0).abs().mean()) < curve_mae
        assert policy.plans == 48 and policy.plan_seconds > 0


def test_a_replan_interval_applies_the_plans_next_hours_between_plans():
    """With ``replan_every=4`` the oracle plans at hours 0, 4, 8, ... and applies the plan's next hours in between
    (its model is the building, so a feasible plan stays feasible); planned every hour it departs from them."""
    plan_key, setpoint = "mpc_plan", "supply_temp_setpoint"
    _, every_hour, hourly = _run("mpc_oracle", "physics", seeds=SEEDS[:1])
    _, policy, sparse = _run("mpc_oracle", "physics", ["baselines.mpc_oracle.replan_every=4"], seeds=SEEDS[:1])
    assert policy.replan_every == 4 and (policy.plans, every_hour.plans) == (12, 48)  # 48 decisions, 12 plans
    torch.testing.assert_close(sparse[setpoint][:, 0], hourly[setpoint][:, 0])  # the same first plan
    for start in (0, 4, 40):
        made = sparse[plan_key][0, start, :4]
        torch.testing.assert_close(sparse[setpoint][0, start : start + 4, 0], made)
    replanned = hourly[plan_key][0, 0, 1:4] - hourly[setpoint][0, 1:4, 0]
    assert float(replanned.abs().max()) > 1e-3
    with pytest.raises(ValueError, match=r"replan_every must lie in \[1, horizon = 12\]"):
        _run("mpc_oracle", "physics", ["baselines.mpc_oracle.replan_every=13"], seeds=SEEDS[:1])


def test_a_plan_made_after_a_replan_interval_starts_the_hours_past_the_last_plan_from_the_curve():
    """With ``replan_every=4`` each plan is warm-started from the previous one shifted by 4 h; its last 4 h, which
    no plan covered, start from the water curve on the planning weather (they were the previous plan's last hour
    repeated, which walked a 24-h plan every 24 h down to the plan's low end). With a negligible Adam step every
    plan stays at its start: the curve over the whole horizon, held to the ramp from what was applied."""
    steps = ["baselines.mpc_oracle.replan_every=4", "baselines.mpc_oracle.gradient.lr=1e-7"]
    _, policy, rollout = _run("mpc_oracle", "physics", steps, seeds=SEEDS[:1])
    H = policy.horizon
    for t in (4, 8, 40):
        td = rollout[:, t]
        rows, hour = policy.weather.rows(td["season_id"].reshape(-1)), td["season_hour"].reshape(-1).long()
        curve = policy._curve(policy.weather.hours(rows, hour.unsqueeze(-1) + torch.arange(H))["outdoor_temp"])
        expected = policy.project(curve.double(), td["supply_temp"].reshape(-1).double()).float()
        torch.testing.assert_close(td["mpc_plan"], expected, atol=1e-4, rtol=0)


def test_the_mpc_refuses_a_missing_or_short_forecast_and_bad_settings():
    with pytest.raises(KeyError, match="compose a forecast"):
        _run("mpc", "physics", ["forecast=none"])
    with pytest.raises(ValueError, match="forecast.horizon >= 29"):
        _run("mpc", "physics", ["baselines.mpc.horizon=30"])  # forecast.horizon: 24
    with pytest.raises(ValueError, match="solver must be one of"):
        _run("mpc", "physics", ["baselines.mpc.solver=newton"])


def test_a_perfect_forecast_plans_on_the_truth_and_a_medium_one_does_not():
    cfg, policy, rollout = _run("mpc", "physics")
    td = rollout[:, 5]
    rows = policy.weather.rows(td["season_id"].reshape(-1))
    hour = td["season_hour"].reshape(-1)
    planned = policy._horizon_weather(td, rows, hour)
    truth = policy.weather.hours(rows, hour.unsqueeze(-1) + torch.arange(policy.horizon))
    for key in truth:
        assert torch.allclose(planned[key].float(), truth[key].float(), atol=1e-4), key
    _, policy, rollout = _run("mpc", "physics", ["forecast=medium"])
    td = rollout[:, 5]
    planned = policy._horizon_weather(td, rows, hour)
    error = (planned["outdoor_temp"] - truth["outdoor_temp"])[:, 1:]
    assert float(error.abs().mean()) > 0.3  # BOPTEST medium: about 1.2-1.6 K sd
    assert torch.equal(planned["solar_altitude"], truth["solar_altitude"])  # astronomy is exact


def test_evaluate_py_writes_the_mpc_rows_with_a_medium_forecast(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "evaluate.py", *TINY_RUN, "evaluation.num_seasons=2", "policies=[water_curve,pid,mpc]",
           "forecast=medium", "baselines.mpc.gradient.iterations=5", f"hydra.run.dir={out}"]  # fmt: skip
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True)
    results = json.loads((out / "results.json").read_text())
    row = results["policies"]["mpc"]["physics"]
    assert set(row) >= {"mae", "energy_kwh", "cost", "saving_equal_comfort_pct"}
    assert results["baselines"]["mpc"]["settings"]["solver"] == "gradient"
    assert "MPC (surrogate)" in (out / "results.md").read_text()
    for name in ("fig_supply_by_hour_physics.png", "fig_supply_vs_outdoor_physics.png", "fig_frontier_physics.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_an_interrupted_mpc_rollout_resumes_from_its_checkpoint_to_the_same_rollout(tmp_path, monkeypatch, capsys):
    from torchdh import evaluation

    monkeypatch.setattr(evaluation, "CHUNK_HOURS", 10)  # 48 h: chunks of 10, a checkpoint after each
    _, env, policy = _built("mpc", "physics")  # the surrogate MPC: model state, plan and bias carried hour to hour
    memory = evaluation._memory_keys(env)
    assert "mpc_model_state" in memory and ("next", "mpc_plan") in memory
    with torch.no_grad():
        straight = env.rollout(env.base_env.control_hours, policy, break_when_any_done=False).exclude(*memory)
    saved = evaluation.RolloutCheckpoint(tmp_path / "mpc-physics.partial.pt", "these settings", minutes=0.0)

    class Interrupted(Exception):
        pass

    _, env, policy = _built("mpc", "physics")
    calls = []

    def interrupted_at_hour_25(td):
        calls.append(1)
        if len(calls) > 25:
            raise Interrupted
        return policy(td)

    with pytest.raises(Interrupted):
        evaluation._rollout(env, interrupted_at_hour_25, None, saved)
    assert saved.path.exists()
    carried = torch.load(saved.path, weights_only=False)["next"]  # its own tensors, not views of a whole chunk
    assert all(v.untyped_storage().nbytes() == v.numel() * v.element_size() for v in carried.values(True, True))
    _, env, policy = _built("mpc", "physics")  # a new process: a fresh env and planner
    resumed = evaluation._rollout(env, policy, None, saved)
    assert "resuming at hour 20 of 48" in capsys.readouterr().out
    assert not saved.path.exists()  # removed once the rollout is complete
    assert set(resumed.keys(True, True)) == set(straight.keys(True, True))
    for key in straight.keys(True, True):
        torch.testing.assert_close(resumed[key], straight[key], msg=f"{key} differs after the resume")

    # one saved under other settings is not resumed: the policy starts afresh, to the same rollout
    torch.save({"key": "other settings", "hours": 20}, saved.path)
    _, env, policy = _built("mpc", "physics")
    afresh = evaluation._rollout(env, policy, None, saved)
    assert "resuming" not in capsys.readouterr().out
    torch.testing.assert_close(afresh["next", "supply_temp"], straight["next", "supply_temp"])
