"""Evaluate control policies on the test city's seasons (paper, Table 1): a thin Hydra app.

    python evaluate.py                                  # baselines on the detailed building
    python evaluate.py evaluation.models=both hydra.run.dir=DIR   # ... on the surrogate and the building
    python evaluate.py +agents.agent.loader=torchdh.agents:load_policy +agents.agent.checkpoint=RUN/agent.pt

Reads top to bottom: compose the config (Hydra), prepare the artifacts (surrogate when a
backend needs it, the fitted baselines), run the protocol (:mod:`torchdh.evaluation`), write
``results.json``, ``results.md`` (Table 1's layout), ``rollouts/`` and the PNG figures
(``figures=false``: none) into the run folder.
"""

from __future__ import annotations

from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig

from torchdh.artifacts import prepare
from torchdh.config import check_config
from torchdh.evaluation import EvaluationSettings, run_evaluation
from torchdh.reports import network_layout, results_table, write_figures
from torchdh.utils.io import atomic_write_json, atomic_write_text


@hydra.main(version_base="1.3", config_path="conf", config_name="evaluate")
def main(cfg: DictConfig) -> None:
    check_config(cfg)  # a misspelt key or a wrong type is refused before any work
    from hydra.core.hydra_config import HydraConfig

    torch.set_num_threads(1)
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    settings = EvaluationSettings.from_config(cfg)
    artifacts = prepare(cfg, backends=list(settings.backends), baselines=list(settings.baselines))
    results = run_evaluation(settings, artifacts, out_dir=out_dir)
    atomic_write_json(out_dir / "results.json", results)
    atomic_write_text(out_dir / "results.md", results_table(results))
    if bool(cfg.figures):
        write_figures(
            out_dir,
            [],
            policies=list(results["policies"]),
            backends=list(settings.backends),
            comfort_band=settings.comfort_band,
            results=results,
            network=network_layout(cfg.building),
        )
    figures = " and the figures" if cfg.figures else ""
    print(f"wrote {out_dir / 'results.json'} and {out_dir / 'results.md'}{figures}")


if __name__ == "__main__":
    main()
