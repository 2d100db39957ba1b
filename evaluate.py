"""Evaluate control policies on the test city's seasons (paper, Table 1).

The paper uses one Yuncheng season; here ``evaluation.num_seasons`` (default 5) seasons run
as one batch and the metrics are their means (``evaluation.num_seasons=1``: the paper's protocol).

    python evaluate.py                                  # baselines on the detailed building
    python evaluate.py backend=both hydra.run.dir=DIR   # ... on the surrogate and the building
    python evaluate.py +agents.agent.loader=pkg.module:load_policy \\
        +agents.agent.checkpoint=PATH +agents.agent.action_mode=residual

Writes ``results.json`` (``{"policies": {NAME: {BACKEND: {mae, std, energy_kwh,
energy_gain_pct, co2_saved_g_m2, discomfort_kh}}}, ...}``), ``results.md`` (Table 1's
layout, one table per backend) and ``rollouts/NAME-BACKEND.pt`` (the hourly series) into
the Hydra run directory. The energy gain is relative to the water curve on the same backend.

From Python, :func:`run_evaluation` takes extra policies directly:
``run_evaluation(cfg, extra={"agent": AgentSpec(action_mode="incremental", make_policy=fn)})``
with ``fn(env) -> policy``.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import hydra
import torch
from omegaconf import DictConfig

from torchdh import metrics
from torchdh.baselines import make_baseline_policy
from torchdh.envs import BACKENDS, make_env
from torchdh.tables import results_table
from torchdh.utils.io import atomic_write_json, atomic_write_text, to_plain

METRIC_KEYS = ("mae", "std", "energy_kwh", "energy_gain_pct", "co2_saved_g_m2", "discomfort_kh")
REFERENCE = "water_curve"


@dataclass
class AgentSpec:
    """A policy to evaluate besides the baselines: its action mode and a factory ``env -> policy``."""

    action_mode: str
    make_policy: Callable[[Any], Any]


def _load_callable(path: str) -> Callable[..., Any]:
    module, _, name = path.replace(":", ".").rpartition(".")
    if not module:
        raise ValueError(f"agent loader must be 'package.module:function', got {path!r}")
    return getattr(importlib.import_module(module), name)


def agents_from_config(cfg: Any) -> dict[str, AgentSpec]:
    """``cfg.agents``: NAME -> {loader, checkpoint, action_mode} as :class:`AgentSpec`."""
    specs: dict[str, AgentSpec] = {}
    for name, node in (cfg.get("agents") or {}).items():
        missing = [k for k in ("loader", "checkpoint") if k not in node]
        if missing:
            raise KeyError(f"agents.{name} needs {missing} (loader: 'pkg.module:function', checkpoint: PATH)")
        loader = _load_callable(str(node.loader))
        checkpoint = str(node.checkpoint)
        mode = str(node.get("action_mode", cfg.env.action_mode))
        specs[str(name)] = AgentSpec(mode, lambda env, _l=loader, _c=checkpoint: _l(_c, env=env, cfg=cfg))
    return specs


def _backends(cfg: Any) -> list[str]:
    choice = str(cfg.backend)
    if choice == "both":
        return list(BACKENDS)
    if choice not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS} or 'both', got {choice!r}")
    return [choice]


def evaluation_seeds(cfg: Any) -> list[int]:
    """The test seasons' weather seeds: ``evaluation.seed`` + 0 .. ``evaluation.num_seasons`` - 1."""
    ev = cfg.evaluation
    count = int(ev.num_seasons)
    if count < 1:
        raise ValueError(f"evaluation.num_seasons must be >= 1, got {count}")
    return [int(ev.seed) + i for i in range(count)]


def _test_env(cfg: Any, backend: str, action_mode: str, history: bool):
    """The test city's seasons stepping together, one per batch row (row b: seed + b)."""
    seeds = evaluation_seeds(cfg)
    return make_env(
        cfg,
        backend=backend,
        action_mode=action_mode,
        batch_size=len(seeds),
        cities=[str(cfg.evaluation.city)] * len(seeds),
        seeds=seeds,
        sampling="cycle",
        history=history,
    )


def _rollout(env: Any, policy: Any):
    with torch.no_grad():
        return env.rollout(env.base_env.control_hours, policy, break_when_any_done=False, auto_reset=True)


