"""Reports: the figures write what the report module documents; run tables and sweep tables agree."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch

from torchdh.reports import figures as report
from torchdh.reports.summary import summarize_runs, summary_markdown
from torchdh.reports.tables import agent_label, results_table

METRICS = (
    "mae", "std", "energy_gain_pct", "co2_saved_g_m2", "energy_kwh", "discomfort_kh", "mean_error", "supply_change",
)  # fmt: skip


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
        "headline_metric": "energy_kwh",
        "frontier": {
            backend: {
                "shifts": [-1.0, 0.0, 1.0],
                "mean_error": [[-0.5] * len(seeds), [0.0] * len(seeds), [0.5] * len(seeds)],
                "energy_kwh": [[90.0] * len(seeds), [100.0] * len(seeds), [110.0] * len(seeds)],
            }
            for backend in ("physics", "surrogate")
        },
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
                    "hour_of_day": torch.arange(hours, dtype=torch.float32) % 24,
                    "farthest_supply_temp": torch.linspace(44, 29, hours),
                },
                tmp_path / "rollouts" / f"{policy}-{backend}.pt",
            )
    log = [{"episode": i + 1, "reward": -float(i % 5)} for i in range(40)]
    from omegaconf import OmegaConf

    from torchdh.config import CONF_DIR
    from torchdh.district import layout_from_config

    network = layout_from_config(OmegaConf.load(CONF_DIR / "network" / "small.yaml").layout)  # 3 buildings
    written = report.write_figures(tmp_path, log, results=_results([2_000_000_000, 2_000_000_001]), network=network)
    documented = set(re.findall(r"``(fig_[a-z_<>]+\.png)``", report.__doc__))
    assert len(documented) == 7
    expected = {name.replace("<backend>", b) for name in documented for b in ("physics", "surrogate")}
    assert {p.name for p in written} == expected
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in written)


def test_one_run_summarised_gives_the_run_table_rows():
    """A sweep of one seed: its table has the run table's labels, headings and digits (+- 0)."""
    results = _results([2_000_000_000])
    run = {**results, "agent": {"name": "residual"}, "reward": "constant", "seed": 0}
    del run["per_season"]  # no paired tables: the Table-1 tables only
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


def test_the_crossed_interval_is_the_paired_t_interval_with_one_seed_or_identical_seeds():
    from scipy import stats

    from torchdh.reports.summary import crossed_interval

    gen = torch.Generator().manual_seed(1)
    seasons = torch.randn(20, generator=gen).double().numpy()
    one = crossed_interval(seasons[None, :])
    half = stats.t.ppf(0.975, 19) * seasons.std(ddof=1) / 20**0.5
    assert one["mean"] == pytest.approx(seasons.mean()) and one["ci95"] == pytest.approx(half)
    assert one["df"] == pytest.approx(19) and one["n_seeds"] == 1
    same = crossed_interval(np.stack([seasons] * 3))  # a baseline: every seed's run the same
    assert same["ci95"] == pytest.approx(half) and same["df"] == pytest.approx(19)
    with_nan = seasons.copy()
    with_nan[3] = float("nan")
    assert crossed_interval(np.stack([seasons, with_nan]))["dropped_seasons"] == 1


def test_the_crossed_interval_covers_when_seeds_and_seasons_both_vary():
    """3 seeds x 20 seasons with a seed effect as large as the season effect: ~95 % coverage, where
    an interval over the seasons alone (the seed variance left out) covers far less often."""
    from torchdh.reports.summary import crossed_interval

    rng = np.random.default_rng(0)
    draws, covered, naive = 600, 0, 0
    for _ in range(draws):
        x = rng.normal(0, 1, (3, 1)) + rng.normal(0, 1, (1, 20)) + rng.normal(0, 0.5, (3, 20))
        est = crossed_interval(x)
        covered += abs(est["mean"]) <= est["ci95"]
        season_means = x.mean(axis=0)
        naive += abs(season_means.mean()) <= 2.093 * season_means.std(ddof=1) / 20**0.5
    assert 0.90 <= covered / draws <= 0.995  # 0.928 here (Satterthwaite with 3 seeds is approximate)
    assert naive / draws < 0.8


