"""The training loop: collector -> frame replay -> one loss update per frame.

The learner is a DQN agent (``agent.algorithm: dqn``, :class:`~torchdh.agents.dqn.DQNAgent`;
paper: Agents 1 and 2) or a continuous-action one (``ddpg``, ``td3``:
:class:`~torchdh.agents.actor_critic.ActorCriticAgent`); the loop, the replay, the
checkpoints and the logs are the same.

``B = train.num_envs`` seasons step together (one batched environment); every collector
batch holds ``B x train.steps_per_batch`` frames and is followed by as many gradient
updates (``train.updates_per_frame`` = 1: the paper's schedule), drawn from one replay
sample. All B episodes start and end together, so training runs in *rounds* of B episodes;
``train.episodes`` is rounded up to whole rounds.

Checkpoints (``<run>/checkpoint.pt``, atomic) are written at round ends, every
``train.checkpoint_every_rounds`` rounds, and hold the whole training state: network,
target, optimiser, epsilon, target-update counter, replay buffer, RNG states (global,
exploration, replay, the environment's season draws) and the logs. ``resume=true`` continues from it;
the continuation is the same computation as an uninterrupted run.

Episode returns and steps come from TorchRL's ``RewardSum`` (``episode_reward``) and
``StepCounter`` (``step_count``), appended to the training env. Metrics go to the
``logger`` config group (``torchrl.record.loggers``: csv, tensorboard, wandb, mlflow; one
value per round, x = frames); ``train_log.csv`` (one row per episode, read by the figures
and restored from the checkpoint on resume) is written whatever the logger.

``train`` reads as its steps: build the env (:func:`make_train_env`), size the run
(:class:`_Plan`), build the agent and the replay, restore a checkpoint, then for each
collector batch :meth:`_Session.store_and_learn` and, at a round's end,
:meth:`_Session.close_round` (log the episodes, checkpoint).

Many seeds in one process (``train.seeds=[0,1,2]``, :func:`train_seeds`): the K seeds' ``B``
environments are one env of ``K x B`` rows (row block k draws seed k's seasons), their
Q-networks one :class:`~torchdh.agents.stacked.StackedDQN` (one update for all K), their
replays one buffer of K blocks, each sampled by its own seed's generator. Each seed's
folder (``RUN/seed<k>/``) gets what a single run writes (``train_log.csv``, the logger's
files, later ``agent.pt``); the group's one checkpoint is ``RUN/checkpoint.pt``.
"""

from __future__ import annotations

import copy
import csv
import importlib.util
import io
import math
import os
import shutil
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from torchrl.data import Bounded
from tqdm.auto import tqdm

from torchdh.agents.actor_critic import CONTINUOUS_ALGORITHMS, ActorCriticAgent
from torchdh.agents.dqn import DQNAgent, stream_seed
from torchdh.agents.replay import FrameReplayBuffer
from torchdh.agents.stacked import StackedDQN
from torchdh.config import resolve_device, with_training_weather
from torchdh.envs import EnvArtifacts
from torchdh.utils.io import atomic_torch_save, atomic_write_text, to_plain

__all__ = [
    "TrainResult",
    "train",
    "history_shape",
    "make_train_env",
    "make_logger",
    "seed_run_dirs",
    "train_seeds",
    "CHECKPOINT",
    "AGENT_FILE",
    "LOG_FILE",
    "LOG_COLUMNS",
    "ALGORITHMS",
]

CHECKPOINT = "checkpoint.pt"
AGENT_FILE = "agent.pt"
LOG_FILE = "train_log.csv"
LOG_COLUMNS = ("episode", "round", "frames", "reward", "loss", "epsilon", "frames_per_second", "elapsed_s")
#: agent.algorithm values the trainer runs
ALGORITHMS = ("dqn", *CONTINUOUS_ALGORITHMS)
#: logger.backend -> the package it needs beyond torchrl (None: none)
LOGGER_PACKAGES = {"csv": None, "tensorboard": "tensorboard", "wandb": "wandb", "mlflow": "mlflow"}


@dataclass
class TrainResult:
    agent: DQNAgent | ActorCriticAgent
    frames: int
    seconds: float  # training wall time over all sessions (resumes included)
    log: list[dict[str, float]] = field(default_factory=list)
    obs_dim: int = 0
    n_actions: int = 0
    complete: bool = True
    replay_bytes: int = 0

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else float("nan")


