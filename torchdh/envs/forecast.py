"""Weather forecasts with realistic error (``conf/forecast/``): the :class:`Forecast` transform.

The base env (``lookahead_hours = H``) writes the true outdoor temperature and GHI of the next H hours
(``outdoor_temp_ahead``, ``ghi_ahead`` [B, H]) and ``season_id``; :class:`Forecast` turns them into
``forecast_outdoor_temp`` and ``forecast_ghi`` [B, H] and removes the truth.

Error model (BOPTEST's forecast emulator, Zheng et al. 2025, doi:10.1080/19401493.2025.2453537), lead
k = 0 .. H-1: outdoor temperature ``e_0 ~ N(F0, K0)``, ``e_{k+1} ~ N(F e_k + mu, K)``; GHI ``e_0 ~ Laplace(ag0,
bg0)``, ``e_{k+1} ~ Laplace(phi e_k + ag, bg)`` W/m2; ``forecast = truth - e``, GHI clipped to
``[0.2, 2] x truth`` (one draw, without BOPTEST's redraws). Every draw is a pure function of
(``forecast.seed``, season, issue hour) (:mod:`torchdh.utils.random`): every policy sees the same forecast.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded

from torchdh.envs.transforms import CallOnReset
from torchdh.utils.random import mix_keys, uniforms

__all__ = [
    "FORECAST_SUMMARY_KEYS",
    "FORECAST_VARIABLES",
    "Forecast",
    "ForecastSummary",
    "GhiError",
    "TemperatureError",
    "forecast_from_config",
]

#: The forecast variables: base-env truth key -> forecast key.
FORECAST_VARIABLES = {"outdoor_temp_ahead": "forecast_outdoor_temp", "ghi_ahead": "forecast_ghi"}
_STREAM_TEMP, _STREAM_GHI = 11, 12


@dataclass(frozen=True)
class TemperatureError:
    """Gaussian AR(1) error of the outdoor temperature forecast, K: ``e_0 ~ N(F0, K0)``,
    ``e_{k+1} ~ N(F e_k + mu, K)``."""

    F0: float
    K0: float
    F: float
    K: float
    mu: float

    def sample(self, uniform: np.ndarray) -> np.ndarray:
        """Errors [B, H] from uniforms [B, H]."""
        from scipy import special

        z = special.ndtri(uniform)
        e = np.empty_like(z)
        e[:, 0] = self.F0 + self.K0 * z[:, 0]
        for k in range(1, z.shape[1]):  # over lead times, all seasons at once
            e[:, k] = self.F * e[:, k - 1] + self.mu + self.K * z[:, k]
        return e


@dataclass(frozen=True)
class GhiError:
    """Laplace AR(1) error of the GHI forecast, W/m2: ``e_0 ~ L(ag0, bg0)``, ``e_{k+1} ~ L(phi e_k + ag, bg)``."""

    ag0: float
    bg0: float
    phi: float
    ag: float
    bg: float

    def sample(self, uniform: np.ndarray) -> np.ndarray:
        """Errors [B, H] from uniforms [B, H] (the Laplace inverse CDF)."""
        centred = uniform - 0.5
        unit = -np.sign(centred) * np.log1p(-2.0 * np.abs(centred))  # Laplace(0, 1)
        e = np.empty_like(unit)
        e[:, 0] = self.ag0 + self.bg0 * unit[:, 0]
        for k in range(1, unit.shape[1]):
            e[:, k] = self.phi * e[:, k - 1] + self.ag + self.bg * unit[:, k]
        return e


class Forecast(CallOnReset):
    """``forecast_outdoor_temp``, ``forecast_ghi`` [*B, H] from the base env's truth ahead (module docstring):
    ``horizon`` H hours, the error models ``temperature`` and ``ghi`` (None: perfect), ``seed`` mixed into
    every season's key."""

    def __init__(self, horizon: int, temperature: TemperatureError | None, ghi: GhiError | None, seed: int = 0) -> None:
        if horizon < 1:
            raise ValueError(f"forecast.horizon must be >= 1, got {horizon}")
        if (temperature is not None or ghi is not None) and horizon > 48:
            raise ValueError(
                f"forecast.horizon must be <= 48 h with an error model (BOPTEST's calibration), got {horizon}"
            )
        super().__init__(
            in_keys=[*FORECAST_VARIABLES, "season_id", "season_hour"], out_keys=list(FORECAST_VARIABLES.values())
        )
        self.horizon, self.temperature, self.ghi, self.seed = int(horizon), temperature, ghi, int(seed)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        truth_t = next_tensordict.pop("outdoor_temp_ahead")
        truth_g = next_tensordict.pop("ghi_ahead")
        shape = truth_t.shape
        if shape[-1] != self.horizon:
            raise ValueError(f"the env looks {shape[-1]} h ahead but forecast.horizon is {self.horizon}")
        forecast_t, forecast_g = truth_t.clone(), truth_g.clone()
        if self.temperature is not None or self.ghi is not None:
            season = next_tensordict["season_id"].reshape(-1).cpu().numpy().astype(np.uint64)
            keys = mix_keys(season ^ np.uint64(self.seed), next_tensordict["season_hour"].reshape(-1).cpu().numpy())
            if self.temperature is not None:
                error = self.temperature.sample(uniforms(keys, _STREAM_TEMP, self.horizon))
                forecast_t = truth_t - torch.as_tensor(error, dtype=truth_t.dtype, device=truth_t.device).reshape(shape)
            if self.ghi is not None:
                drawn = self.ghi.sample(uniforms(keys, _STREAM_GHI, self.horizon))
                error = torch.as_tensor(drawn, dtype=truth_g.dtype, device=truth_g.device)
                raw = truth_g - error.reshape(shape)
                forecast_g = torch.minimum(torch.maximum(raw, 0.2 * truth_g), 2.0 * truth_g)
        next_tensordict.set("forecast_outdoor_temp", forecast_t)
        next_tensordict.set("forecast_ghi", forecast_g)
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        for truth, forecast in FORECAST_VARIABLES.items():
            ref = observation_spec[truth]
            del observation_spec[truth]
            observation_spec[forecast] = Unbounded(shape=ref.shape, dtype=ref.dtype, device=ref.device)
        return observation_spec


