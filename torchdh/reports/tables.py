"""Labels and Markdown tables of evaluation results in the paper's Table 1 layout.

The one place for how results are named in reports: the policy labels, the agents' labels by action mode,
the metric columns (heading, digits) and the order of the backends; ``results_table`` (one run: evaluate.py,
train.py), the README's headline table of a sweep summary (:mod:`torchdh.reports.summary`).
"""

from __future__ import annotations

import math
import os
from collections import defaultdict
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from torchdh.utils.io import atomic_write_text

__all__ = [
    "AGENT_LABELS", "BACKEND_ORDER", "METRIC_COLUMNS", "POLICY_LABELS", "README_TABLE_MARKERS", "agent_label",
    "headline_table", "ordered_backends", "policy_labels", "results_table", "table_header", "write_readme_table",
]  # fmt: skip

#: Table label of each policy name of results.json.
POLICY_LABELS = {
    "water_curve": "Baseline (water curve)",
    "pid": "PID",
    "design_curve": "Design curve (operators)",
    "mpc": "MPC (surrogate)",
    "mpc_oracle": "MPC oracle (building, true weather)",
    "agent": "Agent",
}
#: The paper's names of the two agents, by action mode.
AGENT_LABELS = {"incremental": "Agent 1 (incremental)", "residual": "Agent 2 (residual)"}
#: Metric key of results.json -> (column heading, digits shown), in column order.
METRIC_COLUMNS = {
    "mae": ("MAE Tin (C)", 3),
    "std": ("std Tin (C)", 3),
    "energy_gain_pct": ("Energy gain (%)", 2),
    "co2_saved_g_m2": ("CO2 saved (g/m2)", 0),
    "energy_kwh": ("Energy (kWh)", 0),
    "discomfort_kh": ("Discomfort (K h/zone)", 1),
    "supply_change": ("mean abs dTs (K/h)", 2),
}
#: Backends in table order (the detailed building first); others follow.
BACKEND_ORDER = ("physics", "surrogate")


def agent_label(action_mode: str, algorithm: str = "dqn") -> str:
    """The paper's label of the DQN agent of ``action_mode`` (e.g. "Agent 2 (residual)"); a
    continuous agent's is its algorithm's ("TD3 (residual)")."""
    if algorithm != "dqn":
        return f"{algorithm.upper()} ({action_mode})"
    return AGENT_LABELS.get(action_mode, f"Agent ({action_mode})")


def policy_labels(overrides: Mapping[str, str] | None = None) -> dict[str, str]:
    """:data:`POLICY_LABELS` with ``overrides`` (e.g. ``{"agent": agent_label(mode)}``) on top."""
    return {**POLICY_LABELS, **(overrides or {})}


def sort_backends(names: Iterable[str]) -> list[str]:
    """``names`` in :data:`BACKEND_ORDER` (the detailed building first), unknown ones after."""
    return sorted(names, key=lambda b: BACKEND_ORDER.index(b) if b in BACKEND_ORDER else len(BACKEND_ORDER))


def ordered_backends(per_policy: Iterable[Mapping[str, Any]]) -> list[str]:
    """The backends named in ``{backend: ...}`` mappings, in :data:`BACKEND_ORDER`."""
    return sort_backends({b for per in per_policy for b in per})


def table_header(extra: tuple[str, ...] = ()) -> list[str]:
    """The two header lines of a Markdown table of :data:`METRIC_COLUMNS` (then ``extra`` columns)."""
    heads = [head for head, _ in METRIC_COLUMNS.values()] + list(extra)
    return ["| | " + " | ".join(heads) + " |", "|---|" + "---|" * len(heads)]


def number(value: float, digits: int) -> str:
    """``value`` with ``digits`` decimals, or ``n/a`` for a metric that does not apply (NaN)."""
    return "n/a" if math.isnan(value) else f"{value:.{digits}f}"


