"""The continuous-action agents (agent=ddpg|td3): the action, the lean update, training to evaluation."""

from __future__ import annotations

import json

import pytest
import torch
from omegaconf import open_dict
from tensordict import TensorDict
from tiny import TINY_RUN, TINY_SEASONS
from torchrl.data import Bounded, OneHot

from torchdh.agents import ActorCriticAgent, DQNAgent, TrainSettings, load_policy, saved_action_space, train
from torchdh.config import compose_config
from torchdh.envs import EnvSettings, OffsetAction, make_env

OFFSETS = [-3.0, -1.5, 0.0, 1.5, 3.0]
SMALL = ["train.num_envs=2", "train.episodes=6", "agent.learning_starts=20"]


def test_continuous_offset_is_clipped_to_the_grid_range_and_the_supply_bounds():
    transform = OffsetAction("residual", OFFSETS, 20.0, 50.0, curve=(38.0, -0.6), continuous=True)
    state = TensorDict({"outdoor_temp": torch.tensor([[0.0], [0.0], [-20.0], [0.0]])}, [4])
    action = torch.tensor([[1.25], [-7.0], [3.0], [0.4]])
    setpoint = transform.setpoint(state, action)
    # 38 + 1.25; the offset clipped to -3; 38 + 12 + 3 = 53 clipped to the supply's 50; 38.4
    torch.testing.assert_close(setpoint, torch.tensor([[39.25], [35.0], [50.0], [38.4]]))
    incremental = OffsetAction("incremental", OFFSETS, 20.0, 50.0, continuous=True)
    torch.testing.assert_close(
        incremental.setpoint(TensorDict({"supply_temp": torch.tensor([[30.0]])}, [1]), torch.tensor([[-0.7]])),
        torch.tensor([[29.3]]),
    )


@pytest.mark.parametrize("space", ["continuous", "discrete"])
def test_env_action_spec_follows_the_agents_action_space(space):
    agent = "agent=td3" if space == "continuous" else "agent=residual"
    cfg = compose_config([*TINY_SEASONS, agent], config_name="train")
    env = make_env(EnvSettings.from_config(cfg), backend="physics", batch_size=3)
    spec = env.full_action_spec["action"]
    if space == "continuous":
        assert isinstance(spec, Bounded) and spec.shape == (3, 1) and spec.dtype == torch.float32
        assert float(spec.space.low.min()) == -3.0 and float(spec.space.high.max()) == 3.0  # env.action_offsets' range
        rollout = env.rollout(4)  # random actions from the Bounded spec
        assert rollout["action"].shape == (3, 4, 1)
    else:
        assert isinstance(spec, OneHot) and spec.shape == (3, 13)


def _agent_cfg(algorithm: str, impl: str):
    return compose_config([f"agent={algorithm}", f"agent.loss_impl={impl}"], config_name="train").agent


def _batch(n: int, obs_dim: int) -> TensorDict:
    return TensorDict(
        {
            "observation": torch.randn(n, obs_dim),
            "action": torch.rand(n, 1) * 6 - 3,
            "next": TensorDict(
                {
                    "observation": torch.randn(n, obs_dim),
                    "reward": -torch.rand(n, 1) * 10,
                    "done": torch.rand(n, 1) < 0.1,
                    "terminated": torch.rand(n, 1) < 0.05,
                },
                [n],
            ),
        },
        [n],
    )


