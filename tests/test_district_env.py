"""The district network through the apps: env=network's observation, evaluate.py and train.py end to end."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import torch
from tiny import TINY_RUN, TINY_SEASONS
from torchrl.envs.utils import check_env_specs

from torchdh.artifacts import prepare
from torchdh.config import compose_config
from torchdh.data import load_or_build
from torchdh.envs import EnvSettings, make_env
from torchdh.surrogate import load_surrogate

ROOT = Path(__file__).resolve().parents[1]
#: The small inline network (3 buildings, 155 m of pipe) and short seasons (evaluate.py appends the experiment,
#: +experiment=network; train.yaml lists the group, experiment=network).
NETWORK = ["network=small", *TINY_RUN, "evaluation.num_seasons=2"]
NETWORK_KEYS = {"pumping_kwh", "underheating_kh", "overheating_kh", "worst_mae", "loss_pct"}


def test_the_network_env_observes_the_plant_and_the_measured_buildings():
    cfg = compose_config(["env=network", "network=small", "env.sentinels=2", *TINY_RUN[:2], "env.water_curve=[60,-1]"])
    env = make_env(EnvSettings.from_config(cfg), backend="physics", batch_size=2, action_mode="incremental")
    check_env_specs(env)
    rollout = env.rollout(5, break_when_any_done=False)
    nxt = rollout["next"]
    assert nxt["indoor_temp"].shape == (2, 5, 3) and nxt["sentinel_temp"].shape == (2, 5, 2)
    model = env.base_env.backend.model
    farthest = model.sentinel_rooms(2)
    assert torch.equal(nxt["sentinel_temp"], nxt["indoor_temp"][..., farthest])
    assert float(nxt["plant_flow"].min()) > 0 and float(nxt["pipe_loss"].min()) > 0
    assert env.base_env.mass_flow[0].item() == model.nominal_mass_flow  # env.mass_flow: null -> the design flow
    features = 6 + 2  # outdoor, supply, hour sin/cos, return, plant flow + 2 sentinels
    assert rollout["observation"].shape[-1] == 25 * features


def test_train_runs_an_agent_on_the_physics_network_and_evaluates_it_beside_the_network_baselines(tmp_path):
    """train.py experiment=network: an agent trained on the physics network, then evaluated with the design curve,
    the fitted curve and the PID (evaluate.py +experiment=network composes the same policies and network)."""
    out = tmp_path / "run"
    cmd = [
        sys.executable, str(ROOT / "train.py"), f"hydra.run.dir={out}", "experiment=network", *NETWORK,
        "train.model=physics", "train.num_envs=2", "train.episodes=2", "agent.learning_starts=20",
    ]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    assert set(results["policies"]) == {"agent", "design_curve", "water_curve", "pid"}
    assert len(pd.read_csv(out / "train_log.csv")) >= 1
    for name, row in results["policies"].items():
        physics = row["physics"]
        assert NETWORK_KEYS <= set(physics), name
        assert 0 < physics["loss_pct"] < 20 and physics["pumping_kwh"] > 0 and physics["worst_mae"] >= physics["mae"]
    buildings = results["buildings"]["pid"]["physics"]
    assert len(buildings["mae"]) == 3 and max(buildings["mae"]) <= results["policies"]["pid"]["physics"]["worst_mae"]
    design, fitted = (results["policies"][k]["physics"] for k in ("design_curve", "water_curve"))
    assert design["mean_error"] > fitted["mean_error"]  # the design point's curve runs warm (radiators oversized)
    assert (out / "fig_network_physics.png").stat().st_size > 10_000
    evaluate = compose_config(["+experiment=network", *NETWORK], config_name="evaluate")
    assert list(evaluate.policies) == ["design_curve", "water_curve", "pid"] and evaluate.evaluation.models == "physics"
    assert evaluate.building._target_ == "torchdh.district.DistrictNetwork" and evaluate.building.name == "small"


def test_a_network_surrogate_learns_the_plants_flow_and_steps_the_env():
    """On the network behind thermostatic valves the dataset records the plant's flow the valves set, the
    surrogate predicts it after the buildings and the return, and the surrogate env reports it (the reward bills
    the heat at it); the physics network's own losses and pumping it does not claim."""
    over = ["env=network", "network=small", "valves=thermostatic", *TINY_SEASONS, "env.water_curve=[75.0,-1.0]"]
    cfg = compose_config([*over, "progress=false"])
    dataset = load_or_build(cfg, progress=False)
    flow = dataset["plant_flow"].double()
    assert float((flow / dataset["mass_flow"].double() - 1).abs().max()) > 0.05  # the valves throttle
    artifacts = prepare(cfg, backends=["surrogate"], progress=False)
    surrogate = load_surrogate(artifacts.surrogate_path)
    assert surrogate.extra_outputs == ("plant_flow",) and surrogate.output_names[-2:] == ("return_temp", "plant_flow")
    env = make_env(EnvSettings.from_config(cfg), artifacts.env, backend="surrogate", batch_size=2)
    check_env_specs(env)
    nxt = env.rollout(4, break_when_any_done=False)["next"]
    assert nxt["plant_flow"].shape == (2, 4, 1) and bool(torch.isfinite(nxt["plant_flow"]).all())
    assert nxt["sentinel_temp"].shape == (2, 4, 3)
    assert "pipe_loss" not in nxt.keys() and "pump_power" not in nxt.keys()
