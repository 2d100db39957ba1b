"""Measured substation data: the CSV schema (docs/measured-data.md), its loader and an exporter.

The loader turns one hourly CSV into the dataset keys of docs/ARCHITECTURE.md (to fine-tune a surrogate on
a real building). Every problem is a :class:`MeasuredDataError` naming the file, column and CSV line, or an
explicit, logged rule:

- errors: not UTF-8 text, a row with another field count than the header, repeated or missing columns,
  timestamps that are not ISO 8601 date and time (a UTC offset on every row or none), not hourly,
  repeated or going back, NaN / empty cells (never a silent fill); readings the controller's shield
  refuses (:mod:`torchdh.readings`, ``control.shield``): ``out_of_range`` (a zero flow too),
  ``return_above_supply``, ``frozen``, naming the rule, line, timestamp and what to check;
- a gap (a jump of more than one hour): ``on_gap="split"`` cuts the data into segments there (logged),
  ``"error"`` raises; segments shorter than ``min_segment_hours`` are dropped (logged);
- GHI down to ``-GHI_NIGHT_TOLERANCE`` W/m2 (a pyranometer's night offset) is set to 0 (logged).

Solar angles come from the timestamps and site with pvlib (as :mod:`torchdh.weather.geometry`); facade
irradiance, unless given as columns, from GHI (Erbs split, isotropic transposition).
"""

from __future__ import annotations

import csv
import io
import logging
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from tensordict import TensorDict, TensorDictBase

from torchdh.constants import FACADES, SURROGATE_WINDOW, fixed_offset_zone
from torchdh.readings import DEFAULT_RULES, HINTS, INDOOR_PREFIX, ReadingRules, outside, quantity, same_value_runs
from torchdh.utils.io import atomic_write_text

log = logging.getLogger(__name__)

#: Required columns and their units. Indoor columns are all columns named
#: ``indoor_temp_<room>`` (at least one).
UNITS = {"outdoor_temp": "C", "ghi": "W/m2", "supply_temp": "C", "mass_flow": "kg/s", "return_temp": "C"}
#: The lowest mass flow accepted, kg/s: the controller takes a stopped pump, the surrogate needs a flow.
MIN_MASS_FLOW = 1e-6
INDOOR_RANGE = ("C", *DEFAULT_RULES.ranges["indoor_temp"])


def column_ranges(
    rules: ReadingRules = DEFAULT_RULES, indoor: Sequence[str] = ()
) -> dict[str, tuple[str, float, float]]:
    """Column -> (unit, lowest, highest accepted value): the rules' ranges, a flow > 0; the required
    columns, then the ``indoor`` ones."""
    out = {}
    for col, unit in UNITS.items():
        lo, hi = rules.range_of(col) or DEFAULT_RULES.range_of(col)
        out[col] = (unit, max(lo, MIN_MASS_FLOW) if col == "mass_flow" else lo, hi)
    indoor_range = rules.range_of(INDOOR_PREFIX) or INDOOR_RANGE[1:]
    return out | {col: ("C", *indoor_range) for col in indoor}


#: The accepted ranges with the default rules (``control.shield.ranges``).
COLUMNS: dict[str, tuple[str, float, float]] = column_ranges()
#: Optional facade irradiance columns (W/m2), all four or none.
FACADE_COLUMNS = tuple(f"facade_irradiance_{f}" for f in FACADES)
FACADE_RANGE = ("W/m2", 0.0, 1400.0)
#: Negative GHI down to this (W/m2) is a sensor's night offset and is set to 0 (logged).
GHI_NIGHT_TOLERANCE = 10.0
#: Cells read as empty (missing) rather than as text that is not a number.
EMPTY_CELLS = ("", "NA", "N/A", "n/a", "NaN", "nan", "-NaN", "-nan", "null", "NULL", "None", "#N/A", "#NA", "<NA>")
_TIMESTAMP_RE = re.compile(r"\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}(?::\d{2}(?:\.\d+)?)?(?:Z|[+-]\d{2}(?::?\d{2})?)?")
_OFFSET_RE = re.compile(r"(?:Z|[+-]\d{2}(?::?\d{2})?)$")


