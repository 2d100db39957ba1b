"""A measured substation as a TorchRL environment, so a policy sees what it was trained on.

:class:`SiteEnv` (B = 1) has the raw observation and setpoint specs of :class:`torchdh.envs.DistrictHeatingEnv`, so the
transform chain of :func:`torchdh.envs.env_transforms` (target, hour encoding, scaling, 24-hour history, the agent's
action transform) fits on it unchanged. It does not simulate anything: the controller ``feed``s it each period's checked
observation and then calls ``reset`` (at start, with the stored past periods as the History's warm-up frames) or
``step`` (every following period); the environment returns what was fed. The setpoint itself reaches the substation
through the controller's interface, after the shield.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from torchdh.envs import WARMUP_KEY, set_raw_specs

__all__ = ["SiteEnv", "raw_observation"]

_SCALARS = ("outdoor_temp", "hour_of_day", "supply_temp", "return_temp")
#: Bound of the ``season_hour`` spec at a site (hours since its season start).
_SITE_SEASON_HOURS = 24 * 366


def raw_observation(observation: Mapping[str, Any], network: bool = False) -> TensorDictBase:
    """One raw observation (the env's keys and dtypes, batch_size ``[]``) from a stored observation dict.

    ``observation``: ``outdoor_temp``, ``hour_of_day``, ``supply_temp``, ``return_temp`` (C / h),
    ``indoor_temp`` (list, C), ``season_hour`` (int); ``network``: also ``plant_flow`` (kg/s, the ``mass_flow``
    reading) and ``sentinel_temp`` (the measured buildings: every ``indoor_temp``).
    """
    out = {k: torch.tensor([float(observation[k])], dtype=torch.float32) for k in _SCALARS}
    out["indoor_temp"] = torch.tensor([float(v) for v in observation["indoor_temp"]], dtype=torch.float32)
    out["season_hour"] = torch.tensor([int(observation["season_hour"])], dtype=torch.int64)
    if network:
        out["plant_flow"] = torch.tensor([float(observation["mass_flow"])], dtype=torch.float32)
        out["sentinel_temp"] = out["indoor_temp"].clone()
    return TensorDict(out, batch_size=[])


class SiteEnv(EnvBase):
    """The site, one row: ``reset``/``step`` return the observation last given to :meth:`feed`. ``network``: a
    network's heat station, whose indoor sensors are its sentinel buildings and whose flow meter gives the
    ``plant_flow`` its policy observes (the env's ``env=network`` keys)."""

    batch_locked = True

    def __init__(self, n_rooms: int, supply_temp_min: float, supply_temp_max: float, network: bool = False):
        super().__init__(batch_size=torch.Size([1]), device=torch.device("cpu"))
        self.n_rooms, self.network = int(n_rooms), bool(network)
        set_raw_specs(
            self, self.n_rooms, float(supply_temp_min), float(supply_temp_max), _SITE_SEASON_HOURS,
            extra_keys=("plant_flow",) if network else (), sentinels=self.n_rooms if network else 0,
        )  # fmt: skip
        self._pending: TensorDictBase | None = None
        self._warmup: TensorDictBase | None = None

    def feed(self, observation: Mapping[str, Any], warmup: Sequence[Mapping[str, Any]] = ()) -> None:
        """The observation of the coming ``reset``/``step``; ``warmup``: past ones (oldest first, reset only)."""
        td = raw_observation(observation, self.network).unsqueeze(0)
        if td["indoor_temp"].shape[-1] != self.n_rooms:
            raise ValueError(f"the observation has {td['indoor_temp'].shape[-1]} rooms, the site {self.n_rooms}")
        self._pending = td
        past = [raw_observation(o, self.network) for o in warmup]
        self._warmup = torch.stack(past).unsqueeze(0) if warmup else None

    def _take(self) -> TensorDictBase:
        if self._pending is None:
            raise RuntimeError("SiteEnv: feed() the period's observation before reset()/step()")
        out, self._pending = self._pending, None
        flags = torch.zeros(1, 1, dtype=torch.bool)
        out.update({"done": flags, "terminated": flags.clone(), "truncated": flags.clone()})
        return out

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        out = self._take()
        if self._warmup is not None:
            out.set(WARMUP_KEY, self._warmup)
        self._warmup = None
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = self._take()
        out.set("reward", torch.zeros(1, 1))
        return out

    def _set_seed(self, seed: int | None) -> None:
        """Nothing random at a site."""
