"""Reports: the figures write what the report module documents; run tables and sweep tables agree."""

from __future__ import annotations

import re

import torch

from torchdh.reports import figures as report
from torchdh.reports.summary import summarize_runs, summary_markdown
from torchdh.reports.tables import agent_label, results_table

METRICS = ("mae", "std", "energy_gain_pct", "co2_saved_g_m2", "energy_kwh", "discomfort_kh")


def _results(seeds: list[int]) -> dict:
    gen = torch.Generator().manual_seed(0)

    def row() -> dict[str, float]:
        return {m: float(v) for m, v in zip(METRICS, 40 * torch.rand(len(METRICS), generator=gen))}

    policies = ("agent", "water_curve", "pid")
    return {
        "policies": {p: {"surrogate": row(), "physics": row()} for p in policies},
        "per_season": {
            p: {
                "physics": {
                    "mae": torch.rand(len(seeds), generator=gen).tolist(),
                    "energy_gain_pct": torch.randn(len(seeds), generator=gen).tolist(),
                }
            }
            for p in policies
        },
        "evaluation": {"city": "Yuncheng", "seeds": seeds},
    }


def test_write_figures_writes_the_files_its_docstring_names(tmp_path):
    hours = 30
    (tmp_path / "rollouts").mkdir()
    for policy in ("agent", "water_curve"):
        for backend in ("physics", "surrogate"):
            torch.save(
                {
                    "outdoor_temp": torch.linspace(-10, 5, hours),
                    "supply_temp": torch.linspace(45, 30, hours),
                    "indoor_temp": 20 + torch.randn(hours, 3),
                    "target_temp": torch.full((hours,), 20.0),
                },
                tmp_path / "rollouts" / f"{policy}-{backend}.pt",
            )
    log = [{"episode": i + 1, "reward": -float(i % 5)} for i in range(40)]
    written = report.write_figures(tmp_path, log, results=_results([2_000_000_000, 2_000_000_001]))
    documented = set(re.findall(r"``(fig_[a-z_<>]+\.png)``", report.__doc__))
    assert len(documented) == 4
    expected = {name.replace("<backend>", b) for name in documented for b in ("physics", "surrogate")}
    assert {p.name for p in written} == expected
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in written)


def test_one_run_summarised_gives_the_run_table_rows():
    """A sweep of one seed: its table has the run table's labels, headings and digits (+- 0)."""
    results = _results([2_000_000_000])
    run = {**results, "agent": {"name": "residual"}, "reward": "constant", "seed": 0}
    labels = {"agent": agent_label("residual")}
    run_lines = [line for line in results_table(results, labels).splitlines() if line.startswith("|")]
    sweep_table = summary_markdown(summarize_runs([run]), labels)
    sweep_lines = [line for line in sweep_table.splitlines() if line.startswith("|")]
    assert len(run_lines) == len(sweep_lines) == 2 * (2 + 3)  # two backends: header, rule, three policies

    def cells(line: str) -> list[str]:
        return [c.strip() for c in line.strip("|").split("|")]

    for run_line, sweep_line in zip(run_lines, sweep_lines):
        ours, theirs = cells(run_line), cells(sweep_line)
        assert theirs[0] == ours[0]
        if ours[1].startswith("---"):
            continue
        assert theirs[-1] in ("n", "1")
        assert [c.split(" +- ")[0] for c in theirs[1:-1]] == ours[1:]
    assert "| Agent 2 (residual) |" in "\n".join(run_lines)
