"""Summarise a sweep: mean and 95 % interval across seeds, per policy (``python summarize.py DIR``).

Reads every ``results.json`` under the sweep folder, groups the runs (agent, reward, building, plant, tariff
and the overrides that differ) and reports per policy and backend each metric's mean over the seeds with
its 95 % Student-t half-width, and paired statistics over training seeds x test seasons
(:func:`crossed_interval`): the per-season difference to the water curve and the PID of the same run, and
the savings at equal comfort / discomfort.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from torchdh.reports.tables import (  # write_readme_table: re-exported for summarize.py
    METRIC_COLUMNS,
    agent_label,
    ordered_backends,
    policy_labels,
    table_header,
    write_readme_table,
)

__all__ = [
    "PAIRED_COLUMNS", "SEED_POLICY", "collect_runs", "crossed_interval", "paired_statistics", "split_seed_policies",
    "summarize_runs", "summary_markdown", "summarize_sweep", "t_quantile_975", "write_frontier_figures",
    "write_readme_table",
]  # fmt: skip

#: The policies every other one is compared with, season by season.
PAIRED_REFERENCES = ("water_curve", "pid")
#: Paired columns: key -> (heading, digits, how a season's value is formed): "diff" policy minus reference (K),
#: "pct" 100 (policy - reference) / reference, "value" the per-season value itself (a saving on the frontier).
PAIRED_COLUMNS = {
    "saving_equal_comfort_pct": ("saving at equal mean Tin (%)", 2, "value"),
    "saving_equal_comfort_final_energy_pct": ("final energy saved at equal mean Tin (%)", 2, "value"),
    "saving_equal_comfort_co2_pct": ("CO2 saved at equal mean Tin (%)", 2, "value"),
    "saving_equal_discomfort_pct": ("saving at equal discomfort (%)", 2, "value"),
    "mean_error": ("d mean Tin (K)", 3, "diff"),
    "mae": ("d MAE (K)", 3, "diff"),
    "energy_kwh": ("d heat (%)", 2, "pct"),
    "final_energy_kwh": ("d final energy (%)", 2, "pct"),
    "cost": ("d cost (%)", 2, "pct"),
    "co2_kg": ("d CO2 (%)", 2, "pct"),
    # a network's (torchdh.metrics.network_metrics): shown where the runs hold them
    "worst_mae": ("d worst building MAE (K)", 3, "diff"),
    "underheating_kh": ("d underheating (K h)", 1, "diff"),
    "overheating_kh": ("d overheating (K h)", 1, "diff"),
    "loss_pct": ("d losses (points)", 2, "diff"),
    "pumping_kwh": ("d pumping (%)", 2, "pct"),
}


def t_quantile_975(dof: int) -> float:
    """The 97.5 % quantile of Student's t with ``dof`` degrees of freedom."""
    from scipy.stats import t

    return float(t.ppf(0.975, dof))


def collect_runs(sweep_dir: str | os.PathLike) -> list[dict[str, Any]]:
    """Every run's ``results.json`` under ``sweep_dir`` (with ``run_dir`` added), sorted by path."""
    found = [
        {**json.loads(p.read_text()), "run_dir": str(p.parent)} for p in sorted(Path(sweep_dir).rglob("results.json"))
    ]
    runs = [seed_run for run in found if "policies" in run for seed_run in split_seed_policies(run)]
    if not runs:
        raise FileNotFoundError(f"no results.json with evaluated policies under {sweep_dir}")
    return runs


#: A policy named ``NAME_seedK`` (evaluate.py's ``+agents.NAME_seedK.loader=...``) is seed K of ``NAME``.
SEED_POLICY = re.compile(r"^(?P<name>.+)_seed(?P<seed>\d+)$")