def history_shape(env: Any) -> tuple[int, int]:
    """``(H, F)`` of the env's History transform: past frames and features per frame."""
    from torchdh.envs.transforms import History

    transforms = getattr(env.transform, "transforms", [env.transform])
    hist = [t for t in transforms if isinstance(t, History)]
    if not hist:
        raise ValueError("the training environment has no History transform (make_env(..., history=True))")
    width = int(env.observation_spec["observation"].shape[-1])
    n_frames = hist[0].n_frames
    if width % n_frames:
        raise ValueError(f"observation width {width} is not a multiple of {n_frames} frames")
    return n_frames - 1, width // n_frames


def season_stream_seeds(seeds: Sequence[int]) -> list[int]:
    """The season draws' generator seed of each run seed: its own named stream (``stream_seed(seed,
    "seasons")``), so the draws share nothing with the replay's sampling (``"replay"``), the exploration
    (``"exploration"``) or the network's initialisation (``torch.manual_seed(seed)``)."""
    return [stream_seed(int(s), "seasons") for s in seeds]


def make_train_env(cfg: Any, artifacts: EnvArtifacts, seed: int | Sequence[int] | None = None) -> Any:
    """The training environment: ``train.backend``, the agent's action mode, ``train.num_envs``
    rows per seed (``seed``: one seed, or the K seeds of a vectorised run: K blocks of rows,
    each drawing its own seed's seasons), the training cities (``env.seasons``: never the
    test city), with ``StepCounter`` (``step_count``: steps since the reset) and ``RewardSum``
    (``episode_reward``) appended. The pool's weather is ``train.weather`` when set (e.g.
    ``train.weather=coupled``), else ``weather``.

    ``artifacts``: what the artifact stage prepared (:func:`torchdh.artifacts.prepare`: the
    surrogate, the fitted water curve). The one place the trainer builds an env."""
    from torchrl.envs import RewardSum, StepCounter

    from torchdh.envs import make_env
    from torchdh.weather import TEST_CITY

    pool_cities = to_plain(cfg.env.seasons.cities)
    cities = pool_cities if isinstance(pool_cities, list) else [pool_cities]
    if "test" in cities or TEST_CITY in cities:
        raise ValueError(f"env.seasons.cities={pool_cities!r} includes the test city {TEST_CITY}: train on 'train'")
    seeds = [int(cfg.seed if seed is None else seed)] if not isinstance(seed, Sequence) else [int(s) for s in seed]
    streams = season_stream_seeds(seeds)
    env = make_env(
        with_training_weather(cfg),
        artifacts,
        backend=str(cfg.train.backend),
        action_mode=str(cfg.agent.action_mode),
        batch_size=len(seeds) * int(cfg.train.num_envs),
        # each seed's season draws from its own named stream, apart from its replay's and its network's
        seed=streams if len(streams) > 1 else streams[0],
    )
    env.append_transform(StepCounter())
    env.append_transform(RewardSum())
    return env.to(resolve_device(cfg.device))


# ----------------------------------------------------------------------------- logging
def make_logger(
    logger_cfg: Mapping[str, Any] | None, run_dir: str | os.PathLike, saved_state: Mapping[str, Any] | None = None
) -> Any:
    """The ``torchrl.record.loggers`` logger that ``cfg.logger`` (conf/logger/*.yaml) selects, or
    None without a ``logger`` node. ``saved_state`` (a checkpoint's ``logger.state_dict()``)
    continues the same run: CSV files hold the checkpoint's rows (a fresh run's start empty), the same W&B run."""
    if logger_cfg is None:
        return None
    backend = str(logger_cfg["backend"])
    if backend not in LOGGER_PACKAGES:
        raise ValueError(f"logger.backend must be one of {sorted(LOGGER_PACKAGES)}, got {backend!r}")
    package = LOGGER_PACKAGES[backend]
    if package is not None and importlib.util.find_spec(package) is None:
        raise ModuleNotFoundError(
            f"logger={backend} needs the {package!r} package, which is not installed: "
            f"pip install {package} (or train with the default logger=csv)"
        )
    run_dir = Path(run_dir)
    exp_name = str(logger_cfg["exp_name"])
    log_dir = str(run_dir / str(logger_cfg["log_dir"]))
    if backend == "csv":
        from torchrl.record.loggers import CSVLogger

        logger = CSVLogger(exp_name, log_dir=log_dir)
        # its files are appended to: clear what an earlier run (or the part after the checkpoint) wrote; a
        # resumed run's rows are written back from the checkpoint below
        scalars = Path(logger.experiment.log_dir) / "scalars"
        shutil.rmtree(scalars, ignore_errors=True)
        scalars.mkdir(parents=True)
    elif backend == "tensorboard":
        from torchrl.record.loggers import TensorboardLogger

        logger = TensorboardLogger(exp_name, log_dir=log_dir)
    elif backend == "wandb":
        from torchrl.record.loggers import WandbLogger

        resume = {} if saved_state is None else {"id": saved_state.get("local", {}).get("id"), "resume": "must"}
        logger = WandbLogger(
            exp_name,
            save_dir=log_dir,
            project=logger_cfg.get("project"),
            offline=bool(logger_cfg.get("offline", False)),
            **resume,
        )
    else:
        from torchrl.record.loggers import MLFlowLogger

        uri = logger_cfg.get("tracking_uri") or f"sqlite:///{(run_dir / 'mlflow.db').resolve()}"
        logger = MLFlowLogger(exp_name, tracking_uri=str(uri))
    if saved_state is not None and backend in ("csv", "wandb"):
        logger.load_state_dict(saved_state)
        if backend == "csv":
            _rewrite_csv_scalars(logger)
    return logger


