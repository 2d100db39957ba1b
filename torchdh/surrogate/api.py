"""Config-level entry points: the data a surrogate config trains on, and the cached checkpoint.

:func:`load_or_fit_surrogate` (called by :func:`torchdh.artifacts.prepare` and ``fit_surrogate.py``) returns
``<cache>/surrogates/<hash>/surrogate.pt`` for a config, fitting it first when missing in ``<hash>.work/`` (resumable:
an interrupted fit resumes on the next call). The final folder appears atomically with its manifest; a cached surrogate
that does not match it is fitted again (:func:`torchdh.utils.io.verified_artifact`).
"""

from __future__ import annotations

import logging
import shutil
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from torchdh.surrogate.features import input_keys_for
from torchdh.surrogate.holdout import holdout_metrics, holdout_plan
from torchdh.surrogate.measured import SiteLocation, load_measured_csv, split_by_time
from torchdh.surrogate.model import Surrogate, load_surrogate
from torchdh.surrogate.scoring import evaluate_streaming, evaluate_windowed
from torchdh.surrogate.sequences import SequenceData
from torchdh.surrogate.train import fit, fit_defaults
from torchdh.utils.io import (
    atomic_dir,
    atomic_write_json,
    cache_lock,
    cache_root,
    config_hash,
    file_digest,
    to_plain,
    verified_artifact,
)

log = logging.getLogger(__name__)

#: Bump when a change to the training code should invalidate cached surrogates.
SURROGATE_CODE_VERSION = 1
#: Config groups recorded inside the checkpoint (``paths`` is machine-specific and left out).
RECORDED_GROUPS = ("building", "weather", "dataset", "data", "surrogate", "init_from")


def _get(cfg: Mapping[str, Any], dotted: str, default: Any = None) -> Any:
    node: Any = cfg
    for part in dotted.split("."):
        if node is None or part not in node:
            return default
        node = node[part]
    return node


def _data_cfg(cfg: Mapping[str, Any]) -> dict[str, Any]:
    data = to_plain(_get(cfg, "data")) or {"kind": "simulated"}
    if data.get("kind") not in ("simulated", "measured"):
        raise ValueError(f"data.kind must be 'simulated' or 'measured', got {data.get('kind')!r}")
    return data


def surrogate_key(cfg: Mapping[str, Any]) -> str:
    """Cache key of the surrogate made by ``cfg``: its data, ``surrogate`` group and ``init_from``."""
    data = _data_cfg(cfg)
    if data["kind"] == "simulated":
        from torchdh.data import dataset_key

        data_id: Any = {"dataset": dataset_key(cfg)}
    else:
        data_id = {**data, "path": None, "file_sha256": file_digest(data["path"])}
    init_from = _get(cfg, "init_from")
    init_id = file_digest(init_from) if init_from else None
    return config_hash(data_id, to_plain(cfg["surrogate"]), init_id, SURROGATE_CODE_VERSION)


def surrogate_dir(cfg: Mapping[str, Any]) -> Path:
    return cache_root(_get(cfg, "paths")) / "surrogates" / surrogate_key(cfg)


def build_sequence_data(
    cfg: Mapping[str, Any], input_keys: tuple[str, ...], n_rooms: int | None = None, progress: bool = True
) -> tuple[SequenceData, tuple[str, ...] | None]:
    """The training/val/test sequences of ``cfg`` and the room names (when known)."""
    data = _data_cfg(cfg)
    if data["kind"] == "simulated":
        from torchdh.building import make_physics_model
        from torchdh.data import load_or_build

        dataset = load_or_build(cfg, progress=progress)
        rooms = tuple(make_physics_model(cfg["building"]).room_names)
        return SequenceData.from_tensordict(dataset, input_keys), rooms
    if not data.get("path"):
        raise ValueError("data=measured needs data.path=<csv file> (schema: docs/measured-data.md)")
    measured = load_measured_csv(
        data["path"],
        SiteLocation.from_mapping(data["site"]),
        n_rooms=n_rooms,
        on_gap=data["on_gap"],
        min_segment_hours=int(data["min_segment_hours"]),
    )
    pieces, labels = split_by_time(measured, data["split"])
    window = int(cfg["surrogate"]["window"])
    for label, split in enumerate(("train", "val", "test")):
        hours = [int(p.batch_size[0]) for p, k in zip(pieces, labels) if k == label]
        if not any(h >= window for h in hours):
            raise ValueError(
                f"data=measured {data['path']}: the {split} split's pieces are {hours or 'none'} h long, none as long "
                f"as the surrogate's {window} h window, so nothing could be scored: give it more hours with data.split "
                f"(now {list(data['split'])}), keep gaps inside pieces (data.on_gap), or measure a longer file"
            )
    return SequenceData.from_segments(pieces, labels, input_keys), measured.room_names


def evaluation_metrics(model: Surrogate, data: SequenceData, stride: int = 1) -> dict[str, Any]:
    """Test and validation errors (C) of ``model``, windowed and streaming."""
    t0 = time.perf_counter()
    test_w = evaluate_windowed(model, data, "test", stride=stride)
    test_s = evaluate_streaming(model, data, "test")
    val_w = evaluate_windowed(model, data, "val", stride=stride)
    val_s = evaluate_streaming(model, data, "val")
    return {
        "test_mae": test_w.mae,
        "test_std": test_w.std,
        "test_mae_stream": test_s.mae,
        "test_std_stream": test_s.std,
        "val_mae": val_w.mae,
        "val_mae_stream": val_s.mae,
        "per_output_mae": test_w.per_output,
        "per_output_mae_stream": test_s.per_output,
        "n_test_predictions": test_w.n_predictions,
        "test_window_stride": stride,
        "eval_seconds": round(time.perf_counter() - t0, 2),
    }


