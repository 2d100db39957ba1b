"""Reporting of a training run: results.md (Table 1's layout) and the PNG figures.

Figures (matplotlib, Agg), read from the evaluation's ``rollouts/NAME-BACKEND.pt`` series
and the training log:

- ``fig_supply_vs_outdoor.png``: Ts vs To of the agent and the water curve (paper, Fig. 2/5 left);
- ``fig_indoor_<backend>.png``: Tin of every apartment over the test season with the target
  band, one panel per policy (paper, Fig. 2/5 right);
- ``fig_training_reward.png``: the reward of every training episode (paper, Fig. 4);
- ``fig_test_seasons.png``: MAE and energy gain per test season (``evaluation.num_seasons`` > 1).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from torchdh.tables import POLICY_LABELS, results_table

__all__ = ["POLICY_LABELS", "results_table", "write_figures", "agent_label"]

_AGENT_NAMES = {"incremental": "Agent 1 (incremental)", "residual": "Agent 2 (residual)"}


def agent_label(action_mode: str) -> str:
    return _AGENT_NAMES.get(action_mode, f"Agent ({action_mode})")


def _load_series(run_dir: Path, name: str, backend: str) -> dict[str, torch.Tensor] | None:
    path = run_dir / "rollouts" / f"{name}-{backend}.pt"
    return torch.load(path, weights_only=False) if path.exists() else None


def write_figures(run_dir: str | os.PathLike, log_rows: Sequence[Mapping[str, float]], *,
                  policies: Sequence[str] = ("agent", "water_curve", "pid"), backends: Sequence[str] = ("physics", "surrogate"),
                  labels: Mapping[str, str] | None = None, comfort_band: tuple[float, float] = (1.0, 1.0),
                  results: Mapping[str, Any] | None = None) -> list[Path]:
    """Write the PNG figures into ``run_dir``; returns their paths.

    The trajectories are the first test season's (``rollouts/``); with ``results`` holding
    several test seasons (``per_season``), ``fig_test_seasons.png`` shows MAE and energy gain
    season by season on the detailed building.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    labels = {**POLICY_LABELS, **(labels or {})}
    written: list[Path] = []
    # training reward per episode
    if log_rows:
        fig, ax = plt.subplots(figsize=(6, 3.5))
        episodes = [r["episode"] for r in log_rows]
        rewards = [r["reward"] for r in log_rows]
        ax.plot(episodes, rewards, ".", ms=3, alpha=0.6, label="episode")
        window = max(1, len(rewards) // 20)
        if window > 1:
            smooth = torch.tensor(rewards).unfold(0, window, 1).mean(-1)
            ax.plot(episodes[window - 1:], smooth.tolist(), "-", lw=1.5, label=f"mean of {window}")
        ax.set_xlabel("training episode")
        ax.set_ylabel("episode reward (K h)")
        ax.set_title("Training reward")
        ax.legend()
        fig.tight_layout()
        written.append(run_dir / "fig_training_reward.png")
        fig.savefig(written[-1], dpi=120)
        plt.close(fig)
    # Ts vs To (first backend that has the agent's rollout)
    for backend in backends:
        series = {p: _load_series(run_dir, p, backend) for p in policies}
        series = {p: s for p, s in series.items() if s is not None}
        if not series:
            continue
        fig, ax = plt.subplots(figsize=(5, 4))
        for p in ("agent", "water_curve"):
            if p in series:
                s = series[p]
                ax.plot(s["outdoor_temp"], s["supply_temp"], ".", ms=2, alpha=0.5, label=labels.get(p, p))
        ax.set_xlabel("outdoor temperature To (C)")
        ax.set_ylabel("supply temperature Ts (C)")
        ax.set_title(f"Control strategy ({backend})")
        ax.legend(markerscale=4)
        fig.tight_layout()
        written.append(run_dir / f"fig_supply_vs_outdoor_{backend}.png")
        fig.savefig(written[-1], dpi=120)
        plt.close(fig)
        # Tin trajectories, one panel per policy
        names = list(series)
        fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.6 * len(names)), sharex=True, squeeze=False)
        for ax, p in zip(axes[:, 0], names):
            s = series[p]
            hours = torch.arange(s["indoor_temp"].shape[0])
            ax.plot(hours, s["indoor_temp"], lw=0.5)
            target = s["target_temp"]
            ax.fill_between(hours, target - comfort_band[0], target + comfort_band[1], color="grey", alpha=0.2, lw=0)
            ax.plot(hours, target, "k--", lw=0.8)
            ax.set_ylabel("Tin (C)")
            ax.set_title(labels.get(p, p), fontsize=9)
        axes[-1, 0].set_xlabel("hour of the test season")
        fig.tight_layout()
        written.append(run_dir / f"fig_indoor_{backend}.png")
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    per_season = (results or {}).get("per_season") or {}
    seeds = ((results or {}).get("evaluation") or {}).get("seeds") or []
    backend = next((b for b in backends if any(b in per for per in per_season.values())), None)
    if len(seeds) > 1 and backend is not None:
        names = [p for p in policies if backend in per_season.get(p, {})]
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
        width = 0.8 / max(1, len(names))
        for k, p in enumerate(names):
            rows = per_season[p][backend]
            xs = [i + (k - (len(names) - 1) / 2) * width for i in range(len(seeds))]
            axes[0].bar(xs, rows["mae"], width, label=labels.get(p, p))
            axes[1].bar(xs, rows["energy_gain_pct"], width, label=labels.get(p, p))
        for ax, ylabel in zip(axes, ("MAE Tin (C)", "energy gain vs water curve (%)")):
            ax.set_xticks(range(len(seeds)), [str(s) for s in seeds], rotation=20, fontsize=7)
            ax.set_xlabel("test season (weather seed)")
            ax.set_ylabel(ylabel)
        axes[1].axhline(0.0, color="k", lw=0.8)
        axes[0].legend(fontsize=8)
        fig.suptitle(f"Test seasons, {backend}", fontsize=10)
        fig.tight_layout()
        written.append(run_dir / "fig_test_seasons.png")
        fig.savefig(written[-1], dpi=120)
        plt.close(fig)
    return written
