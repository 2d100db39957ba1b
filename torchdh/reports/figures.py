"""Figures of a run (matplotlib, Agg), written into the run folder by ``train.py`` and ``evaluate.py``.

From the evaluation's ``rollouts/NAME-BACKEND.pt`` (the first test season), its results and the training
log: ``fig_training_reward.png`` (paper, Fig. 4); per backend ``fig_supply_vs_outdoor_<backend>.png`` (Fig.
2/5 left), ``fig_supply_by_hour_<backend>.png``, ``fig_indoor_<backend>.png`` (Fig. 2/5 right),
``fig_frontier_<backend>.png`` (the policies over the water curve's frontier) and, on a district network,
``fig_network_<backend>.png``; ``fig_test_seasons.png`` with several test seasons.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from torchdh.reports.tables import policy_labels, sort_backends

__all__ = ["network_layout", "plot_frontier", "plot_network", "save_figure", "write_figures"]


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path, dpi: int) -> Path:
    """Lay ``fig`` out, write it to ``path`` and close it."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    _pyplot().close(fig)
    return path


def _load_rollouts(run_dir: Path, policies: Sequence[str], backend: str) -> dict[str, dict[str, torch.Tensor]]:
    """``{policy: series}`` of the policies with a ``rollouts/POLICY-BACKEND.pt`` file, in ``policies`` order."""
    paths = {p: run_dir / "rollouts" / f"{p}-{backend}.pt" for p in policies}
    return {p: torch.load(path, weights_only=False) for p, path in paths.items() if path.exists()}


