"""Train an agent (paper: DQN Agent 1 / Agent 2; or DDPG / TD3) and evaluate it against the baselines.

    python train.py                                             # Agent 1, constant target, seed 0
    python train.py agent=td3 seed=0                            # continuous offsets in [-3, 3] K (agent=ddpg)
    python train.py agent=residual reward=two_level seed=1 hydra.run.dir=DIR
    python train.py agent=incremental hydra.run.dir=DIR resume=true   # continue an interrupted run
    python train.py -m agent=incremental,residual seed=0,1,2    # sweep (joblib, local cores)
    python train.py -m agent=incremental,residual 'train.seeds=[0,1,2]'   # 3 seeds per process, vectorised
    python summarize.py outputs/sweeps/<date>                   # table with 95 % intervals

Reads top to bottom: the artifact stage (dataset -> surrogate -> fitted baselines, each
cached by the hash of what it is computed from), training, evaluation, reports. Writes into
the run folder: ``checkpoint.pt`` (the whole training state),
``agent.pt`` (the greedy network), ``train_log.csv``, ``results.json`` (evaluation schema
plus ``train_frames``, ``train_seconds``, ``frames_per_second``), ``results.md`` and PNG figures.
"""

from __future__ import annotations

import copy
import resource
import time
from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig, open_dict

import torchdh.config  # noqa: F401  (registers the ${seed_tag:...} resolver of conf/train.yaml)
from torchdh.agents import (
    AGENT_FILE,
    TrainSettings,
    agent_action_space,
    load_agent_file,
    load_policy,
    save_agent,
    seed_run_dirs,
    stacked_learner_of,
    train_seeds,
)
from torchdh.artifacts import prepare
from torchdh.config import check_config
from torchdh.evaluation import AgentSpec, EvaluationSettings, evaluation_backends, evaluation_policies, run_evaluation
from torchdh.reports import agent_label, network_layout, results_table, write_figures
from torchdh.utils.io import atomic_write_json, atomic_write_text, to_plain


def run(cfg: DictConfig, run_dir: Path) -> dict:
    """Prepare the artifacts, train, save the agent, evaluate, report; returns the results mapping
    (with ``train.seeds``: the seeds train together and each seed's folder gets its own; the
    mapping returned is then ``{"seeds": {seed: results}}``)."""
    torch.set_num_threads(int(cfg.train.num_threads))
    wall_start = time.perf_counter()
    progress = bool(cfg.get("progress", True))
    evaluate = bool(cfg.evaluate) and cfg.train.get("max_rounds") is None
    group = cfg.train.get("seeds")
    seeds = [int(cfg.seed)] if group is None else [int(s) for s in group]
    compiled = bool(cfg.train.compile)
    stacked_learner_of(str(cfg.agent._target_), len(seeds) > 1 or compiled, compiled)  # refused before the fits
    backends = {str(cfg.train.model), *(evaluation_backends(cfg) if evaluate else [])}
    artifacts = prepare(cfg, backends=sorted(backends), baselines=evaluation_policies(cfg) if evaluate else ())
    trained = train_seeds(
        TrainSettings.from_config(cfg),
        run_dir,
        artifacts.env,
        seeds,
        resume=bool(cfg.resume),
        progress=progress,
        max_rounds=cfg.train.get("max_rounds"),
    )
    outputs = {}
    baseline_runs: dict = {}  # the baselines' rollouts, shared by the seeds' evaluations (they do not depend on them)
    for seed, seed_dir, result in zip(seeds, seed_run_dirs(run_dir, seeds), trained):
        seed_cfg = cfg if group is None else _with_seed(cfg, seed)
        outputs[seed] = _report(seed_cfg, seed_dir, artifacts, result, evaluate, wall_start, progress, baseline_runs)
    return outputs[seeds[0]] if group is None else {"seeds": outputs}


