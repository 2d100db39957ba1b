"""The training environment: B seasons per seed in lock step, with episode returns and step counts."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from torchdh.agents.dqn import stream_seed
from torchdh.config import resolve_device
from torchdh.envs import EnvArtifacts

if TYPE_CHECKING:
    from torchdh.agents.settings import TrainSettings

__all__ = ["history_shape", "make_train_env"]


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


def make_train_env(settings: TrainSettings, artifacts: EnvArtifacts, seed: int | Sequence[int] | None = None) -> Any:
    """The training env: ``train.model``, the agent's action mode, ``train.num_envs`` rows per seed (``seed``:
    one, or the K seeds of a vectorised run, each row block drawing its seed's seasons), the training cities,
    with ``StepCounter`` (``step_count``) and ``RewardSum`` (``episode_reward``) appended."""
    from torchrl.envs import RewardSum, StepCounter

    from torchdh.envs import make_env
    from torchdh.weather import TEST_CITY

    pool_cities = settings.env.seasons["cities"]
    cities = pool_cities if isinstance(pool_cities, list) else [pool_cities]
    if "test" in cities or TEST_CITY in cities:
        raise ValueError(f"env.seasons.cities={pool_cities!r} includes the test city {TEST_CITY}: train on 'train'")
    seeds = [int(settings.seed if seed is None else seed)] if not isinstance(seed, Sequence) else [int(s) for s in seed]
    streams = [stream_seed(s, "seasons") for s in seeds]
    env = make_env(
        settings.env,
        artifacts,
        backend=settings.model,
        action_mode=str(settings.agent.action_mode),
        batch_size=len(seeds) * settings.num_envs,
        # each seed's season draws from its own named stream, apart from its replay's and its network's
        seed=streams if len(streams) > 1 else streams[0],
    )
    env.append_transform(StepCounter())
    env.append_transform(RewardSum())
    return env.to(resolve_device(settings.device))
