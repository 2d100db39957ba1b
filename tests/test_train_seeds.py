"""Many seeds in one process (``train.seeds``): the vectorised path equals the single-seed one.

- K = 1 through :class:`StackedDQN` is bit-identical to the single-seed trainer (DQNAgent).
- K = 2: each seed's initialisation, seasons, exploration and replay are its own; without
  updates its returns equal its single-seed run's to float rounding (the surrogate's kernels
  on 4 rows round differently than on 2); with updates the fused Adam's vector tail differs
  too (torchdh/agents/stacked.py), and the runs agree in distribution, not bitwise.
- The shared replay gives each seed exactly the draws its own buffer would give.
- A group resumes as one; the seeds' folders hold what single runs write.
"""

from __future__ import annotations

import json

import pytest
import torch
from test_agents import compose
from tiny import TINY_RUN

from torchdh.agents import DQNAgent, TrainSettings, train, train_seeds
from torchdh.artifacts import prepare


def _small_cfg(*extra: str):
    return compose(
        "train",
        [
            *TINY_RUN,
            "train.num_envs=2",
            "train.episodes=6",
            "agent.learning_starts=20",
            "agent.target_update_interval=25",
            *extra,
        ],
    )


@pytest.fixture(scope="module")
def small():
    cfg = _small_cfg()
    return cfg, prepare(cfg, backends=[str(cfg.train.model)], progress=False).env


def _params(agent: DQNAgent) -> list[torch.Tensor]:
    return [p.detach() for p in agent._online] + [p.detach() for p in agent._target]


def test_one_seed_stacked_is_bit_identical_to_the_single_seed_trainer(small, tmp_path):
    cfg, artifacts = small
    with_seed = _small_cfg("seed=3")
    solo = train(TrainSettings.from_config(with_seed), tmp_path / "solo", artifacts, progress=False)
    (stacked,) = train_seeds(
        TrainSettings.from_config(cfg), tmp_path / "stacked", artifacts, [3], progress=False, stacked=True
    )
    assert solo.agent.updates == stacked.agent.updates > 100
    for a, b in zip(_params(solo.agent), _params(stacked.agent)):
        assert torch.equal(a, b)
    assert [r["reward"] for r in solo.log] == [r["reward"] for r in stacked.log]
    assert [r["loss"] for r in solo.log] == [r["loss"] for r in stacked.log]


def test_without_updates_a_group_seed_is_bit_identical_to_its_single_run(small, tmp_path):
    """Seasons, exploration, initialisation: with no gradient step, a group seed is its single run
    (returns to float rounding: the batched surrogate's kernels round by the row count)."""
    _, artifacts = small
    no_learning = ("agent.learning_starts=100000",)
    solos = [
        train(
            TrainSettings.from_config(_small_cfg(f"seed={s}", *no_learning)),
            tmp_path / f"s{s}",
            artifacts,
            progress=False,
        )
        for s in (1, 2)
    ]
    group = train_seeds(
        TrainSettings.from_config(_small_cfg(*no_learning)), tmp_path / "g", artifacts, [1, 2], progress=False
    )
    for solo, member in zip(solos, group):
        assert [r["reward"] for r in member.log] == pytest.approx([r["reward"] for r in solo.log], rel=1e-5)
        for a, b in zip(_params(solo.agent), _params(member.agent)):
            assert torch.equal(a, b)  # the seed's own initialisation
    assert [r["reward"] for r in group[0].log] != [r["reward"] for r in group[1].log]


def test_a_group_resumes_as_the_uninterrupted_group(small, tmp_path):
    cfg, artifacts = small
    full = train_seeds(TrainSettings.from_config(cfg), tmp_path / "full", artifacts, [0, 1], progress=False)
    # different seeds: different networks and returns; each seed's folder has its training log
    assert not torch.equal(full[0].agent._online[0], full[1].agent._online[0])
    assert [r["reward"] for r in full[0].log] != [r["reward"] for r in full[1].log]
    assert full[0].agent.updates == full[1].agent.updates > 100
    assert all((tmp_path / "full" / f"seed{s}" / "train_log.csv").is_file() for s in (0, 1))
    assert (tmp_path / "full" / "checkpoint.pt").is_file()
    part = train_seeds(
        TrainSettings.from_config(cfg), tmp_path / "part", artifacts, [0, 1], progress=False, max_rounds=1
    )
    assert not part[0].complete and part[0].frames == 2 * 48
    resumed = train_seeds(
        TrainSettings.from_config(cfg), tmp_path / "part", artifacts, [0, 1], progress=False, resume=True
    )
    for a, b in zip(full, resumed):
        assert b.complete and a.frames == b.frames
        for x, y in zip(_params(a.agent), _params(b.agent)):
            assert torch.equal(x, y)
        assert [r["reward"] for r in a.log] == [r["reward"] for r in b.log]
    with pytest.raises(ValueError, match="seeds"):
        train_seeds(
            TrainSettings.from_config(cfg), tmp_path / "part", artifacts, [0, 1, 2], progress=False, resume=True
        )
    # the same number of other seeds would continue seeds 0 and 1's networks under new names: refused
    with pytest.raises(ValueError, match=r"checkpoint of seeds \[0, 1\], this run trains seeds \[7, 8\]"):
        train_seeds(TrainSettings.from_config(cfg), tmp_path / "part", artifacts, [7, 8], progress=False, resume=True)
    # a replay that wraps around must keep every stored transition's history (it hung before)
    with pytest.raises(ValueError, match="agent.buffer_size=20 is too small"):
        train_seeds(
            TrainSettings.from_config(_small_cfg("agent.buffer_size=20")),
            tmp_path / "tiny_replay",
            artifacts,
            [0],
            progress=False,
        )


