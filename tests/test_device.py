"""``device=cpu|cuda|mps``: training on an accelerator where this machine has one, and the
refusals that say what to do where it has none.

The GPU tests are skipped on a machine without CUDA/MPS (this project's CI); on one with a GPU
they train a tiny run end to end on it and check that it equals the CPU run in distribution
(the same seasons, exploration and initial weights; float kernels differ) and that the saved
policy loads and acts on the CPU.
"""

from __future__ import annotations

import pytest
import torch
from test_agents import compose
from tiny import TINY_RUN

from torchdh.agents import TrainSettings, load_policy, save_agent, train, train_seeds
from torchdh.artifacts import prepare
from torchdh.config import resolve_device
from torchdh.envs import EnvArtifacts, EnvSettings, make_env

ACCELERATORS = [
    pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU here")),
    pytest.param("mps", marks=pytest.mark.skipif(not torch.backends.mps.is_available(), reason="no MPS here")),
]
SMALL = [
    *TINY_RUN,
    "train.num_envs=2",
    "train.episodes=4",
    "agent.learning_starts=20",
    "agent.target_update_interval=20",
]


def test_device_names_are_checked():
    assert resolve_device("cpu") == torch.device("cpu")
    with pytest.raises(ValueError, match="device must be one of"):
        resolve_device("tpu")
    with pytest.raises(ValueError, match="device must be one of"):
        resolve_device("gpu please")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA GPU here.*device=cpu"):
            resolve_device("cuda")


def test_physics_backend_refuses_an_accelerator_with_what_to_do():
    cfg = compose("train", ["env.control_hours=30", "env.water_curve=[40.0,-1.0]", "weather.n_hours=240"])
    env = make_env(
        EnvSettings.from_config(cfg), EnvArtifacts(), backend="physics", action_mode="incremental", batch_size=2
    )
    with pytest.raises(ValueError, match="train.model=surrogate"):
        env.to("cuda")
    assert env.to("cpu") is env  # the CPU is a no-op


def test_env_to_cpu_keeps_every_tensor_where_it_was(tmp_path):
    """DistrictHeatingEnv.to moves its pool, state and backend: after .to('cpu') a rollout is unchanged."""
    cfg = compose("train", ["env.control_hours=30", "env.water_curve=[40.0,-1.0]", "weather.n_hours=240"])
    rollouts = []
    for move in (False, True):
        env = make_env(
            EnvSettings.from_config(cfg),
            EnvArtifacts(),
            backend="physics",
            action_mode="incremental",
            batch_size=2,
            seed=0,
        )
        if move:
            env = env.to("cpu")
        env.set_seed(0)
        torch.manual_seed(0)  # the random actions
        rollouts.append(env.rollout(10, break_when_any_done=False)["next", "observation"])
    assert torch.equal(*rollouts)


def test_env_to_moves_every_tensor_and_leaves_the_shared_surrogate_where_it_was(monkeypatch):
    """On the ``meta`` device (no GPU needed): ``DistrictHeatingEnv.to`` moves every tensor of the base env and
    its backend (a forgotten one is a CPU tensor here: the CPU test above cannot see it), and the surrogate that
    every env built from the same checkpoint shares stays on the CPU (moving it in place crashed the next CPU
    env, e.g. train.py's evaluation after ``device=cuda`` training; review, 2026-12-22). TorchRL's own
    ``EnvBase.to`` (the specs) cannot go to meta (its bounds call ``.item()``), so it is left out here."""
    from tensordict import TensorDictBase
    from torchrl.envs import EnvBase

    monkeypatch.setattr(EnvBase, "to", lambda self, device: self)

    cfg = compose("train", SMALL)
    artifacts = prepare(cfg, backends=["surrogate"], progress=False).env
    env = make_env(
        EnvSettings.from_config(cfg), artifacts, backend="surrogate", action_mode="incremental", batch_size=2
    )
    base, shared = env.base_env, env.base_env.backend.surrogate
    base.to("meta")
    held = {n: v for n, v in vars(base).items() if isinstance(v, (torch.Tensor, TensorDictBase))}
    assert len(held) >= 10, sorted(held)
    assert {n: v.device.type for n, v in held.items() if v.device.type != "meta"} == {}
    assert all(p.device.type == "meta" for p in base.backend.surrogate.parameters())
    assert all(p.device.type == "cpu" for p in shared.parameters())
    rollout = make_env(
        EnvSettings.from_config(cfg), artifacts, backend="surrogate", action_mode="incremental", batch_size=2
    ).rollout(3)
    assert rollout["next", "indoor_temp"].device.type == "cpu" and bool(rollout["next", "indoor_temp"].isfinite().all())


@pytest.mark.parametrize("device", ACCELERATORS)
def test_tiny_training_on_an_accelerator(device, tmp_path):
    cfg = compose("train", [*SMALL, f"device={device}"])
    cpu_cfg = compose("train", SMALL)
    artifacts = prepare(cpu_cfg, backends=["surrogate"], progress=False).env
    on_device = train(TrainSettings.from_config(cfg), tmp_path / device, artifacts, progress=False)
    on_cpu = train(TrainSettings.from_config(cpu_cfg), tmp_path / "cpu", artifacts, progress=False)
    assert all(p.device.type == device for p in on_device.agent._online)
    assert on_device.agent.updates == on_cpu.agent.updates > 0
    # the same seasons and exploration: the first round's returns agree to float kernels
    assert on_device.log[0]["reward"] == pytest.approx(on_cpu.log[0]["reward"], rel=1e-3)
    path = tmp_path / "agent.pt"
    save_agent(on_device.agent, path, cfg.agent, on_device.obs_dim, on_device.n_actions)
    env = make_env(EnvSettings.from_config(cpu_cfg), artifacts, backend="surrogate", batch_size=2)
    policy = load_policy(path, env=env, cfg=cpu_cfg)
    assert env.rollout(5, policy, break_when_any_done=False)["action"].device.type == "cpu"
    # vectorised seeds and the compiled update on the device too
    group = train_seeds(
        TrainSettings.from_config(compose("train", [*SMALL, f"device={device}", "train.compile=true"])),
        tmp_path / "group",
        artifacts,
        [0, 1],
        progress=False,
    )
    assert all(r.agent.updates == on_cpu.agent.updates for r in group)
    # a forecast's error draws (numpy, keyed by season and hour) from an env that lives on the device
    forecast_cfg = compose("train", [*SMALL, "forecast=low", "agent.observe_forecast=true"])
    forecast_env = make_env(EnvSettings.from_config(forecast_cfg), artifacts, backend="surrogate", batch_size=2).to(
        device
    )
    assert forecast_env.rollout(5, break_when_any_done=False)["observation"].device.type == device
