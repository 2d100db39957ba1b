"""Read one heating season from an EnergyPlus EPW weather file.

EPW rows are hour-ending: the row labelled hour ``k`` (1..24) of a day covers ``[k-1, k)`` local standard time, its
irradiances sums over that hour (Wh/m2, i.e. the hour-mean W/m2). We label it with the hour *start* (``k-1``:00, as
``pvlib.iotools.read_epw`` does): our row ``t`` covers ``[t, t+1)``. Its dry-bulb temperature (the value at the hour's
end) is the hour's value. Solar angles are pvlib's at mid-hour at the file's location; the facade irradiance is pvlib's
isotropic transposition of the file's own GHI / DNI / DHI (as in the synthetic generator).

The file is parsed here, not by pvlib, so that every break is an :class:`EPWError` naming the file and the problem: the
LOCATION header must hold a latitude, longitude, whole-hour TZ and elevation in range; every data row must have the
format's 35 fields and a valid date (any row); the temperature and irradiance of the season's rows must be numbers, not
the format's missing-value codes, and in range (:data:`EPW_RANGE`). Rows are found by their date labels, so their order
in the file does not matter. Nothing is filled or interpolated.

Typical-year files (each (month, day, hour) at most once, e.g. TMY/IWEC/CSWD files, whose months come from different
years) are read by calendar position, so a season may wrap the year end (``start="12-15"`` continues with the file's
January); a typical year has no Feb 29, so a season whose calendar crosses one skips it (the hour after Feb 28 23:00 is
Mar 1 00:00, whatever the years written on the rows). Files holding several years are read by their actual timestamps.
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

__all__ = ["read_epw_season", "EPWError", "EPW_MISSING", "EPW_RANGE", "EPW_FIELDS"]

#: EPW missing-value codes (EnergyPlus Auxiliary Programs) of the columns we need: a value
#: at or above the code means "missing".
EPW_MISSING = {"temp_air": 99.9, "ghi": 9999.0, "dni": 9999.0, "dhi": 9999.0}
#: Accepted values of those columns (the format's dry-bulb range, C; irradiance, W/m2, up to
#: what no hour on Earth reaches).
EPW_RANGE = {"temp_air": (-70.0, 57.0), "ghi": (0.0, 1500.0), "dni": (0.0, 1500.0), "dhi": (0.0, 1000.0)}
#: Plausibility of a heating season's weather (C, W/m2, degrees, hours): a season mean outdoor temperature above
#: this is no heating season (a file written in Fahrenheit reads so); irradiance above NIGHT_GHI with the sun more
#: than NIGHT_ELEVATION below the horizon at mid-hour is a shifted clock; a time zone this far from longitude / 15.
MAX_SEASON_MEAN_TEMP = 20.0
NIGHT_GHI, NIGHT_ELEVATION = 10.0, -8.0
MAX_TZ_OFFSET_FROM_LONGITUDE = 3.5
#: The 35 fields of an EPW data row, named as pvlib.iotools.read_epw names them.
EPW_FIELDS = tuple(
    """year month day hour minute data_source_unct temp_air temp_dew relative_humidity atmospheric_pressure etr etrn
    ghi_infrared ghi dni dhi global_hor_illum direct_normal_illum diffuse_horizontal_illum zenith_luminance
    wind_direction wind_speed total_sky_cover opaque_sky_cover visibility ceiling_height present_weather_observation
    present_weather_codes precipitable_water aerosol_optical_depth snow_depth days_since_last_snowfall albedo
    liquid_precipitation_depth liquid_precipitation_quantity""".split()
)
_HEADER_LINES = 8
#: LOCATION header fields we use -> (field index, lowest, highest accepted value).
_LOCATION = {
    "latitude": (6, -90.0, 90.0),
    "longitude": (7, -180.0, 180.0),
    "TZ": (8, -12.0, 14.0),
    "altitude": (9, -1000.0, 9000.0),
}
#: Years a row may carry (pandas' nanosecond timestamps).
_YEARS = (pd.Timestamp.min.year + 1, pd.Timestamp.max.year - 1)


class EPWError(ValueError):
    """An EPW file that cannot give the requested season; the message names the file and the problem (with the line,
    where one line is at fault)."""


def _fail(path: Path, problem: str) -> EPWError:
    return EPWError(f"EPW file {str(path)!r}: {problem}")


def _read(path: Path) -> tuple[pd.DataFrame, dict]:
    """Parse and check the file's structure: the LOCATION header and 35 fields per data row with valid dates. Values
    are checked later, for the season's rows only."""
    if not path.is_file():
        raise FileNotFoundError(f"EPW file {str(path)!r} does not exist (check the weather config's path)")
    lines = _text_lines(path)
    if not lines or not lines[0].upper().startswith("LOCATION"):
        raise _fail(path, "malformed: the first line must be the 'LOCATION,...' header of an EPW file")
    meta = _location(path, lines[0])
    rows = lines[_HEADER_LINES:]
    while rows and not rows[-1].strip():
        rows.pop()  # trailing blank lines
    if not rows:
        raise _fail(path, f"malformed: no hourly data rows after the {_HEADER_LINES} header lines")
    n_fields = np.char.count(np.array(rows, dtype=str), ",") + 1
    wrong = np.flatnonzero(n_fields != len(EPW_FIELDS))
    if len(wrong):
        i = int(wrong[0])
        raise _fail(
            path,
            f"malformed: line {_HEADER_LINES + i + 1} has {n_fields[i]} fields, an EPW data row has "
            f"{len(EPW_FIELDS)} ({len(wrong)} such line(s)); is the file truncated or edited?",
        )
    data = pd.DataFrame([row.split(",") for row in rows], columns=list(EPW_FIELDS))
    data.index = _row_timestamps(path, data)
    return data, meta


