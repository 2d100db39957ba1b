"""The control loop on the simulated substation over real OPC UA (loopback TCP), on short seasons.

The offline equivalence, the scripted faults (sensor, server, controller crash, policy),
the app's summary, the store's export and a CSV replay. The agent is a DQN network with
seeded random weights saved as ``agent.pt``: what matters here is that the loop gives it
exactly the observations and applies exactly the setpoints of the offline evaluation.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tests.tiny import TINY_RUN
from torchdh.agents import DQNAgent, load_policy, save_agent
from torchdh.artifacts import prepare
from torchdh.config import compose_config
from torchdh.deploy import PolicyChoice, SimulatedClock, SQLiteStore, SupervisoryController, make_shield, make_site_env
from torchdh.deploy.faults import check_decisions, run_scenario
from torchdh.deploy.replay import CsvReplayIO
from torchdh.deploy.substation import Fault
from torchdh.evaluation import AgentSpec, EvaluationSettings, run_evaluation
from torchdh.surrogate.measured import load_measured_csv

ROOT = Path(__file__).resolve().parents[1]
LOOP = [*TINY_RUN, "control.io=simulated", "evaluation.num_seasons=1", "policies=[water_curve]"]
#: the tiny fitted curve leaves apartments below 16 C; the floor would (rightly) override the agent
NO_FLOOR = ["control.shield.comfort_floor.temp=null"]


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    cfg = compose_config([*LOOP, *NO_FLOOR], config_name="control")
    artifacts = prepare(cfg, backends=["physics"], baselines=["water_curve"])
    torch.manual_seed(0)
    agent = DQNAgent.build(cfg.agent, 375, 13, 1000)
    path = save_agent(agent, tmp_path_factory.mktemp("agent") / "agent.pt", cfg.agent, 375, 13)
    return cfg, artifacts, PolicyChoice("agent", path, "test agent")


@pytest.fixture(scope="module")
def clean(setup, tmp_path_factory):
    cfg, artifacts, choice = setup
    return run_scenario(cfg, artifacts, choice, tmp_path_factory.mktemp("clean") / "store.sqlite")


def test_the_opcua_loop_gives_the_offline_evaluation_bit_for_bit(setup, clean, tmp_path):
    cfg, artifacts, choice = setup
    spec = AgentSpec("incremental", lambda env: load_policy(choice.checkpoint, env=env))
    offline = run_evaluation(EvaluationSettings.from_config(cfg), artifacts, extra={"agent": spec}, out_dir=tmp_path)
    series = torch.load(tmp_path / "rollouts" / "agent-physics.pt")
    looped = clean.rollout["next"]
    assert looped["supply_temp"].shape[1] == int(cfg.env.control_hours)
    assert torch.equal(looped["supply_temp"][0, :, 0], series["supply_temp"])
    assert torch.equal(looped["indoor_temp"][0], series["indoor_temp"])
    assert clean.mae == offline["policies"]["agent"]["physics"]["mae"]
    # the controller decided every period from the plant's start, the first 24 on the curve (no history yet)
    assert clean.summary["fallbacks"] == {"history": 24} and clean.summary["sources"]["policy"] == 48
    assert check_decisions(clean.decisions, cfg) == dict.fromkeys(
        ("out_of_bounds", "ramp_violations", "lost_rows", "duplicated_rows"), 0
    )


FAULTS = [
    Fault("dropout", 120, 2, ("outdoor_temp",)),
    Fault("bad", 123, 1, ("supply_temp",)),
    Fault("nan", 125, 2, ("indoor_temp_1S", "indoor_temp_2E")),
    Fault("stale", 128, 1, ("return_temp",), 3.0),
    Fault("spike", 130, 1, ("indoor_temp_3E",), 80.0),
    Fault("stuck", 132, 6, ("outdoor_temp",)),
    Fault("server_down", 140, 2),
    Fault("dropout", 153, 1, ("indoor_temp_*",)),
]
KILLS = {145: "before_record", 147: "before_write"}
POLICY_ERRORS = {150}


@pytest.fixture(scope="module")
def faulted(setup, tmp_path_factory):
    cfg, artifacts, choice = setup
    return run_scenario(
        cfg,
        artifacts,
        choice,
        tmp_path_factory.mktemp("faults") / "store.sqlite",
        faults=FAULTS,
        kills=KILLS,
        policy_errors=POLICY_ERRORS,
    )


def _at(result, hour: int):
    (decision,) = [d for d in result.decisions if d.observation["season_hour"] == hour]
    return decision, " | ".join(f"{r['rule']}: {r['reason']}" for r in decision.rules)


@pytest.mark.parametrize(
    ("hour", "expect"),
    [
        (120, "measurement: outdoor_temp bad_status: BadNoCommunication"),
        (121, "outdoor_held"),
        (123, "measurement: supply_temp bad_status: BadSensorFailure"),
        (125, "indoor_imputed: 1S nan"),
        (128, "measurement: return_temp stale"),
        (130, "indoor_imputed: 3E out_of_range"),
        (135, "measurement: outdoor_temp frozen"),  # stuck from 132: found at the 4th equal value (frozen.periods)
        (140, "io: OPC UA"),
        (141, "io: OPC UA"),
        (150, "policy_error: RuntimeError: injected policy failure"),
        (153, "indoor_sensors: 0 of 11 valid"),
    ],
)
def test_each_fault_gets_its_rule_in_its_period(faulted, hour, expect):
    decision, rules = _at(faulted, hour)
    assert expect in rules
    assert decision.source == "fallback" or "indoor_imputed" in expect


def test_faults_leave_no_setpoint_out_of_bounds_or_ramp_and_no_lost_or_doubled_row(setup, faulted, clean):
    cfg = setup[0]
    assert check_decisions(faulted.decisions, cfg) == dict.fromkeys(
        ("out_of_bounds", "ramp_violations", "lost_rows", "duplicated_rows"), 0
    )
    assert faulted.restarts == 2 and len(faulted.decisions) == len(clean.decisions)
    # after the recovery the policy is back at once: the restarted controller rebuilt its history from the store
    for hour in (142, 145, 146, 147, 148):
        decision, rules = _at(faulted, hour)
        assert decision.source == "policy", (hour, rules)
    # the crash after the commit: the restarted controller wrote the recorded setpoint (once, same heartbeat)
    decision, _ = _at(faulted, 147)
    assert decision.written and decision.heartbeat == _at(faulted, 146)[0].heartbeat + 1
    # while the server was down nothing reached the PLC; its heartbeat timeout (2 periods) switched it to its curve
    assert not _at(faulted, 140)[0].written and not _at(faulted, 141)[0].written
    log = {int(r["season_hour"]): bool(r["local_curve"]) for r in faulted.plant.log}
    assert log[141] and not log[140] and not log[142]
    assert math.isfinite(faulted.mae) and faulted.mae != clean.mae


def test_control_app_writes_its_summary(setup, tmp_path):
    cfg, _, choice = setup
    run_dir = tmp_path / "run"
    overrides = [*LOOP, *NO_FLOOR, "control.hours=30", f"hydra.run.dir={run_dir}"]
    overrides.append(f"control.policy.checkpoint={choice.checkpoint}")
    done = subprocess.run(
        [sys.executable, "control.py", *overrides], cwd=ROOT, capture_output=True, text=True, env=dict(os.environ)
    )
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((run_dir / "control_summary.json").read_text())
    assert summary["hours"] == 30 and summary["setpoints_written"] == 30 and summary["policy"] == "agent"
    assert summary["out_of_bounds"] == 0 and summary["lost_rows"] == 0 and summary["fallbacks"] == {"history": 24}
    assert summary["max_ramp_k_per_h"] <= float(cfg.control.shield.ramp_k_per_period)
    assert summary["decision_latency_ms"]["median"] > 0
    # the plant's comfort counts from the evaluation's first controlled hour (119): hours 95 + 30 reach 124
    assert summary["plant"]["from_season_hour"] == 119 and summary["plant"]["hours"] == 6
    assert (run_dir / "decisions.sqlite").exists()


def test_the_store_exports_what_the_loader_reads_and_a_replay_in_shadow_writes_nothing(setup, clean, tmp_path):
    cfg, artifacts, _ = setup
    rooms = clean.plant.rooms
    path = tmp_path / "measured.csv"
    with SQLiteStore(clean.store_path) as store:
        store.export_measured_csv(path, rooms=rooms)
    data = load_measured_csv(path, {"latitude": 35.0, "longitude": 111.0}, n_rooms=len(rooms), min_segment_hours=24)
    (segment,) = data.segments
    log = {int(r["season_hour"]): r for r in clean.plant.log}
    first = min(log)
    assert segment.batch_size[0] == len(clean.decisions) - 1
    # row h: the supply temperature applied over hour h, the indoor temperatures at its end
    applied = torch.stack([log[first + i]["supply_temp"][0] for i in range(5)])
    assert torch.allclose(segment["supply_temp"][:5].double(), applied.double(), atol=1e-3)
    assert torch.allclose(segment["indoor_temp"][0].double(), log[first]["indoor_temp"].double(), atol=1e-3)
    # replay the file in shadow mode with the water curve
    clock_io = CsvReplayIO(path)
    clock = SimulatedClock(clock_io.start_time())
    clock_io.clock = clock
    choice = PolicyChoice("water_curve", None, "replay")
    env, policy = make_site_env(cfg, artifacts, choice, rooms)
    with SQLiteStore(tmp_path / "replay.sqlite") as store:
        controller = SupervisoryController(
            env=env,
            policy=policy,
            policy_name="water_curve",
            curve=artifacts.env.water_curve,
            shield=make_shield(cfg, rooms),
            io=clock_io,
            store=store,
            clock=clock,
            mode="shadow",
            history_hours=24,
            utc_offset_hours=8,
            season_start=clock_io.start_time(),
        )
        decisions = controller.run(clock_io.hours)
        controller.close()
    assert len(decisions) == clock_io.hours and not any(d.written for d in decisions) and clock_io.written == []
    assert all(d.setpoint is not None for d in decisions)


def test_control_py_killed_and_restarted_against_the_substation_process(setup, tmp_path):
    """Real processes over TCP: ``python -m torchdh.deploy.substation`` on a 1 s clock, control.py killed (SIGKILL)."""
    import signal
    import time

    from torchdh.deploy.opcua import free_port

    endpoint = f"opc.tcp://127.0.0.1:{free_port()}/torchdh/"
    # the longest season the tiny weather holds (119 + 120 h): the plant serves >= 97 periods before
    # its season ends, room for two control.py start-ups on a loaded machine
    common = [
        *TINY_RUN,
        "env.control_hours=120",
        f"control.io.endpoint={endpoint}",
        "control.shield.comfort_floor.temp=null",
    ]
    plant_log = tmp_path / "plant.log"  # a file, not a pipe: a full pipe would stall the plant
    plant = subprocess.Popen(
        [sys.executable, "-m", "torchdh.deploy.substation", *common, "control.io.seconds_per_period=1"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=plant_log.open("w"),
        # a shell running the suite in the background (`... &`) ignores SIGINT for its children, and
        # Python then installs no Ctrl-C handler: give the plant a terminal's default disposition
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    store = tmp_path / "decisions.sqlite"
    control = [
        sys.executable,
        "control.py",
        *common,
        "control.period_seconds=1",
        "control.mode=live",
        "control.policy.name=water_curve",
        f"control.store.path={store}",
    ]
    try:
        deadline = time.time() + 180  # generous: a loaded CI machine imports torch slowly
        while "serving" not in plant_log.read_text():
            assert plant.poll() is None and time.time() < deadline, f"the plant did not start: {plant_log.read_text()}"
            time.sleep(0.2)
        first = subprocess.Popen([*control, "control.hours=30", f"hydra.run.dir={tmp_path / 'a'}"], cwd=ROOT)
        while time.time() < deadline:
            time.sleep(0.5)
            if store.exists():
                with SQLiteStore(store, period_seconds=1) as s:
                    if len(s.decisions()) >= 4:
                        break
        first.send_signal(signal.SIGKILL)
        first.wait()
        with SQLiteStore(store, period_seconds=1) as s:
            before = s.decisions()
        again = subprocess.run(
            [*control, "control.hours=4", f"hydra.run.dir={tmp_path / 'b'}"], cwd=ROOT, capture_output=True, text=True
        )
        assert again.returncode == 0, again.stderr[-3000:]
    finally:
        plant.send_signal(signal.SIGINT)  # Ctrl-C: the plant stops its server and exits
        try:
            plant.wait(timeout=60)
        except subprocess.TimeoutExpired:
            plant.kill()
            raise AssertionError(f"the plant did not stop on Ctrl-C: {plant_log.read_text()[-2000:]}") from None
    with SQLiteStore(store, period_seconds=1) as s:
        after = s.decisions()
    periods = [d.period for d in after]
    assert len(before) >= 4 and len(after) == len(before) + 4 and periods == sorted(set(periods))
    assert [d.period for d in after[: len(before)]] == [d.period for d in before]  # nothing of the first run lost
    beats = [d.heartbeat for d in after]
    assert beats == sorted(beats) and len(set(beats)) == len(beats)  # the restarted controller counts on
    assert all(d.written for d in after[len(before) :]) and all(d.setpoint is not None for d in after)
    summary = json.loads((tmp_path / "b" / "control_summary.json").read_text())
    # 4 decisions; on a 1 s clock a slow period start may skip a period (summary["hours"] counts the span)
    assert summary["decisions"] == 4 and summary["out_of_bounds"] == 0 and summary["duplicated_rows"] == 0


class _SlowPolicy(torch.nn.Module):
    """A policy that answers after ``seconds`` (a stalled optimiser, a hung model server)."""

    def __init__(self, policy, seconds: float):
        super().__init__()
        self.policy, self.seconds = policy, seconds

    def forward(self, tensordict):
        import time

        time.sleep(self.seconds)
        return self.policy(tensordict)


@pytest.mark.parametrize("name", ["pid", "water_curve"])
def test_a_baseline_runs_in_the_loop_and_a_slow_policy_falls_back(setup, clean, tmp_path, name):
    cfg, _, _ = setup
    cfg = compose_config([*LOOP, *NO_FLOOR, "control.shield.policy_timeout_ms=50"], config_name="control")
    artifacts = prepare(cfg, backends=["physics"], baselines=["water_curve", name])
    path = tmp_path / "measured.csv"
    with SQLiteStore(clean.store_path) as store:
        store.export_measured_csv(path, rooms=clean.plant.rooms)
    io = CsvReplayIO(path)
    clock = SimulatedClock(io.start_time())
    io.clock = clock
    env, policy = make_site_env(cfg, artifacts, PolicyChoice(name, None, "test"), clean.plant.rooms)
    with SQLiteStore(tmp_path / "s.sqlite") as store:
        controller = SupervisoryController(
            env=env, policy=policy, policy_name=name, curve=artifacts.env.water_curve,
            shield=make_shield(cfg, clean.plant.rooms), io=io, store=store, clock=clock, mode="live",
            history_hours=24, utc_offset_hours=8, season_start=io.start_time(),
        )  # fmt: skip
        fast = controller.run(30)
        controller.policy = _SlowPolicy(policy, 0.2)
        slow = controller.run(2)
        controller.close()
    assert [d.source for d in fast[24:]] == ["policy"] * 6 and all(d.written for d in fast)
    assert [d.rules[0]["rule"] for d in slow] == ["policy_timeout"] * 2  # (then maybe the ramp, towards the curve)
    assert all(d.source == "fallback" and d.proposed is None for d in slow)
    assert len(io.written) == 32  # live mode: the replay interface received every setpoint


def custom_loader(checkpoint, env=None, cfg=None):
    """A user's loader (evaluate.py's protocol): here torchdh's agent behind another name."""
    return load_policy(checkpoint, env=env)


