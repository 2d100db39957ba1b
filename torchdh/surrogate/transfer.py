"""Transfer to another building: export simulated "measurements" and compare fine-tuning.

:func:`export_simulated_building` simulates a few seasons of a building whose parameter
groups are scaled (``building.scale``: envelope, emitter, capacity), at one site, and writes
them in the measured-data CSV schema (docs/measured-data.md). :func:`transfer_experiment`
scores a pre-trained surrogate on that building before and after fine-tuning, and a
surrogate trained from scratch on the same little data.

    python -m torchdh.surrogate.transfer init_from=<surrogate.pt> [out=transfer.json] [overrides]
"""

from __future__ import annotations

import copy
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import DictConfig, OmegaConf

from torchdh.surrogate.measured import Site, export_measured_csv
from torchdh.surrogate.sequences import hourly_view
from torchdh.utils.io import atomic_write_json, to_plain

#: A building 20 % leakier with a 20 % weaker floor emitter than the default.
DEFAULT_TARGET_SCALE = {"envelope": 1.2, "emitter": 0.8, "capacity": 1.0}
#: Weather seeds of exported seasons (below torchdh.data.EVALUATION_SEED_BASE, far from the dataset's).
EXPORT_SEED_BASE = 900_000_000


def export_simulated_building(
    cfg: Mapping[str, Any],
    path: str | Path,
    n_seasons: int = 2,
    scale: Mapping[str, float] | None = None,
    city: str = "Beijing",
    weather_seed_base: int = EXPORT_SEED_BASE,
    progress: bool = False,
) -> tuple[Path, Site]:
    """Simulate ``n_seasons`` at ``city`` with ``building.scale`` = ``scale`` and write the CSV.

    Season i is stamped from ``weather.start`` of year ``weather.year + i`` (the solar
    geometry of neighbouring years differs by < 0.3 deg). Returns (csv path, site).
    """
    from torchdh.data import load_or_build
    from torchdh.weather import get_city

    plain = {k: copy.deepcopy(to_plain(cfg[k])) for k in ("building", "weather", "dataset") if k in cfg}
    plain["building"]["scale"] = {**plain["building"].get("scale", {}), **dict(scale or DEFAULT_TARGET_SCALE)}
    plain["dataset"].update(n_series=int(n_seasons), cities=[city], weather_seed_base=int(weather_seed_base))
    if "paths" in cfg:
        plain["paths"] = cfg["paths"]
    data = load_or_build(plain, progress=progress)
    c = get_city(city)
    site = Site(c.latitude, c.longitude, c.elevation, int(c.utc_offset))
    start = str(plain["weather"]["start"])
    year = int(plain["weather"]["year"])
    starts = [pd.Timestamp(f"{year + i}-{start} 00:00") for i in range(n_seasons)]
    from torchdh.building import BuildingModel

    rooms = BuildingModel.from_config(plain["building"]).room_names
    return export_measured_csv(path, hourly_view(data), starts, site, room_names=rooms), site


def transfer_experiment(cfg: DictConfig, init_from: str | Path, csv_path: str | Path, site: Site, progress: bool = False) -> dict[str, Any]:
    """Test MAE on the exported building: pre-trained (before), fine-tuned (after), from scratch.

    ``cfg`` is a ``fit_surrogate`` config composed with ``data=measured``.
    """
    from torchdh.surrogate.api import load_or_fit_surrogate
    from torchdh.surrogate.model import load_surrogate

    base = OmegaConf.to_container(cfg, resolve=False)
    results: dict[str, Any] = {"csv": str(csv_path), "split": list(cfg.data.split)}
    for name, init in (("finetune", str(init_from)), ("scratch", None)):
        run = OmegaConf.create(copy.deepcopy(base))
        run.data.path = str(csv_path)
        run.data.site = {"latitude": site.latitude, "longitude": site.longitude, "elevation": site.elevation, "utc_offset": site.utc_offset}
        run.init_from = init
        model = load_surrogate(load_or_fit_surrogate(run, progress=progress))
        m = model.metrics
        results[name] = {k: m[k] for k in ("test_mae", "test_std", "test_mae_stream", "val_mae", "train_seconds", "epochs", "best_epoch", "n_train_hours")}
        if init:
            results["before"] = {"test_mae": m["init_test_mae"], "test_mae_stream": m["init_test_mae_stream"], "val_mae": m["init_val_mae"]}
    return results


def main(argv: Sequence[str]) -> dict[str, Any]:
    from torchdh.config import compose_config

    args = dict(a.split("=", 1) for a in argv if a.split("=", 1)[0] in ("init_from", "out", "n_seasons"))
    overrides = [a for a in argv if a.split("=", 1)[0] not in ("init_from", "out", "n_seasons")]
    if not any(o.startswith("paths.cache_dir=") for o in overrides):  # no Hydra run here to resolve the default
        overrides.insert(0, f"paths.cache_dir={os.environ.get('TORCHDH_CACHE', Path.cwd() / '.cache' / 'torchdh')}")
    base = compose_config(config_name="fit_surrogate", overrides=overrides)
    csv_dir = Path(args.get("out", "transfer.json")).resolve().parent
    csv_path, site = export_simulated_building(base, csv_dir / "target_building.csv", n_seasons=int(args.get("n_seasons", 2)))
    cfg = compose_config(config_name="fit_surrogate", overrides=["data=measured", f"data.path={csv_path}", *overrides])
    results = transfer_experiment(cfg, args["init_from"], csv_path, site, progress=True)
    atomic_write_json(args.get("out", "transfer.json"), results)
    print(results)
    return results


if __name__ == "__main__":
    import torch

    torch.set_num_threads(1)
    main(sys.argv[1:])