@pytest.mark.parametrize("algorithm", ["ddpg", "td3"])
def test_lean_update_equals_torchrls_loss(algorithm):
    """The lean losses, gradients and soft target updates are TorchRL's DDPGLoss / TD3Loss's."""
    spec = Bounded(-3.0, 3.0, shape=(1,))
    agents = {}
    for impl in ("lean", "torchrl"):
        torch.manual_seed(0)
        agents[impl] = ActorCriticAgent.build(_agent_cfg(algorithm, impl), 12, spec, 1000, seed=0)
    torch.manual_seed(1)
    batches = [_batch(16, 12) for _ in range(6)]
    for u, batch in enumerate(batches):
        losses = {}
        for impl, agent in agents.items():
            torch.manual_seed(100 + u)  # TD3's target smoothing noise: the same draw
            losses[impl] = agent.update(batch.clone())
        torch.testing.assert_close(losses["lean"], losses["torchrl"], rtol=1e-6, atol=1e-7)
        for p_lean, p_torchrl in zip(agents["lean"].loss.parameters(), agents["torchrl"].loss.parameters()):
            torch.testing.assert_close(p_lean, p_torchrl, rtol=1e-6, atol=1e-7)
            assert (p_lean.grad is None) == (p_torchrl.grad is None)  # the actor's on its delayed updates only
            if p_lean.grad is not None:
                torch.testing.assert_close(p_lean.grad, p_torchrl.grad, rtol=1e-6, atol=1e-7)
    lean_targets = agents["lean"].loss.target_actor_network_params.flatten_keys(".")
    torchrl_targets = agents["torchrl"].loss.target_actor_network_params.flatten_keys(".")
    online = agents["lean"].loss.actor_network_params.flatten_keys(".")
    for key in lean_targets.keys():
        torch.testing.assert_close(lean_targets[key], torchrl_targets[key], rtol=1e-6, atol=1e-7)
        if online[key].requires_grad:  # a weight (not TanhModule's bounds): the target lags it
            assert not torch.equal(lean_targets[key], online[key])


@pytest.mark.parametrize("algorithm", ["ddpg", "td3"])
def test_stacked_seeds_update_as_each_seeds_own_agent(algorithm):
    """``train.seeds`` for DDPG / TD3 (:class:`StackedActorCritic`): K = 2 seeds' stacked update equals each seed's
    own agent's update on its block of the minibatch (critics, actors, targets, losses, to float rounding: batched
    matmuls), gradients clipped per seed, the actor every ``policy_delay`` updates; each seed explores on its own
    stream; write_back hands each agent its seed's networks."""
    from torchdh.agents.stacked import StackedActorCritic

    spec, seeds, n, obs_dim = Bounded(-3.0, 3.0, shape=(1,)), [4, 9], 32, 12
    cfg = _agent_cfg(algorithm, "lean")
    with open_dict(cfg):
        cfg.grad_clip = 0.5  # binding on these batches: the per-seed clip shows

    def build(seed):
        torch.manual_seed(seed)
        return ActorCriticAgent.build(cfg, obs_dim, spec, 1000, seed=seed)

    solo, group = [build(s) for s in seeds], [build(s) for s in seeds]
    stacked = StackedActorCritic(group, seeds)
    torch.manual_seed(1)
    batches = [[_batch(n, obs_dim) for _ in seeds] for _ in range(4)]
    for u, per_seed in enumerate(batches):
        tensors = []
        for b in per_seed:
            nxt = b["next"]
            tensors.append((b["observation"], b["action"], nxt["reward"], nxt["observation"], nxt["terminated"]))
        torch.manual_seed(100 + u)  # TD3's smoothing noise: [K, n, 1] is seed 0's then seed 1's n draws
        losses = stacked.update(tuple(torch.stack(t) for t in zip(*tensors)))
        torch.manual_seed(100 + u)
        own = torch.stack([agent.update(t) for agent, t in zip(solo, tensors)])
        torch.testing.assert_close(losses, own, rtol=1e-5, atol=1e-6)
    assert stacked.updates == 4 and solo[0].updates == 4
    for agent, trained in zip(solo, stacked.write_back()):
        for a, b in zip(agent.loss.parameters(), trained.loss.parameters()):
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
        for a, b in zip(agent._actor_target + agent._critic_target, trained._actor_target + trained._critic_target):
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    assert not torch.allclose(solo[0]._actor[0], solo[1]._actor[0])  # the seeds' own networks
    observation = torch.randn(2 * 5, obs_dim)
    with torch.no_grad():
        together = stacked.policy(TensorDict({"observation": observation}, [10]))["action"]
        alone = [a.policy(TensorDict({"observation": o}, [5]))["action"] for a, o in zip(solo, observation.split(5))]
    torch.testing.assert_close(together, torch.cat(alone), rtol=1e-5, atol=1e-5)  # each seed's own noise stream


