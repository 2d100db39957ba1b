"""Property-based tests of the two file readers: the EPW reader and the measured-data CSV loader.

Each property writes a valid file, breaks it in a generated way (truncated rows, wrong field
counts, non-numeric fields, missing-value codes, huge values, duplicated / missing hours,
DST-like jumps, unsorted rows, empty files, binary junk) and reads it. The reader must either
return exactly what the file holds (compared with the clean file's result, or with the rows
the broken file still holds where that is known) or raise its documented error type
(``EPWError`` / ``MeasuredDataError``) naming the file; never another exception, a hang, or
a silently filled or shifted value. Which of the two is required depends on the break: a
corrupted value inside what is read must raise, a reordering of EPW rows must load, a break
outside what is read may do either.

Fixed hypothesis profile (``torchdh-readers``): 150 examples per property, derandomized, no
deadline, no example database, so CI runs the same examples every time.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from epw_rows import epw_row
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from torchdh.surrogate.measured import MeasuredDataError, SiteLocation, load_measured_csv
from torchdh.weather import read_epw_season
from torchdh.weather.epw import EPWError

EXAMPLES_PER_PROPERTY = 150
settings.register_profile(
    "torchdh-readers",
    max_examples=EXAMPLES_PER_PROPERTY,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
READERS = settings.get_profile("torchdh-readers")

FAIL, EQUAL_REFERENCE, EITHER = "fail", "equal to the clean file", "fail or equal to the clean file"
LOADS_WHAT_IT_HOLDS = "load the rows the file still holds"

#: Texts no parser reads as a number (pandas, numpy or Python).
NOT_NUMBERS = st.one_of(
    st.sampled_from(["", "abc", "1.2.3", "--5", "N/A", "NaN", "nan", "null", "1e", "0x10", "?", "#", "12,5"]),
    st.text(
        alphabet=st.characters(categories=["Lu", "Ll", "Po", "Sm"], exclude_characters="eE.+-_,\n\r\"'"),
        min_size=1,
        max_size=6,
    ),
)
#: Junk bytes that cannot turn one number into another (no digits, signs, dots, exponents).
JUNK_BYTES = st.binary(min_size=1, max_size=8).filter(lambda b: not set(b) & set(b"0123456789.+-eE_ \t"))


class Edit(tuple):
    """(description, broken file, expected outcome[, what it still holds]), shown by its description."""

    def __repr__(self) -> str:
        return f"<{self[0]}: expect {self[2]}>"


class Reference(tuple):
    """(folder, the clean file's result), shown briefly in hypothesis' reports."""

    def __repr__(self) -> str:
        return "<clean file's result>"


def _check_outcome(path: Path, read, expect: str, error_type: type[Exception], equal_reference) -> None:
    """Read ``path``: an ``error_type`` naming the file where allowed, else the clean result."""
    try:
        result = read(path)
    except error_type as err:
        message = str(err)
        event(f"expect {expect}: raised")
        assert expect != EQUAL_REFERENCE, f"a file that must load was refused: {message}"
        assert str(path) in message and len(message) > len(str(path)) + 20, message
        return
    event(f"expect {expect}: loaded")
    assert expect != FAIL, "a broken file loaded"
    equal_reference(result)


# ------------------------------------------------------------------------------------ EPW
EPW_ROWS, SEASON_FIRST_ROW, SEASON_HOURS_READ = 96, 24, 48  # file: Feb 1-4; season: Feb 2-3
SEASON_ROWS = range(SEASON_FIRST_ROW, SEASON_FIRST_ROW + SEASON_HOURS_READ)
EPW_DATE_FIELDS, EPW_VALUE_FIELDS = (0, 1, 2, 3), {6: "temp_air", 13: "ghi", 14: "dni", 15: "dhi"}
EPW_MISSING_CODES = {"temp_air": ["99.9", "999"], "ghi": ["9999", "99999"], "dni": ["9999"], "dhi": ["9999"]}
EPW_HUGE = {
    "temp_air": ["1e30", "-1e30", "1e308", "-1e308", "inf", "-inf", "-100", "75", "1e400"],
    "ghi": ["1e30", "-1e30", "inf", "-5", "5000", "1e6", "1e400"],
}
EPW_HUGE["dni"] = EPW_HUGE["dhi"] = EPW_HUGE["ghi"]
#: LOCATION header fields -> values no real station has: latitude, longitude, TZ (h), elevation (m).
_NON_FINITE = ["1e400", "-1e400", "inf", "nan"]
EPW_BAD_LOCATION = {
    6: ["91", "-90.5", "1e30", *_NON_FINITE],
    7: ["181", "-180.5", "-1e30", *_NON_FINITE],
    8: ["30", "-13", "8.5", "1e30", *_NON_FINITE],
    9: ["1e6", "-1e30", "20000", *_NON_FINITE],
}


def _epw_lines() -> list[str]:
    """A valid 4-day EPW file (8 header lines + 35-field rows), Beijing, Feb 1-4 2019."""
    header = [
        "LOCATION,Beijing,N/A,CHN,torchdh-test,545110,39.80,116.47,8.0,32.0",
        "DESIGN CONDITIONS,0",
        "TYPICAL/EXTREME PERIODS,0",
        "GROUND TEMPERATURES,0",
        "HOLIDAYS/DAYLIGHT SAVINGS,No,0,0,0",
        "COMMENTS 1,tests/test_readers_property.py",
        "COMMENTS 2,",
        "DATA PERIODS,1,1,Data,Friday,2/1,2/4",
    ]
    rows = []
    for i, t in enumerate(pd.date_range("2019-02-01", periods=EPW_ROWS, freq="h")):
        sun = max(0.0, np.sin(np.pi * (t.hour - 7) / 10)) if 7 <= t.hour <= 17 else 0.0
        ghi, dni = round(450 * sun, 1), round(600 * sun, 1)
        dhi = round(0.3 * ghi, 1)
        temp = round(-6 + 6 * np.sin(np.pi * (t.hour - 9) / 12) + 0.05 * i, 1)
        rows.append(epw_row(t.year, t.month, t.day, t.hour, temp, round(temp - 5, 1), ghi, dni, dhi))
    return header + rows


def _read_epw(path: Path):
    return read_epw_season(path, start="02-02", n_hours=SEASON_HOURS_READ)


@pytest.fixture(scope="module")
def epw_reference(tmp_path_factory):
    path = tmp_path_factory.mktemp("epw") / "clean.epw"
    path.write_text("\n".join(_epw_lines()) + "\n")
    reference = _read_epw(path)
    assert reference.batch_size == (1, SEASON_HOURS_READ)
    return Reference((path.parent, reference))


def _epw_equal(reference):
    def check(result) -> None:
        assert set(result.keys()) == set(reference.keys())
        for key in reference.keys():
            assert torch.equal(result[key], reference[key]), f"{key} differs from the clean file's"

    return check


def _set_field(line: str, field: int, value: str) -> str:
    parts = line.split(",")
    parts[field] = value
    return ",".join(parts)


@st.composite
def epw_value_edits(draw):
    """One field of one data row replaced by a non-number, a missing-value code or a huge value."""
    row = draw(st.integers(0, EPW_ROWS - 1))
    field = draw(st.sampled_from([*EPW_DATE_FIELDS, *EPW_VALUE_FIELDS, 4, 7, 8, 20, 34]))
    column = EPW_VALUE_FIELDS.get(field, "temp_air" if field not in EPW_DATE_FIELDS else "ghi")
    kind = draw(st.sampled_from(["text", "missing code", "huge"]))
    value = draw(
        NOT_NUMBERS
        if kind == "text"
        else st.sampled_from(EPW_MISSING_CODES[column] if kind == "missing code" else EPW_HUGE[column])
    )
    lines = _epw_lines()
    lines[8 + row] = _set_field(lines[8 + row], field, value)
    if field in EPW_DATE_FIELDS:
        expect = FAIL
    elif field in EPW_VALUE_FIELDS and row in SEASON_ROWS:
        expect = FAIL
    else:
        expect = EITHER
    return Edit((f"row {row} field {field} = {value!r} ({kind})", lines, expect))


@st.composite
def epw_row_edits(draw):
    """Row structure: truncated rows, a field dropped or added, duplicated / missing hours,
    DST-like hour shifts, unsorted rows."""
    lines = _epw_lines()
    rows = lines[8:]
    kind = draw(st.sampled_from(["truncate", "drop field", "extra field", "duplicate", "drop row", "dst jump"]))
    row = draw(st.integers(0, EPW_ROWS - 1))
    in_season = row in SEASON_ROWS
    if kind == "truncate":
        cut = draw(st.integers(0, rows[row].rindex(",")))
        rows[row] = rows[row][:cut]
        expect = FAIL if in_season else EITHER
    elif kind == "drop field":
        parts = rows[row].split(",")
        del parts[draw(st.integers(0, len(parts) - 1))]
        rows[row] = ",".join(parts)
        expect = FAIL if in_season else EITHER
    elif kind == "extra field":
        parts = rows[row].split(",")
        parts.insert(draw(st.integers(0, len(parts))), draw(st.sampled_from(["0", "1.5", "", "x"])))
        rows[row] = ",".join(parts)
        expect = FAIL if in_season else EITHER
    elif kind == "duplicate":
        rows.insert(row + 1, rows[row])
        expect = EITHER
    elif kind == "drop row":
        del rows[row]
        expect = FAIL if in_season else EITHER
    else:  # dst jump: hour labels of a few rows moved one hour on: one hour missing, one twice
        length = draw(st.integers(1, 5))
        for r in range(row, min(row + length, EPW_ROWS)):
            parts = rows[r].split(",")
            parts[3] = str(int(parts[3]) + 1)
            rows[r] = ",".join(parts)
        expect = FAIL if in_season else EITHER
    return Edit((f"{kind} at row {row}", lines[:8] + list(rows), expect))


@st.composite
def epw_reorders(draw):
    """Unsorted rows: rows are found by their (month, day, hour) labels, so any order gives the
    same season."""
    lines = _epw_lines()
    return Edit(("rows reordered", lines[:8] + list(draw(st.permutations(lines[8:]))), EQUAL_REFERENCE))


@st.composite
def epw_file_edits(draw):
    """Whole-file breaks: empty, cut at a byte, binary junk, junk inserted, header values."""
    text = "\n".join(_epw_lines()) + "\n"
    data = text.encode()
    lines = _epw_lines()
    last_season_row = 8 + SEASON_FIRST_ROW + SEASON_HOURS_READ - 1
    # cutting at or before the last comma of the last season row loses a field of a season row
    last_comma = len("\n".join(lines[:last_season_row])) + 1 + lines[last_season_row].rindex(",")
    kind = draw(st.sampled_from(["empty", "cut", "binary", "insert junk", "header"]))
    if kind == "empty":
        return Edit((kind, b"", FAIL))
    if kind == "cut":
        at = draw(st.integers(0, len(data)))
        return Edit((f"cut at byte {at}", data[:at], FAIL if at <= last_comma else EITHER))
    if kind == "binary":
        return Edit((kind, draw(st.binary(max_size=2000)), FAIL))
    if kind == "insert junk":
        at = draw(st.integers(0, len(data)))
        return Edit((f"junk at byte {at}", data[:at] + draw(JUNK_BYTES) + data[at:], EITHER))
    field = draw(st.sampled_from(sorted(EPW_BAD_LOCATION)))
    value = draw(st.one_of(NOT_NUMBERS, st.sampled_from(EPW_BAD_LOCATION[field])))
    lines[0] = _set_field(lines[0], field, value)
    return Edit((f"LOCATION field {field} = {value!r}", ("\n".join(lines) + "\n").encode(), FAIL))


@READERS
@given(edit=st.one_of(epw_value_edits(), epw_row_edits(), epw_reorders()))
def test_epw_reader_on_broken_rows(epw_reference, edit) -> None:
    folder, reference = epw_reference
    _, lines, expect = edit
    path = folder / "broken_rows.epw"
    path.write_text("\n".join(lines) + "\n")
    _check_outcome(path, _read_epw, expect, EPWError, _epw_equal(reference))


@READERS
@given(edit=epw_file_edits())
def test_epw_reader_on_broken_files(epw_reference, edit) -> None:
    folder, reference = epw_reference
    _, data, expect = edit
    path = folder / "broken_file.epw"
    path.write_bytes(data)
    _check_outcome(path, _read_epw, expect, EPWError, _epw_equal(reference))


# ----------------------------------------------------------------------- measured-data CSV
SITE = SiteLocation(latitude=39.80, longitude=116.47, elevation=32.0, utc_offset=8)
CSV_ROWS, MIN_SEGMENT = 24, 4
CSV_VALUE_COLUMNS = ("outdoor_temp", "ghi", "supply_temp", "mass_flow", "return_temp", "indoor_temp_a", "indoor_temp_b")
CSV_HEADER = ("timestamp", *CSV_VALUE_COLUMNS, "note")  # "note": an extra column the loader ignores
CSV_KEYS = ("outdoor_temp", "ghi", "supply_temp", "mass_flow", "return_temp", "indoor_temp")
CSV_MISSING_CODES = ["", "NA", "NaN", "nan", "null", "#N/A", "-9999", "9999", "-999.9", "99999"]
CSV_HUGE = ["1e30", "-1e30", "1e308", "-1e308", "inf", "-inf", "1e400", "5000"]
CSV_TIMES = pd.date_range("2021-02-01", periods=CSV_ROWS, freq="h", tz=SITE.tz)


def _iso(t: pd.Timestamp) -> str:
    return t.isoformat(timespec="minutes")


def _csv_rows() -> list[list[str]]:
    """A valid 24-hour measured-data table (header first), every value a function of its row."""
    rows = [list(CSV_HEADER)]
    for i, t in enumerate(CSV_TIMES):
        ghi = 0.0 if not 8 <= t.hour <= 16 else 100.0 + 10 * i
        values = [-5 + 0.25 * i, ghi, 40 + 0.1 * i, 1 + 0.01 * i, 30 + 0.1 * i, 20 + 0.01 * i, 21 - 0.01 * i]
        rows.append([_iso(t), *(f"{v:.4f}" for v in values), "ok"])
    return rows


def _csv_text(rows: list[list[str]]) -> str:
    return "".join(",".join(r) + "\n" for r in rows)


def _read_csv(path: Path):
    return load_measured_csv(path, SITE, min_segment_hours=MIN_SEGMENT)


@pytest.fixture(scope="module")
def csv_reference(tmp_path_factory):
    path = tmp_path_factory.mktemp("measured") / "clean.csv"
    path.write_text(_csv_text(_csv_rows()))
    reference = _read_csv(path)
    assert len(reference.segments) == 1 and reference.hours == CSV_ROWS
    return Reference((path.parent, reference))


@dataclasses.dataclass(frozen=True)
class Holds:
    """What a broken file still holds: clean row ``rows[k]`` at local time ``times[k]``."""

    rows: tuple[int, ...]
    times: tuple[pd.Timestamp, ...]

    def segments(self) -> list[list[int]]:
        """Index runs of consecutive hours, at least MIN_SEGMENT long (the loader's cut)."""
        runs: list[list[int]] = []
        for k, t in enumerate(self.times):
            if runs and t - self.times[runs[-1][-1]] == pd.Timedelta(hours=1):
                runs[-1].append(k)
            else:
                runs.append([k])
        return [r for r in runs if len(r) >= MIN_SEGMENT]


def _csv_equal(reference, holds: Holds | None):
    """Check a loaded file against the clean one: by timestamp (holds=None) or row by row."""
    clean = reference.segments[0]

    def check(result) -> None:
        if holds is None:
            assert result.hours == reference.hours and len(result.segments) == 1
            for key in clean.keys():
                assert torch.equal(result.segments[0][key], clean[key]), f"{key} differs from the clean file's"
            return
        runs = holds.segments()
        assert [len(t) for t in result.timestamps] == [len(r) for r in runs], "segments differ from the file's"
        for segment, times, run in zip(result.segments, result.timestamps, runs):
            rows = [holds.rows[k] for k in run]
            assert list(times) == [holds.times[k] for k in run]
            for key in CSV_KEYS:
                assert torch.equal(segment[key], clean[key][rows]), f"{key} differs from the file's rows"
            assert torch.equal(segment["hour_of_day"], torch.tensor([float(holds.times[k].hour) for k in run]))
            same_time = torch.tensor([holds.times[k] == CSV_TIMES[r] for k, r in zip(run, rows)])
            for key in ("solar_altitude", "solar_azimuth", "facade_irradiance"):
                assert torch.equal(segment[key][same_time], clean[key][rows][same_time]), key

    return check


@st.composite
def csv_value_edits(draw):
    """One cell replaced by a non-number, a missing-value code or a huge value."""
    rows = _csv_rows()
    row = draw(st.integers(1, CSV_ROWS))
    column = draw(st.sampled_from(CSV_HEADER))
    col = CSV_HEADER.index(column)
    kind = draw(st.sampled_from(["text", "missing code", "huge"]))
    value = draw(
        NOT_NUMBERS if kind == "text" else st.sampled_from(CSV_MISSING_CODES if kind == "missing code" else CSV_HUGE)
    )
    rows[row][col] = value if "," not in value else f'"{value}"'
    expect = EITHER if column == "note" else FAIL
    return Edit((f"line {row + 1} {column} = {value!r}", _csv_text(rows), expect, None))


@st.composite
def csv_row_edits(draw):
    """Row structure and time axis: truncated rows, wrong field counts, duplicated / missing
    hours, DST-like jumps, unsorted rows."""
    rows = _csv_rows()
    kind = draw(
        st.sampled_from(
            [
                "truncate",
                "drop field",
                "extra field",
                "duplicate",
                "drop row",
                "spring forward",
                "fall back",
                "dst with offsets",
                "swap",
            ]
        )
    )
    row = draw(st.integers(1, CSV_ROWS))
    k = row - 1  # data row index
    times = list(CSV_TIMES)
    if kind == "truncate":  # cut anywhere before the last field starts
        line = ",".join(rows[row])
        rows[row] = line[: draw(st.integers(0, line.rindex(",")))].split(",")
        return Edit((f"{kind} line {row + 1}", _csv_text(rows), FAIL, None))
    if kind == "drop field":
        del rows[row][draw(st.integers(0, len(CSV_HEADER) - 1))]
        return Edit((f"{kind} line {row + 1}", _csv_text(rows), FAIL, None))
    if kind == "extra field":
        rows[row].insert(draw(st.integers(0, len(CSV_HEADER))), draw(st.sampled_from(["0", "1.5", "", "x"])))
        return Edit((f"{kind} line {row + 1}", _csv_text(rows), FAIL, None))
    if kind == "duplicate":
        rows.insert(row + 1, list(rows[row]))
        return Edit((f"{kind} line {row + 1}", _csv_text(rows), FAIL, None))
    if kind == "drop row":
        del rows[row]
        kept = [i for i in range(CSV_ROWS) if i != k]
        holds = Holds(tuple(kept), tuple(times[i] for i in kept))
    elif kind == "spring forward":  # naive local clock skips an hour from row k on: a 1-hour gap
        shifted = [t + pd.Timedelta(hours=1) if i >= k else t for i, t in enumerate(times)]
        for i in range(CSV_ROWS):
            rows[i + 1][0] = shifted[i].tz_localize(None).isoformat(timespec="minutes")
        holds = Holds(tuple(range(CSV_ROWS)), tuple(shifted))
    elif kind == "fall back":  # naive local clock repeats an hour from row k on
        if k == 0:
            k = 1
        for i in range(CSV_ROWS):
            t = times[i] - pd.Timedelta(hours=1) if i >= k else times[i]
            rows[i + 1][0] = t.tz_localize(None).isoformat(timespec="minutes")
        return Edit((f"{kind} at line {k + 2}", _csv_text(rows), FAIL, None))
    elif kind == "dst with offsets":  # a summer-time clock with its offset: the same instants, so it loads
        for i in range(k, CSV_ROWS):
            rows[i + 1][0] = _iso(times[i].tz_convert("Etc/GMT-9"))
        holds = Holds(tuple(range(CSV_ROWS)), tuple(times))
    else:  # unsorted rows: time goes back
        other = draw(st.integers(1, CSV_ROWS).filter(lambda r: r != row))
        rows[row], rows[other] = rows[other], rows[row]
        return Edit((f"swap lines {row + 1} and {other + 1}", _csv_text(rows), FAIL, None))
    expect = EITHER if not holds.segments() else LOADS_WHAT_IT_HOLDS
    return Edit((f"{kind} at line {row + 1}", _csv_text(rows), expect, holds))


@st.composite
def csv_file_edits(draw):
    """Whole-file breaks: empty, header only, cut at a byte, binary junk, junk inserted."""
    text = _csv_text(_csv_rows())
    data = text.encode()
    kind = draw(st.sampled_from(["empty", "header only", "cut", "binary", "insert junk"]))
    if kind == "empty":
        return Edit((kind, b"", FAIL, None))
    if kind == "header only":
        return Edit((kind, text.splitlines(keepends=True)[0].encode(), FAIL, None))
    if kind == "binary":
        return Edit((kind, draw(st.binary(max_size=2000)), FAIL, None))
    if kind == "insert junk":
        at = draw(st.integers(0, len(data)))
        return Edit((f"junk at byte {at}", data[:at] + draw(JUNK_BYTES) + data[at:], EITHER, None))
    line_ends = [i + 1 for i, byte in enumerate(data) if byte == ord("\n")]
    at = draw(st.one_of(st.integers(0, len(data)), st.sampled_from(line_ends)))  # in a row or between rows
    head = data[:at]
    partial = head[head.rfind(b"\n") + 1 :]  # the cut line, empty when the cut falls between lines
    complete_rows = head.count(b"\n") - 1
    if complete_rows < 0 or (partial and partial.count(b",") < len(CSV_HEADER) - 1):
        return Edit((f"cut at byte {at}", head, FAIL, None))  # the header or a row lost fields
    n_rows = complete_rows + (1 if partial else 0)  # a row cut in its last field ("note") keeps its values
    holds = Holds(tuple(range(n_rows)), tuple(CSV_TIMES[:n_rows]))
    expect = EITHER if not holds.segments() else LOADS_WHAT_IT_HOLDS
    return Edit((f"cut at byte {at}", head, expect, holds))


def _check_csv(folder: Path, reference, name: str, data: bytes, expect: str, holds: Holds | None) -> None:
    path = folder / name
    path.write_bytes(data)
    if expect == LOADS_WHAT_IT_HOLDS:
        event(f"expect {expect}: loaded")
        result = _read_csv(path)
        _csv_equal(reference, holds)(result)
        return
    if expect == EITHER and holds is not None and not holds.segments():
        expect = FAIL  # nothing long enough left: "no contiguous stretch" (or an earlier error)
    _check_outcome(path, _read_csv, expect, MeasuredDataError, _csv_equal(reference, holds))


@READERS
@given(edit=st.one_of(csv_value_edits(), csv_row_edits()))
def test_measured_csv_loader_on_broken_rows(csv_reference, edit) -> None:
    folder, reference = csv_reference
    _, text, expect, holds = edit
    _check_csv(folder, reference, "broken_rows.csv", text.encode(), expect, holds)


@READERS
@given(edit=csv_file_edits())
def test_measured_csv_loader_on_broken_files(csv_reference, edit) -> None:
    folder, reference = csv_reference
    _, data, expect, holds = edit
    _check_csv(folder, reference, "broken_file.csv", data, expect, holds)
