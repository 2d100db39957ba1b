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
year end (``start="12-15"`` continues with the file's January); a typical year has no Feb 29,
so a season whose calendar crosses one skips it (the hour after Feb 28 23:00 is Mar 1 00:00,
whatever the years written on the rows). Files holding several years are read by their
actual timestamps.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pvlib
from tensordict import TensorDict

from torchdh.constants import SEASON_HOURS, fixed_offset_zone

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
        year: calendar year of the season start. ``None``: the year written on the file's
            first row of the start date (for a typical-year file only solar geometry uses it).
        albedo: ground reflectance for the facades.

    A typical-year file is read by calendar position; its season skips Feb 29 when the file
    holds no Feb 29 (the hour after Feb 28 23:00 is Mar 1 00:00).

    Raises:
        FileNotFoundError: no such file. EPWError (a ValueError): malformed file, a missing
        or non-numeric needed column, missing-value codes in the season, or a season the
        file does not cover.
    """
    path = Path(path)
    n_hours = check_n_hours(n_hours)
    data, meta = _read(path)
    calendar_keys = _calendar_keys(path, data)
    typical_year = calendar_keys.is_unique
    parse_start(start, 2000)  # validates the format (2000 is leap: allows 02-29)
    if year is None:
        year = _start_row_year(path, data, start)
    hour_starts = _season_hour_starts(start, n_hours, year, skip_feb_29=typical_year and not _has_feb_29(data))
    season = f"{start} + {n_hours} h (year {year})"
    rows = data.iloc[_season_rows(path, data, calendar_keys, hour_starts, typical_year, season)]
    values = _check_columns(path, rows)
    return _to_tensordict(_weather_arrays(values, hour_starts.tz_localize(_zone(path, meta)), meta, albedo))


def _calendar_keys(path: Path, data: pd.DataFrame) -> pd.MultiIndex:
    """(month, day, hour start 0..23) of every row: a typical-year file holds each at most once."""
    for col in _NEEDED:
        if col not in data.columns:
            raise _fail(path, f"column {col!r} is missing")
    month, day, hour = (pd.to_numeric(data[c], errors="coerce") for c in ("month", "day", "hour"))
    if month.isna().any() or day.isna().any() or hour.isna().any() or not hour.between(1, 24).all():
        raise _fail(path, "malformed: month/day/hour columns must be integers (hour 1..24)")
    return pd.MultiIndex.from_arrays([month.astype(int), day.astype(int), hour.astype(int) - 1])


def _has_feb_29(data: pd.DataFrame) -> bool:
    return bool(((pd.to_numeric(data["month"]) == 2) & (pd.to_numeric(data["day"]) == 29)).any())


def _start_row_year(path: Path, data: pd.DataFrame, start: str) -> int:
    """The year written on the first row of the start date ``"MM-DD"``."""
    month, day = (int(x) for x in start.strip().split("-"))
    on_start_date = (pd.to_numeric(data["month"]) == month) & (pd.to_numeric(data["day"]) == day)
    at_start = np.flatnonzero(on_start_date.to_numpy())
    if len(at_start) == 0:
        raise _fail(path, f"season start {start} is not in the file ({_coverage(data)})")
    return int(pd.to_numeric(data["year"].iloc[at_start[0]], errors="coerce"))


def _season_hour_starts(start: str, n_hours: int, year: int, *, skip_feb_29: bool) -> pd.DatetimeIndex:
    """Naive local hour starts of the season; with ``skip_feb_29`` a Feb 29 is left out
    (the season then runs one day further, so it still has ``n_hours`` hours)."""
    first = parse_start(start, year)
    if not skip_feb_29:
        return pd.date_range(first, periods=n_hours, freq="h")
    span = pd.date_range(first, periods=n_hours + 2 * 24, freq="h")  # at most two Feb 29 in 8784 + 48 h
    return span[~((span.month == 2) & (span.day == 29))][:n_hours]


def _season_rows(path: Path, data: pd.DataFrame, calendar_keys: pd.MultiIndex, hour_starts: pd.DatetimeIndex,
                 typical_year: bool, season: str) -> np.ndarray:
    """Row positions of the season's hours: by calendar position in a typical-year file, by
    timestamp in a multi-year one."""
    if typical_year:
        wanted = pd.MultiIndex.from_arrays([hour_starts.month, hour_starts.day, hour_starts.hour])
        pos = calendar_keys.get_indexer(wanted)
    else:
        index = data.index.tz_localize(None)
        if not index.is_unique:
            raise _fail(path, "malformed: duplicate timestamps")
        pos = index.get_indexer(hour_starts)
    if (pos < 0).any():
        first = hour_starts[int(np.argmax(pos < 0))]
        raise _fail(path, f"season {season} is outside the file's dates: "
                          f"no row for {first:%m-%d %H:00} ({_coverage(data)})")
    return pos


def _zone(path: Path, meta: dict) -> str:
    try:
        return fixed_offset_zone(meta["TZ"])
    except ValueError as err:
        raise _fail(path, f"LOCATION header time zone TZ={meta['TZ']}: {err}") from None


def _weather_arrays(values: dict[str, np.ndarray], hour_starts: pd.DatetimeIndex, meta: dict,
                    albedo: float) -> dict[str, np.ndarray]:
    """Weather keys [1, T] from the season's temperature and GHI/DNI/DHI: solar angles at
    mid-hour (pvlib) and the facades' isotropic transposition of the file's own irradiance."""
    geo = solar_geometry(hour_starts, meta["latitude"], meta["longitude"], meta["altitude"])
    zen, azi = geo["apparent_zenith"].to_numpy(), geo["azimuth"].to_numpy()
    facade = np.stack([
        np.asarray(pvlib.irradiance.get_total_irradiance(
            90.0, surface_azimuth, zen, azi, dni=values["dni"], ghi=values["ghi"], dhi=values["dhi"],
            albedo=albedo, model="isotropic",
        )["poa_global"], dtype=np.float64)
        for surface_azimuth in FACADE_AZIMUTHS.values()
    ], axis=-1)
    return {
        "hour_of_day": np.asarray(hour_starts.hour, dtype=np.float64)[None],
        "outdoor_temp": values["temp_air"][None],
        "ghi": values["ghi"][None],
        "solar_altitude": geo["apparent_elevation"].to_numpy()[None],
        "solar_azimuth": azi[None],
        "facade_irradiance": facade[None],
    }


def _coverage(data: pd.DataFrame) -> str:
    def label(row: pd.Series) -> str:
        return f"{row['year']}-{int(row['month']):02d}-{int(row['day']):02d} hour {int(row['hour'])}"

    return f"file covers {label(data.iloc[0])} to {label(data.iloc[-1])}, {len(data)} rows"