def test_a_custom_loader_needs_its_action_mode_and_then_runs_as_the_agent(setup, clean, tmp_path):
    _, artifacts, choice = setup
    loader = ["control.policy.loader=tests.test_deploy_loop:custom_loader"]
    cfg = compose_config([*LOOP, *NO_FLOOR, *loader], config_name="control")
    with pytest.raises(ValueError, match="control.policy.action_mode"):
        make_site_env(cfg, artifacts, choice, clean.plant.rooms)
    cfg = compose_config([*LOOP, *NO_FLOOR, *loader, "control.policy.action_mode=incremental"], config_name="control")
    result = run_scenario(cfg, artifacts, choice, tmp_path / "store.sqlite", periods=40)
    assert [d.setpoint for d in result.decisions] == [d.setpoint for d in clean.decisions[:40]]


def test_a_continuous_agent_runs_in_the_loop(setup, clean, tmp_path):
    """A TD3 actor (agent.pt of format torchdh-actor-1) drives the site env with continuous offsets."""
    from torchrl.data import Bounded

    from torchdh.agents import ActorCriticAgent

    cfg, artifacts, _ = setup
    td3 = compose_config([*LOOP, *NO_FLOOR, "agent=td3"], config_name="control")
    torch.manual_seed(0)
    agent = ActorCriticAgent.build(td3.agent, 375, Bounded(-3.0, 3.0, shape=(1,)), 1000)
    path = save_agent(agent, tmp_path / "agent.pt", td3.agent, 375, 1)
    choice = PolicyChoice("agent", path, "test td3")
    env, policy = make_site_env(cfg, artifacts, choice, clean.plant.rooms)
    assert isinstance(env.full_action_spec["action"], Bounded)
    result = run_scenario(cfg, artifacts, choice, tmp_path / "store.sqlite", periods=30)
    setpoints = [d.setpoint for d in result.decisions]
    assert len(setpoints) == 30 and all(20.0 <= s <= 50.0 for s in setpoints)
    assert setpoints != [d.setpoint for d in clean.decisions[:30]]  # not the DQN agent's decisions