def test_paired_statistics_pair_each_run_with_its_own_references():
    from torchdh.reports.summary import paired_statistics, summarize_runs, summary_markdown

    seeds = [2_000_000_000 + i for i in range(4)]

    def run(seed: int, agent_cost: list[float]) -> dict:
        curve = {"cost": [100.0, 120.0, 80.0, 90.0], "mean_error": [0.0] * 4, "saving_equal_comfort_pct": [0.0] * 4}
        agent = {
            "cost": agent_cost,
            "mean_error": [0.1] * 4,
            "saving_equal_comfort_pct": [5.0, 4.0, float("nan"), 6.0],
        }
        return {
            "policies": {"agent": {"physics": {"mae": 0.5}}, "water_curve": {"physics": {"mae": 0.6}}},
            "per_season": {"agent": {"physics": agent}, "water_curve": {"physics": curve}},
            "evaluation": {"seeds": seeds},
            "agent": {"name": "incremental"},
            "reward": "comfort_cost",
            "plant": "heat_pump",
            "tariff": "time_of_use",
            "seed": seed,
        }

    runs = [run(0, [95.0, 114.0, 76.0, 85.5]), run(1, [90.0, 108.0, 72.0, 81.0])]  # -5 % and -10 % every season
    paired = paired_statistics(runs)["agent"]["physics"]
    cost = paired["water_curve"]["cost"]
    assert cost["mean"] == pytest.approx(-7.5) and cost["n_seeds"] == 2 and cost["n_seasons"] == 4
    assert paired["water_curve"]["mean_error"]["mean"] == pytest.approx(0.1)
    saving = paired["frontier"]["saving_equal_comfort_pct"]
    assert saving["mean"] == pytest.approx(5.0) and saving["dropped_seasons"] == 1
    summary = summarize_runs(runs)
    (group,) = summary
    assert "plant=heat_pump" in group and "tariff=time_of_use" in group
    text = summary_markdown(summary)
    assert "Paired, physics" in text and "-7.50 +-" in text and "+5.00 +-" in text
    assert "worst building" not in text and "d heat" not in text  # columns no run holds are left out
    other = run(2, [1.0] * 4)
    other["evaluation"] = {"seeds": seeds[:3]}
    with pytest.raises(ValueError, match="different test seasons"):
        paired_statistics([*runs, other])


def test_runs_that_differ_in_an_override_are_separate_groups_and_a_doubled_seed_is_refused(tmp_path):
    from torchdh.reports.summary import collect_runs, summarize_runs

    def run(folder: str, seed: int, overrides: list[str], mae: float) -> None:
        path = tmp_path / folder
        (path / ".hydra").mkdir(parents=True)
        (path / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in [f"seed={seed}", *overrides]))
        result = {"policies": {"agent": {"physics": {"mae": mae}}}, "agent": {"name": "incremental"}, "seed": seed}
        (path / "results.json").write_text(__import__("json").dumps({**result, "reward": "constant"}))

    run("0", 0, ["agent.lr=0.001", "reward=constant"], 0.5)
    run("1", 1, ["agent.lr=0.001", "reward=constant", "resume=true"], 0.6)  # resumed: still the same group
    run("2", 0, ["agent.lr=0.0001", "reward=constant"], 0.9)
    summary = summarize_runs(collect_runs(tmp_path))
    group = "incremental, reward=constant, agent.lr="
    assert sorted(summary) == [group + "0.0001", group + "0.001"] and summary[group + "0.001"]["seeds"] == [0, 1]
    run("3", 1, ["agent.lr=0.001", "reward=constant"], 0.7)  # seed 1 twice, nothing tells the two apart
    with pytest.raises(ValueError, match="both seed 1 of group"):
        summarize_runs(collect_runs(tmp_path))


