"""Summarise a sweep: mean and 95 % interval across seeds, per policy (``python summarize.py DIR``).

Reads every ``results.json`` under the sweep folder (one per run, as ``train.py`` writes
them), groups the runs by (agent, reward, building) and reports, for each policy and
backend, the mean of each metric over the seeds and the half-width of its 95 % Student-t
confidence interval (``t_{0.975, n-1} s / sqrt(n)``; 0 with a single seed).
"""

from __future__ import annotations

import json
import math
import os
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from torchdh.reports.tables import METRIC_COLUMNS, ordered_backends, policy_labels, table_header

__all__ = ["collect_runs", "summarize_runs", "summary_markdown", "summarize_sweep", "t_quantile_975"]

#: The metrics summarised, in column order (torchdh.reports.tables.METRIC_COLUMNS).
METRICS = tuple(METRIC_COLUMNS)


def t_quantile_975(dof: int) -> float:
    """The 97.5 % quantile of Student's t with ``dof`` degrees of freedom."""
    from scipy.stats import t

    return float(t.ppf(0.975, dof))


def collect_runs(sweep_dir: str | os.PathLike) -> list[dict[str, Any]]:
    """Every run's ``results.json`` under ``sweep_dir`` (with ``run_dir`` added), sorted by path."""
    runs = []
    for path in sorted(Path(sweep_dir).rglob("results.json")):
        data = json.loads(path.read_text())
        if "policies" not in data:
            continue
        data["run_dir"] = str(path.parent)
        runs.append(data)
    if not runs:
        raise FileNotFoundError(f"no results.json with evaluated policies under {sweep_dir}")
    return runs


def _group_name(run: Mapping[str, Any]) -> str:
    agent = run.get("agent", {})
    name = agent.get("name", agent.get("action_mode", "agent")) if isinstance(agent, Mapping) else str(agent)
    parts = [str(name), f"reward={run.get('reward', '?')}"]
    if run.get("building"):
        parts.append(f"building={run['building']}")
    return ", ".join(parts)


def summarize_runs(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """``{group: {"seeds": [...], "policies": {policy: {backend: {metric: {mean, ci95, n, values}}}}}}``."""
    values: dict[str, dict[str, dict[str, dict[str, list[float]]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    )
    seeds: dict[str, list[Any]] = defaultdict(list)
    for run in runs:
        group = _group_name(run)
        seeds[group].append(run.get("seed"))
        for policy, per in run["policies"].items():
            for backend, row in per.items():
                for metric in METRICS:
                    if metric in row:
                        values[group][policy][backend][metric].append(float(row[metric]))
    out: dict[str, Any] = {}
    for group, per_policy in values.items():
        out[group] = {"seeds": seeds[group], "policies": {}}
        for policy, per_backend in per_policy.items():
            for backend, per_metric in per_backend.items():
                for metric, xs in per_metric.items():
                    n = len(xs)
                    mean = sum(xs) / n
                    if n > 1:
                        sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1))
                        ci = t_quantile_975(n - 1) * sd / math.sqrt(n)
                    else:
                        ci = 0.0
                    out[group]["policies"].setdefault(policy, {}).setdefault(backend, {})[metric] = {
                        "mean": mean,
                        "ci95": ci,
                        "n": n,
                        "values": xs,
                    }
    return out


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
                    cells.append("" if s is None else f"{s['mean']:.{d}f} +- {s['ci95']:.{d}f}")
                n = max(s["n"] for s in per[backend].values())
                lines.append(f"| {labels.get(policy, policy)} | " + " | ".join(cells) + f" | {n} |")
            lines.append("")
    return "\n".join(lines)


def summarize_sweep(sweep_dir: str | os.PathLike, write: bool = True) -> tuple[dict[str, Any], str]:
    """Summary and its markdown for ``sweep_dir``; writes ``summary.json`` / ``summary.md`` there."""
    from torchdh.utils.io import atomic_write_json, atomic_write_text

    summary = summarize_runs(collect_runs(sweep_dir))
    text = summary_markdown(summary)
    if write:
        atomic_write_json(Path(sweep_dir) / "summary.json", summary)
        atomic_write_text(Path(sweep_dir) / "summary.md", text)
    return summary, text
