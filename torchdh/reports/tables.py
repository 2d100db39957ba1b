"""Labels and Markdown tables of evaluation results in the paper's Table 1 layout.

The one place for how results are named in reports: the policy labels, the agents' labels
by action mode, the metric columns (heading, digits) and the order of the backends.
``results_table`` (one run: evaluate.py, train.py) and :mod:`torchdh.reports.summary` (a sweep)
both read them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

__all__ = [
    "AGENT_LABELS",
    "BACKEND_ORDER",
    "METRIC_COLUMNS",
    "POLICY_LABELS",
    "agent_label",
    "ordered_backends",
    "policy_labels",
    "results_table",
    "table_header",
]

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
                # a results.json written before a metric existed shows nan in its column
                row = per[backend]
                cells = [f"{row.get(key, float('nan')):.{digits}f}" for key, (_, digits) in METRIC_COLUMNS.items()]
                lines.append(f"| {labels.get(name, name)} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)