def test_control_py_on_a_postgres_store_end_to_end(setup, tmp_path, postgres_server):
    """``control.store=postgres``: control.py records every period in the database named by the URL variable, and a
    reader of that database sees the decisions its summary counts."""
    import psycopg

    from torchdh.deploy.store import PostgresStore

    cfg, _, choice = setup
    with psycopg.connect(f"host={postgres_server} port=5432 user=postgres dbname=postgres", autocommit=True) as conn:
        conn.execute("CREATE DATABASE control_end_to_end")
    url = f"host={postgres_server} port=5432 user=postgres dbname=control_end_to_end"
    run_dir = tmp_path / "run"
    overrides = [*LOOP, *NO_FLOOR, "control.hours=30", "control.store=postgres", f"hydra.run.dir={run_dir}"]
    overrides.append(f"control.policy.checkpoint={choice.checkpoint}")
    done = subprocess.run(
        [sys.executable, "control.py", *overrides],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "TORCHDH_STORE_URL": url},
    )
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((run_dir / "control_summary.json").read_text())
    assert summary["hours"] == 30 and summary["setpoints_written"] == 30 and summary["lost_rows"] == 0
    assert summary["out_of_bounds"] == 0 and not (run_dir / "decisions.sqlite").exists()
    with PostgresStore(url, period_seconds=int(cfg.control.period_seconds)) as store:
        decisions = store.decisions()
    assert len(decisions) == 30 and all(d.written for d in decisions)
    assert [d.period for d in decisions] == list(range(decisions[0].period, decisions[0].period + 30))