def _text_lines(path: Path) -> list[str]:
    raw = path.read_bytes()
    if b"\x00" in raw:
        raise _fail(path, "not a text file (it holds NUL bytes)")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # old files' station names; the numbers are ASCII either way
    return [line.removesuffix("\r") for line in text.split("\n")]


def _location(path: Path, line: str) -> dict:
    fields = line.split(",")
    if len(fields) != 10:
        raise _fail(
            path,
            f"malformed LOCATION header: {len(fields)} fields, expected 10 "
            "(LOCATION,city,state,country,source,WMO,latitude,longitude,TZ,elevation)",
        )
    meta = {"city": fields[1].strip()}
    for key, (i, lo, hi) in _LOCATION.items():
        value = pd.to_numeric(fields[i], errors="coerce")
        if not np.isfinite(value) or not lo <= value <= hi:
            raise _fail(
                path, f"malformed LOCATION header: {key} is {fields[i]!r}, expected a number in [{lo:g}, {hi:g}]"
            )
        meta[key] = float(value)
    if meta["TZ"] != round(meta["TZ"]):
        raise _fail(path, f"LOCATION header time zone TZ={meta['TZ']}: only whole-hour time zones are supported")
    return meta


def _row_timestamps(path: Path, data: pd.DataFrame) -> pd.DatetimeIndex:
    """Naive hour-start timestamps of the rows from their year, month, day and hour (1..24)."""
    ymdh = {}
    for col, (lo, hi) in {"year": _YEARS, "month": (1, 12), "day": (1, 31), "hour": (1, 24)}.items():
        values = pd.to_numeric(data[col], errors="coerce").to_numpy(dtype=np.float64)
        bad = ~(np.isfinite(values) & (values == np.round(values)) & (values >= lo) & (values <= hi))
        if bad.any():
            i = int(np.argmax(bad))
            raise _fail(
                path,
                f"malformed: line {_HEADER_LINES + i + 1}: {col} {data[col].iloc[i]!r} is not an integer "
                f"in {lo}..{hi} ({int(bad.sum())} such row(s))",
            )
        ymdh[col] = values.astype(np.int64)
    month_days = pd.to_datetime(pd.DataFrame({"year": ymdh["year"], "month": ymdh["month"], "day": 1})).dt.days_in_month
    bad = ymdh["day"] > month_days.to_numpy()
    if bad.any():
        i = int(np.argmax(bad))
        raise _fail(
            path,
            f"malformed: line {_HEADER_LINES + i + 1}: {ymdh['year'][i]}-{ymdh['month'][i]:02d}-"
            f"{ymdh['day'][i]:02d} is not a date",
        )
    stamps = pd.DataFrame({"year": ymdh["year"], "month": ymdh["month"], "day": ymdh["day"], "hour": ymdh["hour"] - 1})
    return pd.DatetimeIndex(pd.to_datetime(stamps))


