"""Training of the LSTM surrogate (its scoring: :mod:`torchdh.surrogate.scoring`).

- a batch: ``batch_size`` random ``seq_len``-hour training sequences, each from a fresh LSTM state;
- the loss (on normalised outputs) covers the hours after ``burn_in``, hour k after it weighted
  ``1 + early_weight * exp(-k / early_hours)`` (mean 1);
- Adam with a cosine learning-rate decay and gradient clipping; after each epoch of ``steps_per_epoch`` batches the val
  split is scored windowed and streaming for early stopping and selection (``select_on``);
- every epoch writes a resumable checkpoint and the CSV log; ``resume`` continues identically.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn
from tqdm.auto import tqdm

from torchdh.surrogate.model import Surrogate
from torchdh.surrogate.scoring import evaluate_streaming, evaluate_windowed
from torchdh.surrogate.sequences import SequenceData
from torchdh.utils.io import atomic_torch_save, atomic_write_text, config_hash, load_torch_file, to_plain

log = logging.getLogger(__name__)


def fit_defaults() -> dict[str, Any]:
    """Defaults of every ``surrogate.fit`` key: the ``fit`` block of conf/surrogate/lstm.yaml."""
    from omegaconf import OmegaConf

    from torchdh.config import CONF_DIR

    return OmegaConf.to_container(OmegaConf.load(CONF_DIR / "surrogate" / "lstm.yaml").fit)


#: The columns of ``losses.csv``, one row per epoch.
CSV_COLUMNS = tuple("epoch steps lr train_loss val_mae_window val_mae_stream val_metric is_best seconds".split())


class TrainingInterrupted(RuntimeError):
    """Raised by :func:`fit` when ``stop_after_epochs`` is reached (tests of ``resume``)."""


@dataclass
class FitResult:
    model: Surrogate
    history: list[dict[str, Any]]
    best_epoch: int
    best_metric: float
    train_seconds: float
    stop_reason: str


def _loss_fn(name: str) -> Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]:
    """Hour-weighted loss ``(pred, target, weight [1, H, 1]) -> scalar`` on normalised outputs."""
    if name == "mse":
        return lambda a, b, w: ((a - b) ** 2 * w).mean()
    if name == "l1":
        return lambda a, b, w: ((a - b).abs() * w).mean()
    if name == "huber":
        return lambda a, b, w: (nn.functional.huber_loss(a, b, delta=0.1, reduction="none") * w).mean()
    raise ValueError(f"surrogate.fit.loss must be mse, l1 or huber, got {name!r}")


def _write_csv(path: Path, history: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, extrasaction="ignore")
    writer.writeheader()
    writer.writerows(history)
    atomic_write_text(path, buf.getvalue())


def _training_window_starts(data: SequenceData, seq_len: int) -> torch.Tensor:
    """Rows where a ``seq_len``-hour training sequence may start; an error when none exists."""
    starts = data.window_starts("train", seq_len)
    if len(starts) == 0:
        ids = data.sequence_ids("train")
        longest = int(data.lengths[ids].max()) if len(ids) else 0
        raise ValueError(
            f"no training sequence is >= seq_len={seq_len} h (longest: {longest} h); lower surrogate.fit.seq_len"
        )
    return starts


def _normalized_data(
    model: Surrogate, data: SequenceData, fit_normalization: bool
) -> tuple[torch.Tensor, torch.Tensor]:
    """Features and targets in the model's normalised units (the normalisation fitted on the train split first)."""
    if fit_normalization:
        rows = data.rows("train")
        model.input_norm.fit(data.x[rows])
        model.output_norm.fit(data.y[rows])
    return model.input_norm.normalize(data.x), model.output_norm.normalize(data.y)


def _validation_window_ends(data: SequenceData, window: int, n_windows: int, seed: int) -> torch.Tensor:
    """A fixed, sorted sample of ``n_windows`` validation window ends (the same every epoch and across resumes)."""
    ends = data.window_ends("val", window)
    if len(ends) == 0:
        raise ValueError(f"the validation split holds no sequence of >= {window} h; check the data split")
    n = min(n_windows, len(ends))
    return ends[torch.randperm(len(ends), generator=torch.Generator().manual_seed(seed))[:n]].sort().values


def _hour_weights(cfg: Mapping[str, Any]) -> torch.Tensor:
    """Loss weight [1, seq_len - burn_in, 1] of scored hour k: ``1 + early_weight * exp(-k / early_hours)``, mean 1."""
    scored = int(cfg["seq_len"]) - int(cfg["burn_in"])
    weight = 1.0 + float(cfg["early_weight"]) * torch.exp(-torch.arange(scored) / float(cfg["early_hours"]))
    return (weight / weight.mean())[None, :, None]


