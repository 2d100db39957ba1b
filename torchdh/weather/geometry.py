"""Season calendar, solar geometry, clear sky and facade transposition (pvlib, cached).

Everything here is deterministic per (city, season calendar) and computed once with pvlib, then cached: the batched
generator only gathers these arrays. Conventions (docs/ARCHITECTURE.md): row ``t`` covers ``[t, t+1)`` local standard
time; solar angles and clear-sky irradiance are evaluated at mid-hour (``t + 30 min``), which is also what the hour mean
is approximated by.

Facades: pvlib's isotropic sky model (``get_total_irradiance``, tilt 90, azimuths E 90 / S 180 / W 270 / N 0), linear
in (DNI, DHI, GHI): its coefficients per hour and facade come from pvlib once per city (:func:`facade_coefficients`).
"""

from __future__ import annotations

import calendar
import re
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pandas as pd
import pvlib

from torchdh.constants import FACADES

from .cities import City, get_city

__all__ = [
    "FACADE_AZIMUTHS", "DEFAULT_ALBEDO", "parse_start", "solar_geometry", "facade_coefficients", "erbs_split",
    "CityGeometry", "city_geometry", "MAX_SEASON_HOURS",
]  # fmt: skip

#: Surface azimuths (deg clockwise from North) of the vertical facades, in FACADES order.
FACADE_AZIMUTHS: dict[str, float] = {"E": 90.0, "S": 180.0, "W": 270.0, "N": 0.0}
assert tuple(FACADE_AZIMUTHS) == FACADES
#: Ground reflectance for the facades' ground-reflected term (winter/spring urban ground).
DEFAULT_ALBEDO = 0.2
#: Longest season accepted, hours (one leap year).
MAX_SEASON_HOURS = 8784

_START_RE = re.compile(r"^\s*(\d{1,2})-(\d{1,2})\s*$")


def parse_start(start: str, year: int) -> pd.Timestamp:
    """Parse a ``"MM-DD"`` season start (00:00 local) into a naive timestamp of ``year``."""
    m = _START_RE.match(str(start))
    if m is None:
        raise ValueError(f"season start must look like 'MM-DD' (e.g. '02-01'), got {start!r}")
    month, day = int(m.group(1)), int(m.group(2))
    if not 1 <= month <= 12 or not 1 <= day <= calendar.monthrange(year, month)[1]:
        raise ValueError(f"season start {start!r} is not a valid date in {year}")
    return pd.Timestamp(year=year, month=month, day=day)


def check_n_hours(n_hours: object) -> int:
    """Validate a season length in hours (an int in 1..8784)."""
    if isinstance(n_hours, bool) or not isinstance(n_hours, (int, np.integer)):
        raise TypeError(f"n_hours must be an integer number of hours, got {n_hours!r}")
    if not 1 <= int(n_hours) <= MAX_SEASON_HOURS:
        raise ValueError(
            f"n_hours={n_hours} is out of range: a season has 1..{MAX_SEASON_HOURS} hours (the paper's season is 2002)"
        )
    return int(n_hours)


def solar_geometry(hour_starts: pd.DatetimeIndex, latitude: float, longitude: float, elevation: float) -> pd.DataFrame:
    """pvlib solar position at mid-hour: columns ``apparent_zenith``, ``apparent_elevation``, ``azimuth`` (deg), plus
    ``dni_extra`` (W/m2)."""
    mid = hour_starts + pd.Timedelta(minutes=30)
    loc = pvlib.location.Location(latitude, longitude, tz=str(hour_starts.tz), altitude=elevation)
    pos = loc.get_solarposition(mid)
    out = pos[["apparent_zenith", "apparent_elevation", "azimuth"]].copy()
    out["dni_extra"] = np.asarray(pvlib.irradiance.get_extra_radiation(mid))
    return out


def facade_coefficients(apparent_zenith: np.ndarray, azimuth: np.ndarray, albedo: float = DEFAULT_ALBEDO) -> np.ndarray:
    """Isotropic-sky transposition coefficients, shape [T, 4 facades, 3 (beam, sky, ground)].

    ``facade = DNI*c[...,0] + DHI*c[...,1] + GHI*c[...,2]`` equals pvlib's isotropic ``poa_global`` of a vertical
    surface (``get_total_irradiance``: the model is linear in the three irradiances).
    """
    zen = np.asarray(apparent_zenith, dtype=np.float64)
    azi = np.asarray(azimuth, dtype=np.float64)
    one, zero = np.ones_like(zen), np.zeros_like(zen)
    coef = np.empty((zen.shape[0], len(FACADES), 3))
    for f, surface_azimuth in enumerate(FACADE_AZIMUTHS.values()):
        for k, (dni, dhi, ghi) in enumerate(((one, zero, zero), (zero, one, zero), (zero, zero, one))):
            sky = dict(dni=dni, ghi=ghi, dhi=dhi, albedo=albedo, model="isotropic")
            poa = pvlib.irradiance.get_total_irradiance(90.0, surface_azimuth, zen, azi, **sky)["poa_global"]
            coef[:, f, k] = np.asarray(poa, dtype=np.float64)
    return coef


