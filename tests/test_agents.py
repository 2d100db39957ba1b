"""DQN agent pieces: replay re-stacking, epsilon schedule, target updates, loss decrease, policy file."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from torchdh.agents import DQNAgent, FrameReplayBuffer, StackedDQN, TrainSettings, load_policy, save_agent
from torchdh.config import compose_config
from torchdh.envs import EnvArtifacts


def compose(name, overrides):
    return compose_config(overrides, config_name=name)


SMALL = [
    "train.model=physics",
    "env.water_curve=[40.0,-1.0]",  # a fixed warm-up curve: no PSO fit in these tests
    "env.control_hours=30",
    "env.warmup_hours=30",
    "train.num_envs=3",
    "train.episodes=3",
]


@pytest.fixture(scope="module")
def cfg():
    return compose("train", SMALL)


@pytest.fixture(scope="module")
def rollout(cfg):
    """Two consecutive episodes of 3 envs under a random policy, as the collector yields them."""
    from torchrl.collectors import Collector

    from torchdh.agents import make_train_env

    env = make_train_env(TrainSettings.from_config(cfg), EnvArtifacts())
    n = 2 * 30 * 3
    collector = Collector(env, None, frames_per_batch=3, total_frames=n, auto_register_policy_transforms=False)
    batches = [b.clone() for b in collector]
    collector.shutdown()
    return env, torch.cat(batches, dim=1)  # [B, T]


def _buffer(env, capacity: int) -> FrameReplayBuffer:
    from torchdh.agents import history_shape

    H, F = history_shape(env)
    K = env.full_action_spec["action"].shape[-1]
    return FrameReplayBuffer(capacity, n_envs=3, frame_dim=F, history=H, n_actions=K, min_episode_steps=30)


def _extend(buf, env, data):
    step = data["season_hour"] - env.base_env.warmup_hours
    for t in range(data.shape[1]):  # one collector batch at a time, as in training
        buf.extend(data[:, t : t + 1], step[:, t : t + 1])


def test_a_replay_too_small_to_keep_a_history_refuses_to_wrap(rollout):
    env, data = rollout
    H = _buffer(env, 10_000).history
    buf = _buffer(env, 3 * H)  # 3 envs: fewer than (H + 1) x 3 transitions
    with pytest.raises(ValueError, match="cannot wrap around"):
        _extend(buf, env, data)


def test_replay_restacks_the_exact_observations(rollout):
    env, data = rollout
    buf = _buffer(env, 10_000)
    _extend(buf, env, data)
    assert len(buf) == data.numel()
    # global write order is time-major: index t * B + b
    g = torch.arange(data.numel())
    out = buf.gather(g)
    flat = data.transpose(0, 1).reshape(-1)
    torch.testing.assert_close(out["observation"], flat["observation"], rtol=0, atol=0)
    torch.testing.assert_close(out["next", "observation"], flat["next", "observation"], rtol=0, atol=0)
    torch.testing.assert_close(out["action"], flat["action"].long())
    torch.testing.assert_close(out["next", "reward"], flat["next", "reward"])
    assert torch.equal(out["next", "done"], flat["next", "done"])
    # the history really spans warm-up frames and previous steps (not a repeated frame)
    obs = out["observation"][5].reshape(25, -1)
    assert not torch.allclose(obs[0], obs[-1])


def test_replay_ring_never_samples_a_lost_history(rollout):
    env, data = rollout
    buf = _buffer(env, 100)  # smaller than the 180 transitions: the ring wraps
    _extend(buf, env, data)
    g = buf.sample_indices(4000)
    assert g.min() >= buf.written - buf.capacity
    flat = data.transpose(0, 1).reshape(-1)
    out = buf.gather(g)
    torch.testing.assert_close(out["observation"], flat["observation"][g], rtol=0, atol=0)
    # the transitions whose 24-hour history was overwritten are never drawn
    s = flat["season_hour"][g, 0] - env.base_env.warmup_hours
    assert ((g - s.clamp(max=24) * 3) >= buf.written - buf.capacity).all()
    # and state_dict round-trips
    other = _buffer(env, 100)
    other.load_state_dict(buf.state_dict())
    torch.testing.assert_close(other.gather(g)["observation"], out["observation"])


def _agent(cfg, total_frames=1000, **over):
    acfg = dict(cfg.agent)
    acfg.update(over)
    return DQNAgent.build(acfg, obs_dim=8, n_actions=4, total_frames=total_frames)


def _fixed_batch(n=32, obs_dim=8, n_actions=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(n, obs_dim, generator=g)
    return TensorDict(
        {
            "observation": obs,
            "action": torch.nn.functional.one_hot(torch.randint(n_actions, (n,), generator=g), n_actions),
            "next": {
                "observation": torch.randn(n, obs_dim, generator=g),
                "reward": -obs[:, :1].abs(),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        [n],
    )


def test_epsilon_schedule_is_linear_over_80_percent(cfg):
    torch.manual_seed(0)
    agent = _agent(cfg, total_frames=1000)
    assert agent.exploration.value == pytest.approx(1.0)
    agent.exploration.anneal(400)  # half of the 800 annealing frames
    assert agent.exploration.value == pytest.approx(0.55, abs=1e-7)
    agent.exploration.anneal(800)
    assert agent.exploration.value == pytest.approx(0.1, abs=1e-7)
    agent.exploration.anneal(1000)
    assert agent.exploration.value == pytest.approx(0.1, abs=1e-7)
    # at the paper's scale too: TorchRL's per-frame float32 decrements reached 0.1 at 80.5 % of the frames
    # (0.5556 at the half-way frame; review, 2026-12-22)
    paper = _agent(cfg, total_frames=564_900)
    paper.exploration.anneal(225_960)
    assert paper.exploration.value == pytest.approx(0.55, abs=1e-6)
    paper.exploration.anneal(451_919)
    assert 0.1 < paper.exploration.value < 0.1 + 1e-5


def test_target_network_is_copied_every_interval(cfg):
    torch.manual_seed(0)
    agent = _agent(cfg, target_update_interval=5)
    batch = _fixed_batch()
    params = agent.loss.value_network_params
    target = agent.loss.target_value_network_params
    copies = []
    for _ in range(1, 13):
        agent.update(batch)
        same = all(torch.equal(a, b) for a, b in zip(params.values(True, True), target.values(True, True)))
        copies.append(same)
    assert [u for u, c in enumerate(copies, 1) if c] == [5, 10]


def test_loss_decreases_on_a_fixed_batch(cfg):
    torch.manual_seed(0)
    agent = _agent(cfg, target_update_interval=10_000)
    batch = _fixed_batch()
    losses = [float(agent.update(batch)) for _ in range(200)]
    assert losses[-1] < 0.1 * losses[0]


def test_greedy_policy_file_round_trip(cfg, tmp_path, rollout):
    env, data = rollout
    from torchdh.agents import history_shape

    H, F = history_shape(env)
    K = env.full_action_spec["action"].shape[-1]
    torch.manual_seed(0)
    agent = DQNAgent.build(cfg.agent, (H + 1) * F, K, 1000)
    path = save_agent(agent, tmp_path / "agent.pt", cfg.agent, (H + 1) * F, K)
    policy = load_policy(path, env=env)
    obs = data[:, :4].reshape(-1).select("observation")
    expect = agent.actor(obs.clone())["action"]
    assert torch.equal(policy(obs.clone())["action"], expect)
    with pytest.raises(ValueError, match="expects observation"):
        small = compose("train", SMALL + ["env.history.hours=4"])
        from torchdh.agents import make_train_env

        load_policy(path, env=make_train_env(TrainSettings.from_config(small), EnvArtifacts()))


@pytest.mark.parametrize("loss_function,double", [("smooth_l1", False), ("l2", True)])
def test_lean_loss_equals_dqnloss(cfg, loss_function, double):
    torch.manual_seed(0)
    agent = _agent(cfg, loss_function=loss_function, double_dqn=double, target_update_interval=3)
    batch = _fixed_batch()
    batch["next", "terminated"][:5] = True  # terminal transitions do not bootstrap
    for _ in range(4):  # target != online after a few updates
        agent.update(batch)
    params = [p for g in agent.optimizer.param_groups for p in g["params"]]
    reference = agent.loss(batch.clone())["loss"]
    ref_grads = torch.autograd.grad(reference, params)
    from torchdh.agents.dqn import _td_to_tensors

    lean = agent.lean_loss(*_td_to_tensors(batch))
    lean_grads = torch.autograd.grad(lean, params)
    torch.testing.assert_close(lean, reference)
    for a, b in zip(lean_grads, ref_grads):
        torch.testing.assert_close(a, b)


def test_fast_adam_step_equals_optimizer_step(cfg):
    batch = _fixed_batch()
    torch.manual_seed(0)
    fast = _agent(cfg)
    torch.manual_seed(0)
    slow = _agent(cfg)
    slow._adam_step = slow.optimizer.step  # the reference: torch.optim.Adam.step
    for _ in range(5):
        fast.update(batch)
        slow.update(batch)
    for a, b in zip(fast._online, slow._online):
        assert torch.equal(a, b)


def test_load_policy_refuses_an_env_of_another_action_mode(cfg, tmp_path, rollout):
    """Regression: a residual agent loaded for an incremental env used to run silently as incremental."""
    from torchdh.agents import env_action_mode, history_shape, make_train_env, saved_action_mode

    env, _ = rollout
    assert env_action_mode(env) == "incremental"
    H, F = history_shape(env)
    K = env.full_action_spec["action"].shape[-1]
    residual = compose("train", SMALL + ["agent=residual"])
    agent = DQNAgent.build(residual.agent, (H + 1) * F, K, 1000)
    path = save_agent(agent, tmp_path / "agent.pt", residual.agent, (H + 1) * F, K)
    assert saved_action_mode(path) == "residual"
    with pytest.raises(ValueError, match="action_mode='residual'.*action_mode='incremental'"):
        load_policy(path, env=env)
    residual_env = make_train_env(TrainSettings.from_config(residual), EnvArtifacts())
    assert env_action_mode(residual_env) == "residual"
    policy = load_policy(path, env=residual_env)
    obs = residual_env.reset().select("observation")
    assert torch.equal(policy(obs.clone())["action"], agent.actor(obs.clone())["action"])


def test_train_env_counts_steps_and_sums_rewards_with_torchrl_transforms(rollout):
    """StepCounter / RewardSum in the lock-step batch: the replay's step and the logged returns."""
    env, data = rollout  # two 30-step episodes of 3 envs
    step = (data["season_hour"] - env.base_env.warmup_hours).reshape(3, -1)
    assert torch.equal(data["step_count"].reshape(3, -1), step)
    assert step[:, 0].eq(0).all() and step[:, 30].eq(0).all()
    reward = data["next", "reward"].reshape(3, -1).double()
    returns = data["next", "episode_reward"].reshape(3, -1)
    torch.testing.assert_close(returns[:, 29].double(), reward[:, :30].sum(1), rtol=1e-6, atol=1e-4)
    torch.testing.assert_close(returns[:, 59].double(), reward[:, 30:].sum(1), rtol=1e-6, atol=1e-4)


