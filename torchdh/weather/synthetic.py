"""Synthetic hourly heating seasons, calibrated to the paper's Table 2 (batched, seeded).

Model (per season; all seasons of a batch in one vectorised pass, cities may differ):

* Daily clearness ``k_d`` (the clear-sky index, GHI / clear-sky GHI): a Beta marginal on
  ``[0, clearness_max]`` through a Gaussian copula whose latent variable is a stationary
  AR(1) over days (``clearness_ar``), correlated with the daily temperature anomaly
  (``anomaly_clearness_corr``: the stationary correlation of the two latent daily
  processes; negative couples cold spells with clear skies). ``clearness_max > 1`` lets the clearest days exceed
  pvlib's Ineichen clear sky, whose climatological Linke turbidity is a monthly average.
* Hourly GHI = ``k_d`` x Ineichen clear-sky GHI at mid-hour (zero when the sun is down),
  split into DNI / DHI with pvlib's Erbs model, transposed onto the E, S, W, N facades with
  pvlib's isotropic model (see :mod:`torchdh.weather.geometry`).
* Outdoor temperature ``To = mu_c + lambda_c * X`` with
  ``X = A_c * s(t) + anomaly_std * a(t) + (diurnal_base + diurnal_clear * k(t)) * f(t)``:
  ``s(t) = -cos(2 pi (doy - coldest_day) / 365.25)`` the annual cycle (``A_c`` the city's
  ``annual_temp_amplitude`` prior), ``a(t)`` a stationary unit AR(1) over days
  (``anomaly_ar``), ``f`` a zero-mean diurnal shape in local solar time (minimum 06:00,
  maximum 14:30, half-cosine pieces), its amplitude growing with the day's clearness. Daily
  values sit at local noon and are interpolated linearly to the hours, so nothing jumps at
  midnight.

Calibration (per city, from the targets in :data:`torchdh.weather.CITIES` only): the
clearness mean is analytic (mean daily max GHI = E[k] x mean daily max of the clear sky);
its spread is fitted by a few Monte Carlo fixed-point steps on daily values (fixed
calibration seeds, disjoint from user seeds by construction of the random streams);
``lambda_c`` is exact from one Monte Carlo pass (``To``'s std is linear in it) and ``mu_c``
is analytic (the anomaly has zero mean). Fitting takes well under a second and is done at
first use and cached per configuration (:func:`calibrate`). Seasons shorter than the
paper's 2002 hours are calibrated on the 2002-hour season from the same start, so a short
season is exactly the prefix of the long one with the same seed.

Domain randomisation (``randomize``: parameter -> ``[low, high]``, :data:`RANDOMIZABLE`): each
season draws its own ``temp_shift`` (K added to the city's mean), ``temp_scale`` (factor on its
spread), ``clearness_scale`` (factor on the daily clear-sky index, capped at ``clearness_max``),
``anomaly_ar``, ``clearness_ar`` and ``anomaly_clearness_corr``, uniform in the ranges, from
its own random stream; the calibration stays that of the configured generator.

Randomness: counter-based (splitmix64 of (city, seed, stream, day)), so season ``b`` is a
pure function of ``(cities[b], seeds[b], config)`` whatever else is in the batch, and two
cities given the same seed get independent weather.

Statistics definitions (:func:`season_statistics`, used for calibration and tests): over a
season's full calendar days (the trailing partial day of a 2002-hour season is left out of
the solar statistics and kept in the temperature ones); std with Bessel's correction; the
"std To" is the std over the hours of one season, and all four numbers are then averaged
over seasons (seeds).
"""

from __future__ import annotations

import dataclasses
import math
import operator
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from types import MappingProxyType
from typing import Any

import numpy as np
import torch
from omegaconf import OmegaConf
from scipy import special
from tensordict import TensorDict

from torchdh.config import CONF_DIR
from torchdh.constants import SEASON_HOURS
from torchdh.utils.random import season_keys, standard_normals

from .cities import CITIES, CITY_NAMES, validate_cities
from .geometry import CityGeometry, check_n_hours, city_geometry, erbs_split, parse_start

__all__ = [
    "SyntheticWeatherConfig",
    "CityParams",
    "generate_seasons",
    "calibrate",
    "season_statistics",
    "season_parameters",
    "RANDOMIZABLE",
    "WEATHER_KEYS",
]