def _rewrite_csv_scalars(logger: Any) -> None:
    """Write CSVLogger's per-scalar files from its restored in-memory rows (the files were cleared: a metric
    first logged after the checkpoint is not in them)."""
    experiment = logger.experiment
    for name, rows in experiment.scalars.items():
        text = "".join(f"{step},{value}\n" for step, value in rows)
        atomic_write_text(Path(experiment.log_dir) / "scalars" / f"{name}.csv", text)


class _TrainLog:
    """``train_log.csv`` (one row per episode, rewritten whole and atomically) and the logger's scalars."""

    def __init__(self, run_dir: Path, rows: list[dict[str, float]], logger: Any):
        self.path = run_dir / LOG_FILE
        self.rows = list(rows)
        self.logger = logger
        self._write()  # the checkpoint's rows: drop what came after it

    def _write(self) -> None:
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=LOG_COLUMNS, lineterminator="\r\n")
        writer.writeheader()
        writer.writerows(self.rows)
        atomic_write_text(self.path, buffer.getvalue())

    def add_round(self, rows: list[dict[str, float]]) -> None:
        self.rows += rows
        self._write()
        if self.logger is None:
            return
        last = rows[-1]
        rewards = torch.tensor([r["reward"] for r in rows])
        metrics = {
            "train/reward_mean": float(rewards.mean()),
            "train/reward_min": float(rewards.min()),
            "train/reward_max": float(rewards.max()),
            "train/epsilon": last["epsilon"],
            "train/frames_per_second": last["frames_per_second"],
            "train/episodes": last["episode"],
        }
        if math.isfinite(last["loss"]):
            metrics["train/loss"] = last["loss"]
        self.logger.log_metrics(metrics, step=int(last["frames"]))

    def close(self) -> None:
        if self.logger is not None:
            self.logger.flush()


