"""Synthetic hourly heating seasons, calibrated to the paper's Table 2 (batched, seeded).

The model, its config and its randomness: :mod:`torchdh.weather.generator`.

Calibration (per city, from the targets in :data:`torchdh.weather.CITIES` only): the clearness mean is analytic (mean
daily max GHI = E[k] x mean daily max of the clear sky); its spread is fitted by a few Monte Carlo fixed-point steps on
daily values (fixed calibration seeds, far from any user's); ``lambda_c`` is exact from one Monte Carlo pass (``To``'s
std is linear in it) and ``mu_c`` is analytic (the anomaly has zero mean). It is done at first use and cached per
configuration (:func:`calibrate`). Seasons shorter than the paper's 2002 hours are calibrated on the 2002-hour season
from the same start, so a short season is exactly the prefix of the long one with the same seed.

Statistics (:func:`season_statistics`, used for calibration and tests): the solar ones over a season's full calendar
days, the temperature ones over all its hours; std with Bessel's correction, per season (calibration averages them over
seeds).
"""

from __future__ import annotations

import dataclasses
import operator
import warnings
from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from torchdh.utils.random import season_keys

from .cities import CITIES, CITY_NAMES, validate_cities
from .generator import (
    RANDOMIZABLE,
    CityParams,
    SyntheticWeatherConfig,
    _daily_clearness,
    _daily_latents,
    _diurnal_shape,
    _n_daily,
    _simulate,
    _trend_shape,
    season_parameters,
)
from .geometry import CityGeometry, city_geometry

__all__ = [
    "SyntheticWeatherConfig", "CityParams", "generate_seasons", "calibrate", "season_statistics", "season_parameters",
    "RANDOMIZABLE", "WEATHER_KEYS",
]  # fmt: skip

#: Keys of a weather TensorDict (docs/ARCHITECTURE.md).
WEATHER_KEYS = ("hour_of_day", "outdoor_temp", "ghi", "solar_altitude", "solar_azimuth", "facade_irradiance")

_CALIBRATION_SEED0 = 1 << 62  # calibration seasons use seeds far from any user's


def calibrate(cfg: SyntheticWeatherConfig | None = None) -> dict[str, CityParams]:
    """Fit every city's generator parameters to its Table 2 targets (cached per config; ``None``:
    :meth:`SyntheticWeatherConfig.default`).

    Warns (and clips) where the configured season's sun cannot deliver the table's mean daily maximum GHI (e.g. a
    mid-December start for Beijing, Harbin, Shenyang). Only the calibration calendar matters: configs differing in
    ``n_hours`` below 2002 share a fit. The fit is cached per process, so the warning appears once per configuration.
    """
    cfg = SyntheticWeatherConfig.default() if cfg is None else cfg
    return dict(_calibrate(cfg.calibration_calendar()))


@lru_cache(maxsize=16)
def _calibrate(cfg: SyntheticWeatherConfig) -> dict[str, CityParams]:
    """Every city's parameters fitted on the calibration calendar ``cfg`` (module docstring)."""
    names = list(CITY_NAMES)
    geos = [city_geometry(n, cfg.start, cfg.n_hours, cfg.year, cfg.albedo) for n in names]
    n_seeds = cfg.calibration_seeds
    seeds = [_CALIBRATION_SEED0 + i for i in range(n_seeds)]
    keys = np.stack([season_keys([n] * n_seeds, seeds) for n in names]).reshape(-1)  # [C * S]
    n_full = cfg.n_hours // 24
    cs_daily_max = np.stack([g.clearsky_ghi[: n_full * 24].reshape(n_full, 24).max(1) for g in geos])  # [C, D]
    k_mean, clipped = _clearness_mean(cfg, names, cs_daily_max)
    k_std = _clearness_std(cfg, names, k_mean, cs_daily_max, keys)
    a, b = _beta_from_moments(k_mean, k_std, cfg.clearness_max)
    unit = {
        n: CityParams(0.0, 1.0, float(k_mean[c]), float(k_std[c]), float(a[c]), float(b[c]), bool(clipped[c]))
        for c, n in enumerate(names)
    }
    return _fit_temperature(cfg, names, geos, keys, unit)