def test_exploration_noise_is_seeded_annealed_and_kept_in_bounds():
    agent = ActorCriticAgent.build(_agent_cfg("td3", "lean"), 12, Bounded(-3.0, 3.0, shape=(1,)), 100, seed=3)
    td = TensorDict({"observation": torch.randn(500, 12)}, [500])
    with torch.no_grad():
        first = agent.policy(td.clone())["action"]
    assert float(first.abs().max()) <= 3.0 and float(first.std()) > 0.5  # sigma 1 K on a near-constant actor
    again = ActorCriticAgent.build(_agent_cfg("td3", "lean"), 12, Bounded(-3.0, 3.0, shape=(1,)), 100, seed=3)
    again.actor.load_state_dict(agent.actor.state_dict())
    with torch.no_grad():
        assert torch.equal(again.policy(td.clone())["action"], first)  # the seed's own stream
    agent.exploration.anneal(80)  # fraction 0.8 of 100 frames: annealed to sigma_end
    assert agent.exploration.value == pytest.approx(0.1)


@pytest.mark.parametrize("algorithm", ["td3"])
def test_continuous_agent_trains_resumes_and_is_evaluated(tmp_path, algorithm):
    import train as train_app
    from torchdh.artifacts import prepare

    cfg = compose_config([*TINY_RUN, f"agent={algorithm}", *SMALL], config_name="train")
    artifacts = prepare(cfg, backends=["surrogate"], progress=False).env
    full = train(TrainSettings.from_config(cfg), tmp_path / "full", artifacts, progress=False)
    part = train(TrainSettings.from_config(cfg), tmp_path / "part", artifacts, progress=False, max_rounds=1)
    assert not part.complete
    resumed = train(TrainSettings.from_config(cfg), tmp_path / "part", artifacts, progress=False, resume=True)
    assert resumed.complete and resumed.frames == full.frames == 3 * 2 * 48
    assert resumed.agent.updates == full.agent.updates > 0
    for a, b in zip(full.agent.loss.parameters(), resumed.agent.loss.parameters()):
        assert torch.equal(a, b)
    assert [r["reward"] for r in resumed.log] == [r["reward"] for r in full.log]
    # train.py end to end on the detailed building: results.json holds the agent's row, labelled by algorithm
    with open_dict(cfg):
        cfg.evaluation.models = "physics"
        cfg.policies = ["water_curve"]
        cfg.evaluation.num_seasons = 2
        cfg.figures = False
    out = tmp_path / "run"
    results = train_app.run(cfg, out)
    assert results["agent"]["algorithm"] == algorithm and results["train_frames"] == 3 * 2 * 48
    row = results["policies"]["agent"]["physics"]
    assert 0 < row["mae"] < 10 and row["energy_kwh"] > 0
    assert f"{algorithm.upper()} (residual)" in (out / "results.md").read_text()
    assert saved_action_space(out / "agent.pt") == "continuous"
    assert json.loads((out / "results.json").read_text())["policies"]["agent"]["physics"]["mae"] == row["mae"]
    # the saved actor refuses a discrete env, and acts within [-3, 3] K on its own
    discrete = make_env(
        EnvSettings.from_config(compose_config([*TINY_SEASONS, "agent=residual"], config_name="train")),
        backend="physics",
    )
    with pytest.raises(ValueError, match="continuous action space"):
        load_policy(out / "agent.pt", env=discrete)
    # a continuous policy run by a discrete env (a custom loader that did not state its action space) is refused:
    # the argmax over its one column was offset index 0, -3 K every hour (review, 2026-12-22)
    with pytest.raises(ValueError, match="one-hot over the 13 offsets"):
        discrete.step(discrete.reset().set("action", torch.zeros(1, 1)))
    # ... and so is an env whose action range is not the one the actor was trained on (it would clip the offsets)
    narrow = make_env(
        EnvSettings.from_config(
            compose_config([*TINY_SEASONS, "agent=residual", "env.action_offsets=[-1.0,0.0,1.0]"], config_name="train")
        ),
        backend="physics",
        action_mode="residual",
        action_space="continuous",
    )
    with pytest.raises(ValueError, match=r"action range is \[-1.0, 1.0\] K"):
        load_policy(out / "agent.pt", env=narrow)
    # evaluate.py's loader hook reads the action space from the file
    from torchdh.evaluation import agents_from_config

    hooked = compose_config(
        [*TINY_RUN, "+agents.td3.loader=torchdh.agents:load_policy", f"+agents.td3.checkpoint={out / 'agent.pt'}"]
    )
    spec = agents_from_config(hooked)["td3"]
    assert (spec.action_mode, spec.action_space) == ("residual", "continuous")
    continuous = make_env(
        EnvSettings.from_config(cfg), artifacts, backend="physics", action_mode="residual", action_space="continuous"
    )
    policy = spec.make_policy(continuous)  # load_policy checks the env's action space and sizes
    with torch.no_grad():
        acted = policy(continuous.reset())["action"]
    assert acted.shape == (1, 1) and acted.dtype == torch.float32 and float(acted.abs().max()) <= 3.0
    actor = load_policy(out / "agent.pt")
    action = actor(TensorDict({"observation": torch.randn(7, full.obs_dim) * 5}, [7]))["action"]
    assert action.shape == (7, 1) and float(action.abs().max()) <= 3.0