def _with_seed(cfg: DictConfig, seed: int) -> DictConfig:
    """``cfg`` as the single-seed run of ``seed`` would have it (its results and titles name it)."""
    seed_cfg = copy.deepcopy(cfg)
    with open_dict(seed_cfg):
        seed_cfg.seed = int(seed)
        seed_cfg.train.seeds = None
    return seed_cfg


def _report(
    cfg: DictConfig,
    run_dir: Path,
    artifacts,
    result,
    evaluate: bool,
    wall_start: float,
    progress: bool,
    baseline_runs: dict,
) -> dict:
    """Save one seed's agent, evaluate it with the baselines, write results.json/.md and figures."""
    agent_path = run_dir / AGENT_FILE
    save_agent(result.agent, agent_path, cfg.agent, result.obs_dim, result.n_actions)
    summary = {
        "train_frames": result.frames,
        "train_seconds": round(result.seconds, 2),
        "frames_per_second": round(result.frames_per_second, 1),
        "train_episodes": len(result.log),
        "replay_mb": round(result.replay_bytes / 2**20, 1),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "agent": to_plain(cfg.agent),
        "reward": str(cfg.reward.name),
        "building": str(cfg.building.name),
        "seed": int(cfg.seed),
    }
    if cfg.train.get("max_rounds") is not None:
        # an intentionally time-boxed session: report how far it got, no evaluation
        atomic_write_json(run_dir / "train_summary.json", summary)
        return summary
    results: dict = {}
    if evaluate:
        saved = load_agent_file(agent_path)  # the mode and action space the file records
        spec = AgentSpec(
            action_mode=str(saved["action_mode"]),
            make_policy=lambda env: load_policy(agent_path, env=env, cfg=cfg),
            observe_forecast=bool(cfg.agent.get("observe_forecast", False)),
            action_space=agent_action_space(saved),
        )
        settings = EvaluationSettings.from_config(cfg)
        results = run_evaluation(
            settings, artifacts, extra={"agent": spec}, out_dir=run_dir, baseline_runs=baseline_runs
        )
    results.update(summary)
    results["wall_seconds"] = round(time.perf_counter() - wall_start, 2)
    atomic_write_json(run_dir / "results.json", results)
    labels = {"agent": agent_label(str(cfg.agent.action_mode), str(cfg.agent.algorithm))}
    if results.get("policies"):
        title = (
            f"# {labels['agent']}, reward={cfg.reward.name}, seed={cfg.seed}\n\n"
            f"Trained {result.frames:,} frames in {result.seconds:.0f} s ({result.frames_per_second:.0f} frames/s).\n\n"
        )
        atomic_write_text(run_dir / "results.md", title + results_table(results, labels))
    if bool(cfg.figures):
        band = cfg.evaluation.comfort_band
        unit = "K^2 h" if str(cfg.reward.get("comfort", "absolute")) == "squared" else "K h"
        if cfg.reward.get("cost_weight") is not None:
            unit += f" - {cfg.reward.cost_weight} x the bill"
        write_figures(
            run_dir,
            result.log,
            policies=list(results.get("policies") or ("agent", "water_curve", "pid")),  # an evaluated MPC too
            labels=labels,
            comfort_band=(float(band.below), float(band.above)),
            results=results,
            reward_unit=unit,
            network=network_layout(cfg.building),
        )
    return results


@hydra.main(version_base="1.3", config_path="conf", config_name="train")
def main(cfg: DictConfig) -> None:
    check_config(cfg)  # a misspelt key or a wrong type is refused before any work
    from hydra.core.hydra_config import HydraConfig

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    results = run(cfg, run_dir)
    per_seed = results["seeds"] if "seeds" in results else {int(cfg.seed): results}
    for seed_dir, seed_results in zip(seed_run_dirs(run_dir, list(per_seed)), per_seed.values()):
        if seed_results.get("policies"):
            print((seed_dir / "results.md").read_text())
    print(f"run folder: {run_dir}")


if __name__ == "__main__":
    main()
