"""Build (or reuse) the simulated dataset and write ``dataset_summary.json`` in the run folder.

python simulate.py                                  # the paper's 1,373 seasons
python simulate.py dataset.n_series=20 hydra.run.dir=outputs/small
"""

from __future__ import annotations

import time
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from torchdh.config import check_config
from torchdh.data import dataset_dir, load_or_build, read_summary
from torchdh.utils.io import atomic_write_json


@hydra.main(config_path="conf", config_name="simulate", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    check_config(cfg)  # a misspelt key or a wrong type is refused before any work
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    load_or_build(cfg, progress=bool(cfg.progress), force=bool(cfg.force))
    folder = dataset_dir(cfg)
    summary = {k: v for k, v in read_summary(folder).items() if k != "build_seconds"}
    summary["seconds"] = round(time.perf_counter() - t0, 2)
    summary["dataset_path"] = str(folder)
    out = Path(HydraConfig.get().runtime.output_dir) / "dataset_summary.json"
    atomic_write_json(out, summary)
    print(
        f"dataset: {summary['n_series']} seasons x {summary['n_hours']} h, {summary['n_rooms']} rooms, "
        f"split {summary['split']}, energy balance max rel error {summary['energy_balance_max_rel_error']:.1e}, "
        f"{summary['seconds']} s -> {folder}\nsummary: {out}"
    )
    return summary


if __name__ == "__main__":
    main()