def _series(rollout: Any) -> dict[str, torch.Tensor]:
    """The hourly series of the first test season (batch row 0), as the figures read them."""
    nxt = rollout["next"]
    return {
        "outdoor_temp": rollout["outdoor_temp"][0, :, 0],
        "supply_temp": nxt["supply_temp"][0, :, 0],
        "return_temp": nxt["return_temp"][0, :, 0],
        "indoor_temp": nxt["indoor_temp"][0],
        "target_temp": nxt["target_temp"][0, :, 0],
        "hour_of_day": rollout["hour_of_day"][0, :, 0],
        "reward": nxt["reward"][0, :, 0],
    }


def run_evaluation(
    cfg: Any, extra: Mapping[str, AgentSpec] | None = None, out_dir: str | Path | None = None
) -> dict[str, Any]:
    """Roll out the baselines and agents on the test seasons; returns the results mapping.

    With ``evaluation.num_seasons`` = n > 1 the n seasons run as one batch; each metric is
    the mean over them (the energy gain is taken season by season, then averaged) and
    ``results["per_season"][policy][backend][metric]`` lists the n values.
    """
    names = [str(n) for n in cfg.policies]
    if REFERENCE not in names:
        names.insert(0, REFERENCE)  # the energy gain's reference
    agents = {**agents_from_config(cfg), **(extra or {})}
    band = cfg.evaluation.comfort_band
    results: dict[str, Any] = {"policies": {}, "baselines": {}, "per_season": {},
                               "evaluation": {**to_plain(cfg.evaluation), "seeds": evaluation_seeds(cfg)}}
    fits = {}
    for name in names:
        policy, transforms = make_baseline_policy(cfg, name)
        fits[name] = (policy, transforms)
    from torchdh.baselines import load_or_fit_baseline

    results["baselines"] = {
        n: {k: v for k, v in load_or_fit_baseline(cfg, n).items() if k not in ("config",)} for n in names
    }
    for backend in _backends(cfg):
        runs: list[tuple[str, Any, Any]] = []
        for name in names:
            env = _test_env(cfg, backend, "absolute", history=False)
            policy, transforms = fits[name]
            for t in transforms:
                env.append_transform(t.clone())
            runs.append((name, env, policy))
        for name, spec in agents.items():
            env = _test_env(cfg, backend, spec.action_mode, history=True)
            runs.append((name, env, spec.make_policy(env)))
        reference_energy = None
        for name, env, policy in runs:
            start = time.perf_counter()
            rollout = _rollout(env, policy)
            flow = env.base_env.mass_flow
            energy = metrics.energy_kwh(rollout, flow)
            if name == REFERENCE:
                reference_energy = energy
            gain = metrics.energy_gain_pct(energy, reference_energy)
            row = {
                "mae": metrics.mae(rollout),
                "std": metrics.error_std(rollout),
                "energy_kwh": energy,
                "energy_gain_pct": gain,
                "co2_saved_g_m2": metrics.co2_saved_g_m2(gain),
                "discomfort_kh": metrics.thermal_discomfort_kh(rollout, float(band.below), float(band.above)),
            }
            results["policies"].setdefault(name, {})[backend] = {k: float(v.mean()) for k, v in row.items()}
            results["per_season"].setdefault(name, {})[backend] = {k: v.reshape(-1).tolist() for k, v in row.items()}
            if out_dir is not None:
                path = Path(out_dir) / "rollouts" / f"{name}-{backend}.pt"
                path.parent.mkdir(parents=True, exist_ok=True)
                torch.save(_series(rollout), path)
            if bool(cfg.get("progress", True)):
                r = results["policies"][name][backend]
                print(f"[{backend}] {name}: MAE {r['mae']:.3f} C, std {r['std']:.3f} C, "
                      f"energy {r['energy_kwh']:.0f} kWh ({r['energy_gain_pct']:+.2f} %), "
                      f"{time.perf_counter() - start:.1f} s")
    return results


@hydra.main(version_base="1.3", config_path="conf", config_name="evaluate")
def main(cfg: DictConfig) -> None:
    torch.set_num_threads(1)
    from hydra.core.hydra_config import HydraConfig

    out_dir = Path(HydraConfig.get().runtime.output_dir)
    results = run_evaluation(cfg, out_dir=out_dir)
    atomic_write_json(out_dir / "results.json", results)
    atomic_write_text(out_dir / "results.md", results_table(results))
    print(f"wrote {out_dir / 'results.json'} and {out_dir / 'results.md'}")


if __name__ == "__main__":
    main()
