"""The training checkpoint (``RUN/checkpoint.pt``): the whole training state, and the resume policy.

Written atomically at round ends, every ``train.checkpoint_every_rounds`` rounds: the learner's and the
replay's ``state_dict`` and ``state`` (frames, rounds, seconds, each seed's log rows and logger state, the
env's season RNGs, the global CPU and accelerator RNGs). ``resume=true`` continues from it (the same
computation as an uninterrupted run), refused under other settings (:data:`RESUMABLE_SETTINGS`). Not
``torchrl.checkpoint.Checkpoint``: its replacement by two renames can leave no checkpoint after a kill.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from torchdh.agents.interface import Learner
from torchdh.agents.plan import RunPlan
from torchdh.agents.replay import FrameReplayBuffer
from torchdh.config import resolve_device
from torchdh.utils.io import atomic_torch_save, load_torch_file

if TYPE_CHECKING:
    from torchdh.agents.settings import TrainSettings

__all__ = ["CHECKPOINT", "RESUMABLE_SETTINGS", "restore", "restore_global_rngs", "rng_states", "save_checkpoint"]

CHECKPOINT = "checkpoint.pt"

#: Settings a resumed run may change: how it runs, and what happens after training (the evaluation); every
#: other setting must be the checkpoint's (a new learning rate or gamma mixed with the saved optimizer and
#: exploration states silently).
RESUMABLE_SETTINGS = (
    "resume", "progress", "evaluate", "figures", "policies", "agents", "evaluation", "logger", "paths", "hydra",
    "device", "train.num_threads", "train.compile",
    "train.max_rounds",  # a time-boxed session (+train.max_rounds=N) resumed without the box
    "seed", "train.seeds",  # the seeds are checked on their own (the checkpoint's state["seeds"])
)  # fmt: skip


def env_rngs(env: Any) -> list[torch.Generator]:
    """The env's season generators (one per seed block), empty for an env without them."""
    return list(getattr(env.base_env, "season_generators", []))


def rng_states(env: Any) -> list[torch.Tensor]:
    """The env's season generators' states now."""
    return [g.get_state() for g in env_rngs(env)]


def save_checkpoint(
    path: Path,
    settings: TrainSettings,
    plan: RunPlan,
    learner: Learner,
    replay: FrameReplayBuffer,
    state: dict[str, Any],
) -> None:
    """Add the global RNGs' states to ``state`` (the loop's progress: frames, seconds, log, env_rng, logger),
    then write the checkpoint atomically, with ``settings.checkpoint_config`` (what a resume is checked against)."""
    device = resolve_device(settings.device)
    accelerator = None if device.type == "cpu" else torch.get_device_module(device).get_rng_state(device)
    state.update(torch_rng=torch.get_rng_state(), accelerator_rng=accelerator, accelerator_type=device.type)
    blob = {
        "agent": learner.state_dict(),
        "replay": replay.state_dict(),
        "state": dict(state),
        "total_frames": plan.total_frames,
        "seeds": plan.n_seeds,
        "config": settings.checkpoint_config,
    }
    atomic_torch_save(blob, path)


def restore(
    path: Path,
    resume: bool,
    plan: RunPlan,
    learner: Learner,
    replay: FrameReplayBuffer,
    env: Any,
    seeds: list[int],
    config: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The training state: a fresh one, or the checkpoint's (learner, replay and env RNGs restored in place,
    read onto the CPU and copied wherever they live). ``config``: this run's unresolved config
    (``TrainSettings.checkpoint_config``), a checkpoint of other settings is refused (None: not checked)."""
    fresh = {"frames": 0, "round": 0, "seconds": 0.0, "log": [[] for _ in seeds], "env_rng": None, "seeds": list(seeds)}
    if not resume:
        return fresh
    if not path.exists():
        print(f"resume=true but no {path}: starting afresh")
        return fresh
    ckpt = load_torch_file(
        path, "training checkpoint", "restore a good copy, or start afresh with resume=false (or another run folder)"
    )
    _check_resumable(path, ckpt, plan, seeds, config)
    learner.load_state_dict(ckpt["agent"])
    replay.load_state_dict(ckpt["replay"])
    state = ckpt["state"]
    if state["env_rng"] is not None:
        for generator, rng_state in zip(env_rngs(env), state["env_rng"]):
            generator.set_state(rng_state)
    print(f"resuming {path.parent} at frame {state['frames']:,} (round {state['round']}/{plan.rounds})", flush=True)
    return state


def restore_global_rngs(state: Mapping[str, Any], device: torch.device) -> None:
    """The global CPU and accelerator generators as the checkpoint left them (after the collector's reset:
    the same draws as the uninterrupted run); a fresh run's are left alone."""
    if "torch_rng" in state:
        torch.set_rng_state(state["torch_rng"])
    if state.get("accelerator_rng") is not None:  # what TorchRL's losses draw on the device
        saved_type = state.get("accelerator_type")  # absent from checkpoints written before it was recorded
        if device.type != "cpu" and saved_type in (None, device.type):
            torch.get_device_module(device).set_rng_state(state["accelerator_rng"], device)
        else:  # resumed on another kind of device: its generator starts from the seed (float kernels differ anyway)
            print(f"resumed a {saved_type or 'GPU'} run on {device}: its device RNG state is not restored")


def _check_resumable(
    path: Path, ckpt: Mapping[str, Any], plan: RunPlan, seeds: Sequence[int], config: Mapping[str, Any] | None
) -> None:
    """Refuse a checkpoint of another run size, other seeds or other settings."""
    if ckpt["total_frames"] != plan.total_frames:
        raise ValueError(
            f"{path} is for a run of {ckpt['total_frames']} frames, this config has "
            f"{plan.total_frames}: resume with the same config"
        )
    if ckpt.get("seeds", 1) != plan.n_seeds:
        raise ValueError(f"{path} is for {ckpt.get('seeds', 1)} seeds, this run has {plan.n_seeds}")
    saved_seeds = ckpt["state"].get("seeds")  # absent from checkpoints written before it was recorded
    if saved_seeds is not None and list(saved_seeds) != list(seeds):
        raise ValueError(
            f"{path} is the checkpoint of seeds {list(saved_seeds)}, this run trains seeds {list(seeds)}: "
            "resume with the same seed (or train.seeds), or start in another run folder"
        )
    saved = ckpt.get("config")
    if saved is None or config is None:
        return
    old, new = _settings(saved), _settings(config)
    changed = sorted(k for k in old.keys() | new.keys() if old.get(k, "(unset)") != new.get(k, "(unset)"))
    if changed:
        shown = ", ".join(f"{k}: {old.get(k, '(unset)')!r} -> {new.get(k, '(unset)')!r}" for k in changed[:8])
        more = f" and {len(changed) - 8} more" if len(changed) > 8 else ""
        raise ValueError(
            f"{path} was trained with other settings ({shown}{more}): resume with the checkpoint's config "
            "(only how it runs and the evaluation may change), or start in another run folder"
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