class MeasuredDataError(ValueError):
    """A measured-data CSV breaks the schema; the message names file, column and line."""


@dataclass(frozen=True)
class SiteLocation:
    """Where the building stands: degrees North/East, metres, hours east of UTC (whole)."""

    latitude: float
    longitude: float
    elevation: float = 0.0
    utc_offset: int = 8

    def __post_init__(self) -> None:
        fixed_offset_zone(self.utc_offset)  # whole hours only (raises ValueError otherwise)
        object.__setattr__(self, "utc_offset", int(round(float(self.utc_offset))))

    @property
    def tz(self) -> str:
        """Fixed-offset zone name of ``utc_offset`` for pandas (``Etc/GMT-8`` = UTC+8)."""
        return fixed_offset_zone(self.utc_offset)

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any]) -> SiteLocation:
        try:
            return cls(
                float(cfg["latitude"]),
                float(cfg["longitude"]),
                float(cfg.get("elevation", 0.0)),
                float(cfg.get("utc_offset", 8)),
            )
        except KeyError as err:
            raise KeyError(f"data.site needs latitude and longitude (deg), got {dict(cfg)}") from err


@dataclass
class MeasuredData:
    """Contiguous hourly segments of one CSV, each a TensorDict ``[T_i]`` with dataset keys."""

    path: Path
    segments: list[TensorDict]
    timestamps: list[pd.DatetimeIndex]
    room_names: tuple[str, ...]
    notes: list[str] = field(default_factory=list)

    @property
    def n_rooms(self) -> int:
        return len(self.room_names)

    @property
    def hours(self) -> int:
        return sum(len(t) for t in self.timestamps)


def _fail(path: Path, msg: str) -> MeasuredDataError:
    return MeasuredDataError(f"{path}: {msg} (schema: docs/measured-data.md)")


def _line(df: pd.DataFrame, i: int) -> int:
    """File line number of data row ``i`` (line 1 is the header; the table's index)."""
    return int(df.index[int(i)])


def _read_table(path: Path) -> pd.DataFrame:
    """The CSV as text cells, indexed by file line; every row must have the header's fields."""
    raw = path.read_bytes()
    if b"\x00" in raw:
        raise _fail(path, "not a text file (it holds NUL bytes)")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise _fail(path, f"not UTF-8 text (byte {err.start}); save the CSV as UTF-8") from None
    reader = csv.reader(io.StringIO(text, newline=""), skipinitialspace=True, strict=True)
    try:
        rows, lines = [], []
        for row in reader:
            rows.append(row)
            lines.append(reader.line_num)
    except csv.Error as err:
        raise _fail(path, f"line {reader.line_num + 1}: not valid CSV ({err})") from None
    while rows and not rows[-1]:  # trailing blank lines
        rows.pop()
        lines.pop()
    if not rows:
        raise _fail(path, "empty file: no header line")
    header = [c.strip() for c in rows[0]]
    repeated = sorted({c for c in header if header.count(c) > 1})
    if repeated:
        raise _fail(path, f"column(s) {repeated} appear more than once in the header")
    n_fields = np.array([len(r) for r in rows[1:]], dtype=np.int64)
    wrong = np.flatnonzero(n_fields != len(header))
    if len(wrong):
        i = int(wrong[0])
        raise _fail(
            path,
            f"line {lines[i + 1]}: {n_fields[i]} fields, the header has {len(header)} "
            f"({len(wrong)} such line(s)); a truncated row or a stray/missing separator?",
        )
    return pd.DataFrame(rows[1:], columns=header, index=pd.Index(lines[1:], name="line"), dtype=str)