class DQNWithoutStacking(DQNAgent):
    """A user's agent that inherits the DQN's update but declares no stacked learner of its own."""


def test_train_py_refuses_seeds_an_agent_cannot_train_together_before_its_fits(tmp_path, monkeypatch):
    """``train.seeds`` for an agent without a stacked learner, or ``train.compile`` for TD3, whose stacked learner
    does not compile, was refused after the curve's and the PID's fits (16 min on the network); now before them."""
    import train as train_app

    monkeypatch.setattr(train_app, "prepare", lambda *a, **k: pytest.fail("the fits started before the check"))
    cfg = compose_config(["agent=td3", "train.compile=true"], config_name="train")
    with pytest.raises(ValueError, match="does not compile its update"):
        train_app.run(cfg, tmp_path)
    cfg = compose_config([f"agent._target_={__name__}.DQNWithoutStacking", "train.seeds=[0,1]"], config_name="train")
    with pytest.raises(ValueError, match="one seed per process"):
        train_app.run(cfg, tmp_path)


def test_continuous_agents_refuse_what_they_cannot_run():
    from torchdh.agents.plan import RunPlan
    from torchdh.agents.seeds import build_learner

    plan = RunPlan(2, 1, 48, 3, 24, 5, 1, 1, (-3.0, 3.0))
    cfg = compose_config(["agent=td3", "train.seeds=[0,1]"], config_name="train")
    learner, agents = build_learner(TrainSettings.from_config(cfg), plan, [0, 1])
    assert type(learner).__name__ == "StackedActorCritic" and len(agents) == learner.n_seeds == 2
    cfg = compose_config(["agent=td3", "train.compile=true"], config_name="train")
    with pytest.raises(ValueError, match="does not compile its update"):
        build_learner(TrainSettings.from_config(cfg), plan, [0])
    discrete_plan = RunPlan(2, 1, 48, 3, 24, 5, 13, 1, None)
    with pytest.raises(ValueError, match="agent.action_space=continuous"):
        build_learner(TrainSettings.from_config(cfg), discrete_plan, [0])
    bad = compose_config(["agent=ddpg"], config_name="train").agent
    with open_dict(bad):
        bad.tau = 0.0
    with pytest.raises(ValueError, match="agent.tau"):
        ActorCriticAgent.build(bad, 12, Bounded(-3.0, 3.0, shape=(1,)), 100)
