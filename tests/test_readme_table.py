"""``python summarize.py DIR --readme FILE``: the headline table between the README's markers is the sweep's summary."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest
from test_summary import _results

from torchdh.reports.summary import collect_runs, summarize_runs
from torchdh.reports.tables import README_TABLE_MARKERS

ROOT = Path(__file__).parents[1]
_spec = importlib.util.spec_from_file_location("summarize", ROOT / "summarize.py")
summarize = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(summarize)

SEASONS = [2_000_000_000, 2_000_000_001, 2_000_000_002]
SETTINGS = {  # subfolder prefix -> the run's reward, plant, tariff, headline resource
    "constant": ("constant", "district_heat", "flat", "energy_kwh"),
    "comfort_cost": ("comfort_cost", "heat_pump", "time_of_use", "cost"),
}


def _sweep(folder: Path) -> None:
    """A sweep folder as ``train.py -m`` leaves it: one ``results.json`` per (agent, setting, seed), in the
    evaluation schema of ``tests/test_summary.py`` with an MPC, costs and the frontier's savings per season."""
    for mode in ("incremental", "residual"):
        for name, (reward, plant, tariff, headline) in SETTINGS.items():
            for seed in (0, 1, 2):
                results = _results(SEASONS)
                results["policies"]["mpc"] = json.loads(json.dumps(results["policies"]["pid"]))
                results["per_season"]["mpc"] = json.loads(json.dumps(results["per_season"]["pid"]))
                for k, (policy, per) in enumerate(results["per_season"].items()):
                    per["physics"]["saving_equal_comfort_pct"] = [0.1 * k + 0.01 * s + 0.02 * seed for s in range(3)]
                    results["policies"][policy]["physics"]["cost"] = 1000.0 + 10 * k + seed
                agent = results["policies"]["agent"]["physics"]
                agent["mae"] += 0.01 * seed + (0.1 if mode == "residual" else 0.0)
                results["per_season"]["agent"]["physics"]["mae"] = [agent["mae"] + 0.001 * s for s in range(3)]
                results.update(
                    agent={"name": mode, "action_mode": mode, "algorithm": "dqn"},
                    reward=reward,
                    plant=plant,
                    tariff=tariff,
                    headline_metric=headline,
                    seed=seed,
                )
                run = folder / f"{mode}-{name}-multi_apartment-seed{seed}"
                run.mkdir(parents=True)
                (run / "results.json").write_text(json.dumps(results))


README = """# project

Intro text that stays.

{begin}
Run the sweep to fill this table.
{end}

## After

More text | with a pipe that stays.
"""


def _rows(block: str, setting: str) -> dict[str, list[str]]:
    """The rows of the table under the heading that starts with ``setting``: label -> cells."""
    table = block.split(f"**{setting}", 1)[1].split("\n\n", 2)[1]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in table.splitlines() if line.startswith("| ")]
    return {row[0]: row[1:] for row in rows[1:]}


def test_the_readme_block_is_the_sweeps_summary_and_the_rest_is_untouched(tmp_path, capsys):
    sweep, readme = tmp_path / "sweep", tmp_path / "README.md"
    _sweep(sweep)
    begin, end = README_TABLE_MARKERS
    original = README.format(begin=begin, end=end)
    readme.write_text(original)

    summarize.main([str(sweep), "--readme", str(readme)])

    text = readme.read_text()
    head, tail = original.split(begin)[0], original.split(end)[1]
    assert text.startswith(head + begin + "\n") and text.endswith(end + tail)
    block = text[len(head + begin) : -len(end + tail)]
    assert "Run the sweep" not in block
    summary = json.loads((sweep / "summary.json").read_text())
    assert summary == json.loads(json.dumps(summarize_runs(collect_runs(sweep))))  # the block's source

    district = _rows(block, "district_heat, flat tariff, reward=constant")
    heat_pump = _rows(block, "heat_pump, time_of_use tariff, reward=comfort_cost")
    rows = ["Baseline (water curve)", "PID", "MPC (surrogate)", "Agent 1 (incremental)", "Agent 2 (residual)"]
    assert list(district) == rows and list(heat_pump) == rows
    assert block.index("district_heat") < block.index("heat_pump")  # district heat first
    for label, mode in (("Agent 1 (incremental)", "incremental"), ("Agent 2 (residual)", "residual")):
        group = summary[f"{mode}, reward=constant, plant=district_heat, tariff=flat"]
        mae = group["policies"]["agent"]["physics"]["mae"]
        maes = [json.loads((sweep / f"{mode}-constant-multi_apartment-seed{s}" / "results.json").read_text())
                ["policies"]["agent"]["physics"]["mae"] for s in (0, 1, 2)]  # fmt: skip
        assert mae["mean"] == pytest.approx(sum(maes) / 3) and mae["ci95"] > 0
        assert district[label][0] == f"{mae['mean']:.3f} +- {mae['ci95']:.3f}"
        saving = group["paired"]["agent"]["physics"]["frontier"]["saving_equal_comfort_pct"]
        assert district[label][3] == f"{saving['mean']:+.2f} +- {saving['ci95']:.2f}"
        vs_pid = group["paired"]["agent"]["physics"]["pid"]["mae"]
        assert district[label][4] == f"{vs_pid['mean']:+.3f} +- {vs_pid['ci95']:.3f}"
        assert district[label][-1] == "3"
    pid = summary["incremental, reward=constant, plant=district_heat, tariff=flat"]["policies"]["pid"]["physics"]
    assert district["PID"][0] == f"{pid['mae']['mean']:.3f}"  # the same in every seed: no interval
    assert district["PID"][4] == ""  # not against itself
    hp_cost = summary["residual, reward=comfort_cost, plant=heat_pump, tariff=time_of_use"]["policies"]["agent"]
    cost = hp_cost["physics"]["cost"]
    assert heat_pump["Agent 2 (residual)"][6] == f"{cost['mean']:,.0f} +- {cost['ci95']:,.0f}"
    assert f"python summarize.py {sweep} --readme {readme}" in block

    summarize.main([str(sweep), "--readme", str(readme)])  # again: the same file
    assert readme.read_text() == text
    capsys.readouterr()


def test_a_file_without_the_markers_is_refused_and_left_alone(tmp_path):
    sweep, readme = tmp_path / "sweep", tmp_path / "README.md"
    _sweep(sweep)
    readme.write_text("# no markers here\n")
    with pytest.raises(ValueError, match="headline-table:begin"):
        summarize.main([str(sweep), "--no-write", "--readme", str(readme)])
    assert readme.read_text() == "# no markers here\n"


def test_the_projects_readme_holds_the_markers_once_and_no_hand_typed_table():
    text = (ROOT / "README.md").read_text()
    begin, end = README_TABLE_MARKERS
    assert text.count(begin) == 1 and text.count(end) == 1 and text.index(begin) < text.index(end)
    block = text.split(begin)[1].split(end)[0]
    if "| MAE Tin (C) |" in block:  # a table: only the one summarize.py writes, with its source named
        assert re.search(r"Written by `python summarize\.py \S+ --readme README\.md`", block)
    else:
        assert "summarize.py" in block and "experiment=" in block  # the note names the commands that fill it