def _plot_training_reward(log_rows: Sequence[Mapping[str, float]], unit: str = "K h") -> Any:
    """Reward per training episode (``unit``), with its running mean over 1/20 of the episodes."""
    fig, ax = _pyplot().subplots(figsize=(6, 3.5))
    episodes = [r["episode"] for r in log_rows]
    rewards = [r["reward"] for r in log_rows]
    ax.plot(episodes, rewards, ".", ms=3, alpha=0.6, label="episode")
    window = max(1, len(rewards) // 20)
    if window > 1:
        smooth = torch.tensor(rewards).unfold(0, window, 1).mean(-1)
        ax.plot(episodes[window - 1 :], smooth.tolist(), "-", lw=1.5, label=f"mean of {window}")
    ax.set_xlabel("training episode")
    ax.set_ylabel(f"episode reward ({unit})")
    ax.set_title("Training reward")
    ax.legend()
    return fig


def _plot_supply_vs_outdoor(
    series: Mapping[str, Mapping[str, torch.Tensor]], backend: str, labels: Mapping[str, str]
) -> Any:
    """Ts vs To (C) of every policy in ``series`` on one backend (the water curve drawn last, on top)."""
    fig, ax = _pyplot().subplots(figsize=(5, 4))
    for p in sorted(series, key=lambda name: name == "water_curve"):
        s = series[p]
        ax.plot(s["outdoor_temp"], s["supply_temp"], ".", ms=2, alpha=0.4, label=labels.get(p, p))
    ax.set_xlabel("outdoor temperature To (C)")
    ax.set_ylabel("supply temperature Ts (C)")
    ax.set_title(f"Control strategy ({backend})")
    ax.legend(markerscale=4)
    return fig


def _plot_supply_by_hour(
    series: Mapping[str, Mapping[str, torch.Tensor]], backend: str, labels: Mapping[str, str]
) -> Any:
    """Mean supply temperature (C) by clock hour of every policy: where in the day each one puts its heat."""
    fig, ax = _pyplot().subplots(figsize=(6, 3.6))
    for p, s in series.items():
        hour = s["hour_of_day"].long() % 24
        total = torch.zeros(24, dtype=torch.float64).index_add_(0, hour, s["supply_temp"].double())
        count = torch.bincount(hour, minlength=24).clamp(min=1)
        ax.plot(range(24), (total / count).tolist(), marker=".", label=labels.get(p, p))
    ax.set_xlabel("clock hour (start)")
    ax.set_ylabel("mean supply temperature Ts (C)")
    ax.set_xticks(range(0, 24, 3))
    ax.set_title(f"Supply temperature by hour of day ({backend}, first test season)")
    ax.legend(fontsize=8)
    return fig


def _plot_indoor(
    series: Mapping[str, Mapping[str, torch.Tensor]], labels: Mapping[str, str], comfort_band: tuple[float, float]
) -> Any:
    """Tin (C) of every apartment hour by hour with the target and its comfort band, one panel per policy."""
    names = list(series)
    fig, axes = _pyplot().subplots(len(names), 1, figsize=(8, 2.6 * len(names)), sharex=True, squeeze=False)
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
    return fig


def network_layout(building: Mapping[str, Any]) -> Any:
    """The district network's layout when the physics model of ``building`` (the config node) is a network, else
    None (what :func:`write_figures` draws ``fig_network`` from)."""
    from torchdh.envs import make_backend
    from torchdh.utils.io import to_plain

    return getattr(make_backend(to_plain(building), "physics").model, "layout", None)


def plot_network(layout: Any, series: Mapping[str, Mapping[str, torch.Tensor]], labels: Mapping[str, str]) -> Any:
    """The network (pipe width by diameter, the plant a black square), each building coloured by its mean indoor
    error (K), one row per policy, and a week of supply temperatures at the plant and the farthest substation."""
    plt = _pyplot()
    names = list(series)
    fig, axes = plt.subplots(
        len(names) + 1, 1, figsize=(10, 1.8 * len(names) + 3), gridspec_kw={"height_ratios": [1] * len(names) + [1.8]}
    )
    errors = {p: (s["indoor_temp"] - s["target_temp"][:, None]).mean(0) for p, s in series.items()}
    span = max(0.5, max(float(e.abs().max()) for e in errors.values()))
    x, y = layout.x.numpy(), layout.y.numpy()
    width = (layout.diameter / layout.diameter.max()).numpy() * 4.0 + 0.5
    nodes = layout.substation_node.numpy()
    for ax, p in zip(axes[:-1], names):
        for k, (a, b) in enumerate(zip(layout.pipe_from.tolist(), layout.pipe_to.tolist())):
            ax.plot([x[a], x[b]], [y[a], y[b]], color="0.6", lw=width[k], zorder=1)
        dots = ax.scatter(x[nodes], y[nodes], c=errors[p].numpy(), cmap="coolwarm", vmin=-span, vmax=span, s=40,
                          edgecolors="k", linewidths=0.4, zorder=2)  # fmt: skip
        ax.scatter(x[:1], y[:1], marker="s", s=70, color="k", zorder=3)
        ax.set_title(f"{labels.get(p, p)}: each building's mean Tin - target", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(dots, ax=ax, label="K", pad=0.01)
    ax = axes[-1]
    week = slice(0, 168)
    for p, s in series.items():
        line = ax.plot(s["supply_temp"][week], lw=1.0, label=f"{labels.get(p, p)}: plant")[0]
        if "farthest_supply_temp" in s:
            ax.plot(
                s["farthest_supply_temp"][week], lw=1.0, ls="--", color=line.get_color(), label="farthest substation"
            )
    ax.set_xlabel("hour of the test season")
    ax.set_ylabel("supply temperature (C)")
    ax.legend(fontsize=7, ncol=2)
    return fig


def _backend_figures(
    run_dir: Path,
    series: Mapping[str, Mapping[str, torch.Tensor]],
    backend: str,
    labels: Mapping[str, str],
    comfort_band: tuple[float, float],
    network: Any,
) -> list[Path]:
    """The figures of one backend's rollouts (none without rollouts)."""
    if not series:
        return []
    figures = {
        f"fig_supply_vs_outdoor_{backend}.png": (_plot_supply_vs_outdoor(series, backend, labels), 120),
        f"fig_indoor_{backend}.png": (_plot_indoor(series, labels, comfort_band), 110),
        f"fig_supply_by_hour_{backend}.png": (_plot_supply_by_hour(series, backend, labels), 120),
    }
    if network is not None:
        figures[f"fig_network_{backend}.png"] = (plot_network(network, series, labels), 110)
    return [save_figure(fig, run_dir / name, dpi=dpi) for name, (fig, dpi) in figures.items()]


def _season_backend(results: Mapping[str, Any] | None, backends: Sequence[str]) -> str | None:
    """The first of ``backends`` in table order with per-season results, when ``results`` holds several
    test seasons."""
    per_season = (results or {}).get("per_season") or {}
    seeds = ((results or {}).get("evaluation") or {}).get("seeds") or []
    if len(seeds) < 2:
        return None
    return next((b for b in sort_backends(backends) if any(b in per for per in per_season.values())), None)


def _plot_test_seasons(
    results: Mapping[str, Any], policies: Sequence[str], backend: str, labels: Mapping[str, str]
) -> Any:
    """Bars of MAE (C) and energy gain (%) per policy, test season by test season."""
    per_season = results["per_season"]
    seeds = results["evaluation"]["seeds"]
    names = [p for p in policies if backend in per_season.get(p, {})]
    fig, axes = _pyplot().subplots(1, 2, figsize=(10, 3.6))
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
    return fig


#: Axis label of each resource a frontier figure can show.
_RESOURCE_LABELS = {
    "energy_kwh": "heat delivered (kWh per season)",
    "final_energy_kwh": "final energy bought (kWh per season)",
    "cost": "cost (currency per season)",
    "co2_kg": "CO2 (kg per season)",
}


def plot_frontier(
    frontier: Mapping[str, Sequence[Any]],
    points: Mapping[str, tuple[float, float, float, float]],
    resource: str,
    title: str,
) -> Any:
    """The curve's frontier (``results["frontier"][backend]``, season means per shift) and the policies
    (``points``: label -> (mean error K, resource, half-width of each, 0 for none)) on the (mean Tin - target,
    ``resource``) plane."""
    import numpy as np

    fig, ax = _pyplot().subplots(figsize=(6.4, 4.4))
    x = np.asarray(frontier["mean_error"], dtype=float).mean(axis=1)
    y = np.asarray(frontier[resource], dtype=float).mean(axis=1)
    ax.plot(x, y, "-", color="0.5", lw=1.2, zorder=1, label="water curve shifted in level")
    for shift, xs, ys in zip(frontier["shifts"], x, y):
        ax.plot(xs, ys, "o", color="0.5", ms=3, zorder=1)
        ax.annotate(
            f"{float(shift):+g} K", (xs, ys), textcoords="offset points", xytext=(4, -10), fontsize=7, color="0.4"
        )
    for label, (px, py, ex, ey) in points.items():
        ax.errorbar(px, py, xerr=ex or None, yerr=ey or None, fmt="o", ms=6, capsize=3, label=label, zorder=3)
    ax.axvline(0.0, color="k", lw=0.6, ls=":")
    if points:  # zoom on the policies: the frontier's far shifts would crowd them into a dot
        px = np.array([p[0] for p in points.values()])
        py = np.array([p[1] for p in points.values()])
        lo, hi = min(px.min(), 0.0) - 0.25, max(px.max(), 0.0) + 0.25
        order = np.argsort(x)
        ends = np.interp([lo, hi], x[order], y[order])
        ys = np.concatenate([py, ends, y[(x >= lo) & (x <= hi)]])
        pad = 0.05 * (ys.max() - ys.min() + 1e-9)
        ax.set_xlim(lo, hi)
        ax.set_ylim(ys.min() - pad, ys.max() + pad)
    ax.set_xlabel("mean indoor temperature - target (K)")
    ax.set_ylabel(_RESOURCE_LABELS.get(resource, resource))
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    return fig


def _frontier_figures(
    run_dir: Path, results: Mapping[str, Any] | None, policies: Sequence[str], labels: Mapping[str, str]
) -> list[Path]:
    """``fig_frontier_<backend>.png`` per backend with a frontier in ``results``."""
    written = []
    resource = (results or {}).get("headline_metric", "energy_kwh")
    for backend, frontier in ((results or {}).get("frontier") or {}).items():
        if resource not in frontier:
            continue
        points = {}
        for name in policies:
            row = results["policies"].get(name, {}).get(backend)
            if row is not None and resource in row:
                points[labels.get(name, name)] = (row["mean_error"], row[resource], 0.0, 0.0)
        seasons = len(frontier["mean_error"][0])
        plant, tariff = results.get("plant"), results.get("tariff")
        title = f"{backend}: means over {seasons} test seasons, plant {plant}, tariff {tariff}"
        figure = plot_frontier(frontier, points, resource, title)
        written.append(save_figure(figure, run_dir / f"fig_frontier_{backend}.png", dpi=120))
    return written


def write_figures(
    run_dir: str | os.PathLike,
    log_rows: Sequence[Mapping[str, float]],
    *,
    policies: Sequence[str] = ("agent", "water_curve", "pid"),
    backends: Sequence[str] = ("physics", "surrogate"),
    labels: Mapping[str, str] | None = None,
    comfort_band: tuple[float, float] = (1.0, 1.0),
    results: Mapping[str, Any] | None = None,
    reward_unit: str = "K h",
    network: Any = None,
) -> list[Path]:
    """Write the PNG figures (module docstring) into the existing folder ``run_dir``; their paths.

    ``log_rows``: the training log's rows (``episode``, ``reward`` in ``reward_unit``), none: no reward figure;
    ``comfort_band``: K below and above the target; ``results``: the evaluation's; ``network``: the district
    network's layout, None: not a network.
    """
    run_dir = Path(run_dir)
    labels = policy_labels(labels)
    written: list[Path] = []
    if log_rows:
        figure = _plot_training_reward(log_rows, reward_unit)
        written.append(save_figure(figure, run_dir / "fig_training_reward.png", dpi=120))
    for backend in backends:
        series = _load_rollouts(run_dir, policies, backend)
        written += _backend_figures(run_dir, series, backend, labels, comfort_band, network)
    season_backend = _season_backend(results, backends)
    if season_backend is not None:
        figure = _plot_test_seasons(results, policies, season_backend, labels)
        written.append(save_figure(figure, run_dir / "fig_test_seasons.png", dpi=120))
    written += _frontier_figures(run_dir, results, policies, labels)
    return written