#: Keys of a weather TensorDict (docs/ARCHITECTURE.md).
WEATHER_KEYS = ("hour_of_day", "outdoor_temp", "ghi", "solar_altitude", "solar_azimuth", "facade_irradiance")


#: The one place for the generator's defaults (read by :meth:`SyntheticWeatherConfig.default`).
DEFAULTS_YAML = CONF_DIR / "weather" / "synthetic.yaml"


@dataclass(frozen=True)
class SyntheticWeatherConfig:
    """Knobs of the synthetic generator; every field is required. The defaults live in
    ``conf/weather/synthetic.yaml`` only: :meth:`default` reads them, :meth:`from_mapping`
    builds from a (Hydra) ``weather`` node, :meth:`with_options` overrides some of the defaults.

    Attributes:
        start: season start, ``"MM-DD"`` at 00:00 local time (the YAML's Feb 1: see docs/results.md,
            the paper's Table 2 is only reachable with a late-winter/spring sun).
        n_hours: season length, h (paper: 2002).
        year: calendar year used for solar geometry.
        anomaly_std: std of the daily temperature anomaly before the per-city scale, K.
        anomaly_ar: day-to-day autocorrelation of that anomaly.
        diurnal_base: diurnal half-range on a fully overcast day, before scaling, K.
        diurnal_clear: added diurnal half-range per unit clearness, before scaling, K.
        coldest_day: day of year of the annual temperature minimum (northern China: ~Jan 20).
        clearness_ar: day-to-day autocorrelation of the clearness copula.
        anomaly_clearness_corr: stationary correlation of the daily anomaly and the clearness
            copula's latent process, in (-1, 1) and reachable with the two AR coefficients
            (``|corr| <= sqrt((1 - a^2)(1 - b^2)) / (1 - a b)``); 0: independent.
        clearness_max: upper bound of the daily clear-sky index.
        albedo: ground reflectance for the facades' ground-reflected irradiance.
        calibration_seeds: Monte Carlo seasons per city used to calibrate.
    """

    start: str
    n_hours: int
    year: int
    anomaly_std: float
    anomaly_ar: float
    diurnal_base: float
    diurnal_clear: float
    coldest_day: float
    clearness_ar: float
    anomaly_clearness_corr: float
    clearness_max: float
    albedo: float
    calibration_seeds: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_hours", check_n_hours(self.n_hours))
        object.__setattr__(self, "start", str(self.start).strip())
        parse_start(self.start, int(self.year))
        for name in ("anomaly_ar", "clearness_ar"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {getattr(self, name)}")
        reach = innovation_reach(self.anomaly_ar, self.clearness_ar)
        if not abs(self.anomaly_clearness_corr) <= reach:
            raise ValueError(
                f"anomaly_clearness_corr={self.anomaly_clearness_corr} is out of reach with anomaly_ar="
                f"{self.anomaly_ar} and clearness_ar={self.clearness_ar}: |corr| <= {reach:.3f}"
            )
        if self.clearness_max <= 0 or self.anomaly_std < 0 or self.calibration_seeds < 8:
            raise ValueError(f"invalid synthetic weather config: {self}")

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any]) -> SyntheticWeatherConfig:
        """Build from a (Hydra) mapping holding every field; ``kind`` is ignored, unknown or
        missing keys are an error."""
        fields = [f.name for f in dataclasses.fields(cls)]
        items = {k: v for k, v in dict(cfg).items() if k != "kind"}
        unknown = sorted(set(items) - set(fields))
        if unknown:
            raise TypeError(f"unknown synthetic weather option(s) {unknown}; valid: {sorted(fields)}")
        missing = [name for name in fields if name not in items]
        if missing:
            raise TypeError(
                f"synthetic weather config lacks {missing}: a weather node needs every field of "
                f"{DEFAULTS_YAML} (compose it from conf/, or use SyntheticWeatherConfig.with_options)"
            )
        return cls(**items)

    @classmethod
    def default(cls) -> SyntheticWeatherConfig:
        """The defaults: ``conf/weather/synthetic.yaml``."""
        return cls.from_mapping(_yaml_defaults())

    @classmethod
    def with_options(cls, **options: Any) -> SyntheticWeatherConfig:
        """The YAML defaults with some fields replaced (unknown names are an error)."""
        return cls.from_mapping({**_yaml_defaults(), **options})

    def calibration_calendar(self) -> SyntheticWeatherConfig:
        """The config calibration runs on: at least the paper's 2002-hour season."""
        return dataclasses.replace(self, n_hours=max(self.n_hours, SEASON_HOURS))