def fit_from_config(
    cfg: Mapping[str, Any],
    work_dir: Path,
    progress: bool = True,
    stop_after_epochs: int | None = None,
    resume: bool = True,
) -> Surrogate:
    """Fit the surrogate of ``cfg`` in ``work_dir``; return it with metrics. ``resume``: continue from the per-epoch
    checkpoint an interrupted fit left there (when its fingerprint matches), else start over."""
    scfg = to_plain(cfg["surrogate"])
    fit_cfg = {**fit_defaults(), **scfg.get("fit", {})}
    init_from = _get(cfg, "init_from")
    plain_cfg = {k: to_plain(cfg[k]) for k in RECORDED_GROUPS if k in cfg}
    stride = int(_get(cfg, "surrogate.eval.test_window_stride", 1))
    # checked before the fit: a bad holdout config must not fail after a long training
    holdout = holdout_plan(cfg) if _data_cfg(cfg)["kind"] == "simulated" else None
    init_metrics: dict[str, Any] = {}
    if init_from:
        model = load_surrogate(init_from)
        model.config = {"fit": plain_cfg, "init_from": str(init_from), "pretrain": model.config}
        data, rooms = build_sequence_data(cfg, model.input_keys, n_rooms=model.n_rooms, progress=progress)
        fit_cfg["fit_normalization"] = False  # keep the pre-trained normalisation
        pre = evaluation_metrics(model, data, stride)
        init_metrics = {f"init_{k}": pre[k] for k in ("test_mae", "test_mae_stream", "val_mae")}
        log.info("init_from %s: test MAE %.4f C before fine-tuning", init_from, pre["test_mae"])
    else:
        keys = input_keys_for(bool(scfg["use_facade_irradiance"]))
        data, rooms = build_sequence_data(cfg, keys, progress=progress)
        torch.manual_seed(int(fit_cfg["seed"]))
        model = Surrogate(  # a fresh one of conf/surrogate/*.yaml, predicting data.extra after the return
            n_rooms=data.n_outputs - 1 - len(data.extra),
            input_keys=keys,
            hidden_size=int(scfg["hidden_size"]),
            num_layers=int(scfg["num_layers"]),
            window=int(scfg["window"]),
            room_names=rooms,
            extra_outputs=data.extra,
            config=plain_cfg,
        )
    result = fit(model, data, fit_cfg, work_dir, resume=resume, progress=progress, stop_after_epochs=stop_after_epochs)
    model = result.model
    metrics = evaluation_metrics(model, data, stride)
    metrics.update(init_metrics)
    if holdout is not None:
        metrics.update(holdout_metrics(model, cfg, holdout, stride=stride, progress=progress))
    metrics.update(
        train_seconds=round(result.train_seconds, 2),
        stop_reason=result.stop_reason,
        best_epoch=result.best_epoch,
        epochs=len(result.history),
        best_val_metric=result.best_metric,
        n_train_sequences=int((data.split == 0).sum()),
        n_train_hours=int(data.lengths[data.split == 0].sum()),
        num_threads=torch.get_num_threads(),
    )
    model.metrics = metrics
    return model


def load_or_fit_surrogate(
    cfg: Mapping[str, Any], progress: bool = True, force: bool = False, resume: bool = True
) -> Path:
    """Path of the cached surrogate checkpoint for ``cfg``, fitting it first when missing. ``resume``: an interrupted
    fit of this cache entry continues from its per-epoch checkpoint (``False``: starts over); the fit's own switch,
    not an app's ``resume`` key (``train.py``'s means the agent's), so the artifact stage always resumes a fit.

    ``cfg`` needs the ``surrogate`` group and either the ``building``/``weather``/``dataset`` groups (default, simulated
    data) or ``data`` (``kind: measured``, ``path``, ``site``), and optionally ``init_from`` (a checkpoint to fine-tune)
    and ``paths`` (the cache root).
    """
    final = surrogate_dir(cfg)
    ckpt = final / "surrogate.pt"
    if force and final.exists():
        shutil.rmtree(final)
    if verified_artifact(final, "surrogate"):
        return ckpt
    # One fitter per config: a second process asking for the same surrogate waits for the
    # first one (an exclusive lock beside the cache entry), then finds its checkpoint.
    with cache_lock(final, "surrogate"):
        if verified_artifact(final, "surrogate"):
            return ckpt
        work = final.with_name(final.name + ".work")
        model = fit_from_config(cfg, work, progress=progress, resume=resume)
        with atomic_dir(final, manifest=True) as tmp:
            model.save(tmp / "surrogate.pt")
            atomic_write_json(tmp / "metrics.json", model.metrics)
            if (work / "losses.csv").exists():
                shutil.copy2(work / "losses.csv", tmp / "losses.csv")
        shutil.rmtree(work, ignore_errors=True)
    log.info("surrogate cached at %s (test MAE %.4f C)", ckpt, model.metrics["test_mae"])
    return ckpt