def test_td3_seeds_train_together_as_their_single_runs_and_resume(small, tmp_path):
    """TD3's seeds in one process (:class:`StackedActorCritic`): without updates each seed is its single run
    (returns to float rounding, the same initialisation); a group resumes as the uninterrupted group."""
    _, artifacts = small

    def cfg(*extra: str):
        return compose("train", [*TINY_RUN, "agent=td3", "train.num_envs=2", "train.episodes=6", *extra])

    def networks(result) -> list[torch.Tensor]:
        return [p.detach() for p in result.agent.loss.parameters()]

    quiet = ("agent.learning_starts=100000",)
    solos = [
        train(TrainSettings.from_config(cfg(f"seed={s}", *quiet)), tmp_path / f"s{s}", artifacts, progress=False)
        for s in (1, 2)
    ]
    group = train_seeds(TrainSettings.from_config(cfg(*quiet)), tmp_path / "g", artifacts, [1, 2], progress=False)
    for solo, member in zip(solos, group):
        assert [r["reward"] for r in member.log] == pytest.approx([r["reward"] for r in solo.log], rel=1e-5)
        for a, b in zip(networks(solo), networks(member)):
            assert torch.equal(a, b)
    assert [r["reward"] for r in group[0].log] != [r["reward"] for r in group[1].log]
    learning = cfg("agent.learning_starts=20")
    full = train_seeds(TrainSettings.from_config(learning), tmp_path / "full", artifacts, [0, 1], progress=False)
    assert full[0].agent.updates == full[1].agent.updates > 100
    settings = TrainSettings.from_config(learning)
    part = train_seeds(settings, tmp_path / "part", artifacts, [0, 1], progress=False, max_rounds=1)
    assert not part[0].complete
    resumed = train_seeds(settings, tmp_path / "part", artifacts, [0, 1], progress=False, resume=True)
    for a, b in zip(full, resumed):
        assert b.complete and a.frames == b.frames
        for x, y in zip(networks(a), networks(b)):
            assert torch.equal(x, y)
        assert [r["reward"] for r in a.log] == [r["reward"] for r in b.log]


def test_train_py_with_seeds_writes_one_folder_per_seed(tmp_path):
    import subprocess
    import sys

    from test_train import ROOT

    out = tmp_path / "run"
    cmd = [
        sys.executable, str(ROOT / "train.py"), *TINY_RUN, "train.num_envs=2", "train.episodes=2",
        "agent.learning_starts=20", "train.seeds=[0,1]", "evaluation.models=physics", "evaluation.num_seasons=2",
        "figures=false", f"hydra.run.dir={out}",
    ]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for seed in (0, 1):
        results = json.loads((out / f"seed{seed}" / "results.json").read_text())
        assert results["seed"] == seed and "agent" in results["policies"]
        assert (out / f"seed{seed}" / "agent.pt").is_file()


def test_compiled_single_seed_run_follows_the_eager_one(small, tmp_path):
    """train.compile=true: the seed trains through the compiled stacked update (stacked even at
    K = 1) and stays with the eager run to float rounding over a short run; it resumes."""
    from torchdh.agents import make_train_env
    from torchdh.agents.plan import RunPlan
    from torchdh.agents.seeds import build_learner

    cfg, artifacts = small
    compiled_cfg = _small_cfg("train.compile=true")
    env = make_train_env(TrainSettings.from_config(compiled_cfg), artifacts)
    learner, _ = build_learner(
        TrainSettings.from_config(compiled_cfg), RunPlan.from_env(TrainSettings.from_config(compiled_cfg), env), [0]
    )
    assert learner.compiled and learner.n_seeds == 1
    eager = train(TrainSettings.from_config(cfg), tmp_path / "eager", artifacts, progress=False)
    part = train(
        TrainSettings.from_config(compiled_cfg), tmp_path / "compiled", artifacts, progress=False, max_rounds=1
    )
    compiled = train(
        TrainSettings.from_config(compiled_cfg), tmp_path / "compiled", artifacts, progress=False, resume=True
    )
    assert not part.complete and compiled.complete
    assert compiled.agent.updates == eager.agent.updates > 100
    for a, b in zip(_params(compiled.agent), _params(eager.agent)):
        torch.testing.assert_close(a, b, rtol=1e-3, atol=1e-4)
    assert [r["reward"] for r in compiled.log] == pytest.approx([r["reward"] for r in eager.log], rel=1e-3)
