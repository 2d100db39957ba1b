"""Markdown tables of evaluation results in the paper's Table 1 layout (evaluate.py, train.py)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["POLICY_LABELS", "results_table"]

POLICY_LABELS = {"water_curve": "Baseline (water curve)", "pid": "PID", "agent": "Agent"}


def results_table(results: Mapping[str, Any], labels: Mapping[str, str] | None = None) -> str:
    """Markdown tables in Table 1's layout (one per backend), physics first."""
    labels = {**POLICY_LABELS, **(labels or {})}
    order = ("physics", "surrogate")
    backends = sorted({b for per in results["policies"].values() for b in per}, key=lambda b: order.index(b) if b in order else 9)
    ev = results.get("evaluation", {})
    seeds = ev.get("seeds") or [ev.get("seed", "?")]
    seasons = f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {seeds[0]}..{seeds[-1]} (mean of {len(seeds)} seasons)"
    lines = []
    for backend in backends:
        what = "detailed building (physics)" if backend == "physics" else "LSTM surrogate"
        lines += [
            f"### {ev.get('city', 'test city')}, {seasons}: evaluated on the {what}",
            "",
            "| | MAE Tin (C) | std Tin (C) | Energy gain (%) | CO2 saved (g/m2) | Energy (kWh) | Discomfort (K h/zone) |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, per in results["policies"].items():
            if backend in per:
                r = per[backend]
                lines.append(
                    f"| {labels.get(name, name)} | {r['mae']:.3f} | {r['std']:.3f} | {r['energy_gain_pct']:.2f} | "
                    f"{r['co2_saved_g_m2']:.0f} | {r['energy_kwh']:.0f} | {r['discomfort_kh']:.1f} |"
                )
        lines.append("")
    return "\n".join(lines)