def test_stacked_update_is_each_seeds_update(cfg):
    """One stacked update of 3 seeds = each seed's DQNAgent update on its own batch, to float
    rounding (batched kernels and the fused Adam's vector tail round differently)."""
    obs_dim, n_actions, n = 40, 5, 32
    agents, twins = [], []
    for seed in (0, 1, 2):
        for group in (agents, twins):
            torch.manual_seed(seed)
            group.append(DQNAgent.build(cfg.agent, obs_dim, n_actions, 1000, seed=seed))
    stacked = StackedDQN(twins, [0, 1, 2])
    g = torch.Generator().manual_seed(0)
    for _ in range(3):
        batch = (
            torch.randn(3, n, obs_dim, generator=g),
            torch.randint(n_actions, (3, n, 1), generator=g),
            torch.randn(3, n, 1, generator=g),
            torch.randn(3, n, obs_dim, generator=g),
            torch.rand(3, n, 1, generator=g) < 0.1,
        )
        expected = torch.stack([a.lean_loss(*(t[k] for t in batch)) for k, a in enumerate(agents)])
        torch.testing.assert_close(stacked.losses(*batch).detach(), expected.detach(), rtol=1e-6, atol=1e-7)
        for k, a in enumerate(agents):
            a.update(tuple(t[k] for t in batch))
        stacked.update(batch)
    for k, agent in enumerate(stacked.write_back()):
        for a, b in zip(agents[k]._online, agent._online):
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-7)
        assert not torch.equal(stacked.online[0][0], stacked.online[0][1])