def _check_values(path: Path, df: pd.DataFrame, col: str, unit: str, lo: float, hi: float) -> np.ndarray:
    raw = df[col]
    text = raw.str.strip()
    values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=np.float64)
    empty = text.isin(EMPTY_CELLS).to_numpy()
    bad_text = np.isnan(values) & ~empty
    if bad_text.any():
        i = int(np.flatnonzero(bad_text)[0])
        raise _fail(
            path, f"column '{col}', line {_line(df, i)}: {raw.iloc[i]!r} is not a number ({bad_text.sum()} such cells)"
        )
    nan = np.isnan(values)
    if nan.any():
        i = int(np.flatnonzero(nan)[0])
        raise _fail(
            path,
            f"column '{col}', line {_line(df, i)}: empty/NaN value ({nan.sum()} in the column); "
            "fill or drop those hours yourself (rows removed make a gap, see on_gap)",
        )
    out = outside(values, lo, hi)
    if out.any():
        i = int(np.flatnonzero(out)[0])
        hint = " (kelvin? the schema wants C)" if unit == "C" and 200 < values[i] < 400 else ""
        raise _fail(
            path,
            f"column '{col}', line {_line(df, i)}: {values[i]:g} {unit} is outside [{lo:g}, {hi:g}] "
            f"{unit}{hint} ({out.sum()} values out of range; rule out_of_range at {_stamp(df, i)})",
        )
    return values


def _stamp(df: pd.DataFrame, i: int) -> str:
    """The timestamp of data row ``i`` as the file gives it."""
    return str(df["timestamp"].iloc[int(i)]).strip()


def _check_timestamp_text(path: Path, df: pd.DataFrame, raw: pd.Series) -> bool:
    """Every cell an ISO 8601 date and time, with a UTC offset on every row or none; True if with."""
    form = raw.str.fullmatch(_TIMESTAMP_RE).to_numpy(dtype=bool)
    if not form.all():
        i = int(np.argmin(form))
        raise _fail(
            path,
            f"column 'timestamp', line {_line(df, i)}: {raw.iloc[i]!r} is not an ISO 8601 date and time "
            "(e.g. 2021-02-01 00:00 or 2021-02-01T00:00+08:00)",
        )
    has_offset = raw.str.contains(_OFFSET_RE).to_numpy(dtype=bool)
    if has_offset.any() and not has_offset.all():
        i = int(np.argmax(has_offset != has_offset[0]))
        raise _fail(
            path,
            f"column 'timestamp', line {_line(df, i)}: {raw.iloc[i]!r} mixes timestamps with and "
            "without a UTC offset; give every row an offset or none",
        )
    return bool(has_offset[0])


def _parse_timestamps(path: Path, df: pd.DataFrame, site: SiteLocation) -> pd.DatetimeIndex:
    """The 'timestamp' column as increasing hour starts in the site's fixed-offset zone (times with an offset are
    converted to it, others are in it)."""
    raw = df["timestamp"].str.strip()
    with_offset = _check_timestamp_text(path, df, raw)
    try:
        ts = pd.to_datetime(raw, format="ISO8601", utc=with_offset)
    except (ValueError, OverflowError):
        bad = pd.to_datetime(raw, format="ISO8601", utc=with_offset, errors="coerce").isna().to_numpy()
        i = int(np.flatnonzero(bad)[0]) if bad.any() else 0
        raise _fail(
            path,
            f"column 'timestamp', line {_line(df, i)}: {raw.iloc[i]!r} is not a valid time "
            "(e.g. 2021-02-01 00:00 or 2021-02-01T00:00+08:00)",
        ) from None
    idx = pd.DatetimeIndex(ts)
    idx = idx.tz_localize(site.tz) if idx.tz is None else idx.tz_convert(site.tz)
    _check_hour_starts_increase(path, df, raw, idx)
    return idx


