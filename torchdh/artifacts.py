"""The artifact stage: dataset -> surrogate -> fitted baselines, built explicitly, cached by key.

An app calls :func:`prepare` once, before it builds any environment, and passes
``artifacts.env`` to :func:`torchdh.envs.make_env`, which never fits anything. (The surrogate's
own fit builds the datasets it reads, its holdout seasons included, through the same cached
``load_or_build``; the Gymnasium adapter, an entry point itself, calls :func:`prepare`.)
Each artifact is cached under ``<cache>/`` keyed by the hash of everything it is computed from:

- dataset, ``datasets/<key>/``: the ``dataset``, ``building`` and ``weather`` groups
  (:func:`torchdh.data.dataset_key`);
- surrogate, ``surrogates/<key>/surrogate.pt``: the dataset's key (or the measured file's
  sha256), the ``surrogate`` group, ``init_from``, the surrogate code version;
- baseline fit, ``baselines/<name>/<key>.json``: the baseline's config, the env settings it runs
  under, ``reward``, ``weather``, ``building``, the surrogate's key when it is fitted on the
  surrogate, the curve it trims or warms up under, the fit code version (:func:`baseline_key`).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from torchdh.baselines import BASELINES, FITTED_BASELINES, baseline_config, fit_baseline
from torchdh.envs import BACKENDS, EnvArtifacts, resolve_baseline_curve, supply_temp_bounds
from torchdh.utils.io import atomic_write_json, cache_root, config_hash, to_plain, weather_identity

__all__ = [
    "BASELINE_CODE_VERSION",
    "Artifacts",
    "baseline_cache_path",
    "baseline_key",
    "load_or_fit_baseline",
    "needs_surrogate",
    "prepare",
]

log = logging.getLogger(__name__)

#: Bump when the PSO fit, the baseline policies or the environment they run in (the detailed
#: building, the env's warm-up and stepping) change what a fit computes. The dataset's key
#: (torchdh.data.dataset_key) holds its config, not a version of the simulator's code.
BASELINE_CODE_VERSION = 2


@dataclass(frozen=True)
class Artifacts:
    """What the artifact stage built: the surrogate checkpoint, the baseline fit records (the
    ones asked for, and the water curve whenever it was fitted), and the env's view of them
    (``env``, for :func:`torchdh.envs.make_env`)."""

    env: EnvArtifacts
    surrogate_path: Path | None = None
    baselines: dict[str, dict[str, Any]] = field(default_factory=dict)


def _check_backends(backends: Sequence[str]) -> list[str]:
    names = [str(b) for b in backends]
    unknown = [b for b in names if b not in BACKENDS]
    if unknown:
        raise ValueError(f"unknown backends {unknown}; known: {BACKENDS}")
    return names


def needs_surrogate(cfg: Any, backends: Sequence[str], baselines: Sequence[str] = ()) -> bool:
    """Whether the surrogate is needed: an env on it, or a baseline fitted on it."""
    return "surrogate" in _check_backends(backends) or any(
        str(baseline_config(cfg, name).backend) == "surrogate" for name in baselines
    )


def _progress(cfg: Any, progress: bool | None) -> bool:
    return bool(cfg.get("progress", True)) if progress is None else bool(progress)


def baseline_key(cfg: Any, name: str, artifacts: EnvArtifacts) -> dict[str, Any]:
    """Everything the fit of baseline ``name`` is computed from (its cache key, stored in the record)."""
    bcfg = baseline_config(cfg, name)
    env = cfg.env
    key: dict[str, Any] = {
        "baseline": to_plain(bcfg),
        "env": {
            "warmup_hours": int(env.warmup_hours),
            "control_hours": int(env.control_hours),
            "supply_temp_bounds": supply_temp_bounds(env),
            "mass_flow": float(env.mass_flow),
        },
        "reward": to_plain(cfg.reward),
        "weather": weather_identity(cfg.weather),
        "building": to_plain(cfg.building),
        "code_version": BASELINE_CODE_VERSION,
    }
    heating_end = env.get("heating_end", None)
    if heating_end is not None and str(heating_end.get("rule", "none")) != "none":  # fits cost the heated hours
        key["env"]["heating_end"] = to_plain(heating_end)
    if cfg.reward.get("cost_weight") is not None:  # the reward prices the bill: a fit is per plant and tariff
        key["plant"] = to_plain(cfg.plant)
        key["tariff"] = to_plain(cfg.tariff)
    if str(bcfg.backend) == "surrogate":
        from torchdh.surrogate.api import surrogate_key

        key["surrogate"] = surrogate_key(cfg)
    if name == "pid":
        # the curve the PID trims (feedforward=water_curve) or its seasons warm up under (constant)
        if str(bcfg.feedforward) == "water_curve":
            if artifacts.water_curve is None:
                raise ValueError("the PID's key needs the fitted water curve: fit the water curve first")
            key["water_curve"] = [float(v) for v in artifacts.water_curve]
        else:
            key["warmup_curve"] = list(resolve_baseline_curve(cfg, artifacts))
    return key


def baseline_cache_path(cfg: Any, name: str, artifacts: EnvArtifacts) -> Path:
    """Where the fit of baseline ``name`` for this config (and these artifacts) is cached."""
    key = config_hash(baseline_key(cfg, name, artifacts))
    return cache_root(cfg.get("paths", None)) / "baselines" / name / f"{key}.json"


def load_or_fit_baseline(cfg: Any, name: str, artifacts: EnvArtifacts, progress: bool | None = None) -> dict[str, Any]:
    """The fit record of baseline ``name``: read from the cache, or fitted (PSO) and cached.

    Returns the parameters (``alpha``, ``beta``; or ``kp``, ``ki``, ``kd`` and the feed-forward),
    ``cost`` and ``cost_history`` (K h per season), ``fit_seconds`` and ``config`` (its key).
    """
    if name not in FITTED_BASELINES:  # an MPC: nothing to fit or cache
        return {**fit_baseline(cfg, name, artifacts, False), "config": baseline_key(cfg, name, artifacts)}
    path = baseline_cache_path(cfg, name, artifacts)
    if path.exists():
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise ValueError(f"the cached baseline fit {path} is not valid JSON ({err}); delete it to refit") from err
    record = fit_baseline(cfg, name, artifacts, _progress(cfg, progress))
    record["config"] = baseline_key(cfg, name, artifacts)
    atomic_write_json(path, record)
    return record


def _surrogate(cfg: Any, progress: bool) -> Path:
    """The dataset (simulated data), then the surrogate fitted on it: the checkpoint's path."""
    from torchdh.surrogate.api import load_or_fit_surrogate, surrogate_dir

    if (
        not (surrogate_dir(cfg) / "surrogate.pt").exists()
        and str(cfg.get("data", {}).get("kind", "simulated")) == "simulated"
    ):
        from torchdh.data import load_or_build

        load_or_build(cfg, progress=progress)
    return load_or_fit_surrogate(cfg, progress=progress)