#: The keys :class:`ForecastSummary` writes.
FORECAST_SUMMARY_KEYS = ("forecast_outdoor_temp_mean", "forecast_ghi_mean")


class ForecastSummary(CallOnReset):
    """The forecast in a few numbers a History frame can hold (``agent.observe_forecast``):
    ``forecast_outdoor_temp_mean`` [*B, k] (C) averaged over the leads ``(0, ends[0]]``, ``(ends[0], ends[1]]``,
    ... hours ahead, ``forecast_ghi_mean`` [*B, 1] (W/m2) over all ``ends[-1]`` hours."""

    def __init__(self, ends: Sequence[int]):
        ends = [int(e) for e in ends]
        if not ends or ends[0] < 1 or any(b <= a for a, b in zip(ends, ends[1:], strict=False)):
            raise ValueError(f"env.forecast_observation.windows must be increasing hours >= 1, got {ends}")
        super().__init__(in_keys=list(FORECAST_VARIABLES.values()), out_keys=list(FORECAST_SUMMARY_KEYS))
        self.ends = ends

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        outdoor, ghi = (next_tensordict[k] for k in self.in_keys)
        if outdoor.shape[-1] < self.ends[-1]:
            raise ValueError(
                f"the forecast covers {outdoor.shape[-1]} h, env.forecast_observation.windows reach {self.ends[-1]} h: "
                "shorten the windows or lengthen forecast.horizon"
            )
        starts = [0, *self.ends[:-1]]
        means = [outdoor[..., a:b].mean(-1, keepdim=True) for a, b in zip(starts, self.ends, strict=True)]
        next_tensordict.set(self.out_keys[0], torch.cat(means, -1))
        next_tensordict.set(self.out_keys[1], ghi[..., : self.ends[-1]].mean(-1, keepdim=True))
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        ref = observation_spec[self.in_keys[0]]
        for key, width in zip(self.out_keys, (len(self.ends), 1), strict=True):
            observation_spec[key] = Unbounded(shape=(*ref.shape[:-1], width), dtype=ref.dtype, device=ref.device)
        return observation_spec


def forecast_from_config(node: Mapping[str, Any] | None) -> Forecast | None:
    """The ``forecast`` group's transform: None for ``forecast=none`` (horizon 0)."""
    if node is None or int(node.get("horizon", 0) or 0) == 0:
        return None
    errors = node.get("error") or {}
    unknown = sorted(set(errors) - {"outdoor_temp", "ghi"})
    if unknown:
        raise ValueError(f"forecast.error: unknown variable(s) {unknown}; choose outdoor_temp, ghi")

    def build(cls: type, key: str) -> Any:
        params = errors.get(key)
        if params is None:
            return None
        try:
            return cls(**{k: float(v) for k, v in dict(params).items()})
        except TypeError as exc:
            raise ValueError(f"forecast.error.{key} needs {list(cls.__dataclass_fields__)}: {exc}") from None

    return Forecast(
        int(node["horizon"]),
        build(TemperatureError, "outdoor_temp"),
        build(GhiError, "ghi"),
        int(node.get("seed", 0)),
    )