def _check_hour_starts_increase(path: Path, df: pd.DataFrame, raw: pd.Series, idx: pd.DatetimeIndex) -> None:
    """Every time on the hour, each later than the one before (gaps are cut later, not here)."""
    off_hour = (idx.minute != 0) | (idx.second != 0)
    if off_hour.any():
        i = int(np.flatnonzero(off_hour)[0])
        raise _fail(
            path,
            f"column 'timestamp', line {_line(df, i)}: {raw.iloc[i]!r} is not on the hour; "
            "rows are hour starts (resample hour means first)",
        )
    step = np.diff(_epoch_seconds(idx))
    back = step <= 0
    if back.any():
        i = int(np.flatnonzero(back)[0]) + 1
        kind = "repeats" if step[i - 1] == 0 else "goes back in time from"
        raise _fail(
            path,
            f"column 'timestamp', line {_line(df, i)}: {raw.iloc[i]!r} {kind} the previous row "
            f"{raw.iloc[i - 1]!r}; timestamps must increase by one hour",
        )


def _epoch_seconds(idx: pd.DatetimeIndex) -> np.ndarray:
    """Seconds since 1970 (int64), whatever the index's resolution."""
    return idx.tz_convert("UTC").tz_localize(None).to_numpy().astype("datetime64[s]").astype(np.int64)


def facade_from_ghi(
    ghi: np.ndarray, apparent_zenith: np.ndarray, azimuth: np.ndarray, day_of_year: np.ndarray
) -> np.ndarray:
    """Facade irradiance [T, 4] (E, S, W, N; W/m2) from GHI: Erbs split + isotropic transposition."""
    from torchdh.weather.geometry import erbs_split, facade_coefficients

    dni, dhi = erbs_split(ghi, apparent_zenith, day_of_year)
    coef = facade_coefficients(apparent_zenith, azimuth)
    return dni[:, None] * coef[..., 0] + dhi[:, None] * coef[..., 1] + ghi[:, None] * coef[..., 2]


def _select_columns(path: Path, df: pd.DataFrame, n_rooms: int | None) -> tuple[list[str], bool]:
    """Check the header's columns; returns (indoor columns in file order, facade columns given)."""
    indoor_cols = [c for c in df.columns if c.startswith(INDOOR_PREFIX)]
    missing = [c for c in ("timestamp", *COLUMNS) if c not in df.columns]
    if missing or not indoor_cols:
        need = missing + ([] if indoor_cols else [f"{INDOOR_PREFIX}<room> (one or more)"])
        raise _fail(path, f"missing column(s) {need}; found {list(df.columns)}")
    if n_rooms is not None and len(indoor_cols) != n_rooms:
        raise _fail(
            path,
            f"{len(indoor_cols)} indoor temperature columns {indoor_cols}, but the surrogate predicts "
            f"{n_rooms} rooms; give one '{INDOOR_PREFIX}<room>' column per modelled room",
        )
    facade_present = [c for c in FACADE_COLUMNS if c in df.columns]
    if facade_present and len(facade_present) != len(FACADE_COLUMNS):
        raise _fail(path, f"facade columns must be all of {list(FACADE_COLUMNS)} or none; found {facade_present}")
    if len(df) == 0:
        raise _fail(path, "no data rows")
    return indoor_cols, bool(facade_present)


@dataclass
class _Readings:
    """The validated measurement columns as float64 arrays over the file's rows."""

    values: dict[str, np.ndarray]  # COLUMNS key -> [T]
    indoor: np.ndarray  # [T, n_rooms] C
    facade: np.ndarray | None  # [T, 4] W/m2 (E, S, W, N), None when not in the file


def _read_values(
    path: Path, df: pd.DataFrame, indoor_cols: Sequence[str], with_facade: bool, rules: ReadingRules
) -> _Readings:
    """Parse every measurement column as numbers inside its range (:func:`column_ranges`, FACADE_RANGE)."""
    ranges = column_ranges(rules, indoor_cols)
    values = {col: _check_values(path, df, col, *ranges[col]) for col in UNITS}
    indoor = np.stack([_check_values(path, df, c, *ranges[c]) for c in indoor_cols], -1)
    facade = None
    if with_facade:
        facade = np.stack([_check_values(path, df, c, *FACADE_RANGE) for c in FACADE_COLUMNS], -1)
    return _Readings(values, indoor, facade)