def _check_columns(path: Path, rows: pd.DataFrame) -> dict[str, np.ndarray]:
    """Numeric, not-missing, in-range values of the needed columns of the season's rows."""
    out = {}
    for col in ("temp_air", "ghi", "dni", "dhi"):
        values = pd.to_numeric(rows[col], errors="coerce")
        bad = values.isna()
        if bad.any():
            first = rows.index[np.argmax(bad.to_numpy())]
            raise _fail(
                path,
                f"column {col!r} is missing or not a number in {int(bad.sum())} season row(s), "
                f"first at {first:%Y-%m-%d %H:00} (hour start)",
            )
        missing = values >= EPW_MISSING[col]
        if missing.any():
            first = rows.index[np.argmax(missing.to_numpy())]
            raise _fail(
                path,
                f"column {col!r} holds the EPW missing-value code (>= {EPW_MISSING[col]}) in "
                f"{int(missing.sum())} season row(s), first at {first:%Y-%m-%d %H:00}; "
                f"fill the gaps or choose another season",
            )
        lo, hi = EPW_RANGE[col]
        outside = (values < lo) | (values > hi)
        if outside.any():
            i = int(np.argmax(outside.to_numpy()))
            raise _fail(
                path,
                f"column {col!r}: {values.iloc[i]:g} at {rows.index[i]:%Y-%m-%d %H:00} is outside "
                f"[{lo:g}, {hi:g}] ({int(outside.sum())} season row(s))",
            )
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
        year: calendar year of the season start. ``None``: the year written on the file's first row of the start date
            (for a typical-year file only solar geometry uses it).
        albedo: ground reflectance for the facades.

    Raises:
        FileNotFoundError: no such file.
        EPWError: (a ValueError naming the file and the problem) a malformed file, a season value that is not a
            number, missing or out of :data:`EPW_RANGE`, implausible weather, or a season the file does not cover.
        ValueError / TypeError: bad ``start`` / ``n_hours`` arguments.
    """
    path = Path(path)
    n_hours = check_n_hours(n_hours)
    data, meta = _read(path)
    calendar_keys = _calendar_keys(data.index)
    typical_year = calendar_keys.is_unique
    parse_start(start, 2000)  # validates the format (2000 is leap: allows 02-29)
    if year is None:
        year = _start_row_year(path, data, start)
    has_feb_29 = ((data.index.month == 2) & (data.index.day == 29)).any()
    hour_starts = _season_hour_starts(start, n_hours, year, skip_feb_29=typical_year and not has_feb_29)
    season = f"{start} + {n_hours} h (year {year})"
    rows = data.iloc[_season_rows(path, data, calendar_keys, hour_starts, typical_year, season)]
    values = _check_columns(path, rows)
    arrays = _weather_arrays(values, hour_starts.tz_localize(fixed_offset_zone(meta["TZ"])), meta, albedo)
    _check_plausible(path, meta, arrays, hour_starts, season)
    return _to_tensordict(arrays)


def _check_plausible(
    path: Path, meta: dict, arrays: dict[str, np.ndarray], hour_starts: pd.DatetimeIndex, season: str
) -> None:
    """Refuse weather that cannot be a heating season's as read: Fahrenheit temperatures, irradiance at night (a
    clock or time zone off by hours), or a time zone that contradicts the longitude."""
    if abs(meta["TZ"] - meta["longitude"] / 15.0) > MAX_TZ_OFFSET_FROM_LONGITUDE:
        raise _fail(
            path,
            f"LOCATION header: time zone TZ={meta['TZ']:g} h contradicts longitude {meta['longitude']:g} deg "
            f"(about {meta['longitude'] / 15.0:+.1f} h; east is positive): check the longitude's sign and TZ",
        )
    mean = float(arrays["outdoor_temp"].mean())
    if mean > MAX_SEASON_MEAN_TEMP:
        raise _fail(
            path,
            f"the season {season} averages {mean:.1f} C outdoors, no heating season: is the file written in "
            "Fahrenheit? EPW's dry-bulb temperature (field 7) is in C",
        )
    night = (arrays["solar_altitude"][0] < NIGHT_ELEVATION) & (arrays["ghi"][0] > NIGHT_GHI)
    if night.any():
        i = int(np.argmax(night))
        raise _fail(
            path,
            f"global horizontal irradiance {arrays['ghi'][0, i]:g} W/m2 at {hour_starts[i]:%Y-%m-%d %H:00}, with the "
            f"sun {-arrays['solar_altitude'][0, i]:.0f} deg below the horizon ({int(night.sum())} such hours): check "
            "the file's time zone (LOCATION TZ) and the irradiance columns (fields 14-16, W/m2)",
        )


def _calendar_keys(hours: pd.DatetimeIndex) -> pd.MultiIndex:
    """(month, day, hour start 0..23) of every hour: a typical-year file holds each at most once."""
    return pd.MultiIndex.from_arrays([hours.month, hours.day, hours.hour])


def epw_season_clock(path: str | os.PathLike, start: str) -> tuple[int, float]:
    """``(year, utc_offset_hours)`` of a season from ``start`` (``"MM-DD"``) in the EPW file ``path``: the year
    written on the start date's first row (the season's year when ``weather.year`` is null) and the file's time zone
    (LOCATION's TZ: its rows are that zone's standard time). Raises EPWError as :func:`read_epw_season` does."""
    path = Path(path)
    data, meta = _read(path)
    return _start_row_year(path, data, start), float(meta["TZ"])


def _start_row_year(path: Path, data: pd.DataFrame, start: str) -> int:
    """The year written on the first row of the start date ``"MM-DD"``."""
    month, day = (int(x) for x in start.strip().split("-"))
    at_start = np.flatnonzero((data.index.month == month) & (data.index.day == day))
    if len(at_start) == 0:
        raise _fail(path, f"season start {start} is not in the file ({_coverage(data)})")
    return int(data.index.year[at_start[0]])


def _season_hour_starts(start: str, n_hours: int, year: int, *, skip_feb_29: bool) -> pd.DatetimeIndex:
    """Naive local hour starts of the season; with ``skip_feb_29`` a Feb 29 is left out (the season then runs one day
    further, so it still has ``n_hours`` hours)."""
    first = parse_start(start, year)
    if not skip_feb_29:
        return pd.date_range(first, periods=n_hours, freq="h")
    span = pd.date_range(first, periods=n_hours + 2 * 24, freq="h")  # at most two Feb 29 in 8784 + 48 h
    return span[~((span.month == 2) & (span.day == 29))][:n_hours]


def _season_rows(
    path: Path,
    data: pd.DataFrame,
    calendar_keys: pd.MultiIndex,
    hour_starts: pd.DatetimeIndex,
    typical_year: bool,
    season: str,
) -> np.ndarray:
    """Row positions of the season's hours: by calendar position in a typical-year file, by timestamp in a multi-year
    one."""
    if typical_year:
        pos = calendar_keys.get_indexer(_calendar_keys(hour_starts))
    else:
        if not data.index.is_unique:
            first = data.index[data.index.duplicated()][0]
            raise _fail(
                path,
                f"malformed: two rows for {first:%Y-%m-%d %H:00} (hour start) and the file is not a "
                "typical year (some (month, day, hour) repeats); a duplicated or shifted hour?",
            )
        pos = data.index.get_indexer(hour_starts)
    if (pos < 0).any():
        first = hour_starts[int(np.argmax(pos < 0))]
        raise _fail(
            path, f"season {season} is outside the file's dates: no row for {first:%m-%d %H:00} ({_coverage(data)})"
        )
    return pos


def _weather_arrays(
    values: dict[str, np.ndarray], hour_starts: pd.DatetimeIndex, meta: dict, albedo: float
) -> dict[str, np.ndarray]:
    """Weather keys [1, T] from the season's temperature and GHI/DNI/DHI: solar angles at mid-hour (pvlib) and the
    facades' isotropic transposition of the file's own irradiance."""
    geo = solar_geometry(hour_starts, meta["latitude"], meta["longitude"], meta["altitude"])
    zen, azi = geo["apparent_zenith"].to_numpy(), geo["azimuth"].to_numpy()
    sky = dict(dni=values["dni"], ghi=values["ghi"], dhi=values["dhi"], albedo=albedo, model="isotropic")
    facade = np.stack(
        [
            np.asarray(pvlib.irradiance.get_total_irradiance(90.0, az, zen, azi, **sky)["poa_global"], dtype=np.float64)
            for az in FACADE_AZIMUTHS.values()
        ],
        axis=-1,
    )
    return {
        "hour_of_day": np.asarray(hour_starts.hour, dtype=np.float64)[None],
        "outdoor_temp": values["temp_air"][None],
        "ghi": values["ghi"][None],
        "solar_altitude": geo["apparent_elevation"].to_numpy()[None],
        "solar_azimuth": azi[None],
        "facade_irradiance": facade[None],
    }


def _coverage(data: pd.DataFrame) -> str:
    return f"file rows run from {data.index[0]:%Y-%m-%d %H:00} to {data.index[-1]:%Y-%m-%d %H:00}, {len(data)} rows"