def erbs_split(ghi: np.ndarray, apparent_zenith: np.ndarray, day_of_year: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split GHI into (DNI, DHI) with pvlib's Erbs model; arrays of any (equal) shape, W/m2.

    Only daytime entries (GHI > 0) are passed to pvlib; the rest are 0.
    """
    ghi = np.asarray(ghi, dtype=np.float64)
    zen = np.broadcast_to(apparent_zenith, ghi.shape)
    doy = np.broadcast_to(day_of_year, ghi.shape)
    dni, dhi = np.zeros_like(ghi), np.zeros_like(ghi)
    day = ghi > 0
    if day.any():
        res = pvlib.irradiance.erbs(ghi[day], zen[day], doy[day])
        dni[day], dhi[day] = res["dni"], res["dhi"]
    return dni, dhi


@dataclass(frozen=True)
class CityGeometry:
    """Deterministic per-(city, calendar) arrays, all of length T (float64 numpy, read-only)."""

    hour_of_day: np.ndarray  # h, 0..23 (hour start)
    day_index: np.ndarray  # calendar day of the season, 0.. (int64)
    day_of_year: np.ndarray  # continuous day of year at mid-hour (1.0 = Jan 1 00:00), may exceed 365
    solar_hour_of_day: np.ndarray  # local apparent solar time at mid-hour, h (approx.: longitude only)
    apparent_zenith: np.ndarray  # deg
    solar_altitude: np.ndarray  # deg (apparent elevation, negative at night)
    solar_azimuth: np.ndarray  # deg clockwise from North
    dni_extra: np.ndarray  # W/m2
    clearsky_ghi: np.ndarray  # W/m2, pvlib Ineichen with climatological Linke turbidity
    facade_coef: np.ndarray  # [T, 4, 3], see facade_coefficients


@lru_cache(maxsize=64)
def city_geometry(name: str, start: str, n_hours: int, year: int, albedo: float = DEFAULT_ALBEDO) -> CityGeometry:
    """Solar geometry, clear sky and facade coefficients of one city's season (cached)."""
    city: City = get_city(name)
    times = pd.date_range(parse_start(start, year), periods=check_n_hours(n_hours), freq="h").tz_localize(city.tz)
    geo = solar_geometry(times, city.latitude, city.longitude, city.elevation)
    loc = pvlib.location.Location(city.latitude, city.longitude, tz=city.tz, altitude=city.elevation)
    mid = times + pd.Timedelta(minutes=30)
    cs = loc.get_clearsky(mid, model="ineichen", solar_position=geo, dni_extra=geo["dni_extra"])
    ghi_cs = np.clip(np.asarray(cs["ghi"], dtype=np.float64), 0.0, None)
    ghi_cs[np.asarray(geo["apparent_elevation"]) <= 0] = 0.0
    t = np.arange(n_hours)
    doy0 = float(times[0].day_of_year)
    arrays = dict(
        hour_of_day=np.asarray(times.hour, dtype=np.float64),
        day_index=(t // 24).astype(np.int64),
        day_of_year=doy0 + (t + 0.5) / 24.0,
        solar_hour_of_day=np.mod(
            np.asarray(times.hour, dtype=np.float64) + 0.5 + (city.longitude - 15.0 * city.utc_offset) / 15.0, 24.0
        ),
        apparent_zenith=np.asarray(geo["apparent_zenith"], dtype=np.float64),
        solar_altitude=np.asarray(geo["apparent_elevation"], dtype=np.float64),
        solar_azimuth=np.asarray(geo["azimuth"], dtype=np.float64),
        dni_extra=np.asarray(geo["dni_extra"], dtype=np.float64),
        clearsky_ghi=ghi_cs,
        facade_coef=facade_coefficients(geo["apparent_zenith"].to_numpy(), geo["azimuth"].to_numpy(), albedo),
    )
    for a in arrays.values():
        a.setflags(write=False)
    return CityGeometry(**arrays)