_CONTROLLER = "the controller's shield refuses these readings too"


def _check_frozen(path: Path, df: pd.DataFrame, col: str, values: np.ndarray, rules: ReadingRules) -> None:
    """The ``frozen`` rule over one column: its first run of ``frozen_periods`` or more equal values."""
    runs = same_value_runs(values)
    bad = rules.frozen(col, runs)
    if not bad.any():
        return
    end = int(np.flatnonzero(bad)[0])
    while end + 1 < len(runs) and runs[end + 1] > runs[end]:
        end += 1
    first = end - int(runs[end]) + 1
    sensor = quantity(col).removesuffix("_temp") + " sensor"
    raise _fail(
        path,
        f"column '{col}', line {_line(df, first)}: rule frozen: {sensor} frozen at {values[first]:g} from "
        f"{_stamp(df, first)} to {_stamp(df, end)} (lines {_line(df, first)}-{_line(df, end)}, {end - first + 1} "
        f"equal readings in a row, >= {rules.frozen_periods}); {HINTS['frozen']} ({_CONTROLLER}: "
        "control.shield.frozen)",
    )


def _check_reading_rules(
    path: Path, df: pd.DataFrame, readings: _Readings, indoor_cols: Sequence[str], rules: ReadingRules
) -> None:
    """The shield's rules beyond the ranges (:mod:`torchdh.readings`) over the whole file."""
    ret, supply = readings.values["return_temp"], readings.values["supply_temp"]
    bad = rules.return_above_supply(ret, supply)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise _fail(
            path,
            f"column 'return_temp', line {_line(df, i)}: rule return_above_supply at {_stamp(df, i)}: return "
            f"{ret[i]:g} C > supply_temp {supply[i]:g} C + {rules.return_above_supply_k:g} K ({bad.sum()} of "
            f"{len(bad)} rows); {HINTS['return_above_supply']} ({_CONTROLLER}: control.shield.return_above_supply_k)",
        )
    for col, values in readings.values.items():
        _check_frozen(path, df, col, values, rules)
    for r, col in enumerate(indoor_cols):
        _check_frozen(path, df, col, readings.indoor[:, r], rules)


def _solar_inputs(
    times: pd.DatetimeIndex, site: SiteLocation, readings: _Readings, notes: list[str]
) -> dict[str, np.ndarray]:
    """``solar_altitude``, ``solar_azimuth`` (deg) from the timestamps and site; ``facade_irradiance`` [T, 4] (W/m2)
    from the file, else from GHI (noted)."""
    from torchdh.weather.geometry import solar_geometry

    geo = solar_geometry(times, site.latitude, site.longitude, site.elevation)
    zenith = geo["apparent_zenith"].to_numpy(np.float64)
    azimuth = geo["azimuth"].to_numpy(np.float64)
    facade = readings.facade
    if facade is None:
        mid = times + pd.Timedelta(minutes=30)
        doy = (mid.day_of_year + (mid.hour + mid.minute / 60.0) / 24.0).to_numpy(np.float64)
        facade = facade_from_ghi(readings.values["ghi"], zenith, azimuth, doy)
        notes.append("facade_irradiance computed from ghi (Erbs split, isotropic sky)")
    altitude = geo["apparent_elevation"].to_numpy(np.float64)
    return {"solar_altitude": altitude, "solar_azimuth": azimuth, "facade_irradiance": facade}


