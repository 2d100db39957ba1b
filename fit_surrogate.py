"""Fit (or reuse) the LSTM surrogate and write ``surrogate.json`` in the run folder.

    python fit_surrogate.py                                   # default: 1,373 seasons of the 7 training cities
    python fit_surrogate.py dataset.n_series=30 surrogate.fit.max_epochs=2
    python fit_surrogate.py data=measured data.path=substation.csv init_from=/path/surrogate.pt

The checkpoint is cached under ``<cache>/surrogates/<hash>/surrogate.pt`` (keyed by the data
and the ``surrogate`` config), where ``torchdh.surrogate.api.load_or_fit_surrogate`` (the
artifact stage, ``torchdh.artifacts.prepare``) finds it; an
interrupted fit resumes from its per-epoch checkpoint on the next run (``resume=true``).
``surrogate.json`` holds the test/val errors (C) and, on simulated data, the errors on the
held-out city's seasons (``holdout_*``, ``surrogate.eval.holdout``: Yuncheng by default). The
surrogate's speed vs the detailed model: ``python benchmarks/bench_surrogate.py``.
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchdh.config import check_config
from torchdh.surrogate import load_surrogate
from torchdh.surrogate.api import load_or_fit_surrogate
from torchdh.utils.io import atomic_write_json

log = logging.getLogger("fit_surrogate")

#: Metrics copied from the checkpoint into surrogate.json when present (C, except where named).
REPORT_KEYS = (
    "test_mae",
    "test_std",
    "val_mae",
    "test_mae_stream",
    "test_std_stream",
    "val_mae_stream",
    "per_output_mae",
    "per_output_mae_stream",
    "holdout_city",
    "holdout_in_distribution",
    "holdout_n_seasons",
    "holdout_weather_seeds",
    "holdout_mae",
    "holdout_std",
    "holdout_mae_stream",
    "holdout_std_stream",
    "holdout_per_output_mae",
    "train_seconds",
    "init_test_mae",
    "init_test_mae_stream",
    "init_val_mae",
)
FIT_KEYS = (
    "stop_reason",
    "best_epoch",
    "epochs",
    "n_train_sequences",
    "n_train_hours",
    "num_threads",
    "eval_seconds",
    "n_test_predictions",
    "test_window_stride",
)


@hydra.main(config_path="conf", config_name="fit_surrogate", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    check_config(cfg)  # a misspelt key or a wrong type is refused before any work
    torch.set_num_threads(int(cfg.num_threads))
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    path = load_or_fit_surrogate(cfg, progress=bool(cfg.progress), force=bool(cfg.force), resume=bool(cfg.resume))
    m = dict(load_surrogate(path).metrics)
    report = {
        **{k: m[k] for k in REPORT_KEYS if k in m},
        "paper": {"test_mae": 0.110, "test_std": 0.132},
        "fit": {k: m[k] for k in FIT_KEYS},
        "checkpoint": str(path),
    }
    losses = path.parent / "losses.csv"
    if losses.exists():
        shutil.copy2(losses, run_dir / "losses.csv")
    atomic_write_json(run_dir / "surrogate.json", report)
    log.info(
        "test MAE %.4f C (std %.4f) windowed, %.4f C streaming; val %.4f C; train %.0f s -> %s",
        report["test_mae"],
        report["test_std"],
        report["test_mae_stream"],
        report["val_mae"],
        report["train_seconds"],
        path,
    )
    if "holdout_mae" in report:
        seen = report["holdout_in_distribution"]
        label = "in-distribution: the dataset draws from it" if seen else "a city never seen"
        log.info(
            "%d %s seasons (%s): MAE %.4f C windowed, %.4f C streaming",
            report["holdout_n_seasons"],
            report["holdout_city"],
            label,
            report["holdout_mae"],
            report["holdout_mae_stream"],
        )
    return report


if __name__ == "__main__":
    main()
