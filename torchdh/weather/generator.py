"""The synthetic weather generator's model: its config, per-city parameters, random daily processes and their assembly
into hourly seasons (batched; calibration and the public API: :mod:`torchdh.weather.synthetic`).

* Daily clearness ``k_d`` (the clear-sky index, GHI / clear-sky GHI): a Beta marginal on ``[0, clearness_max]`` through
  a Gaussian copula whose latent variable is a stationary AR(1) over days (``clearness_ar``), correlated with the daily
  temperature anomaly (``anomaly_clearness_corr``: the stationary correlation of the two latent daily processes;
  negative couples cold spells with clear skies). ``clearness_max > 1`` lets the clearest days exceed pvlib's Ineichen
  clear sky, whose Linke turbidity is a monthly climatology.
* Hourly GHI = ``k_d`` x Ineichen clear-sky GHI at mid-hour (zero when the sun is down), split into DNI / DHI with
  pvlib's Erbs model, transposed onto the E, S, W, N facades with pvlib's isotropic model (see
  :mod:`torchdh.weather.geometry`).
* Outdoor temperature ``To = mu_c + lambda_c * X``,
  ``X = A_c * s(t) + anomaly_std * a(t) + (diurnal_base + diurnal_clear * k(t)) * f(t)``:
  ``s(t) = -cos(2 pi (doy - coldest_day) / 365.25)`` the annual cycle (``A_c`` the city's ``annual_temp_amplitude``
  prior), ``a(t)`` a stationary unit AR(1) over days (``anomaly_ar``), ``f`` a zero-mean diurnal shape in local solar
  time (minimum 06:00, maximum 14:30, half-cosine pieces), its amplitude growing with the day's clearness. Daily values
  sit at local noon and are interpolated linearly to the hours.

Domain randomisation (``randomize``: parameter -> ``[low, high]``, :data:`RANDOMIZABLE`): each season draws its own
``temp_shift`` (K added to the city's mean), ``temp_scale`` (factor on its spread), ``clearness_scale`` (factor on the
daily clear-sky index, capped at ``clearness_max``), ``anomaly_ar``, ``clearness_ar`` and ``anomaly_clearness_corr``,
uniform in the ranges, from its own random stream; the calibration stays that of the configured generator.

Randomness: counter-based (splitmix64 of (city, seed, stream, day)), so season ``b`` is a pure function of
``(cities[b], seeds[b], config)`` whatever else is in the batch, and two cities given the same seed get independent
weather.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from types import MappingProxyType
from typing import Any

import numpy as np
from omegaconf import OmegaConf
from scipy import special

from torchdh.config import CONF_DIR
from torchdh.constants import SEASON_HOURS
from torchdh.utils.random import standard_normals

from .cities import CITIES
from .geometry import CityGeometry, check_n_hours, city_geometry, erbs_split, parse_start

#: The one place for the generator's defaults (read by :meth:`SyntheticWeatherConfig.default`).
DEFAULTS_YAML = CONF_DIR / "weather" / "synthetic.yaml"


@dataclass(frozen=True)
class SyntheticWeatherConfig:
    """Knobs of the synthetic generator; every field is required. The defaults live in ``conf/weather/synthetic.yaml``
    only: :meth:`default` reads them, :meth:`from_mapping` builds from a (Hydra) ``weather`` node, :meth:`with_options`
    overrides some of the defaults."""

    start: str  # season start, "MM-DD" at 00:00 local time
    n_hours: int  # season length, h (paper: 2002)
    year: int  # calendar year of the solar geometry
    anomaly_std: float  # std of the daily temperature anomaly before the per-city scale, K
    anomaly_ar: float  # day-to-day autocorrelation of that anomaly
    diurnal_base: float  # diurnal half-range on a fully overcast day, before scaling, K
    diurnal_clear: float  # added diurnal half-range per unit clearness, before scaling, K
    coldest_day: float  # day of year of the annual temperature minimum (northern China: ~Jan 20)
    clearness_ar: float  # day-to-day autocorrelation of the clearness copula
    #: stationary correlation of the daily anomaly and the clearness copula's latent process, within reach of the two
    #: AR coefficients (:func:`innovation_reach`); 0: independent
    anomaly_clearness_corr: float
    clearness_max: float  # upper bound of the daily clear-sky index
    albedo: float  # ground reflectance for the facades' ground-reflected irradiance
    calibration_seeds: int  # Monte Carlo seasons per city used to calibrate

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
        """Build from a (Hydra) mapping of every field (``kind`` ignored); unknown or missing keys are an error."""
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


def innovation_reach(anomaly_ar: Any, clearness_ar: Any) -> Any:
    """The largest stationary correlation two unit AR(1) processes reach with fully correlated innovations."""
    return np.sqrt((1.0 - np.square(anomaly_ar)) * (1.0 - np.square(clearness_ar))) / (1.0 - anomaly_ar * clearness_ar)


def season_parameters(
    keys: np.ndarray, cfg: SyntheticWeatherConfig, randomize: Mapping[str, Sequence[float]] | None = None
) -> dict[str, np.ndarray]:
    """Each season's generator parameters [B] (:data:`RANDOMIZABLE`): the config's, or drawn in ``randomize``'s ranges.

    Raises ``ValueError`` naming the parameter for an unknown name, a range that is not ``[low, high]`` with
    ``low <= high``, an AR coefficient outside [0, 1), a scale <= 0, or a correlation range out of reach of the AR
    ranges.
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
        uniform = special.ndtr(standard_normals(keys, _STREAM_RANDOMIZE, len(RANDOMIZABLE))[:, index])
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

    The clearness innovations are ``r e_T + sqrt(1 - r^2) e_k`` (``e_T`` the anomaly's), still i.i.d. N(0, 1), so each
    process keeps its own marginal and persistence; ``r`` is set so the stationary correlation is
    ``anomaly_clearness_corr`` (the first day is drawn with that correlation directly). ``r = 0`` gives exactly the
    independent streams.
    """
    temp_eps = standard_normals(keys, _STREAM_TEMP, n_days)
    clear_eps = standard_normals(keys, _STREAM_CLEAR, n_days)
    if params is None:
        anomaly_ar, clearness_ar, corr = cfg.anomaly_ar, cfg.clearness_ar, float(cfg.anomaly_clearness_corr)
    else:
        anomaly_ar, clearness_ar = params["anomaly_ar"][:, None], params["clearness_ar"][:, None]
        corr = params["anomaly_clearness_corr"][:, None]
    r = corr / innovation_reach(anomaly_ar, clearness_ar)
    mixed = r * temp_eps + np.sqrt(1.0 - r * r) * clear_eps
    mixed[:, :1] = corr * temp_eps[:, :1] + np.sqrt(1.0 - np.square(corr)) * clear_eps[:, :1]
    return _ar1(temp_eps, anomaly_ar), _ar1(mixed, clearness_ar)


def _ar1(eps: np.ndarray, phi: Any) -> np.ndarray:
    """Stationary unit-variance AR(1) along the last axis (loop over days, not seasons); ``phi`` a float or one
    coefficient per row ([B, 1])."""
    out = np.empty_like(eps)
    out[..., 0] = eps[..., 0]
    phi = np.asarray(phi, dtype=np.float64)
    phi = phi[..., 0] if phi.ndim else phi
    innov = np.sqrt(1.0 - phi * phi)
    for j in range(1, eps.shape[-1]):
        out[..., j] = phi * out[..., j - 1] + innov * eps[..., j]
    return out


def _daily_clearness(latent: np.ndarray, a: np.ndarray, b: np.ndarray, cfg: SyntheticWeatherConfig) -> np.ndarray:
    """Daily clear-sky index [B, n_days] (Beta marginal through the Gaussian copula of ``latent``)."""
    return cfg.clearness_max * special.betaincinv(a[:, None], b[:, None], special.ndtr(latent))


def _diurnal_shape(solar_hour: np.ndarray, t_min: float = 6.0, t_max: float = 14.5) -> np.ndarray:
    """Zero-mean diurnal temperature shape in [-1, 1]: -1 at ``t_min``, +1 at ``t_max`` (solar h)."""
    h = np.mod(solar_hour - t_min, 24.0)  # hours since the minimum
    rise = t_max - t_min
    return np.where(h < rise, -np.cos(np.pi * h / rise), np.cos(np.pi * (h - rise) / (24.0 - rise)))


def _trend_shape(geo: CityGeometry, cfg: SyntheticWeatherConfig) -> np.ndarray:
    return -np.cos(2.0 * np.pi * (geo.day_of_year - cfg.coldest_day) / 365.25)


def _noon_interpolation(n_hours: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices (into daily arrays whose entry j is calendar day j-1) and weights that interpolate noon-anchored daily
    values linearly to mid-hours."""
    p = (np.arange(n_hours) + 0.5) / 24.0 - 0.5  # days since the first noon
    lo = np.floor(p)
    return (lo + 1).astype(np.int64), (lo + 2).astype(np.int64), p - lo


def _n_daily(n_hours: int) -> int:
    """Daily values needed: calendar days -1 .. ceil(T/24)."""
    return math.ceil(n_hours / 24) + 2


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

    ``randomize``: per-season parameter ranges (:func:`season_parameters`), None: the config's. Loops run over days and
    distinct cities only.
    """
    distinct, cidx = np.unique(np.asarray(names), return_inverse=True)
    cities = _Cities(
        distinct, cidx, [city_geometry(str(n), cfg.start, cfg.n_hours, cfg.year, cfg.albedo) for n in distinct]
    )
    drawn = season_parameters(keys, cfg, randomize) if randomize else None
    anomaly, latent = _daily_latents(keys, _n_daily(cfg.n_hours), cfg, drawn)
    kc = _daily_clearness(
        latent, cities.value(lambda n: params[n].beta_a), cities.value(lambda n: params[n].beta_b), cfg
    )
    if drawn is not None:  # [B, n_days], entry j = day j-1
        kc = np.minimum(kc * drawn["clearness_scale"][:, None], cfg.clearness_max)
    out = {"outdoor_temp": _temperature(cfg, params, cities, anomaly, kc, drawn)}
    if not temperature_only:
        out.update(_irradiance(cities, kc))
    return out


@dataclass(frozen=True)
class _Cities:
    """The distinct cities of a batch: their names, each season's index into them and their geometry."""

    names: np.ndarray
    index: np.ndarray
    geos: list[CityGeometry]

    def value(self, fn: Callable[[str], float]) -> np.ndarray:
        """Per-season values [B] of a per-city quantity."""
        return np.array([fn(str(n)) for n in self.names], dtype=np.float64)[self.index]

    def hourly(self, field: str | Callable[[CityGeometry], np.ndarray]) -> np.ndarray:
        """Per-season arrays [B, T, ...] of a geometry field (or a function of the geometry)."""
        fn = (lambda g: getattr(g, field)) if isinstance(field, str) else field
        return np.stack([fn(g) for g in self.geos])[self.index]


def _temperature(
    cfg: SyntheticWeatherConfig,
    params: Mapping[str, CityParams],
    cities: _Cities,
    anomaly: np.ndarray,
    kc: np.ndarray,
    drawn: Mapping[str, np.ndarray] | None,
) -> np.ndarray:
    """Outdoor temperature [B, T], C, from the daily anomaly and clearness [B, n_days] interpolated to the hours."""
    lo, hi, w = _noon_interpolation(cfg.n_hours)
    anom_h = (1.0 - w) * anomaly[:, lo] + w * anomaly[:, hi]
    kc_h = (1.0 - w) * kc[:, lo] + w * kc[:, hi]
    x = (
        cities.value(lambda n: CITIES[n].annual_temp_amplitude)[:, None] * cities.hourly(lambda g: _trend_shape(g, cfg))
        + cfg.anomaly_std * anom_h
        + (cfg.diurnal_base + cfg.diurnal_clear * kc_h) * cities.hourly(lambda g: _diurnal_shape(g.solar_hour_of_day))
    )
    offset, scale = cities.value(lambda n: params[n].temp_offset), cities.value(lambda n: params[n].temp_scale)
    if drawn is not None:  # the city's mean moves by the shift, its spread about the mean by the factor
        offset = offset + drawn["temp_shift"] + (1.0 - drawn["temp_scale"]) * scale * x.mean(axis=1)
        scale = scale * drawn["temp_scale"]
    return offset[:, None] + scale[:, None] * x


def _irradiance(cities: _Cities, kc: np.ndarray) -> dict[str, np.ndarray]:
    """GHI, its DNI / DHI split and the facades' irradiance (W/m2), the clearness and the clock of every hour."""
    day = cities.geos[0].day_index + 1
    ghi = kc[:, day] * cities.hourly("clearsky_ghi")
    dni, dhi = erbs_split(ghi, cities.hourly("apparent_zenith"), cities.hourly("day_of_year"))
    coef = np.stack([g.facade_coef for g in cities.geos])  # [C, T, 4, 3]
    facade = np.empty(ghi.shape + (coef.shape[2],))
    for c in range(len(cities.geos)):  # distinct cities, not seasons
        rows = cities.index == c
        facade[rows] = (
            dni[rows, :, None] * coef[c, :, :, 0]
            + dhi[rows, :, None] * coef[c, :, :, 1]
            + ghi[rows, :, None] * coef[c, :, :, 2]
        )
    clock = {k: cities.hourly(k) for k in ("hour_of_day", "solar_altitude", "solar_azimuth")}
    return dict(ghi=ghi, dni=dni, dhi=dhi, facade_irradiance=facade, clearness=kc[:, day], **clock)