def split_seed_policies(run: Mapping[str, Any]) -> list[dict[str, Any]]:
    """``run`` as one run per training seed when its policies include ``NAME_seedK`` (agents evaluated
    together by evaluate.py's loaders): run K holds each ``NAME`` at seed K and the run's other policies (its
    baselines, the same in every seed); ``[run]`` otherwise. Every ``NAME`` must have the same seeds."""
    seeds_of: dict[str, set[int]] = defaultdict(set)
    for policy in run["policies"]:
        if match := SEED_POLICY.match(policy):
            seeds_of[match["name"]].add(int(match["seed"]))
    if not seeds_of:
        return [dict(run)]
    seed_sets = {name: sorted(seeds) for name, seeds in seeds_of.items()}
    if len({tuple(seeds) for seeds in seed_sets.values()}) > 1:
        raise ValueError(
            f"{run.get('run_dir', 'a run')}: its seeded policies have different seeds {seed_sets}: evaluate every "
            "agent at the same seeds (or summarize them from separate runs)"
        )
    split = []
    for seed in next(iter(seed_sets.values())):
        per_seed = dict(run, seed=seed)
        for key in ("policies", "per_season"):
            if key not in run:
                continue
            table = {p: v for p, v in run[key].items() if not SEED_POLICY.match(p)}
            table.update(
                {name: run[key][f"{name}_seed{seed}"] for name in seed_sets if f"{name}_seed{seed}" in run[key]}
            )
            per_seed[key] = table
        split.append(per_seed)
    return split


def _group_name(run: Mapping[str, Any]) -> str:
    agent = run.get("agent", {})
    if isinstance(agent, Mapping):  # an evaluate.py run has no agent: its baselines
        name = agent.get("name", agent.get("action_mode", "agent")) if agent else "baselines"
    else:
        name = str(agent)
    parts = [str(name), f"reward={run.get('reward', '?')}"]
    parts += [f"{key}={run[key]}" for key in ("building", "plant", "tariff") if run.get(key)]
    return ", ".join(parts)


def crossed_interval(values: Any) -> dict[str, float]:
    """Mean and 95 % interval of ``values`` [R training seeds, S test seasons] (a crossed design).

    ``x_rs = mu + a_r + b_s + e_rs``: the grand mean's variance is ``(MS_seeds + MS_seasons - MS_residual) /
    (R S)`` from the two-way ANOVA mean squares, its degrees of freedom Satterthwaite's. Seasons with a NaN
    in any seed are dropped (``dropped_seasons``).
    """
    import numpy as np

    x = np.asarray(values, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"crossed_interval needs [seeds, seasons] values, got shape {x.shape}")
    keep = ~np.isnan(x).any(axis=0)
    dropped = int((~keep).sum())
    x = x[:, keep]
    n_seeds, n_seasons = x.shape
    out = {"n_seeds": n_seeds, "n_seasons": n_seasons, "dropped_seasons": dropped}
    if n_seasons == 0:
        return {**out, "mean": float("nan"), "ci95": float("nan"), "df": float("nan")}
    mean = float(x.mean())
    if n_seeds * n_seasons < 2:
        return {**out, "mean": mean, "ci95": 0.0, "df": float("nan")}
    seed_means, season_means = x.mean(axis=1), x.mean(axis=0)
    terms = []  # (mean square, degrees of freedom)
    if n_seeds > 1:
        terms.append((n_seasons * ((seed_means - mean) ** 2).sum() / (n_seeds - 1), n_seeds - 1))
    if n_seasons > 1:
        terms.append((n_seeds * ((season_means - mean) ** 2).sum() / (n_seasons - 1), n_seasons - 1))
    if n_seeds > 1 and n_seasons > 1:
        resid = x - seed_means[:, None] - season_means[None, :] + mean
        ms_e, df_e = (resid**2).sum() / ((n_seeds - 1) * (n_seasons - 1)), (n_seeds - 1) * (n_seasons - 1)
        total = sum(ms for ms, _ in terms) - ms_e
        total = max(total, ms_e)  # never below the residual's share (a negative variance estimate)
        denom = sum(ms**2 / df for ms, df in terms) + ms_e**2 / df_e
    else:  # one seed or one season: the plain t interval over the other
        total = terms[0][0]
        denom = terms[0][0] ** 2 / terms[0][1]
    var = total / (n_seeds * n_seasons)
    df = total**2 / denom if denom > 0 else float(max(n_seeds, n_seasons) - 1)
    half = t_quantile_975(max(df, 1.0)) * math.sqrt(var) if var > 0 else 0.0
    return {**out, "mean": mean, "ci95": float(half), "df": float(df)}


