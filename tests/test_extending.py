"""The worked examples of docs/extending.md: each new piece from one Python file (tests/extensions/) plus at most
one YAML (tests/extensions/conf/), run through the apps as a user would."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tiny import TINY_RUN

from torchdh.building import make_physics_model

ROOT = Path(__file__).resolve().parents[1]
EXTENSIONS = ROOT / "tests" / "extensions"
#: What a user adds to the command line to find their files: their config folder, their module on the path.
SEARCHPATH = f"hydra.searchpath=[file://{EXTENSIONS / 'conf'}]"


def _app(app: str, *overrides: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXTENSIONS), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, app, SEARCHPATH, *overrides]
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)


def test_a_new_controller_is_fitted_evaluated_and_deployed(tmp_path):
    """ConstantSupply: fitted and cached by the artifact stage, evaluated beside the water curve, run by control.py."""
    compose = [
        "+baseline@baselines.constant_supply=constant_supply",  # the YAML on hydra.searchpath
        "baselines.constant_supply.seasons.cities=[Harbin]",
    ]
    run = tmp_path / "evaluate"
    done = _app(
        "evaluate.py", *TINY_RUN, *compose, "policies=[water_curve,constant_supply]", "evaluation.num_seasons=2",
        "evaluation.frontier.shifts=null", f"hydra.run.dir={run}",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads((run / "results.json").read_text())
    fit = results["baselines"]["constant_supply"]
    assert 25.0 <= fit["supply_temp"] <= 45.0 and fit["supply_temp"] == int(fit["supply_temp"])  # a grid value
    row = results["policies"]["constant_supply"]["physics"]
    assert 0 < row["mae"] < 10
    supply = torch.load(run / "rollouts" / "constant_supply-physics.pt")["supply_temp"]
    steps = torch.diff(supply, dim=-1).abs()  # the env ramps to it from the warm-up's curve at substation.max_ramp
    assert float(steps.max()) <= 4.0 + 1e-5 and torch.all(supply[..., -24:] == fit["supply_temp"])  # then holds it
    cached = list(Path(os.environ["TORCHDH_CACHE"]).glob("baselines/constant_supply/*.json"))
    assert len(cached) == 1 and json.loads(cached[0].read_text())["supply_temp"] == fit["supply_temp"]
    # the same controller on the simulated substation, through the shield and the store
    control = tmp_path / "control"
    done = _app(
        "control.py", *TINY_RUN, *compose, "policies=[water_curve]", "control.io=simulated", "control.hours=4",
        "control.policy.name=constant_supply", "control.shield.comfort_floor.temp=null", f"hydra.run.dir={control}",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((control / "control_summary.json").read_text())
    assert summary["policy"] == "constant_supply" and summary["hours"] == 4 and summary["out_of_bounds"] == 0


def test_a_new_physics_model_runs_the_evaluation(tmp_path):
    """OneZone: the baselines fitted and evaluated on it through evaluate.py, its one room in the results."""
    run = tmp_path / "evaluate"
    done = _app(
        "evaluate.py", *TINY_RUN, "building=one_zone", "evaluation.models=physics", "policies=[water_curve,pid]",
        "evaluation.num_seasons=2", "evaluation.frontier.shifts=null", f"hydra.run.dir={run}",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads((run / "results.json").read_text())
    rollout = torch.load(run / "rollouts" / "pid-physics.pt")
    assert rollout["indoor_temp"].shape[-1] == 1  # the model's one room, not the paper building's 11
    curve, pid = (results["policies"][n]["physics"] for n in ("water_curve", "pid"))
    assert 0 < pid["mae"] < curve["mae"] < 10  # the PID's feedback holds the zone closer than the curve


def test_a_physics_model_is_checked_against_the_interface():
    """A class that builds but lacks the interface is refused by name, and so is a target that does not import."""
    with pytest.raises(TypeError, match="does not implement torchdh.building.PhysicsModel"):
        make_physics_model({"_target_": "test_extending.NotAModel"})
    with pytest.raises(ValueError, match="cannot import"):
        make_physics_model({"_target_": "torchdh.building.NoSuchModel"})


class NotAModel:
    """Has the constructor a physics model needs, and nothing else."""

    @classmethod
    def from_config(cls, node):
        return cls()