@dataclass
class _Optimization:
    """What one training step changes: the optimizer, its cosine schedule and the batch sampler's generator."""

    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LambdaLR
    sampler: torch.Generator

    @classmethod
    def create(cls, model: Surrogate, cfg: Mapping[str, Any]) -> _Optimization:
        optimizer = torch.optim.Adam(model.parameters(), lr=float(cfg["lr"]), weight_decay=float(cfg["weight_decay"]))
        total = int(cfg["max_epochs"]) * int(cfg["steps_per_epoch"])
        final = float(cfg["lr_final_fraction"])
        scheduler = torch.optim.lr_scheduler.LambdaLR(
            optimizer, lambda s: final + (1 - final) * 0.5 * (1 + math.cos(math.pi * min(s, total) / total))
        )
        return cls(optimizer, scheduler, torch.Generator().manual_seed(int(cfg["seed"])))


def _fingerprint(cfg: Mapping[str, Any], data: SequenceData) -> str:
    """Identity of a fit (its config, except the time budget, and its data) that a checkpoint must match to resume."""
    fit_settings = {k: v for k, v in cfg.items() if k != "max_train_seconds"}
    return config_hash(fit_settings, int(data.x.shape[0]), float(data.y[:1000].sum()))


def _save_checkpoint(path: Path, fingerprint: str, model: Surrogate, opt: _Optimization, state: dict[str, Any]) -> None:
    atomic_torch_save(
        {
            "fingerprint": fingerprint,
            "model": model.state_dict(),
            "optimizer": opt.optimizer.state_dict(),
            "scheduler": opt.scheduler.state_dict(),
            "generator": opt.sampler.get_state(),
            "torch_rng": torch.get_rng_state(),
            "state": state,
        },
        path,
    )


def _load_checkpoint(path: Path, fingerprint: str, model: Surrogate, opt: _Optimization) -> dict[str, Any]:
    """Restore model, optimizer, schedule and RNGs from ``path``; return the fit state."""
    ck = load_torch_file(
        path, "surrogate fit checkpoint", "delete it (the fit starts again) or set resume=false", weights_only=True
    )
    if ck.get("fingerprint") != fingerprint:
        raise ValueError(f"{path} was written by another fit config or dataset; delete it or set resume=false")
    model.load_state_dict(ck["model"])
    opt.optimizer.load_state_dict(ck["optimizer"])
    opt.scheduler.load_state_dict(ck["scheduler"])
    opt.sampler.set_state(ck["generator"])
    torch.set_rng_state(ck["torch_rng"])
    log.info("resumed surrogate fit from %s at epoch %d", path, ck["state"]["epoch"])
    return ck["state"]


@dataclass
class _FitData:
    """What an epoch reads: the data, its normalised features and targets, the training sequence starts, the
    hour-weighted loss and the fixed validation window ends."""

    data: SequenceData
    xn: torch.Tensor
    yn: torch.Tensor
    starts: torch.Tensor
    val_ends: torch.Tensor
    loss_fn: Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
    hour_weight: torch.Tensor


def _train_epoch(model: Surrogate, opt: _Optimization, train: _FitData, cfg: Mapping[str, Any], bar: tqdm) -> float:
    """``steps_per_epoch`` optimizer steps on random training sequences; returns the mean loss (normalised units)."""
    seq_len, burn_in, batch_size = int(cfg["seq_len"]), int(cfg["burn_in"]), int(cfg["batch_size"])
    steps = int(cfg["steps_per_epoch"])
    offsets = torch.arange(seq_len)
    model.train()
    running = 0.0
    for _ in range(steps):
        pick = torch.randint(len(train.starts), (batch_size,), generator=opt.sampler)
        rows = train.starts[pick][:, None] + offsets
        pred, _ = model.forward_normalized(train.xn[rows])
        loss = train.loss_fn(pred[:, burn_in:], train.yn[rows[:, burn_in:]], train.hour_weight)
        opt.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if cfg["grad_clip"]:
            nn.utils.clip_grad_norm_(model.parameters(), float(cfg["grad_clip"]))
        opt.optimizer.step()
        opt.scheduler.step()
        running += loss.item()
        bar.update(1)
    return running / steps


def _run_epoch(
    model: Surrogate, opt: _Optimization, fd: _FitData, cfg: Mapping[str, Any], state: dict[str, Any], bar: tqdm
) -> None:
    """Train one epoch, validate, and record it in ``state``: history, best weights, and ``done`` with the
    ``stop_reason`` on early stopping, the time budget or the last epoch."""
    t0 = time.perf_counter()
    train_loss = _train_epoch(model, opt, fd, cfg, bar)
    val_w = evaluate_windowed(model, fd.data, "val", ends=fd.val_ends).mae  # C
    val_s = evaluate_streaming(model, fd.data, "val").mae
    metrics = {"window": val_w, "stream": val_s, "mean": 0.5 * (val_w + val_s), "max": max(val_w, val_s)}
    if (select_on := str(cfg["select_on"])) not in metrics:
        raise ValueError(f"surrogate.fit.select_on must be one of {list(metrics)}, got {select_on!r}")
    metric = metrics[select_on]
    state["epoch"] += 1
    is_best = metric < state["best_metric"]
    if is_best:
        state.update(best_metric=metric, best_epoch=state["epoch"], bad_epochs=0)
        state["best_state"] = {k: v.detach().clone() for k, v in model.state_dict().items()}
    else:
        state["bad_epochs"] += 1
    state["elapsed"] += time.perf_counter() - t0
    steps, lr = state["epoch"] * int(cfg["steps_per_epoch"]), opt.scheduler.get_last_lr()[0]
    row = (state["epoch"], steps, lr, train_loss, val_w, val_s, metric, int(is_best), round(state["elapsed"], 2))
    state["history"].append(dict(zip(CSV_COLUMNS, row)))
    bar.set_postfix(loss=f"{train_loss:.4f}", val_w=f"{val_w:.4f}", val_s=f"{val_s:.4f}")
    max_seconds = cfg["max_train_seconds"]
    if state["bad_epochs"] >= int(cfg["patience"]):
        state.update(done=True, stop_reason="early_stopping")
    elif max_seconds is not None and state["elapsed"] >= float(max_seconds):
        state.update(done=True, stop_reason="max_train_seconds")
    elif state["epoch"] >= int(cfg["max_epochs"]):
        state.update(done=True, stop_reason="max_epochs")