def test_overrides_that_change_nothing_computed_keep_the_seeds_together(tmp_path):
    """An override equal to the default (re-evaluating in place with ``evaluation.num_seasons=20``), ``figures=false``
    and ``train.num_threads`` split a group into one-seed groups of +- 0 (review, 2026-12-22); the settings are
    compared as the runs resolved them (``.hydra/config.yaml``), so only a value that differs splits."""
    import json

    from torchdh.reports.summary import collect_runs, summarize_runs

    def run(folder: str, seed: int, overrides: list[str], lr: float) -> None:
        path = tmp_path / folder
        (path / ".hydra").mkdir(parents=True)
        (path / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in [f"seed={seed}", *overrides]))
        config = {"seed": seed, "agent": {"lr": lr}, "evaluation": {"num_seasons": 20}, "figures": True}
        (path / ".hydra" / "config.yaml").write_text(json.dumps(config))
        result = {"policies": {"agent": {"physics": {"mae": 0.5 + seed}}}, "agent": {"name": "incremental"}}
        (path / "results.json").write_text(json.dumps({**result, "seed": seed, "reward": "constant"}))

    run("0", 0, [], 0.001)
    run("1", 1, ["evaluation.num_seasons=20"], 0.001)
    run("2", 2, ["figures=false", "train.num_threads=2"], 0.001)
    run("3", 3, ["agent.lr=0.001"], 0.001)
    summary = summarize_runs(collect_runs(tmp_path))
    assert list(summary) == ["incremental, reward=constant"] and summary["incremental, reward=constant"]["seeds"] == [
        0,
        1,
        2,
        3,
    ]
    run("4", 0, ["agent.lr=0.01"], 0.01)  # a value that differs is its own group
    assert sorted(summarize_runs(collect_runs(tmp_path))) == [
        "incremental, reward=constant, agent.lr=0.001",  # the runs without the override resolved the same value
        "incremental, reward=constant, agent.lr=0.01",
    ]


def test_the_season_figure_is_the_detailed_buildings_whatever_the_backend_order():
    """``evaluate.py evaluation.models=both`` lists the surrogate first: fig_test_seasons.png showed the surrogate's
    seasons while the README says the detailed building's (review, 2026-12-22)."""
    from torchdh.reports.figures import _season_backend

    results = {"per_season": {"agent": {"surrogate": {}, "physics": {}}}, "evaluation": {"seeds": [1, 2]}}
    assert _season_backend(results, ["surrogate", "physics"]) == "physics"
    assert (
        _season_backend({**results, "per_season": {"agent": {"surrogate": {}}}}, ["surrogate", "physics"])
        == "surrogate"
    )


def test_seeded_policies_of_one_evaluation_are_summarised_as_seeds_of_their_agent(tmp_path):
    import json

    from torchdh.reports.summary import collect_runs, split_seed_policies

    seasons = [2_000_000_000, 2_000_000_001, 2_000_000_002]
    curve = {"cost": [100.0, 120.0, 80.0], "mae": [0.7, 0.8, 0.6], "worst_mae": [1.0] * 3}
    # agent1 saves 5 % (seed 0) and 10 % (seed 1) every season; its MAE 0.5 and 0.3 K, worst building 0.9, 0.7 K
    seed0 = {"cost": [95.0, 114.0, 76.0], "mae": [0.5] * 3, "worst_mae": [0.9] * 3}
    seed1 = {"cost": [90.0, 108.0, 72.0], "mae": [0.3] * 3, "worst_mae": [0.7] * 3}
    run = {
        "policies": {
            "water_curve": {"physics": {"mae": 0.7}},
            "agent1_seed0": {"physics": {"mae": 0.5}},
            "agent1_seed1": {"physics": {"mae": 0.3}},
        },
        "per_season": {
            "water_curve": {"physics": curve},
            "agent1_seed0": {"physics": seed0},
            "agent1_seed1": {"physics": seed1},
        },
        "evaluation": {"seeds": seasons},
        "reward": "comfort_cost",
    }
    (tmp_path / "results.json").write_text(json.dumps(run))
    runs = collect_runs(tmp_path)
    assert [r["seed"] for r in runs] == [0, 1]
    assert all(set(r["policies"]) == {"water_curve", "agent1"} for r in runs)
    (group,) = summarize_runs(runs).values()
    assert group["seeds"] == [0, 1]
    mae = group["policies"]["agent1"]["physics"]["mae"]
    assert mae["mean"] == pytest.approx(0.4) and mae["n"] == 2
    assert group["policies"]["water_curve"]["physics"]["mae"]["mean"] == pytest.approx(0.7)
    cost = group["paired"]["agent1"]["physics"]["water_curve"]["cost"]
    assert cost["mean"] == pytest.approx(-7.5) and cost["n_seeds"] == 2 and cost["n_seasons"] == 3
    worst = group["paired"]["agent1"]["physics"]["water_curve"]["worst_mae"]
    assert worst["mean"] == pytest.approx(-0.2)
    assert "| d worst building MAE (K) |" in summary_markdown(summarize_runs(runs))  # a network's column, shown
    assert split_seed_policies({"policies": {"pid": {}}}) == [{"policies": {"pid": {}}}]  # no seeded policy: as is
    run["policies"]["td3_seed0"] = run["policies"]["agent1_seed0"]
    with pytest.raises(ValueError, match="different seeds"):
        split_seed_policies(run)
