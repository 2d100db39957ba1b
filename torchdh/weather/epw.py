"""Read one heating season from an EnergyPlus EPW weather file.

EPW rows are hour-ending: the row labelled hour ``k`` (1..24) of a day covers
``[k-1, k)`` local standard time, and its irradiances are sums over that hour (Wh/m2, i.e.
the hour-mean W/m2). ``pvlib.iotools.read_epw`` labels that row with the hour *start*
(``k-1``:00), which is exactly our row convention (row ``t`` covers ``[t, t+1)``). The
dry-bulb temperature of an EPW row is the value at the end of the hour; we use it as the
hour's value (no interpolation). Solar angles are computed with pvlib at mid-hour from the
file's location; the facade irradiance is pvlib's isotropic transposition of the file's own
GHI / DNI / DHI (same model and albedo as the synthetic generator).

Typical-year files (each (month, day, hour) at most once, e.g. TMY/IWEC/CSWD files, whose
months come from different years) are read by calendar position, so a season may wrap the
year end (``start="12-15"`` continues with the file's January). Files holding several years
are read by their actual timestamps.
"""

from __future__ import annotations

import calendar
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pvlib
from tensordict import TensorDict

from torchdh.constants import SEASON_HOURS

from .geometry import DEFAULT_ALBEDO, FACADE_AZIMUTHS, check_n_hours, parse_start, solar_geometry
from .synthetic import _to_tensordict

__all__ = ["read_epw_season", "EPWError", "EPW_MISSING"]

#: EPW missing-value codes (EnergyPlus Auxiliary Programs) of the columns we need: a value
#: at or above the code means "missing".
EPW_MISSING = {"temp_air": 99.9, "ghi": 9999.0, "dni": 9999.0, "dhi": 9999.0}
_NEEDED = ("year", "month", "day", "hour", "temp_air", "ghi", "dni", "dhi")


class EPWError(ValueError):
    """An EPW file that cannot give the requested season (the message names the file)."""


def _fail(path: Path, problem: str) -> EPWError:
    return EPWError(f"EPW file {str(path)!r}: {problem}")


def _read(path: Path) -> tuple[pd.DataFrame, dict]:
    if not path.is_file():
        raise FileNotFoundError(f"EPW file {str(path)!r} does not exist (check the weather config's path)")
    with open(path, "r", errors="replace") as fh:
        first = fh.readline()
    if not first.upper().startswith("LOCATION"):
        raise _fail(path, "malformed: the first line must be the 'LOCATION,...' header of an EPW file")
    try:
        data, meta = pvlib.iotools.read_epw(str(path))
    except Exception as exc:  # pandas/pvlib raise many types on malformed input
        raise _fail(path, f"malformed, pvlib.iotools.read_epw failed: {type(exc).__name__}: {exc}") from exc
    for key in ("latitude", "longitude", "TZ", "altitude"):
        if not np.isfinite(meta.get(key, np.nan)):
            raise _fail(path, f"malformed LOCATION header: {key} is not a number")
    if len(data) == 0:
        raise _fail(path, "malformed: no hourly data rows after the 8 header lines")
    return data, meta


def _check_columns(path: Path, rows: pd.DataFrame) -> dict[str, np.ndarray]:
    """Numeric, complete, not-missing values of the needed columns of the season's rows."""
    out = {}
    for col in ("temp_air", "ghi", "dni", "dhi"):
        values = pd.to_numeric(rows[col], errors="coerce")
        bad = values.isna()
        if bad.any():
            first = rows.index[np.argmax(bad.to_numpy())]
            raise _fail(path, f"column {col!r} is missing or not a number in {int(bad.sum())} season row(s), "
                              f"first at {first:%Y-%m-%d %H:00} (hour start)")
        missing = values >= EPW_MISSING[col]
        if missing.any():
            first = rows.index[np.argmax(missing.to_numpy())]
            raise _fail(path, f"column {col!r} holds the EPW missing-value code (>= {EPW_MISSING[col]}) in "
                              f"{int(missing.sum())} season row(s), first at {first:%Y-%m-%d %H:00}; "
                              f"fill the gaps or choose another season")
        if col != "temp_air" and (values < 0).any():
            raise _fail(path, f"column {col!r} has negative irradiance")
        out[col] = values.to_numpy(dtype=np.float64)
    return out