def prepare(
    cfg: Any,
    *,
    backends: Sequence[str],
    baselines: Sequence[str] = (),
    progress: bool | None = None,
) -> Artifacts:
    """Build (or read from the cache) what the environments on ``backends`` and the policies need.

    In order: the dataset and the surrogate (when an env runs on it, or a baseline is fitted
    on it), the water curve (when ``env.baseline_curve`` is ``fitted`` or a baseline needs it),
    then the other ``baselines`` (``water_curve``, ``pid``; ``mpc``, ``mpc_oracle`` fit nothing, their
    planning model is the surrogate or the building).

    Args:
        cfg: the composed root config.
        backends: the backends environments will be built on (``surrogate``, ``physics``).
        baselines: the fitted baselines to prepare (their records land in ``.baselines``).
        progress: progress bars (default: the config's ``progress``).
    """
    show = _progress(cfg, progress)
    unknown = [b for b in baselines if b not in BASELINES]
    if unknown:
        raise ValueError(f"unknown baselines {unknown}; known: {BASELINES}")
    surrogate_path = _surrogate(cfg, show) if needs_surrogate(cfg, backends, baselines) else None
    env = EnvArtifacts(surrogate=surrogate_path)
    records: dict[str, dict[str, Any]] = {}
    if str(cfg.env.baseline_curve) == "fitted" or baselines:
        records["water_curve"] = load_or_fit_baseline(cfg, "water_curve", env, show)
        env = EnvArtifacts(
            surrogate=surrogate_path,
            water_curve=(float(records["water_curve"]["alpha"]), float(records["water_curve"]["beta"])),
        )
    for name in baselines:
        if name not in records:
            records[name] = load_or_fit_baseline(cfg, name, env, show)
    return Artifacts(env=env, surrogate_path=surrogate_path, baselines=records)