def paired_statistics(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """``{policy: {backend: {reference | "frontier": {column: crossed_interval}}}}`` for one group's runs, which
    share their test seasons; ``results["per_season"]`` are paired within each run."""
    import numpy as np

    seasons = {tuple(r.get("evaluation", {}).get("seeds") or ()) for r in runs}
    if len(seasons) != 1:
        raise ValueError(
            f"the runs of one group were evaluated on different test seasons {sorted(seasons)}: "
            "re-evaluate them with the same evaluation.seed and evaluation.num_seasons (resume=true)"
        )
    out: dict[str, Any] = {}
    for policy in sorted({p for r in runs for p in r.get("per_season", {})}):
        for backend in sorted({b for r in runs for b in r["per_season"].get(policy, {})}):
            rows = [r["per_season"].get(policy, {}).get(backend) for r in runs]
            if any(row is None for row in rows):
                continue
            entry: dict[str, Any] = {}
            frontier = {}
            for column, (_, _, kind) in PAIRED_COLUMNS.items():
                if kind == "value" and all(column in row for row in rows):
                    frontier[column] = crossed_interval([row[column] for row in rows])
            if frontier:
                entry["frontier"] = frontier
            for ref in PAIRED_REFERENCES:
                if ref == policy:
                    continue
                refs = [r["per_season"].get(ref, {}).get(backend) for r in runs]
                if any(x is None for x in refs):
                    continue
                paired = {}
                for column, (_, _, kind) in PAIRED_COLUMNS.items():
                    if kind == "value" or not all(column in a and column in b for a, b in zip(rows, refs)):
                        continue
                    x = np.asarray([a[column] for a in rows], dtype=float)
                    y = np.asarray([b[column] for b in refs], dtype=float)
                    paired[column] = crossed_interval(x - y if kind == "diff" else 100.0 * (x - y) / y)
                entry[ref] = paired
            out.setdefault(policy, {})[backend] = entry
    return out


#: Overrides that make a run another seed of its group (the seed), or change nothing it computes (how it
#: runs: resuming, progress bars, where files go): never a group of their own.
SEED_OVERRIDES = ("seed", "train.seeds", "resume", "progress", "figures", "evaluate", "train.num_threads")
OPERATIONAL_PREFIXES = ("hydra", "paths.", "logger")


def _hydra_file(run: Mapping[str, Any], name: str) -> Path | None:
    """``.hydra/<name>`` of ``run``'s folder, or of its parent (a ``train.seeds`` group's seed folder); None."""
    if "run_dir" not in run:
        return None
    folder = Path(run["run_dir"])
    for path in (folder / ".hydra" / name, folder.parent / ".hydra" / name):
        if path.is_file():
            return path
    return None


def _run_overrides(run: Mapping[str, Any]) -> dict[str, str]:
    """The Hydra command-line overrides of ``run`` (``.hydra/overrides.yaml``), less the seed and the
    operational ones; {} without one."""
    from omegaconf import OmegaConf

    path = _hydra_file(run, "overrides.yaml")
    out: dict[str, str] = {}
    for item in (OmegaConf.to_container(OmegaConf.load(path)) or []) if path is not None else []:
        key, _, value = str(item).partition("=")
        key = key.lstrip("+~")
        if key not in SEED_OVERRIDES and not key.startswith(OPERATIONAL_PREFIXES):
            out[key] = value
    return out


def _resolved(run: Mapping[str, Any], key: str, overrides: Mapping[str, str]) -> Any:
    """The value ``key`` took in ``run`` (its ``.hydra/config.yaml``; a group override's whole node), else
    the override's text (a run folder without its config)."""
    from omegaconf import OmegaConf

    path = _hydra_file(run, "config.yaml")
    if path is not None:
        node = OmegaConf.select(OmegaConf.load(path), key, default=None)
        value = OmegaConf.to_container(node, resolve=False) if OmegaConf.is_config(node) else node
        return repr(value)
    return overrides.get(key)


def _group_names(runs: Sequence[Mapping[str, Any]]) -> list[str]:
    """Each run's group: :func:`_group_name`, plus every override that differs among the runs of that name;
    a ``ValueError`` when two runs of one group have the same seed (they differ in a setting not shown)."""
    base = [_group_name(r) for r in runs]
    overrides = [_run_overrides(r) for r in runs]
    peers: dict[str, list[tuple[Mapping[str, Any], dict[str, str]]]] = defaultdict(list)
    for name, run, o in zip(base, runs, overrides):
        peers[name].append((run, o))
    labels: dict[str, dict[str, dict[Any, str]]] = {}  # base name -> varying key -> resolved value -> its label
    for name, group in peers.items():
        labels[name] = {}
        for k in sorted({k for _, o in group for k in o}):
            values = [_resolved(r, k, o) for r, o in group]
            if len(set(values)) > 1:  # the overridden settings whose resolved value differs among its runs
                text = {v: o[k] for v, (_, o) in zip(values, group) if k in o}  # a value's override text, if any
                labels[name][k] = {v: text.get(v, "(default)") for v in values}
    names = [
        ", ".join([name, *(f"{k}={by[_resolved(r, k, o)]}" for k, by in labels[name].items())])
        for name, r, o in zip(base, runs, overrides)
    ]
    seen: dict[tuple[str, Any], str] = {}
    for run, name in zip(runs, names):
        key = (name, run.get("seed"))
        if key in seen:
            raise ValueError(
                f"{seen[key]} and {run.get('run_dir', '?')} are both seed {run.get('seed')} of group '{name}': they "
                "differ in a setting the group does not show; summarize them apart (one folder each)"
            )
        seen[key] = str(run.get("run_dir", "?"))
    return names


def summarize_runs(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """``{group: {"seeds": [...], "policies": {policy: {backend: {metric: {mean, ci95, n, values}}}},
    "paired": paired_statistics(...), "test_seasons": [...]}}``."""
    values: dict[str, dict[str, dict[str, dict[str, list[float]]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    )
    members: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for run, group in zip(runs, _group_names(runs)):
        members[group].append(run)
        for policy, per in run["policies"].items():
            for backend, row in per.items():
                for metric, value in row.items():  # every metric (the table shows METRIC_COLUMNS)
                    if isinstance(value, (int, float)):
                        values[group][policy][backend][metric].append(float(value))
    out: dict[str, Any] = {}
    for group, per_policy in values.items():
        first = members[group][0]
        agent = first.get("agent") if isinstance(first.get("agent"), Mapping) else {}
        setting = {k: first.get(k) for k in ("reward", "plant", "tariff", "headline_metric")}
        label = agent_label(str(agent.get("action_mode", "")), str(agent.get("algorithm", "dqn"))) if agent else None
        seeds = [r.get("seed") for r in members[group]]
        out[group] = {"seeds": seeds, "setting": {"agent": label, **setting}, "policies": {}}
        if all("per_season" in r for r in members[group]):
            out[group]["paired"] = paired_statistics(members[group])
            out[group]["test_seasons"] = list(first.get("evaluation", {}).get("seeds") or [])
        for policy, per_backend in per_policy.items():
            for backend, per_metric in per_backend.items():
                stats = {metric: _over_seeds(xs) for metric, xs in per_metric.items()}
                out[group]["policies"].setdefault(policy, {})[backend] = stats
    return out


def _over_seeds(xs: list[float]) -> dict[str, Any]:
    """Mean and 95 % Student-t half-width of ``xs`` (0 with one value)."""
    n, mean = len(xs), sum(xs) / len(xs)
    sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1)) if n > 1 else 0.0
    ci = t_quantile_975(n - 1) * sd / math.sqrt(n) if n > 1 else 0.0
    return {"mean": mean, "ci95": ci, "n": n, "values": xs}


def summary_markdown(summary: Mapping[str, Any], labels: Mapping[str, str] | None = None) -> str:
    """One table per (group, backend): mean +- 95 % half-width over seeds."""
    labels = policy_labels(labels)
    lines: list[str] = []
    for group, data in summary.items():
        for backend in ordered_backends(data["policies"].values()):
            lines += [f"### {group}: {backend} (mean +- 95 % CI over seeds {data['seeds']})", "", *table_header(("n",))]
            for policy, per in data["policies"].items():
                if backend not in per:
                    continue
                cells = []
                for m, (_, d) in METRIC_COLUMNS.items():
                    s = per[backend].get(m)
                    if s is None:
                        cells.append("")
                    else:
                        cells.append("n/a" if math.isnan(s["mean"]) else f"{s['mean']:.{d}f} +- {s['ci95']:.{d}f}")
                n = max(s["n"] for s in per[backend].values())
                lines.append(f"| {labels.get(policy, policy)} | " + " | ".join(cells) + f" | {n} |")
            lines.append("")
            lines += _paired_markdown(data, backend, labels)
    return "\n".join(lines)


def _paired_markdown(data: Mapping[str, Any], backend: str, labels: Mapping[str, str]) -> list[str]:
    """The paired table of one group and backend: per policy, against the curve's frontier and each reference
    (the columns no row fills left out)."""
    paired = data.get("paired") or {}
    rows = []
    for policy, per in paired.items():
        entry = per.get(backend) or {}
        for against in ("frontier", *PAIRED_REFERENCES):
            stats = entry.get(against)
            if not stats:
                continue
            cells = []
            for column, (_, digits, _) in PAIRED_COLUMNS.items():
                s = stats.get(column)
                if s is None:
                    cells.append("")
                elif s["n_seasons"] == 0:  # every season's policy lies beyond the frontier's reach
                    cells.append("off the frontier")
                else:
                    dropped = f" ({s['dropped_seasons']} seasons off the frontier)" if s["dropped_seasons"] else ""
                    cells.append(f"{s['mean']:+.{digits}f} +- {s['ci95']:.{digits}f}{dropped}")
            n = max((s["n_seeds"] for s in stats.values()), default=0)
            seasons = max((s["n_seasons"] for s in stats.values()), default=0)
            vs = "the curve's frontier" if against == "frontier" else labels.get(against, against)
            rows.append((labels.get(policy, policy), vs, cells, f"{n} x {seasons}"))
    if not rows:
        return []
    shown = [k for k in range(len(PAIRED_COLUMNS)) if any(cells[k] for _, _, cells, _ in rows)]
    heads = [head for head, _, _ in PAIRED_COLUMNS.values()]
    return [
        f"Paired, {backend}: mean over training seeds x test seasons, +- 95 % CI with both variances "
        "(crossed two-way ANOVA, Satterthwaite df)",
        "",
        "| | vs | " + " | ".join(heads[k] for k in shown) + " | seeds x seasons |",
        "|---|---|" + "---|" * len(shown) + "---|",
        *(f"| {p} | {vs} | " + " | ".join(cells[k] for k in shown) + f" | {n} |" for p, vs, cells, n in rows),
        "",
    ]


def summarize_sweep(sweep_dir: str | os.PathLike, write: bool = True) -> tuple[dict[str, Any], str]:
    """Summary and its markdown for ``sweep_dir``; writes ``summary.json`` / ``summary.md`` there."""
    from torchdh.utils.io import atomic_write_json, atomic_write_text

    runs = collect_runs(sweep_dir)
    summary = summarize_runs(runs)
    text = summary_markdown(summary)
    if write:
        atomic_write_json(Path(sweep_dir) / "summary.json", summary)
        atomic_write_text(Path(sweep_dir) / "summary.md", text)
        write_frontier_figures(runs, summary, Path(sweep_dir))
    return summary, text


def write_frontier_figures(runs: Sequence[Mapping[str, Any]], summary: Mapping[str, Any], out_dir: Path) -> list[Path]:
    """``frontier_<k>_<backend>.png`` per group (k in summary order) with a frontier: the curve's frontier of
    its first run, each policy at its mean over seeds with the seeds' 95 % half-widths as error bars."""
    from torchdh.reports.figures import plot_frontier, save_figure

    labels = policy_labels()
    written = []
    names = _group_names(runs)
    for k, (group, data) in enumerate(summary.items()):
        first = next(r for r, name in zip(runs, names) if name == group)
        resource = first.get("headline_metric", "energy_kwh")
        for backend, frontier in (first.get("frontier") or {}).items():
            if resource not in frontier:
                continue
            points = {}
            for policy, per in data["policies"].items():
                row = per.get(backend, {})
                if "mean_error" in row and resource in row:
                    x, y = row["mean_error"], row[resource]
                    points[labels.get(policy, policy)] = (x["mean"], y["mean"], x["ci95"], y["ci95"])
            title = f"{group}: {backend}, seeds {data['seeds']}"
            path = out_dir / f"frontier_{k}_{backend}.png"
            written.append(save_figure(plot_frontier(frontier, points, resource, title), path, dpi=120))
    return written
