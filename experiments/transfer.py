"""Transfer to another building: export simulated "measurements" and compare fine-tuning.

    python experiments/transfer.py init_from=<surrogate.pt>                 # conf/transfer.yaml
    python experiments/transfer.py init_from=<surrogate.pt> transfer.n_seasons=3 surrogate.fit.max_epochs=10

:func:`export_simulated_building` simulates ``transfer.n_seasons`` seasons of a building whose
parameter groups are scaled (``transfer.scale`` -> ``building.scale``: envelope, emitter,
capacity) at ``transfer.city`` and writes them in the measured-data CSV schema
(docs/measured-data.md) as ``target_building.csv`` in the run folder. :func:`transfer_experiment`
scores the pre-trained surrogate on that data's test split before and after fine-tuning, and a
surrogate trained from scratch on the same hours; the app writes them to ``transfer.json``.
The exported dataset and both fits are cached like any other (a rerun reuses them).
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import hydra
import pandas as pd
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from torchdh.building import make_physics_model
from torchdh.config import check_config
from torchdh.data import load_or_build
from torchdh.surrogate.api import load_or_fit_surrogate
from torchdh.surrogate.measured import SiteLocation, export_measured_csv
from torchdh.surrogate.model import load_surrogate
from torchdh.surrogate.sequences import hourly_view
from torchdh.utils.io import atomic_write_json, to_plain
from torchdh.weather import get_city

log = logging.getLogger("transfer")

#: Metrics of each fit copied into transfer.json.
FIT_METRICS = (
    "test_mae",
    "test_std",
    "test_mae_stream",
    "val_mae",
    "train_seconds",
    "epochs",
    "best_epoch",
    "n_train_hours",
)


def export_simulated_building(
    cfg: Mapping[str, Any],
    path: str | Path,
    n_seasons: int,
    scale: Mapping[str, float],
    city: str,
    weather_seed_base: int,
    progress: bool = False,
) -> tuple[Path, SiteLocation]:
    """Simulate ``n_seasons`` at ``city`` with ``building.scale`` = ``scale`` and write the CSV at ``path``.

    ``cfg`` holds the ``building``, ``weather`` and ``dataset`` groups (and optionally ``paths``).
    Season i uses weather seed ``weather_seed_base + i`` and is stamped from ``weather.start``
    of year ``weather.year + i`` (the solar geometry of neighbouring years differs by < 0.3 deg).
    The seeds must lie below the environment's training pool (checked by the dataset build).
    Returns (csv path, site).
    """
    plain = {k: copy.deepcopy(to_plain(cfg[k])) for k in ("building", "weather", "dataset")}
    plain["building"]["scale"] = {**plain["building"].get("scale", {}), **to_plain(scale)}
    plain["dataset"].update(n_series=int(n_seasons), cities=[city], weather_seed_base=int(weather_seed_base))
    if "paths" in cfg:
        plain["paths"] = cfg["paths"]  # resolved only when used (it may read the Hydra run)
    data = load_or_build(plain, progress=progress)
    c = get_city(city)
    site = SiteLocation(c.latitude, c.longitude, c.elevation, int(c.utc_offset))
    start, year = str(plain["weather"]["start"]), int(plain["weather"]["year"])
    starts = [pd.Timestamp(f"{year + i}-{start} 00:00") for i in range(n_seasons)]
    rooms = make_physics_model(plain["building"]).room_names
    return export_measured_csv(path, hourly_view(data), starts, site, room_names=rooms), site


def transfer_experiment(
    cfg: DictConfig, init_from: str | Path, csv_path: str | Path, site: SiteLocation, progress: bool = False
) -> dict[str, Any]:
    """Test MAE (C) on the exported building: pre-trained (before), fine-tuned (after), from scratch.

    ``cfg`` is composed with ``data=measured`` (conf/transfer.yaml); its ``data.path``,
    ``data.site`` and ``init_from`` are set here for each fit.
    """
    base = OmegaConf.to_container(cfg, resolve=False)
    results: dict[str, Any] = {"csv": str(csv_path), "split": list(cfg.data.split)}
    for name, init in (("finetune", str(init_from)), ("scratch", None)):
        run = OmegaConf.create(copy.deepcopy(base))
        run.data.path = str(csv_path)
        run.data.site = {
            "latitude": site.latitude,
            "longitude": site.longitude,
            "elevation": site.elevation,
            "utc_offset": site.utc_offset,
        }
        run.init_from = init
        m = load_surrogate(load_or_fit_surrogate(run, progress=progress, resume=bool(run.get("resume", True)))).metrics
        results[name] = {k: m[k] for k in FIT_METRICS}
        if init:
            results["before"] = {
                "test_mae": m["init_test_mae"],
                "test_mae_stream": m["init_test_mae_stream"],
                "val_mae": m["init_val_mae"],
            }
    return results


@hydra.main(config_path="../conf", config_name="transfer", version_base="1.3")
def main(cfg: DictConfig) -> dict[str, Any]:
    check_config(cfg)  # a misspelt key or a wrong type is refused before any work
    torch.set_num_threads(int(cfg.num_threads))
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    t = cfg.transfer
    csv_path, site = export_simulated_building(
        cfg,
        run_dir / "target_building.csv",
        n_seasons=int(t.n_seasons),
        scale=t.scale,
        city=str(t.city),
        weather_seed_base=int(t.weather_seed_base),
        progress=bool(cfg.progress),
    )
    comparison = transfer_experiment(cfg, cfg.init_from, csv_path, site, progress=bool(cfg.progress))
    results = {"transfer": to_plain(t), **comparison}
    atomic_write_json(run_dir / "transfer.json", results)
    log.info(
        "test MAE on the target building: %.4f C as is, %.4f C fine-tuned, %.4f C from scratch -> %s",
        results["before"]["test_mae"],
        results["finetune"]["test_mae"],
        results["scratch"]["test_mae"],
        run_dir / "transfer.json",
    )
    return results


if __name__ == "__main__":
    main()
