"""Fit (or reuse) the LSTM surrogate and write ``surrogate.json`` in the run folder.

    python fit_surrogate.py                                   # default: 1,373 simulated seasons
    python fit_surrogate.py dataset.n_series=30 surrogate.fit.max_epochs=2
    python fit_surrogate.py data=measured data.path=substation.csv init_from=/path/surrogate.pt

The checkpoint is cached under ``<cache>/surrogates/<hash>/surrogate.pt`` (keyed by the data
and the ``surrogate`` config), where ``torchdh.surrogate.load_or_fit_surrogate`` finds it; an
interrupted fit resumes from its per-epoch checkpoint on the next run (``resume=true``).
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchdh.surrogate import load_surrogate
from torchdh.surrogate.api import load_or_fit_surrogate
from torchdh.surrogate.bench import speed_comparison
from torchdh.utils.io import atomic_write_json

log = logging.getLogger("fit_surrogate")


@hydra.main(config_path="conf", config_name="fit_surrogate", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    torch.set_num_threads(int(cfg.num_threads))
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    path = load_or_fit_surrogate(cfg, progress=bool(cfg.progress), force=bool(cfg.force))
    model = load_surrogate(path)
    m = dict(model.metrics)
    report = {
        "test_mae": m["test_mae"], "test_std": m["test_std"], "val_mae": m["val_mae"],
        "test_mae_stream": m["test_mae_stream"], "test_std_stream": m["test_std_stream"], "val_mae_stream": m["val_mae_stream"],
        "per_output_mae": m["per_output_mae"], "per_output_mae_stream": m["per_output_mae_stream"],
        "train_seconds": m["train_seconds"],
        **{k: m[k] for k in ("init_test_mae", "init_test_mae_stream", "init_val_mae") if k in m},
        "paper": {"test_mae": 0.110, "test_std": 0.132},
        "fit": {k: m[k] for k in ("stop_reason", "best_epoch", "epochs", "n_train_sequences", "n_train_hours", "num_threads", "eval_seconds", "n_test_predictions", "test_window_stride")},
        "checkpoint": str(path),
    }
    if cfg.benchmark.enabled:
        report["speed"] = speed_comparison(model, cfg, batch_sizes=list(cfg.benchmark.batch_sizes), repeats=int(cfg.benchmark.repeats))
    losses = path.parent / "losses.csv"
    if losses.exists():
        shutil.copy2(losses, run_dir / "losses.csv")
    atomic_write_json(run_dir / "surrogate.json", report)
    log.info("test MAE %.4f C (std %.4f) windowed, %.4f C streaming; val %.4f C; train %.0f s -> %s",
             report["test_mae"], report["test_std"], report["test_mae_stream"], report["val_mae"], report["train_seconds"], path)
    return report


if __name__ == "__main__":
    main()