def test_shared_replay_gives_each_seed_its_own_buffers_draws(rollout):
    """3 seeds of 1 env each in one buffer (the ring wraps) = 3 single-env buffers."""
    from torchdh.agents import history_shape

    env, data = rollout  # [3 envs, 60 steps]
    H, F = history_shape(env)
    K = env.full_action_spec["action"].shape[-1]
    sizes = dict(frame_dim=F, history=H, n_actions=K, min_episode_steps=30)
    shared = FrameReplayBuffer(3 * 40, n_envs=3, seed=[7, 8, 9], **sizes)
    _extend(shared, env, data)
    singles = []
    for b, seed in enumerate((7, 8, 9)):
        single = FrameReplayBuffer(40, n_envs=1, seed=seed, **sizes)
        _extend(single, env, data[b : b + 1])
        singles.append(single)
    drawn = shared.sample_indices(500)
    assert torch.equal(drawn.view(3, 500) % 3, torch.arange(3).view(3, 1).expand(3, 500))  # own rows only
    together = shared.gather_tensors(drawn)
    alone = [s.sample_tensors(500) for s in singles]
    for i, column in enumerate(together):
        assert torch.equal(column, torch.cat([a[i] for a in alone])), i
    with pytest.raises(ValueError, match="whole steps"):
        FrameReplayBuffer(3 * 41, n_envs=6, seed=[7, 8, 9], **sizes)