@lru_cache(maxsize=1)
def _yaml_defaults() -> MappingProxyType:
    if not DEFAULTS_YAML.is_file():
        raise FileNotFoundError(
            f"the synthetic weather defaults {DEFAULTS_YAML} are missing: install torchdh "
            "editable from a clone of the repository (pip install -e .)"
        )
    return MappingProxyType(OmegaConf.to_container(OmegaConf.load(DEFAULTS_YAML), resolve=True))


@dataclass(frozen=True)
class CityParams:
    """Fitted per-city generator parameters (see module docstring)."""

    temp_offset: float  # mu_c, C
    temp_scale: float  # lambda_c
    clearness_mean: float  # E[k]
    clearness_std: float  # std of k
    beta_a: float
    beta_b: float
    clearness_clipped: bool  # True when the table's mean GHI is not reachable for this season


# --------------------------------------------------------------------------- random streams
_STREAM_TEMP, _STREAM_CLEAR, _STREAM_RANDOMIZE = 1, 2, 3
#: The parameters domain randomisation draws per season, and their value without it (None: the config's).
RANDOMIZABLE = {
    "temp_shift": 0.0,
    "temp_scale": 1.0,
    "clearness_scale": 1.0,
    "anomaly_ar": None,
    "clearness_ar": None,
    "anomaly_clearness_corr": None,
}
_CALIBRATION_SEED0 = 1 << 62  # calibration seasons use seeds far from any user's


# the counter-based streams (torchdh.utils.random), under the names this module has always used
_season_keys, _standard_normals = season_keys, standard_normals


def innovation_reach(anomaly_ar: Any, clearness_ar: Any) -> Any:
    """The largest stationary correlation two unit AR(1) processes reach with fully correlated innovations."""
    return np.sqrt((1.0 - np.square(anomaly_ar)) * (1.0 - np.square(clearness_ar))) / (1.0 - anomaly_ar * clearness_ar)


def season_parameters(
    keys: np.ndarray, cfg: SyntheticWeatherConfig, randomize: Mapping[str, Sequence[float]] | None = None
) -> dict[str, np.ndarray]:
    """Each season's generator parameters [B] (:data:`RANDOMIZABLE`): the config's, or drawn in ``randomize``'s ranges.

    Raises ``ValueError`` naming the parameter for an unknown name, a range that is not
    ``[low, high]`` with ``low <= high``, an AR coefficient outside [0, 1), a scale <= 0, or a
    correlation range out of reach of the AR ranges.
    """
    randomize = dict(randomize or {})
    unknown = sorted(set(randomize) - set(RANDOMIZABLE))
    if unknown:
        raise ValueError(f"randomize: unknown parameter(s) {unknown}; choose among {sorted(RANDOMIZABLE)}")
    out: dict[str, np.ndarray] = {}
    for index, (name, fixed) in enumerate(RANDOMIZABLE.items()):
        value = getattr(cfg, name) if fixed is None else fixed
        if name not in randomize:
            out[name] = np.full(len(keys), float(value))
            continue
        bounds = [float(v) for v in randomize[name]]
        if len(bounds) != 2 or not bounds[0] <= bounds[1]:
            raise ValueError(f"randomize.{name} must be [low, high] with low <= high, got {randomize[name]}")
        low, high = bounds
        if name.endswith("_ar") and not (0.0 <= low and high < 1.0):
            raise ValueError(f"randomize.{name} must lie in [0, 1), got {bounds}")
        if name.endswith("_scale") and low <= 0:
            raise ValueError(f"randomize.{name} must be > 0, got {bounds}")
        uniform = special.ndtr(_standard_normals(keys, _STREAM_RANDOMIZE, len(RANDOMIZABLE))[:, index])
        out[name] = low + (high - low) * uniform
    reach = innovation_reach(out["anomaly_ar"], out["clearness_ar"])
    if bool((np.abs(out["anomaly_clearness_corr"]) > reach).any()):
        raise ValueError(
            "randomize: some seasons' anomaly_clearness_corr is out of reach of their AR coefficients "
            f"(|corr| <= sqrt((1 - a^2)(1 - b^2)) / (1 - a b), down to {reach.min():.3f} here): narrow the ranges"
        )
    return out