def _contiguous_spans(
    path: Path, df: pd.DataFrame, times: pd.DatetimeIndex, on_gap: str, notes: list[str]
) -> list[tuple[int, int]]:
    """Row ranges ``[a, b)`` between gaps in the hourly timestamps; each gap noted, or an error."""
    step_h = np.diff(_epoch_seconds(times)) // 3600
    gaps = np.flatnonzero(step_h > 1)
    if len(gaps) and on_gap == "error":
        i = int(gaps[0]) + 1
        raise _fail(
            path,
            f"column 'timestamp', line {_line(df, i)}: gap of {int(step_h[i - 1]) - 1} h after "
            f"{times[i - 1]} ({len(gaps)} gaps); use on_gap=split to cut the data there",
        )
    for g in gaps:
        notes.append(
            f"gap: {int(step_h[g]) - 1} missing hour(s) between line {_line(df, g)} ({times[g]}) and "
            f"line {_line(df, g + 1)} ({times[g + 1]}); new segment"
        )
    bounds = [0, *(gaps + 1).tolist(), len(times)]
    return list(zip(bounds[:-1], bounds[1:]))


def _segment_tensordict(
    times: pd.DatetimeIndex, readings: _Readings, solar: dict[str, np.ndarray], rows: slice
) -> TensorDict:
    """Dataset keys (docs/ARCHITECTURE.md) of the rows ``rows``, float32, batch ``[T_i]``."""
    columns = {
        "hour_of_day": times.hour[rows].to_numpy(np.float64),
        "outdoor_temp": readings.values["outdoor_temp"][rows],
        "ghi": readings.values["ghi"][rows],
        **{k: v[rows] for k, v in solar.items()},
        "supply_temp": readings.values["supply_temp"][rows],
        "mass_flow": readings.values["mass_flow"][rows],
        "indoor_temp": readings.indoor[rows],
        "return_temp": readings.values["return_temp"][rows],
    }
    hours = rows.stop - rows.start
    return TensorDict({k: torch.tensor(v, dtype=torch.float32) for k, v in columns.items()}, batch_size=[hours])


def load_measured_csv(
    path: str | os.PathLike,
    site: SiteLocation | Mapping[str, Any],
    n_rooms: int | None = None,
    on_gap: str = "split",
    min_segment_hours: int = SURROGATE_WINDOW,
    rules: ReadingRules = DEFAULT_RULES,
) -> MeasuredData:
    """Read and validate the measured-data CSV ``path`` (docs/measured-data.md) of the building at ``site`` (solar
    angles are computed from it): ``n_rooms`` ``indoor_temp_*`` columns expected (the surrogate's); gaps cut into
    segments (``on_gap="split"``, logged) or refused (``"error"``); segments shorter than ``min_segment_hours``
    dropped (logged); ``rules``: the reading rules' thresholds (default ``control.shield``'s).

    Raises FileNotFoundError (no such file), :class:`MeasuredDataError` (a ValueError: the file breaks the schema of
    the module docstring; the message names the file, and the column and line at fault) or ValueError (a bad
    ``on_gap`` or ``site``).
    """
    path = Path(path)
    site = site if isinstance(site, SiteLocation) else SiteLocation.from_mapping(site)
    if on_gap not in ("split", "error"):
        raise ValueError(f"on_gap must be 'split' or 'error', got {on_gap!r}")
    if not path.is_file():
        raise FileNotFoundError(f"measured data file {path} not found")
    df = _read_table(path)
    indoor_cols, with_facade = _select_columns(path, df, n_rooms)
    notes: list[str] = []
    times = _parse_timestamps(path, df, site)
    ghi_raw = pd.to_numeric(df["ghi"].str.strip(), errors="coerce")
    night = (ghi_raw < 0) & (ghi_raw >= -GHI_NIGHT_TOLERANCE)  # a sensor's night offset: set to 0
    if night.any():
        df.loc[night, "ghi"] = "0"
        notes.append(f"ghi: {int(night.sum())} values in [-{GHI_NIGHT_TOLERANCE:g}, 0) W/m2 set to 0 (night offset)")
    readings = _read_values(path, df, indoor_cols, with_facade, rules)
    _check_reading_rules(path, df, readings, indoor_cols, rules)
    solar = _solar_inputs(times, site, readings, notes)
    segments, stamps = [], []
    for a, b in _contiguous_spans(path, df, times, on_gap, notes):
        if b - a < min_segment_hours:
            notes.append(
                f"segment lines {_line(df, a)}-{_line(df, b - 1)} ({b - a} h) dropped: "
                f"shorter than {min_segment_hours} h"
            )
            continue
        segments.append(_segment_tensordict(times, readings, solar, slice(a, b)))
        stamps.append(times[a:b])
    for note in notes:
        log.warning("%s: %s", path, note)
    if not segments:
        raise _fail(path, f"no contiguous stretch of >= {min_segment_hours} hours")
    room_names = tuple(c[len(INDOOR_PREFIX) :] for c in indoor_cols)
    return MeasuredData(path, segments, stamps, room_names, notes)