def _stacked_batch(K: int, n: int, obs_dim: int, n_actions: int, seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    return (
        torch.randn(K, n, obs_dim, generator=g),
        torch.randint(n_actions, (K, n, 1), generator=g),
        torch.randn(K, n, 1, generator=g),
        torch.randn(K, n, obs_dim, generator=g),
        torch.rand(K, n, 1, generator=g) < 0.2,
    )


def test_per_seed_clipping_is_each_seeds_clip_grad_norm():
    """StackedDQN clips each seed's gradients by that seed's own norm, as clip_grad_norm_ would alone."""
    from torchdh.agents.stacked import _clip_per_seed

    K, max_norm = 3, 1.0
    g = torch.Generator().manual_seed(0)
    grads = [torch.randn(K, 8, 16, generator=g), torch.randn(K, 16, generator=g)]
    for k, scale in enumerate((0.01, 1.0, 10.0)):  # below, near and above the max norm
        for t in grads:
            t[k] *= scale
    clipped = _clip_per_seed(grads, max_norm)
    for k in range(K):
        params = [torch.zeros_like(t[k], requires_grad=True) for t in grads]
        for p, t in zip(params, grads):
            p.grad = t[k].clone()
        torch.nn.utils.clip_grad_norm_(params, max_norm)
        for p, c in zip(params, clipped):
            torch.testing.assert_close(c[k], p.grad, rtol=1e-6, atol=0)


@pytest.mark.parametrize("activation,loss_function,double", [("relu", "smooth_l1", False), ("elu", "l2", True)])
def test_compiled_stacked_update_equals_eager(cfg, activation, loss_function, double):
    """train.compile: the compiled loss, gradients (torch.func.grad) and clipping give the eager
    (autograd) update to float rounding."""
    K, n, obs_dim, n_actions = 2, 24, 8, 4  # n not a power of two: the 1/n of the mean
    learners = []
    for compiled in (False, True):
        agents = []
        for seed in range(K):
            torch.manual_seed(seed)
            agents.append(_agent(cfg, grad_clip=1.0, loss_function=loss_function, double_dqn=double,
                                 network={"num_cells": [16, 8], "activation": activation}))  # fmt: skip
        learners.append(StackedDQN(agents, list(range(K)), compile=compiled))
        with torch.no_grad():  # large targets for seed 1: its Huber loss in the linear part
            learners[-1].target[-1][1].add_(3.0)
    eager, compiled = learners
    for step in range(3):
        batch = _stacked_batch(K, n, obs_dim, n_actions, seed=step)
        torch.testing.assert_close(compiled.update(batch), eager.update(batch), rtol=1e-5, atol=1e-7)
    for a, b, start in zip(compiled.online, eager.online, compiled.target):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
        assert not torch.equal(a, start)  # the updates moved the weights (no target copy yet)


def test_a_runs_random_streams_are_independent():
    """The season draws, the replay's sampling, the exploration and the network's initialisation each have
    their own stream (review, 2026-12-22: the first two and the global generator were all seeded with the
    raw seed, so the replay's first draws were the season draws' numbers)."""
    import itertools

    from torchdh.agents import make_train_env
    from torchdh.agents.plan import RunPlan
    from torchdh.agents.seeds import build_learner, make_replay
    from torchdh.envs import EnvArtifacts

    cfg = compose("train", SMALL)
    env = make_train_env(TrainSettings.from_config(cfg), EnvArtifacts())
    plan = RunPlan.from_env(TrainSettings.from_config(cfg), env)
    learner, _ = build_learner(TrainSettings.from_config(cfg), plan, [0])
    replay = make_replay(TrainSettings.from_config(cfg), plan, [0])
    torch.manual_seed(0)
    states = {
        "seasons": env.base_env.season_generators[0].get_state(),
        "replay": replay.generators[0].get_state(),
        "exploration": learner.exploration.generators[0].get_state(),
        "network": torch.get_rng_state(),
    }
    for (a, x), (b, y) in itertools.combinations(states.items(), 2):
        assert not torch.equal(x, y), (a, b)
