"""The artifact stage: dataset -> surrogate -> fitted baselines, built explicitly, cached by key.

An app calls :func:`prepare` once, before it builds any environment, and passes ``artifacts.env`` to
:func:`torchdh.envs.make_env`, which never fits anything. Each artifact is cached under ``<cache>/`` keyed by
the hash of what it is computed from: ``datasets/<key>/`` (:func:`torchdh.data.dataset_key`),
``surrogates/<key>/surrogate.pt`` and ``baselines/<name>/<key>.json`` (the controller's
:meth:`~torchdh.baselines.Controller.fit_key`).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from torchdh.baselines import make_controller
from torchdh.envs import BACKENDS, EnvArtifacts
from torchdh.utils.io import atomic_write_json, cache_root, config_hash, verified_artifact

__all__ = ["Artifacts", "baseline_cache_path", "load_or_fit_baseline", "needs_surrogate", "prepare"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Artifacts:
    """What the artifact stage built: the surrogate checkpoint, the baseline fit records (the
    ones asked for, and the water curve whenever it was fitted), and the env's view of them
    (``env``, for :func:`torchdh.envs.make_env`)."""

    env: EnvArtifacts
    surrogate_path: Path | None = None
    baselines: dict[str, dict[str, Any]] = field(default_factory=dict)


def needs_surrogate(cfg: DictConfig, backends: Sequence[str], baselines: Sequence[str] = ()) -> bool:
    """Whether the surrogate is needed: an env on it, or a baseline fitted on it or planning with it."""
    names = [str(b) for b in backends]
    if unknown := [b for b in names if b not in BACKENDS]:
        raise ValueError(f"unknown backends {unknown}; known: {BACKENDS}")
    return "surrogate" in names or any(make_controller(cfg, name).model == "surrogate" for name in baselines)


def _progress(cfg: DictConfig, progress: bool | None) -> bool:
    return bool(cfg.get("progress", True)) if progress is None else bool(progress)


def baseline_cache_path(cfg: DictConfig, name: str, artifacts: EnvArtifacts) -> Path:
    """Where the fit of controller ``baselines.<name>`` for this config (and these artifacts) is cached."""
    controller = make_controller(cfg, name)
    key = config_hash(controller.fit_key(cfg, artifacts))
    return cache_root(cfg.get("paths", None)) / "baselines" / controller.name / f"{key}.json"


def load_or_fit_baseline(
    cfg: DictConfig, name: str, artifacts: EnvArtifacts, progress: bool | None = None
) -> dict[str, Any]:
    """The fit record of controller ``baselines.<name>``: read from the cache, or fitted and cached (with its
    ``config``, the key); one that fits nothing (an MPC) holds its settings and is not cached."""
    controller = make_controller(cfg, name)
    if not controller.fitted:
        return {**controller.fit(cfg, artifacts, False), "config": controller.fit_key(cfg, artifacts)}
    path = baseline_cache_path(cfg, name, artifacts)
    if verified_artifact(path, "baseline fit"):  # one that does not match its manifest is set aside and refitted
        return json.loads(path.read_text())
    record = controller.fit(cfg, artifacts, _progress(cfg, progress))
    record["config"] = controller.fit_key(cfg, artifacts)
    atomic_write_json(path, record, manifest=True)
    return record


def _surrogate(cfg: DictConfig, progress: bool) -> Path:
    """The dataset (simulated data), then the surrogate fitted on it: the checkpoint's path."""
    from torchdh.surrogate.api import load_or_fit_surrogate, surrogate_dir

    simulated = str(cfg.get("data", {}).get("kind", "simulated")) == "simulated"
    if not (surrogate_dir(cfg) / "surrogate.pt").exists() and simulated:
        from torchdh.data import load_or_build

        load_or_build(cfg, progress=progress)
    return load_or_fit_surrogate(cfg, progress=progress)


def prepare(
    cfg: DictConfig, *, backends: Sequence[str], baselines: Sequence[str] = (), progress: bool | None = None
) -> Artifacts:
    """Build (or read from the cache) what the environments on ``backends`` and the ``baselines`` need: the
    dataset and the surrogate (an env or a baseline on it), the water curve (``env.water_curve=fitted`` or any
    baseline), then the other baselines. ``cfg``: the whole composed config (every cache key's input);
    ``progress``: progress bars (default: the config's)."""
    show = _progress(cfg, progress)
    for name in baselines:  # every name has a controller node (a clear error before any work)
        make_controller(cfg, name)
    surrogate_path = _surrogate(cfg, show) if needs_surrogate(cfg, backends, baselines) else None
    env = EnvArtifacts(surrogate=surrogate_path)
    records: dict[str, dict[str, Any]] = {}
    if str(cfg.env.water_curve) == "fitted" or baselines:
        curve = records["water_curve"] = load_or_fit_baseline(cfg, "water_curve", env, show)
        env = EnvArtifacts(surrogate=surrogate_path, water_curve=(float(curve["alpha"]), float(curve["beta"])))
    for name in baselines:
        if name not in records:
            records[name] = load_or_fit_baseline(cfg, name, env, show)
    return Artifacts(env=env, surrogate_path=surrogate_path, baselines=records)