# ----------------------------------------------------------------------------- the run's pieces
@dataclass(frozen=True)
class _Plan:
    """The run's sizes: B envs per seed in lock step, whole rounds of B episodes, the frame layout;
    frames are counted per seed (K seeds step ``K x B`` envs)."""

    num_envs: int
    steps_per_batch: int
    episode_steps: int
    rounds: int
    history: int
    frame_dim: int
    n_actions: int
    n_seeds: int = 1
    action_bounds: tuple[float, float] | None = None  # a continuous action's [low, high] (K)

    @classmethod
    def from_env(cls, cfg: Any, env: Any, n_seeds: int = 1) -> _Plan:
        num_envs, steps_per_batch = int(cfg.train.num_envs), int(cfg.train.steps_per_batch)
        if int(cfg.train.episodes) < 1 or steps_per_batch < 1:
            raise ValueError(
                f"train.episodes and train.steps_per_batch must be >= 1, got {cfg.train.episodes} and {steps_per_batch}"
            )
        for key in ("train.updates_per_frame", "train.checkpoint_every_rounds", "agent.batch_size"):
            value = OmegaConf.select(cfg, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{key} must be a whole number >= 1, got {value!r}")
        episode_steps = int(env.base_env.control_hours)
        if episode_steps % steps_per_batch:
            raise ValueError(f"train.steps_per_batch={steps_per_batch} must divide the episode's {episode_steps} steps")
        H, F = history_shape(env)
        action_spec = env.full_action_spec["action"]
        bounds = None
        if action_spec.dtype.is_floating_point:  # a Bounded continuous offset
            bounds = (float(action_spec.space.low.min()), float(action_spec.space.high.max()))
        return cls(
            num_envs,
            steps_per_batch,
            episode_steps,
            math.ceil(int(cfg.train.episodes) / num_envs),
            H,
            F,
            int(action_spec.shape[-1]),
            n_seeds,
            bounds,
        )

    @property
    def total_frames(self) -> int:
        return self.rounds * self.num_envs * self.episode_steps

    @property
    def obs_dim(self) -> int:
        return (self.history + 1) * self.frame_dim


def _build_learner(
    cfg: Any, plan: _Plan, seeds: Sequence[int], stacked: bool | None = None
) -> tuple[DQNAgent | StackedDQN | ActorCriticAgent, list[DQNAgent | ActorCriticAgent], FrameReplayBuffer]:
    """The learner (one DQNAgent, or K stacked; ``stacked=True`` or ``train.compile`` stacks even
    one; or one ActorCriticAgent), the per-seed agents and the replay.

    Seed k's network is initialised as its single-seed run's: ``torch.manual_seed(seed)``
    then ``build``; the global RNG is left as a single-seed run leaves it.
    """
    acfg = cfg.agent
    algorithm = str(acfg["algorithm"])
    if algorithm not in ALGORITHMS:
        raise ValueError(f"agent.algorithm must be one of {ALGORITHMS}, got {algorithm!r}")
    continuous = algorithm in CONTINUOUS_ALGORITHMS
    if continuous != (plan.action_bounds is not None):
        raise ValueError(
            f"agent.algorithm={algorithm} needs a {'continuous' if continuous else 'discrete'} action: set "
            f"agent.action_space={'continuous' if continuous else 'discrete'} (conf/agent/{acfg.name}.yaml states it)"
        )
    compiled = bool(cfg.train.compile)
    device = resolve_device(cfg.device)
    if continuous:
        if len(seeds) > 1 or compiled or stacked:
            raise ValueError(
                f"agent={acfg.name}: train.seeds (vectorised seeds) and train.compile stack the DQN update only; "
                f"train a continuous agent one seed per process (python train.py -m agent={acfg.name} seed=0,1,2)"
            )
        seed = int(seeds[0])
        low, high = plan.action_bounds
        spec = Bounded(low, high, shape=(plan.n_actions,), dtype=torch.float32, device=device)
        torch.manual_seed(seed)
        agents = [ActorCriticAgent.build(acfg, plan.obs_dim, spec, plan.total_frames, seed=seed, device=device)]
        learner = agents[0]
    else:
        agents = []
        for seed in seeds:
            torch.manual_seed(int(seed))
            agents.append(
                DQNAgent.build(acfg, plan.obs_dim, plan.n_actions, plan.total_frames, seed=int(seed), device=device)
            )
        if compiled and acfg.loss_impl != "lean":
            raise ValueError(
                "train.compile=true compiles the lean update: set agent.loss_impl=lean (or train.compile=false)"
            )
        stack = (len(agents) > 1 or compiled) if stacked is None else bool(stacked)
        learner = StackedDQN(agents, seeds, compile=compiled) if stack else agents[0]
    # never more than the run can fill; whole steps of the B envs (each seed's ring of a group)
    capacity = min(int(acfg.buffer_size), plan.total_frames)
    capacity = max(plan.num_envs, capacity - capacity % plan.num_envs)
    if capacity < plan.total_frames and capacity < (plan.history + 1) * plan.num_envs:
        raise ValueError(
            f"agent.buffer_size={acfg.buffer_size} is too small for train.num_envs={plan.num_envs} and "
            f"{plan.history} past hours: a replay that wraps around must hold (history + 1) x num_envs = "
            f"{(plan.history + 1) * plan.num_envs} transitions, or sampled transitions lose their history"
        )
    replay_seeds = [stream_seed(int(s), "replay") for s in seeds]  # apart from the season draws and the network
    replay = FrameReplayBuffer(
        capacity * len(seeds),
        n_envs=plan.num_envs * len(seeds),
        frame_dim=plan.frame_dim,
        history=plan.history,
        n_actions=plan.n_actions,
        min_episode_steps=plan.episode_steps,
        frame_dtype=getattr(torch, str(acfg["replay_dtype"])),
        seed=replay_seeds if len(replay_seeds) > 1 else replay_seeds[0],
        device=device,
        continuous=continuous,
    )
    return learner, agents, replay


def accelerator_rng_state(device: torch.device) -> torch.Tensor | None:
    """The default generator's state of an accelerator ``device``; None on the CPU (``torch.get_rng_state``)."""
    return None if device.type == "cpu" else torch.get_device_module(device).get_rng_state(device)


def set_accelerator_rng_state(device: torch.device, state: torch.Tensor) -> None:
    """Restore what :func:`accelerator_rng_state` returned for ``device``."""
    torch.get_device_module(device).set_rng_state(state, device)


def _env_rngs(env: Any) -> list[torch.Generator]:
    """The env's season generators (one per seed block), empty for an env without them."""
    return list(getattr(env.base_env, "season_generators", []))


def _rng_states(env: Any) -> list[torch.Tensor]:
    return [g.get_state() for g in _env_rngs(env)]


#: Settings a resumed run may change: how it runs, and what happens after training (the evaluation); every
#: other setting must be the checkpoint's (a new learning rate or gamma mixed with the saved optimizer and
#: exploration states silently).
RESUMABLE_SETTINGS = (
    "resume",
    "progress",
    "evaluate",
    "figures",
    "backend",
    "policies",
    "agents",
    "evaluation",
    "logger",
    "paths",
    "hydra",
    "device",
    "train.num_threads",
    "train.compile",
    "train.max_rounds",  # a time-boxed session (+train.max_rounds=N) resumed without the box
    "seed",  # the seeds are checked on their own (the checkpoint's state["seeds"])
    "train.seeds",
)


def _settings(node: Any, prefix: str = "") -> dict[str, Any]:
    """The dotted leaves of a plain config mapping, less :data:`RESUMABLE_SETTINGS`."""
    out: dict[str, Any] = {}
    for key, value in node.items():
        name = f"{prefix}{key}"
        if name in RESUMABLE_SETTINGS:
            continue
        if isinstance(value, Mapping):
            out.update(_settings(value, name + "."))
        else:
            out[name] = value
    return out


def _check_resumed_config(ckpt_path: Path, saved: Mapping[str, Any] | None, cfg: Any) -> None:
    """Refuse to resume under settings that differ from the checkpoint's (listing them)."""
    if saved is None or cfg is None:
        return
    old, new = _settings(saved), _settings(OmegaConf.to_container(cfg, resolve=False))
    changed = sorted(k for k in old.keys() | new.keys() if old.get(k, "(unset)") != new.get(k, "(unset)"))
    if changed:
        shown = ", ".join(f"{k}: {old.get(k, '(unset)')!r} -> {new.get(k, '(unset)')!r}" for k in changed[:8])
        more = f" and {len(changed) - 8} more" if len(changed) > 8 else ""
        raise ValueError(
            f"{ckpt_path} was trained with other settings ({shown}{more}): resume with the checkpoint's config "
            "(only how it runs and the evaluation may change), or start in another run folder"
        )


def _restore(
    ckpt_path: Path,
    resume: bool,
    plan: _Plan,
    learner: Any,
    replay: FrameReplayBuffer,
    env: Any,
    seeds: list[int],
    cfg: Any = None,
) -> dict[str, Any]:
    """The training state: a fresh one, or the checkpoint's (learner, replay and env RNGs restored in place).

    ``state["log"]`` holds each seed's rows (a list per seed); ``state["seeds"]`` the run's seeds. The
    checkpoint is read onto the CPU and copied into the learner and replay wherever they live (a run
    checkpointed on a GPU resumes on the CPU, or on another machine, and the other way round)."""
    fresh = {
        "frames": 0,
        "round": 0,
        "seconds": 0.0,
        "log": [[] for _ in range(plan.n_seeds)],
        "env_rng": None,
        "seeds": list(seeds),
    }
    if not resume:
        return fresh
    if not ckpt_path.exists():
        print(f"resume=true but no {ckpt_path}: starting afresh")
        return fresh
    ckpt = torch.load(ckpt_path, weights_only=False, map_location="cpu")
    if ckpt["total_frames"] != plan.total_frames:
        raise ValueError(
            f"{ckpt_path} is for a run of {ckpt['total_frames']} frames, this config has "
            f"{plan.total_frames}: resume with the same config"
        )
    if ckpt.get("seeds", 1) != plan.n_seeds:
        raise ValueError(f"{ckpt_path} is for {ckpt.get('seeds', 1)} seeds, this run has {plan.n_seeds}")
    saved_seeds = ckpt["state"].get("seeds")  # absent from checkpoints written before it was recorded
    if saved_seeds is not None and list(saved_seeds) != list(seeds):
        raise ValueError(
            f"{ckpt_path} is the checkpoint of seeds {list(saved_seeds)}, this run trains seeds {list(seeds)}: "
            "resume with the same seed (or train.seeds), or start in another run folder"
        )
    _check_resumed_config(ckpt_path, ckpt.get("config"), cfg)
    learner.load_state_dict(ckpt["agent"])
    replay.load_state_dict(ckpt["replay"])
    state = ckpt["state"]
    if state["env_rng"] is not None:
        for generator, rng_state in zip(_env_rngs(env), state["env_rng"]):
            generator.set_state(rng_state)
    print(
        f"resuming {ckpt_path.parent} at frame {state['frames']:,} (round {state['round']}/{plan.rounds})", flush=True
    )
    return state


def _learn(
    agent: DQNAgent | StackedDQN | ActorCriticAgent, replay: FrameReplayBuffer, n_updates: int, batch_size: int
) -> list[torch.Tensor]:
    """``n_updates`` gradient steps (of every seed) on minibatches of one replay draw; their
    losses (one per update; [K] for K stacked seeds)."""
    if isinstance(agent, StackedDQN):  # [K * m, ...] seed-major -> [K, m, ...] -> K x batch_size per update
        K = agent.n_seeds
        tensors = replay.sample_tensors(n_updates * batch_size)[:5]
        parts = [t.view(K, -1, *t.shape[1:]).split(batch_size, dim=1) for t in tensors]
        return [agent.update(tuple(p[u] for p in parts)) for u in range(n_updates)]
    if agent.loss_impl == "lean":  # plain tensors, split into minibatches
        parts = [t.split(batch_size) for t in replay.sample_tensors(n_updates * batch_size)[:5]]
        return [agent.update(tuple(p[u] for p in parts)) for u in range(n_updates)]
    sample = replay.sample(n_updates * batch_size)  # TorchRL's loss on TensorDict minibatches
    return [agent.update(sample[u * batch_size : (u + 1) * batch_size]) for u in range(n_updates)]


def _save_checkpoint(
    path: Path,
    cfg: Any,
    plan: _Plan,
    agent: DQNAgent | StackedDQN | ActorCriticAgent,
    replay: FrameReplayBuffer,
    state: Mapping[str, Any],
) -> None:
    atomic_torch_save(
        {
            "agent": agent.state_dict(),
            "replay": replay.state_dict(),
            "state": dict(state),
            "total_frames": plan.total_frames,
            "seeds": plan.n_seeds,
            "config": OmegaConf.to_container(cfg, resolve=False),
        },
        path,
    )


class _Session:
    """One training session's loop body: store and learn from each batch, close each round.

    ``frames`` counts one seed's frames (every seed collects as many); ``logs`` has one
    :class:`_TrainLog` per seed."""

    def __init__(
        self,
        cfg: Any,
        plan: _Plan,
        learner: DQNAgent | StackedDQN | ActorCriticAgent,
        replay: FrameReplayBuffer,
        logs: list[_TrainLog],
        state: dict[str, Any],
        ckpt_path: Path,
        max_rounds: int | None,
    ):
        self.cfg, self.plan, self.learner, self.replay, self.logs = cfg, plan, learner, replay, logs
        self.state, self.ckpt_path, self.max_rounds = state, ckpt_path, max_rounds
        self.batch_size, self.learning_starts = int(cfg.agent.batch_size), int(cfg.agent.learning_starts)
        self.updates_per_frame = int(cfg.train.updates_per_frame)
        self.checkpoint_every = int(cfg.train.checkpoint_every_rounds)
        self.frames = int(state["frames"])
        self.rounds = 0  # rounds closed in this session
        self.losses: list[torch.Tensor] = []  # of the round in progress ([K] each for K seeds)
        self.start = time.perf_counter()
        self.seconds_before = float(state["seconds"])  # earlier sessions
        self.round_start, self.round_frames0 = self.start, self.frames
        self.postfix: dict[str, Any] = {}  # the progress bar's summary of the last round

    def elapsed(self) -> float:
        """Training seconds over all sessions, up to now."""
        return self.seconds_before + time.perf_counter() - self.start

    def store_and_learn(self, data: Any) -> None:
        """Add the collector batch [K x B, T] to the replay, advance epsilon, run its updates."""
        self.replay.extend(data, data["step_count"])
        n = data.numel() // self.plan.n_seeds  # each seed's frames
        self.frames += n
        self.learner.exploration.anneal(self.frames)
        if self.frames >= self.learning_starts:
            self.losses += _learn(self.learner, self.replay, n * self.updates_per_frame, self.batch_size)

    def close_round(self, data: Any, env_rng_state: list[torch.Tensor]) -> bool:
        """The batch that ended the round's B episodes (of every seed): log them, checkpoint;
        True to stop here.

        ``env_rng_state``: the season RNGs before this batch (its auto-reset already drew the
        next round's seasons, and a resumed collector's first reset must draw them again).
        """
        done = data["next", "done"][:, -1, 0]
        if not bool(done.all()):
            raise RuntimeError("the environments fell out of lock step (episodes of unequal length)")
        state, plan = self.state, self.plan
        K, B = plan.n_seeds, plan.num_envs
        state["round"] += 1
        self.rounds += 1
        now = time.perf_counter()
        returns = data["next", "episode_reward"][:, -1, 0].double().view(K, B)  # RewardSum, per seed
        losses = torch.stack(self.losses).reshape(len(self.losses), -1).mean(0) if self.losses else None
        elapsed = self.elapsed()
        fps = (self.frames - self.round_frames0) / max(now - self.round_start, 1e-9)  # one seed's
        first_episode = (state["round"] - 1) * B
        for k, log in enumerate(self.logs):
            loss = float("nan") if losses is None else float(losses[k])
            log.add_round(
                [
                    {
                        "episode": first_episode + b + 1,
                        "round": state["round"],
                        "frames": self.frames,
                        "reward": float(r),
                        "loss": loss,
                        "epsilon": self.learner.epsilon,
                        "frames_per_second": fps,
                        "elapsed_s": elapsed,
                    }
                    for b, r in enumerate(returns[k].tolist())
                ]
            )
        self.postfix = {
            "episode": first_episode + B,
            "reward": f"{returns.mean():.0f}",
            "eps": f"{self.learner.epsilon:.2f}",
            "loss": "nan" if losses is None else f"{float(losses.mean()):.3g}",
        }
        self.losses = []
        self.round_start, self.round_frames0 = now, self.frames
        last = self.frames >= plan.total_frames
        stop = self.max_rounds is not None and self.rounds >= self.max_rounds
        if last or stop or state["round"] % self.checkpoint_every == 0:
            state.update(
                frames=self.frames,
                seconds=elapsed,
                log=[log.rows for log in self.logs],
                env_rng=env_rng_state,
                torch_rng=torch.get_rng_state(),
                accelerator_rng=accelerator_rng_state(resolve_device(self.cfg.device)),
                accelerator_type=resolve_device(self.cfg.device).type,
                logger=[None if log.logger is None else copy.deepcopy(log.logger.state_dict()) for log in self.logs],
            )
            _save_checkpoint(self.ckpt_path, self.cfg, plan, self.learner, self.replay, state)
        return stop and not last


# ----------------------------------------------------------------------------- the loop
def seed_run_dirs(run_dir: str | os.PathLike, seeds: Sequence[int]) -> list[Path]:
    """Each seed's run folder: ``run_dir`` itself for one seed, ``run_dir/seed<k>`` for several."""
    run_dir = Path(run_dir)
    return [run_dir] if len(seeds) == 1 else [run_dir / f"seed{int(s)}" for s in seeds]


def train(
    cfg: Any,
    run_dir: str | os.PathLike,
    artifacts: EnvArtifacts,
    *,
    resume: bool = False,
    progress: bool = True,
    max_rounds: int | None = None,
) -> TrainResult:
    """Train an agent (``cfg.agent``: DQN, DDPG or TD3) from the composed ``cfg`` (conf/train.yaml,
    seed ``cfg.seed``) in ``run_dir``.

    Args:
        artifacts: the environment's resolved artifacts (``torchdh.artifacts.prepare(...).env``).
        resume: continue from ``run_dir/checkpoint.pt`` when it exists (else start afresh).
        max_rounds: stop after this many rounds *of this session* (tests, time-boxed jobs);
            the run is then incomplete and ``resume=True`` continues it.
    """
    return train_seeds(
        cfg, run_dir, artifacts, [int(cfg.seed)], resume=resume, progress=progress, max_rounds=max_rounds
    )[0]


def train_seeds(
    cfg: Any,
    run_dir: str | os.PathLike,
    artifacts: EnvArtifacts,
    seeds: Sequence[int],
    *,
    resume: bool = False,
    progress: bool = True,
    max_rounds: int | None = None,
    stacked: bool | None = None,
) -> list[TrainResult]:
    """Train one agent per seed in one process (K = 1: :func:`train`); one result per seed.

    K > 1 seeds train vectorised (module docstring): one ``K x B``-row env, one stacked update,
    one replay of K blocks, one checkpoint ``run_dir/checkpoint.pt`` for the group (resume
    continues the whole group), and each seed's logs in :func:`seed_run_dirs`.

    ``stacked``: train with :class:`StackedDQN` (default: when K > 1; ``True`` with one seed
    is the check that the vectorised path equals the single-seed one).
    """
    from torchrl.collectors import Collector

    seeds = [int(s) for s in seeds]
    if len(set(seeds)) != len(seeds) or not seeds:
        raise ValueError(f"train.seeds must be distinct seeds, got {seeds}")
    run_dir = Path(run_dir)
    run_dirs = seed_run_dirs(run_dir, seeds)
    for d in run_dirs:
        d.mkdir(parents=True, exist_ok=True)
    env = make_train_env(cfg, artifacts, seeds if len(seeds) > 1 else seeds[0])
    plan = _Plan.from_env(cfg, env, len(seeds))
    learner, agents, replay = _build_learner(cfg, plan, seeds, stacked)  # leaves the RNG at the last seed's
    ckpt_path = run_dir / CHECKPOINT
    state = _restore(ckpt_path, resume, plan, learner, replay, env, seeds, cfg)
    saved_loggers = state.get("logger") or [None] * len(seeds)
    logs = [
        _TrainLog(d, rows, make_logger(cfg.get("logger"), d, saved))
        for d, rows, saved in zip(run_dirs, state["log"], saved_loggers)
    ]

    def results(frames: int, seconds: float, complete: bool) -> list[TrainResult]:
        for log in logs:
            log.close()
        trained = learner.write_back() if isinstance(learner, StackedDQN) else agents
        per_seed_bytes = replay.nbytes // len(seeds)
        return [
            TrainResult(agent, frames, seconds, log.rows, plan.obs_dim, plan.n_actions, complete, per_seed_bytes)
            for agent, log in zip(trained, logs)
        ]

    remaining = plan.total_frames - state["frames"]
    if remaining <= 0:
        return results(state["frames"], state["seconds"], True)
    exploration_rng = learner.exploration.generator_states()  # the collector's set-up may act once
    collector = Collector(
        env,
        learner.policy,
        frames_per_batch=len(seeds) * plan.num_envs * plan.steps_per_batch,
        total_frames=len(seeds) * remaining,
        device=env.device,
        storing_device=env.device,
        auto_register_policy_transforms=False,
        track_traj_ids=False,
        return_same_td=True,
    )
    if "torch_rng" in state:  # after the collector's reset: the same draws as the uninterrupted run
        torch.set_rng_state(state["torch_rng"])
    device = resolve_device(cfg.device)
    if state.get("accelerator_rng") is not None:  # what TorchRL's losses draw on the device
        saved_type = state.get("accelerator_type")  # absent from checkpoints written before it was recorded
        if device.type != "cpu" and saved_type in (None, device.type):
            set_accelerator_rng_state(device, state["accelerator_rng"])
        else:  # resumed on another kind of device: its generator starts from the seed (float kernels differ anyway)
            print(f"resumed a {saved_type or 'GPU'} run on {device}: its device RNG state is not restored")
    learner.exploration.set_generator_states(exploration_rng)
    session = _Session(cfg, plan, learner, replay, logs, state, ckpt_path, max_rounds)
    bar = tqdm(
        total=len(seeds) * plan.total_frames,
        initial=len(seeds) * session.frames,
        unit="frame",
        disable=not progress,
        desc="train" if len(seeds) == 1 else f"train {len(seeds)} seeds",
        smoothing=0.05,
    )
    rng_before = _rng_states(env)  # the season RNGs before each batch
    for data in collector:
        session.store_and_learn(data)
        bar.update(data.numel())
        if bool(data["next", "done"][:, -1, 0].any()):
            stop = session.close_round(data, rng_before)
            bar.set_postfix(session.postfix)
            if stop:
                break
        rng_before = _rng_states(env)
    bar.close()
    collector.shutdown()
    complete = session.frames >= plan.total_frames
    # a complete run reports the time to the end of its last round, as its checkpoint records it
    # (so that re-evaluating it with resume=true reports the same training time)
    seconds = float(state["seconds"]) if complete else session.elapsed()
    return results(session.frames, seconds, complete)