def _daily_latents(
    keys: np.ndarray, n_days: int, cfg: SyntheticWeatherConfig, params: Mapping[str, np.ndarray] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The daily anomaly and the clearness copula's latent process [B, n_days], correlated as configured.

    The clearness innovations are ``r e_T + sqrt(1 - r^2) e_k`` (``e_T`` the anomaly's), still
    i.i.d. N(0, 1), so each process keeps its own marginal and persistence; ``r`` is set so the
    stationary correlation is ``anomaly_clearness_corr`` (the first day is drawn with that
    correlation directly). ``r = 0`` gives exactly the independent streams.
    """
    temp_eps = _standard_normals(keys, _STREAM_TEMP, n_days)
    clear_eps = _standard_normals(keys, _STREAM_CLEAR, n_days)
    if params is None:
        anomaly_ar, clearness_ar, corr = cfg.anomaly_ar, cfg.clearness_ar, float(cfg.anomaly_clearness_corr)
    else:
        anomaly_ar, clearness_ar = params["anomaly_ar"][:, None], params["clearness_ar"][:, None]
        corr = params["anomaly_clearness_corr"][:, None]
    r = corr / innovation_reach(anomaly_ar, clearness_ar)
    mixed = r * temp_eps + np.sqrt(1.0 - r * r) * clear_eps
    first = corr * temp_eps[:, :1] + np.sqrt(1.0 - np.square(corr)) * clear_eps[:, :1]
    mixed[:, :1] = first
    return _ar1(temp_eps, anomaly_ar), _ar1(mixed, clearness_ar)


def _ar1(eps: np.ndarray, phi: Any) -> np.ndarray:
    """Stationary unit-variance AR(1) along the last axis (loop over days, not seasons); ``phi`` a
    float or one coefficient per row ([B, 1])."""
    out = np.empty_like(eps)
    out[..., 0] = eps[..., 0]
    phi = np.asarray(phi, dtype=np.float64)
    phi = phi[..., 0] if phi.ndim else phi
    innov = np.sqrt(1.0 - phi * phi)
    for j in range(1, eps.shape[-1]):
        out[..., j] = phi * out[..., j - 1] + innov * eps[..., j]
    return out


def _beta_from_moments(mean: np.ndarray, std: np.ndarray, upper: float) -> tuple[np.ndarray, np.ndarray]:
    m, s = mean / upper, std / upper
    nu = m * (1.0 - m) / (s * s) - 1.0
    return m * nu, (1.0 - m) * nu


def _daily_clearness(latent: np.ndarray, a: np.ndarray, b: np.ndarray, cfg: SyntheticWeatherConfig) -> np.ndarray:
    """Daily clear-sky index [B, n_days] (Beta marginal through the Gaussian copula of ``latent``)."""
    return cfg.clearness_max * special.betaincinv(a[:, None], b[:, None], special.ndtr(latent))


# ----------------------------------------------------------------------- deterministic shapes
def _diurnal_shape(solar_hour: np.ndarray, t_min: float = 6.0, t_max: float = 14.5) -> np.ndarray:
    """Zero-mean diurnal temperature shape in [-1, 1]: -1 at ``t_min``, +1 at ``t_max`` (solar h)."""
    h = np.mod(solar_hour - t_min, 24.0)  # hours since the minimum
    rise = t_max - t_min
    return np.where(h < rise, -np.cos(np.pi * h / rise), np.cos(np.pi * (h - rise) / (24.0 - rise)))


def _trend_shape(geo: CityGeometry, cfg: SyntheticWeatherConfig) -> np.ndarray:
    return -np.cos(2.0 * np.pi * (geo.day_of_year - cfg.coldest_day) / 365.25)


def _noon_interpolation(n_hours: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices (into daily arrays whose entry j is calendar day j-1) and weights that
    interpolate noon-anchored daily values linearly to mid-hours."""
    p = (np.arange(n_hours) + 0.5) / 24.0 - 0.5  # days since the first noon
    lo = np.floor(p)
    return (lo + 1).astype(np.int64), (lo + 2).astype(np.int64), p - lo


def _n_daily(n_hours: int) -> int:
    """Daily values needed: calendar days -1 .. ceil(T/24)."""
    return math.ceil(n_hours / 24) + 2


def _full_days(n_hours: int) -> int:
    return n_hours // 24


# ------------------------------------------------------------------------------ calibration
def _daily_max_stats(daily_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean over days, std over days with Bessel) for [..., D] arrays."""
    return daily_max.mean(-1), daily_max.std(-1, ddof=1) if daily_max.shape[-1] > 1 else np.zeros(daily_max.shape[:-1])


def calibrate(cfg: SyntheticWeatherConfig | None = None) -> dict[str, CityParams]:
    """Fit every city's generator parameters to its Table 2 targets (cached per config;
    ``None``: :meth:`SyntheticWeatherConfig.default`).

    Warns (and clips) where the configured season's sun cannot deliver the table's mean
    daily maximum GHI (e.g. a mid-December start for Beijing, Harbin, Shenyang). Only the
    calibration calendar matters: configs differing in ``n_hours`` below 2002 share a fit.
    The fit is cached per process, so the warning appears once per configuration.
    """
    cfg = SyntheticWeatherConfig.default() if cfg is None else cfg
    return dict(_calibrate(cfg.calibration_calendar()))


@lru_cache(maxsize=16)
def _calibrate(cfg: SyntheticWeatherConfig) -> dict[str, CityParams]:
    cal = cfg
    T, n_days, n_full = cal.n_hours, _n_daily(cal.n_hours), _full_days(cal.n_hours)
    names = list(CITY_NAMES)
    geos = [city_geometry(n, cal.start, T, cal.year, cal.albedo) for n in names]
    n_seeds = cal.calibration_seeds
    seeds = [_CALIBRATION_SEED0 + i for i in range(n_seeds)]
    keys = np.stack([_season_keys([n] * n_seeds, seeds) for n in names])  # [C, S]

    # --- clearness: analytic mean, Monte Carlo fixed point on the std of the daily max.
    cs_daily_max = np.stack([g.clearsky_ghi[: n_full * 24].reshape(n_full, 24).max(1) for g in geos])  # [C, D]
    target_mean = np.array([CITIES[n].mean_daily_max_ghi for n in names])
    target_std = np.array([CITIES[n].std_daily_max_ghi for n in names])
    k_mean = target_mean / cs_daily_max.mean(1)
    k_cap = 0.97 * cfg.clearness_max
    clipped = k_mean > k_cap
    beyond_clear_sky = k_mean > 1.0
    if beyond_clear_sky.any():
        bad = [f"{n} (mean clear-sky index {k:.2f})" for n, k, c in zip(names, k_mean, beyond_clear_sky) if c]
        warnings.warn(
            f"season from {cal.start} ({T} h): the table's mean daily max GHI exceeds the clear-sky "
            f"maximum on average for {', '.join(bad)}"
            + (f"; clipped to {k_cap:.2f} (clearness_max={cfg.clearness_max})" if clipped.any() else "")
            + ". A season starting near Feb 1 makes the table physically reachable.",
            stacklevel=3,
        )
        k_mean = np.minimum(k_mean, k_cap)
    k_mean_hi = k_mean / cfg.clearness_max

    def max_std(m: np.ndarray) -> np.ndarray:  # widest Beta we allow (nu >= 0.1)
        return cfg.clearness_max * np.sqrt(m * (1 - m) / 1.1)

    var_cs = cs_daily_max.var(1)
    k_std = np.sqrt(np.clip(target_std**2 - k_mean**2 * var_cs, 1e-4, None) / (cs_daily_max**2).mean(1))
    k_std = np.minimum(np.maximum(k_std, 0.01), max_std(k_mean_hi))
    flat_keys = keys.reshape(-1)
    _, latent = _daily_latents(flat_keys, n_days, cfg)
    for _ in range(10):  # fixed point on common random numbers; converges in a few steps
        a, b = _beta_from_moments(k_mean, k_std, cfg.clearness_max)
        kc = _daily_clearness(latent, np.repeat(a, n_seeds), np.repeat(b, n_seeds), cfg)
        kc = kc.reshape(len(names), n_seeds, n_days)[:, :, 1 : n_full + 1]
        ratio = target_std / _daily_max_stats(kc * cs_daily_max[:, None, :])[1].mean(1)
        new_std = np.minimum(k_std * ratio, max_std(k_mean_hi))
        converged = np.all(np.abs(new_std / k_std - 1.0) < 2e-3)
        k_std = new_std
        if converged:
            break
    a, b = _beta_from_moments(k_mean, k_std, cfg.clearness_max)

    # --- temperature: one pass at scale 1 gives lambda exactly; the offset is analytic.
    unit = {
        n: CityParams(0.0, 1.0, float(k_mean[c]), float(k_std[c]), float(a[c]), float(b[c]), bool(clipped[c]))
        for c, n in enumerate(names)
    }
    x = _simulate([n for n in names for _ in range(n_seeds)], flat_keys, cal, unit, temperature_only=True)
    std_x = x["outdoor_temp"].std(1, ddof=1).reshape(len(names), n_seeds).mean(1)
    params: dict[str, CityParams] = {}
    for c, name in enumerate(names):
        city, geo = CITIES[name], geos[c]
        mean_x = (
            city.annual_temp_amplitude * _trend_shape(geo, cal).mean()
            + (cal.diurnal_base + cal.diurnal_clear * k_mean[c]) * _diurnal_shape(geo.solar_hour_of_day).mean()
        )
        scale = city.std_temp / std_x[c]
        params[name] = dataclasses.replace(
            unit[name], temp_scale=float(scale), temp_offset=float(city.mean_temp - scale * mean_x)
        )
    return params


# ------------------------------------------------------------------------------- generation
def _simulate(
    names: Sequence[str],
    keys: np.ndarray,
    cfg: SyntheticWeatherConfig,
    params: Mapping[str, CityParams],
    *,
    temperature_only: bool = False,
    randomize: Mapping[str, Sequence[float]] | None = None,
) -> dict[str, np.ndarray]:
    """Core batched generator on numpy float64: every array is [B, T] (facades [B, T, 4]).

    ``randomize``: per-season parameter ranges (:func:`season_parameters`), None: the config's.

    Loops run over days and distinct cities only; per-season values are gathered from
    per-city arrays by the season's city index.
    """
    T = cfg.n_hours
    n_days = _n_daily(T)
    distinct, cidx = np.unique(np.asarray(names), return_inverse=True)
    geos = [city_geometry(str(n), cfg.start, T, cfg.year, cfg.albedo) for n in distinct]

    def per_city(fn) -> np.ndarray:  # noqa: ANN001 - small local helper
        return np.array([fn(str(n)) for n in distinct], dtype=np.float64)[cidx]

    def per_hour(arrays: list[np.ndarray]) -> np.ndarray:
        return np.stack(arrays)[cidx]

    beta_a = per_city(lambda n: params[n].beta_a)
    beta_b = per_city(lambda n: params[n].beta_b)
    drawn = season_parameters(keys, cfg, randomize) if randomize else None
    anomaly, latent = _daily_latents(keys, n_days, cfg, drawn)
    kc = _daily_clearness(latent, beta_a, beta_b, cfg)  # [B, n_days], entry j = day j-1
    if drawn is not None:
        kc = np.minimum(kc * drawn["clearness_scale"][:, None], cfg.clearness_max)
    lo, hi, w = _noon_interpolation(T)
    anom_h = (1.0 - w) * anomaly[:, lo] + w * anomaly[:, hi]
    kc_h = (1.0 - w) * kc[:, lo] + w * kc[:, hi]
    x = (
        per_city(lambda n: CITIES[n].annual_temp_amplitude)[:, None] * per_hour([_trend_shape(g, cfg) for g in geos])
        + cfg.anomaly_std * anom_h
        + (cfg.diurnal_base + cfg.diurnal_clear * kc_h) * per_hour([_diurnal_shape(g.solar_hour_of_day) for g in geos])
    )
    offset, scale = per_city(lambda n: params[n].temp_offset), per_city(lambda n: params[n].temp_scale)
    if drawn is not None:  # the city's mean moves by the shift, its spread about the mean by the factor
        offset = offset + drawn["temp_shift"] + (1.0 - drawn["temp_scale"]) * scale * x.mean(axis=1)
        scale = scale * drawn["temp_scale"]
    temp = offset[:, None] + scale[:, None] * x
    out = {"outdoor_temp": temp}
    if temperature_only:
        return out
    day = geos[0].day_index + 1
    ghi = kc[:, day] * per_hour([g.clearsky_ghi for g in geos])
    zenith = per_hour([g.apparent_zenith for g in geos])
    dni, dhi = erbs_split(ghi, zenith, per_hour([g.day_of_year for g in geos]))
    coef = np.stack([g.facade_coef for g in geos])  # [C, T, 4, 3]
    facade = np.empty(ghi.shape + (coef.shape[2],))
    for c in range(len(geos)):  # distinct cities, not seasons
        rows = cidx == c
        facade[rows] = (
            dni[rows, :, None] * coef[c, :, :, 0]
            + dhi[rows, :, None] * coef[c, :, :, 1]
            + ghi[rows, :, None] * coef[c, :, :, 2]
        )
    out.update(
        ghi=ghi,
        dni=dni,
        dhi=dhi,
        facade_irradiance=facade,
        clearness=kc[:, day],
        hour_of_day=per_hour([g.hour_of_day for g in geos]),
        solar_altitude=per_hour([g.solar_altitude for g in geos]),
        solar_azimuth=per_hour([g.solar_azimuth for g in geos]),
    )
    return out


def generate_seasons(
    cities: Sequence[str],
    seeds: Sequence[int],
    **options: Any,
) -> TensorDict:
    """Generate one synthetic hourly season per (city, seed) pair, batched.

    Args:
        cities: city names (registry keys, may repeat and differ across the batch).
        seeds: one integer seed per season; season b depends only on (cities[b], seeds[b],
            config).
        **options: :class:`SyntheticWeatherConfig` fields replacing the defaults of
            ``conf/weather/synthetic.yaml``, e.g. ``start="12-15"`` (``"MM-DD"``, 00:00
            local), ``n_hours`` (h), ``year`` (calendar year of the solar geometry).

    Returns:
        ``TensorDict(batch_size=[B, n_hours])``, float32, keys ``hour_of_day`` (h),
        ``outdoor_temp`` (C), ``ghi`` (W/m2), ``solar_altitude`` (deg), ``solar_azimuth``
        (deg from North, clockwise), ``facade_irradiance`` ([B, T, 4] W/m2, E S W N).
    """
    return _generate(cities, seeds, SyntheticWeatherConfig.with_options(**options))


def _check_batch(cities: Sequence[str], seeds: Sequence[int]) -> tuple[tuple[str, ...], list[int]]:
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
    cities: Sequence[str],
    seeds: Sequence[int],
    cfg: SyntheticWeatherConfig,
    randomize: Mapping[str, Sequence[float]] | None = None,
) -> TensorDict:
    names, seed_list = _check_batch(cities, seeds)
    arrays = _simulate(names, _season_keys(names, seed_list), cfg, calibrate(cfg), randomize=randomize)
    return _to_tensordict(arrays)


def _to_tensordict(arrays: Mapping[str, np.ndarray]) -> TensorDict:
    """Pack the contract's keys (float32) into a TensorDict [B, T]."""
    tensors = {k: torch.from_numpy(np.ascontiguousarray(arrays[k], dtype=np.float32)) for k in WEATHER_KEYS}
    return TensorDict(tensors, batch_size=tensors["ghi"].shape[:2])


def season_statistics(weather: TensorDict) -> TensorDict:
    """Per-season Table 2 statistics of a weather TensorDict [B, T] (definitions above).

    Returns a TensorDict [B] with ``mean_temp``, ``std_temp`` (C, over the season's hours),
    ``mean_daily_max_ghi``, ``std_daily_max_ghi`` (Wh/m2, over its full calendar days).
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
