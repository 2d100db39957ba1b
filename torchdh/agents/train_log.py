"""The training logs: ``train_log.csv`` (one row per episode) and the ``logger`` config group's logger.

``train_log.csv`` (read by the figures, restored from the checkpoint on resume) is written whatever
the logger. The logger (``torchrl.record.loggers``: csv, tensorboard, wandb, mlflow; conf/logger/*.yaml)
gets one value per round, x = frames.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import math
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from torchdh.utils.io import atomic_write_text

__all__ = ["LOG_COLUMNS", "LOG_FILE", "TrainLog", "make_logger"]

LOG_FILE = "train_log.csv"
#: ``epsilon``: the exploration schedule's value (epsilon of a DQN, sigma in K of DDPG and TD3)
LOG_COLUMNS = ("episode", "round", "frames", "reward", "loss", "epsilon", "frames_per_second", "elapsed_s")
#: logger.backend -> the package it needs beyond torchrl (None: none)
LOGGER_PACKAGES = {"csv": None, "tensorboard": "tensorboard", "wandb": "wandb", "mlflow": "mlflow"}


def make_logger(
    logger_cfg: Mapping[str, Any] | None, run_dir: str | os.PathLike, saved_state: Mapping[str, Any] | None = None
) -> Any:
    """The ``torchrl.record.loggers`` logger ``cfg.logger`` selects (None without one); ``saved_state`` (a
    checkpoint's ``logger.state_dict()``) continues the same run (the CSV files' rows, the same W&B run)."""
    if logger_cfg is None:
        return None
    backend = str(logger_cfg["backend"])
    if backend not in LOGGER_PACKAGES:
        raise ValueError(f"logger.backend must be one of {sorted(LOGGER_PACKAGES)}, got {backend!r}")
    package = LOGGER_PACKAGES[backend]
    if package is not None and importlib.util.find_spec(package) is None:
        raise ModuleNotFoundError(
            f"logger={backend} needs the {package!r} package, which is not installed: "
            f"pip install {package} (or train with the default logger=csv)"
        )
    from torchrl.record.loggers import CSVLogger, MLFlowLogger, TensorboardLogger, WandbLogger

    run_dir = Path(run_dir)
    exp_name = str(logger_cfg["exp_name"])
    log_dir = str(run_dir / str(logger_cfg["log_dir"]))
    if backend == "csv":
        logger = CSVLogger(exp_name, log_dir=log_dir)
        # its files are appended to: clear them (a resumed run's rows are written back from the checkpoint below)
        scalars = Path(logger.experiment.log_dir) / "scalars"
        shutil.rmtree(scalars, ignore_errors=True)
        scalars.mkdir(parents=True)
    elif backend == "tensorboard":
        logger = TensorboardLogger(exp_name, log_dir=log_dir)
    elif backend == "wandb":
        resume = {} if saved_state is None else {"id": saved_state.get("local", {}).get("id"), "resume": "must"}
        project, offline = logger_cfg.get("project"), bool(logger_cfg.get("offline", False))
        logger = WandbLogger(exp_name, save_dir=log_dir, project=project, offline=offline, **resume)
    else:
        uri = logger_cfg.get("tracking_uri") or f"sqlite:///{(run_dir / 'mlflow.db').resolve()}"
        logger = MLFlowLogger(exp_name, tracking_uri=str(uri))
    if saved_state is not None and backend in ("csv", "wandb"):
        logger.load_state_dict(saved_state)
        if backend == "csv":
            _rewrite_csv_scalars(logger)
    return logger


def _rewrite_csv_scalars(logger: Any) -> None:
    """Write CSVLogger's per-scalar files from its restored in-memory rows (the files were cleared: a metric
    first logged after the checkpoint is not in them)."""
    experiment = logger.experiment
    for name, rows in experiment.scalars.items():
        text = "".join(f"{step},{value}\n" for step, value in rows)
        atomic_write_text(Path(experiment.log_dir) / "scalars" / f"{name}.csv", text)


class TrainLog:
    """One seed's ``train_log.csv`` (one row per episode, rewritten whole and atomically) and logger."""

    def __init__(self, run_dir: Path, rows: list[dict[str, float]], logger: Any):
        self.path = run_dir / LOG_FILE
        self.rows = list(rows)
        self.logger = logger
        self._write()  # the checkpoint's rows: drop what came after it

    def _write(self) -> None:
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=LOG_COLUMNS, lineterminator="\r\n")
        writer.writeheader()
        writer.writerows(self.rows)
        atomic_write_text(self.path, buffer.getvalue())

    def add_round(self, round: int, returns: Sequence[float], **common: float) -> None:
        """The round's episodes (their ``returns``; episodes ``(round - 1) B + 1 .. round B``), each with
        ``common``: frames, loss, epsilon (the exploration value), frames_per_second, elapsed_s."""
        first = (round - 1) * len(returns)
        rows = [{"episode": first + b + 1, "round": round, "reward": float(r), **common} for b, r in enumerate(returns)]
        self.rows += [{k: row[k] for k in LOG_COLUMNS} for row in rows]
        self._write()
        if self.logger is None:
            return
        rewards = torch.tensor([float(r) for r in returns])
        metrics = {
            "train/reward_mean": float(rewards.mean()),
            "train/reward_min": float(rewards.min()),
            "train/reward_max": float(rewards.max()),
            "train/epsilon": common["epsilon"],
            "train/frames_per_second": common["frames_per_second"],
            "train/episodes": first + len(returns),
        }
        if math.isfinite(common["loss"]):
            metrics["train/loss"] = common["loss"]
        self.logger.log_metrics(metrics, step=int(common["frames"]))

    def close(self) -> None:
        if self.logger is not None:
            self.logger.flush()