def _clearness_mean(
    cfg: SyntheticWeatherConfig, names: list[str], cs_daily_max: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each city's mean clear-sky index [C] (analytic), and where it had to be clipped (with a warning)."""
    target_mean = np.array([CITIES[n].mean_daily_max_ghi for n in names])
    k_mean = target_mean / cs_daily_max.mean(1)
    k_cap = 0.97 * cfg.clearness_max
    clipped = k_mean > k_cap
    beyond_clear_sky = k_mean > 1.0
    if beyond_clear_sky.any():
        bad = [f"{n} (mean clear-sky index {k:.2f})" for n, k, c in zip(names, k_mean, beyond_clear_sky) if c]
        warnings.warn(
            f"season from {cfg.start} ({cfg.n_hours} h): the table's mean daily max GHI exceeds the clear-sky "
            f"maximum on average for {', '.join(bad)}"
            + (f"; clipped to {k_cap:.2f} (clearness_max={cfg.clearness_max})" if clipped.any() else "")
            + ". A season starting near Feb 1 makes the table physically reachable.",
            stacklevel=4,  # the caller of calibrate()
        )
        k_mean = np.minimum(k_mean, k_cap)
    return k_mean, clipped


def _clearness_std(
    cfg: SyntheticWeatherConfig, names: list[str], k_mean: np.ndarray, cs_daily_max: np.ndarray, keys: np.ndarray
) -> np.ndarray:
    """Each city's clear-sky index std [C]: a Monte Carlo fixed point on the std of the daily max GHI over the
    calibration seasons ``keys`` [C * S] (common random numbers)."""
    n_days, n_full, n_seeds = _n_daily(cfg.n_hours), cfg.n_hours // 24, cfg.calibration_seeds
    target_std = np.array([CITIES[n].std_daily_max_ghi for n in names])
    m = k_mean / cfg.clearness_max
    widest = cfg.clearness_max * np.sqrt(m * (1 - m) / 1.1)  # the widest Beta allowed (nu >= 0.1)
    var_cs = cs_daily_max.var(1)
    k_std = np.sqrt(np.clip(target_std**2 - k_mean**2 * var_cs, 1e-4, None) / (cs_daily_max**2).mean(1))
    k_std = np.minimum(np.maximum(k_std, 0.01), widest)
    _, latent = _daily_latents(keys, n_days, cfg)
    for _ in range(10):  # converges in a few steps
        a, b = _beta_from_moments(k_mean, k_std, cfg.clearness_max)
        kc = _daily_clearness(latent, np.repeat(a, n_seeds), np.repeat(b, n_seeds), cfg)
        kc = kc.reshape(len(names), n_seeds, n_days)[:, :, 1 : n_full + 1]
        ratio = target_std / (kc * cs_daily_max[:, None, :]).std(-1, ddof=1).mean(1)  # over days, then seeds
        new_std = np.minimum(k_std * ratio, widest)
        converged = np.all(np.abs(new_std / k_std - 1.0) < 2e-3)
        k_std = new_std
        if converged:
            break
    return k_std


def _beta_from_moments(mean: np.ndarray, std: np.ndarray, upper: float) -> tuple[np.ndarray, np.ndarray]:
    """Beta parameters (a, b) of the given mean and std on ``[0, upper]``."""
    m, s = mean / upper, std / upper
    nu = m * (1.0 - m) / (s * s) - 1.0
    return m * nu, (1.0 - m) * nu


def _fit_temperature(
    cfg: SyntheticWeatherConfig,
    names: list[str],
    geos: list[CityGeometry],
    keys: np.ndarray,
    unit: Mapping[str, CityParams],
) -> dict[str, CityParams]:
    """``unit`` (the clearness fitted, scale 1, offset 0) with each city's temperature scale and offset: one Monte
    Carlo pass at scale 1 gives the scale exactly (the std is linear in it), the offset is analytic."""
    n_seeds = cfg.calibration_seeds
    x = _simulate([n for n in names for _ in range(n_seeds)], keys, cfg, unit, temperature_only=True)
    std_x = x["outdoor_temp"].std(1, ddof=1).reshape(len(names), n_seeds).mean(1)
    params: dict[str, CityParams] = {}
    for c, name in enumerate(names):
        city, geo = CITIES[name], geos[c]
        mean_x = (
            city.annual_temp_amplitude * _trend_shape(geo, cfg).mean()
            + (cfg.diurnal_base + cfg.diurnal_clear * unit[name].clearness_mean)
            * _diurnal_shape(geo.solar_hour_of_day).mean()
        )
        scale = city.std_temp / std_x[c]
        params[name] = dataclasses.replace(
            unit[name], temp_scale=float(scale), temp_offset=float(city.mean_temp - scale * mean_x)
        )
    return params


def generate_seasons(cities: Sequence[str], seeds: Sequence[int], **options: Any) -> TensorDict:
    """One synthetic hourly season per (city, seed) pair, batched: ``TensorDict(batch_size=[B, n_hours])``, float32,
    keys ``hour_of_day`` (h), ``outdoor_temp`` (C), ``ghi`` (W/m2), ``solar_altitude`` (deg), ``solar_azimuth`` (deg
    from North, clockwise), ``facade_irradiance`` ([B, T, 4] W/m2, E S W N).

    ``cities``: registry names (may repeat); ``seeds``: one integer per season, season b depends only on (cities[b],
    seeds[b], config); ``options``: :class:`SyntheticWeatherConfig` fields replacing the defaults of
    ``conf/weather/synthetic.yaml``, e.g. ``start="12-15"`` (``"MM-DD"``, 00:00 local), ``n_hours``, ``year``.
    """
    cfg = SyntheticWeatherConfig.with_options(**options)
    return _generate(*_check_batch(cities, seeds), cfg)


def _check_batch(cities: Sequence[str], seeds: Sequence[int]) -> tuple[tuple[str, ...], list[int]]:
    """The batch's registry city names and integer seeds, one seed per city, at least one season."""
    names = validate_cities(cities)
    try:
        seed_list = [operator.index(s) for s in seeds]
    except TypeError:
        raise TypeError(f"seeds must be a sequence of integers, got {seeds!r}") from None
    if len(seed_list) != len(names):
        raise ValueError(f"need one seed per season: got {len(names)} cities and {len(seed_list)} seeds")
    if not names:
        raise ValueError("need at least one season (cities is empty)")
    return names, seed_list


def _generate(
    names: Sequence[str],
    seeds: Sequence[int],
    cfg: SyntheticWeatherConfig,
    randomize: Mapping[str, Sequence[float]] | None = None,
) -> TensorDict:
    """The seasons of a checked batch (:func:`_check_batch`)."""
    arrays = _simulate(names, season_keys(names, seeds), cfg, calibrate(cfg), randomize=randomize)
    return _to_tensordict(arrays)


def _to_tensordict(arrays: Mapping[str, np.ndarray]) -> TensorDict:
    """Pack the contract's keys (float32) into a TensorDict [B, T]."""
    tensors = {k: torch.from_numpy(np.ascontiguousarray(arrays[k], dtype=np.float32)) for k in WEATHER_KEYS}
    return TensorDict(tensors, batch_size=tensors["ghi"].shape[:2])


def season_statistics(weather: TensorDict) -> TensorDict:
    """Per-season Table 2 statistics of a weather TensorDict [B, T] (definitions above).

    Returns a TensorDict [B] with ``mean_temp``, ``std_temp`` (C, over the season's hours), ``mean_daily_max_ghi``,
    ``std_daily_max_ghi`` (Wh/m2, over its full calendar days).
    """
    hod = weather["hour_of_day"]
    if not torch.all(hod[:, 0] == 0):
        raise ValueError("season_statistics needs seasons that start at 00:00 (hour_of_day[:, 0] == 0)")
    temp = weather["outdoor_temp"].double()
    ghi = weather["ghi"].double()
    n_full = ghi.shape[1] // 24
    if n_full < 2:
        raise ValueError("season_statistics needs at least two full days")
    daily_max = ghi[:, : n_full * 24].reshape(ghi.shape[0], n_full, 24).amax(-1)
    return TensorDict(
        mean_temp=temp.mean(1),
        std_temp=temp.std(1, correction=1),
        mean_daily_max_ghi=daily_max.mean(1),
        std_daily_max_ghi=daily_max.std(1, correction=1),
        batch_size=[ghi.shape[0]],
    )