def split_by_time(data: MeasuredData, fractions: Sequence[float]) -> tuple[list[TensorDict], list[int]]:
    """Cut the segments, in time order, into train / val / test pieces by fractions of hours.

    Returns (pieces, split labels 0/1/2). A piece keeps its own hours only (a model scored on
    it starts from a fresh state at its first hour). Pieces shorter than 1 h are skipped.
    """
    if len(fractions) != 3 or any(f < 0 for f in fractions) or abs(sum(fractions) - 1) > 1e-6:
        raise ValueError(f"data.split fractions must be three non-negative numbers summing to 1, got {list(fractions)}")
    total = data.hours
    cuts = np.round(np.cumsum([0.0, *fractions]) * total).astype(int)
    pieces, labels = [], []
    pos = 0
    for seg in data.segments:
        n = seg.batch_size[0]
        for label in range(3):
            a, b = max(cuts[label], pos) - pos, min(cuts[label + 1], pos + n) - pos
            if b > a:
                pieces.append(seg[a:b])
                labels.append(label)
        pos += n
    return pieces, labels


def export_measured_csv(
    path: str | os.PathLike,
    seasons: TensorDictBase,
    start_times: Sequence[pd.Timestamp | str],
    site: SiteLocation | Mapping[str, Any],
    room_names: Sequence[str] | None = None,
    include_facade: bool = False,
) -> Path:
    """Write simulated seasons ``[N, T]`` (dataset keys) as one measured-data CSV.

    ``start_times[i]`` is the local time of season i's first hour; seasons that do not follow
    each other hour by hour leave a gap (the loader cuts there). Facade columns are written
    only with ``include_facade`` (a real substation rarely measures them).
    """
    site = site if isinstance(site, SiteLocation) else SiteLocation.from_mapping(site)
    n, hours = seasons.batch_size[:2]
    n_rooms = seasons["indoor_temp"].shape[-1]
    room_names = list(room_names) if room_names is not None else [f"{i + 1:02d}" for i in range(n_rooms)]
    frames = []
    for i in range(n):
        t0 = pd.Timestamp(start_times[i])
        t0 = t0.tz_localize(site.tz) if t0.tz is None else t0.tz_convert(site.tz)
        s = seasons[i]
        stamps = pd.date_range(t0, periods=hours, freq="h").strftime("%Y-%m-%dT%H:%M%z")
        cols: dict[str, Any] = {"timestamp": stamps.str.replace(r"(\d\d)(\d\d)$", r"\1:\2", regex=True)}
        for key in COLUMNS:
            cols[key] = s[key].double().numpy()
        for r, name in enumerate(room_names):
            cols[f"{INDOOR_PREFIX}{name}"] = s["indoor_temp"][:, r].double().numpy()
        if include_facade:
            for f, col in enumerate(FACADE_COLUMNS):
                cols[col] = s["facade_irradiance"][:, f].double().numpy()
        frames.append(pd.DataFrame(cols))
    df = pd.concat(frames, ignore_index=True)
    df["ghi"] = df["ghi"].clip(lower=0.0)
    return atomic_write_text(path, df.to_csv(index=False, float_format="%.4f"))