def read_epw_season(
    path: str | os.PathLike,
    *,
    start: str = "02-01",
    n_hours: int = SEASON_HOURS,
    year: int | None = None,
    albedo: float = DEFAULT_ALBEDO,
) -> TensorDict:
    """One season of an EPW file as a weather TensorDict [1, n_hours] (float32).

    Args:
        path: the ``.epw`` file.
        start: ``"MM-DD"`` season start, 00:00 local standard time.
        n_hours: season length, h.
        year: calendar year of the season start. ``None``: for a typical-year file, the
            year written on the start row (moved to a neighbouring year of the file's
            leap-ness if needed: only solar geometry uses it); for a multi-year file, the
            first year holding the start date.
        albedo: ground reflectance for the facades.

    Raises:
        FileNotFoundError: no such file. EPWError (a ValueError): malformed file, a missing
        or non-numeric needed column, missing-value codes in the season, or a season the
        file does not cover.
    """
    path = Path(path)
    n_hours = check_n_hours(n_hours)
    data, meta = _read(path)
    for col in _NEEDED:
        if col not in data.columns:
            raise _fail(path, f"column {col!r} is missing")
    month, day, hour = (pd.to_numeric(data[c], errors="coerce") for c in ("month", "day", "hour"))
    if month.isna().any() or day.isna().any() or hour.isna().any() or not hour.between(1, 24).all():
        raise _fail(path, "malformed: month/day/hour columns must be integers (hour 1..24)")
    keys = pd.MultiIndex.from_arrays([month.astype(int), day.astype(int), hour.astype(int) - 1])
    has_leap_day = bool(((month == 2) & (day == 29)).any())
    typical_year = keys.is_unique
    parse_start(start, 2000)  # validates the format (2000 is leap: allows 02-29)
    m0, d0 = (int(x) for x in start.strip().split("-"))

    if year is None:
        at_start = np.flatnonzero((month == m0).to_numpy() & (day == d0).to_numpy())
        if len(at_start) == 0:
            raise _fail(path, f"season start {start} is not in the file ({_coverage(data)})")
        year = int(pd.to_numeric(data["year"].iloc[at_start[0]], errors="coerce"))
        if typical_year:
            while calendar.isleap(year) != has_leap_day and not (m0, d0) == (2, 29):
                year -= 1
    tz = f"Etc/GMT{-int(round(meta['TZ'])):+d}" if round(meta["TZ"]) else "UTC"
    if abs(meta["TZ"] - round(meta["TZ"])) > 1e-9:
        raise _fail(path, f"only whole-hour time zones are supported (TZ={meta['TZ']})")
    wanted = pd.date_range(parse_start(start, year), periods=n_hours, freq="h")

    if typical_year:
        wanted_keys = pd.MultiIndex.from_arrays([wanted.month, wanted.day, wanted.hour])
        pos = keys.get_indexer(wanted_keys)
    else:
        index = data.index.tz_localize(None)
        pos = index.get_indexer(wanted) if index.is_unique else np.full(n_hours, -1)
        if not index.is_unique:
            raise _fail(path, "malformed: duplicate timestamps")
    if (pos < 0).any():
        first = wanted[int(np.argmax(pos < 0))]
        raise _fail(path, f"season {start} + {n_hours} h (year {year}) is outside the file's dates: "
                          f"no row for {first:%m-%d %H:00} ({_coverage(data)})")
    rows = data.iloc[pos]
    values = _check_columns(path, rows)

    hour_starts = wanted.tz_localize(tz)
    geo = solar_geometry(hour_starts, meta["latitude"], meta["longitude"], meta["altitude"])
    zen, azi = geo["apparent_zenith"].to_numpy(), geo["azimuth"].to_numpy()
    facade = np.stack([
        np.asarray(pvlib.irradiance.get_total_irradiance(
            90.0, surface_azimuth, zen, azi, dni=values["dni"], ghi=values["ghi"], dhi=values["dhi"],
            albedo=albedo, model="isotropic",
        )["poa_global"], dtype=np.float64)
        for surface_azimuth in FACADE_AZIMUTHS.values()
    ], axis=-1)
    arrays = {
        "hour_of_day": np.asarray(wanted.hour, dtype=np.float64)[None],
        "outdoor_temp": values["temp_air"][None],
        "ghi": values["ghi"][None],
        "solar_altitude": geo["apparent_elevation"].to_numpy()[None],
        "solar_azimuth": azi[None],
        "facade_irradiance": facade[None],
    }
    return _to_tensordict(arrays)


def _coverage(data: pd.DataFrame) -> str:
    def label(row: pd.Series) -> str:
        return f"{row['year']}-{int(row['month']):02d}-{int(row['day']):02d} hour {int(row['hour'])}"

    return f"file covers {label(data.iloc[0])} to {label(data.iloc[-1])}, {len(data)} rows"