def results_table(results: Mapping[str, Any], labels: Mapping[str, str] | None = None) -> str:
    """Markdown tables in Table 1's layout (one per backend), physics first."""
    labels = policy_labels(labels)
    ev = results.get("evaluation", {})
    seeds = ev.get("seeds") or [ev.get("seed", "?")]
    seasons = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {seeds[0]}..{seeds[-1]} (mean of {len(seeds)} seasons)"
    lines = []
    for backend in ordered_backends(results["policies"].values()):
        what = "detailed building (physics)" if backend == "physics" else "LSTM surrogate"
        lines += [f"### {ev.get('city', 'test city')}, {seasons}: evaluated on the {what}", "", *table_header()]
        for name, per in results["policies"].items():
            if backend in per:
                # n/a: a metric that does not apply (CO2 saved off district heat) or that a results.json predates
                row = per[backend]
                cells = [number(row.get(key, float("nan")), digits) for key, (_, digits) in METRIC_COLUMNS.items()]
                lines.append(f"| {labels.get(name, name)} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


#: The lines around the README's headline table; ``python summarize.py DIR --readme README.md`` rewrites the rest.
README_TABLE_MARKERS = ("<!-- headline-table:begin -->", "<!-- headline-table:end -->")
#: The baselines the headline table shows, in row order, when a group evaluated them.
HEADLINE_BASELINES = ("water_curve", "pid", "mpc", "mpc_oracle")
#: Headline columns: heading -> (where the value is: a metric over seeds, or a paired entry, key, digits).
HEADLINE_COLUMNS = {
    "MAE Tin (C)": ("metric", "mae", 3),
    "std Tin (C)": ("metric", "std", 3),
    "discomfort (K h/zone)": ("metric", "discomfort_kh", 1),
    "saved at equal mean Tin (%)": ("frontier", "saving_equal_comfort_pct", 2),
    "d MAE vs PID (K)": ("pid", "mae", 3),
    "heat (kWh)": ("metric", "energy_kwh", 0),
    "cost (CNY)": ("metric", "cost", 0),
}


def _headline_cell(stat: Mapping[str, Any] | None, digits: int, signed: bool) -> str:
    """``mean +- ci95`` (the mean alone when the interval is 0: a deterministic baseline); "" when missing."""
    if stat is None:
        return ""
    if stat.get("n_seasons", 1) == 0:
        return "off the frontier"
    mean = f"{stat['mean']:+,.{digits}f}" if signed else f"{stat['mean']:,.{digits}f}"
    return mean if not stat["ci95"] else f"{mean} +- {stat['ci95']:,.{digits}f}"


def headline_table(summary: Mapping[str, Any], backend: str = "physics") -> str:
    """The README's headline table (Table 1 extended) from a sweep summary (:func:`summarize_runs`): one table
    per setting (reward, plant, tariff), district heat first, the baselines of its first group then each
    group's agent on ``backend``; mean +- 95 % over seeds, the paired columns over seeds x test seasons."""
    settings: dict[tuple, list[tuple[str, Mapping[str, Any]]]] = defaultdict(list)
    for group, data in summary.items():
        s = data.get("setting") or {}
        settings[(s.get("reward"), s.get("plant"), s.get("tariff"), s.get("headline_metric"))].append((group, data))
    labels = policy_labels()
    heads = list(HEADLINE_COLUMNS)
    lines: list[str] = []
    for (reward, plant, tariff, headline), groups in sorted(
        settings.items(), key=lambda item: (item[0][1] != "district_heat", str(item[0][1]), str(item[0][0]))
    ):
        first = groups[0][1]
        seasons = len(first.get("test_seasons") or [])
        saved = "heat" if headline == "energy_kwh" else "cost"
        lines += [
            f"**{plant}, {tariff} tariff, reward={reward}** ({backend}, {seasons} test seasons; saved: {saved})",
            "",
            "| | " + " | ".join(heads) + " | seeds |",
            "|---|" + "---|" * (len(heads) + 1),
        ]
        rows = [(labels.get(p, p), first, p) for p in HEADLINE_BASELINES if backend in first["policies"].get(p, {})]
        rows += [((data.get("setting") or {}).get("agent") or group, data, "agent") for group, data in groups]
        for label, data, policy in rows:
            if backend not in data["policies"].get(policy, {}):
                continue
            stats = data["policies"][policy][backend]
            paired = (data.get("paired") or {}).get(policy, {}).get(backend, {})
            cells = []
            for kind, key, digits in HEADLINE_COLUMNS.values():
                stat = stats.get(key) if kind == "metric" else (paired.get(kind) or {}).get(key)
                cells.append(_headline_cell(stat, digits, signed=kind != "metric"))
            lines.append(f"| {label} | " + " | ".join(cells) + f" | {stats['mae']['n'] if 'mae' in stats else ''} |")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def write_readme_table(summary: Mapping[str, Any], readme: str | os.PathLike, note: str = "") -> str:
    """Replace what lies between :data:`README_TABLE_MARKERS` in ``readme`` by :func:`headline_table` (and
    ``note``); the new block. A ``ValueError`` unless each marker is there once, begin before end."""
    path = Path(readme)
    text = path.read_text()
    begin, end = README_TABLE_MARKERS
    if text.count(begin) != 1 or text.count(end) != 1 or text.index(begin) > text.index(end):
        raise ValueError(f"{path} must hold the lines {begin} and {end} once each, in that order: add them")
    block = headline_table(summary) + (f"\n{note}\n" if note else "")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    atomic_write_text(path, f"{head}{begin}\n{block}{end}{tail}")
    return block