def test_control_py_runs_the_network_pid_over_opcua_on_the_sentinels_and_the_plants_flow(tmp_path):
    """``env=network``: the simulated heat station publishes its sentinel buildings' indoor temperatures and the
    plant's flow (its thermostatic valves move it); the PID on the sentinels runs after the history fills, with
    every setpoint in bounds and no row lost, and the store records what it observed."""
    from torchdh.deploy.store import SQLiteStore

    run_dir = tmp_path / "run"
    network = [
        "env=network",
        "network=small",
        "valves=thermostatic",
        "env.sentinels=2",
        *(f"baselines.{name}.seasons.cities=[Beijing]" for name in ("water_curve", "pid")),  # one city: fast
    ]
    overrides = [*LOOP, *NO_FLOOR, "control.hours=30", "control.policy.name=pid", f"hydra.run.dir={run_dir}", *network]
    done = subprocess.run(
        [sys.executable, "control.py", *overrides], cwd=ROOT, capture_output=True, text=True, env=dict(os.environ)
    )
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((run_dir / "control_summary.json").read_text())
    assert summary["hours"] == 30 and summary["setpoints_written"] == 30 and summary["policy"] == "pid"
    assert summary["out_of_bounds"] == 0 and summary["lost_rows"] == 0 and summary["fallbacks"]["history"] == 24
    assert set(summary["fallbacks"]) <= {"history", "ramp"}  # the PID's first step from the curve may be ramped
    with SQLiteStore(run_dir / "decisions.sqlite", period_seconds=3600) as store:
        decisions = store.decisions()
    assert {len(d.observation["indoor_temp"]) for d in decisions} == {2}  # the sentinels, not the 3 buildings
    flows = [d.observation["mass_flow"] for d in decisions]
    assert max(flows) - min(flows) > 1e-3  # the plant's flow meter, moved by the valves
    assert all(d.proposed is not None for d in decisions[24:])  # the PID decided once the history was full