def _best_result(model: Surrogate, state: dict[str, Any]) -> FitResult:
    """The fit's result, ``model`` loaded with its best validation weights."""
    stop_reason = state.get("stop_reason", "max_epochs")
    if state["best_state"] is not None:
        model.load_state_dict(state["best_state"])
    model.eval()
    msg = "surrogate fit: %s after %d epochs, best epoch %d (val %.4f C), %.0f s"
    log.info(msg, stop_reason, state["epoch"], state["best_epoch"], state["best_metric"], state["elapsed"])
    return FitResult(model, state["history"], state["best_epoch"], state["best_metric"], state["elapsed"], stop_reason)


def fit(
    model: Surrogate,
    data: SequenceData,
    fit_cfg: Mapping[str, Any],
    work_dir: str | Path,
    resume: bool = True,
    progress: bool = True,
    stop_after_epochs: int | None = None,
) -> FitResult:
    """Train ``model`` on ``data`` (train split), selecting on the val split.

    Args:
        model: a fresh or pre-trained surrogate (fine-tuning: pass ``fit_normalization=False`` to keep its
            normalisation).
        fit_cfg: the ``surrogate.fit`` config (missing keys: :func:`fit_defaults`).
        work_dir: holds ``checkpoint.pt`` (resumable state, every epoch) and ``losses.csv``.
        resume: continue from ``work_dir/checkpoint.pt`` when it exists (it must come from the same fit config and data,
            else an error says so).
        stop_after_epochs: raise :class:`TrainingInterrupted` after this many epochs in this call (simulates an
            interruption; the checkpoint is already written).

    Returns the model loaded with the best validation weights, and the history.
    """
    cfg = {**fit_defaults(), **to_plain(dict(fit_cfg))}  # the complete surrogate.fit config
    seq_len, burn_in = int(cfg["seq_len"]), int(cfg["burn_in"])
    if not 0 <= burn_in < seq_len:
        raise ValueError(f"surrogate.fit.burn_in ({burn_in}) must be in [0, seq_len={seq_len})")
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    ckpt_path, csv_path = work_dir / "checkpoint.pt", work_dir / "losses.csv"
    train_starts = _training_window_starts(data, seq_len)
    xn, yn = _normalized_data(model, data, bool(cfg["fit_normalization"]))
    val_ends = _validation_window_ends(data, model.window, int(cfg["val_windows"]), int(cfg["seed"]) + 1)
    torch.manual_seed(int(cfg["seed"]))
    opt = _Optimization.create(model, cfg)
    fd = _FitData(data, xn, yn, train_starts, val_ends, _loss_fn(str(cfg["loss"])), _hour_weights(cfg))
    fingerprint = _fingerprint(cfg, data)
    state = dict(epoch=0, history=[], best_metric=math.inf, best_epoch=0, best_state=None, bad_epochs=0, elapsed=0.0)
    if resume and ckpt_path.exists():
        state = _load_checkpoint(ckpt_path, fingerprint, model, opt)
        _write_csv(csv_path, state["history"])  # the checkpoint's epochs: a kill may have come before their CSV row
    steps_per_epoch, max_epochs = int(cfg["steps_per_epoch"]), int(cfg["max_epochs"])
    bar_args = dict(desc="fit surrogate", disable=not progress, dynamic_ncols=True)
    bar = tqdm(total=max_epochs * steps_per_epoch, initial=state["epoch"] * steps_per_epoch, **bar_args)
    epochs_this_call = 0
    try:
        while not state.get("done") and state["epoch"] < max_epochs:
            _run_epoch(model, opt, fd, cfg, state, bar)
            _save_checkpoint(ckpt_path, fingerprint, model, opt, state)
            _write_csv(csv_path, state["history"])
            epochs_this_call += 1
            if stop_after_epochs is not None and epochs_this_call >= stop_after_epochs and not state.get("done"):
                raise TrainingInterrupted(f"stopped after {epochs_this_call} epoch(s) as asked; resume continues")
    finally:
        bar.close()
    return _best_result(model, state)
