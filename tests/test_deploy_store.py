"""The decision store: one transaction per decision, restart from the file, duplicates refused, CSV export.

The behavioural tests run against SQLite and against a real temporary PostgreSQL 15 server
(started here as an unprivileged user; skipped with the reason when it cannot start).
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import sqlite3
import subprocess
import sys
from collections.abc import Mapping
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest

from torchdh.deploy.signals import Reading, measurement_signals
from torchdh.deploy.store import (
    SCHEMA_VERSION,
    Decision,
    DuplicateDecisionError,
    PostgresStore,
    SQLiteStore,
    StoreError,
    make_store,
)

ROOT = Path(__file__).resolve().parents[1]
ROOMS = ["1S", "2N"]
P0 = 450_000  # 2021-05-03 00:00 UTC, in hours since 1970


def start_of(period: int) -> datetime:
    return datetime.fromtimestamp(period * 3600, UTC)


def make_decision(period: int, **changes) -> Decision:
    fields = dict(
        period=period,
        period_start=start_of(period),
        decided_at=start_of(period) + timedelta(seconds=2.5),
        mode="shadow",
        policy="dqn",
        proposed=40.0 + period % 7,
        curve=38.5,
        setpoint=39.0 + period % 5,
        source="policy",
        rules=[{"rule": "ramp", "reason": f"limited to 3 K from period {period - 1}"}],
        observation={"obs": [0.1 * (period % 10), float("nan"), -1.5], "hour": float(period % 24)},
    )
    fields.update(changes)
    return Decision(**fields)


def make_readings(period: int) -> dict[str, Reading]:
    at = start_of(period) - timedelta(seconds=30)
    values = {
        "outdoor_temp": -5.0 + 0.1 * (period % 24),
        "ghi": 0.0,
        "supply_temp": 40.0,
        "return_temp": 30.0,
        "mass_flow": 1.25,
        "indoor_temp_1S": 20.5,
        "indoor_temp_2N": float("nan"),
    }
    readings = {name: Reading(value, good=True, source_time=at) for name, value in values.items()}
    readings["indoor_temp_2N"] = Reading(float("nan"), good=False, source_time=None, status="BadSensorFailure")
    return readings


def assert_readings_equal(got: Mapping[str, Reading], want: Mapping[str, Reading]) -> None:
    assert set(got) == set(want)
    for name, w in want.items():
        g = got[name]
        assert (g.good, g.status, g.source_time) == (w.good, w.status, w.source_time), name
        assert (math.isnan(g.value) and math.isnan(w.value)) or g.value == w.value, name


def assert_decisions_equal(got: Decision, want: Decision) -> None:
    got_obs, want_obs = json.dumps(got.observation), json.dumps(want.observation)  # NaN == NaN as text
    assert got_obs == want_obs
    for name in ("period", "period_start", "decided_at", "mode", "policy", "proposed", "curve", "setpoint"):
        assert getattr(got, name) == getattr(want, name), name
    for name in ("source", "rules", "latency_ms", "heartbeat", "written", "written_at"):
        assert getattr(got, name) == getattr(want, name), name


# --------------------------------------------------------------------------- backends


_db_counter = iter(range(10**6))


@pytest.fixture(params=["sqlite", "postgres"])
def location(request, tmp_path) -> tuple[str, str]:
    """(kind, where) of an empty store: an SQLite path, or the URL of a fresh PostgreSQL database."""
    if request.param == "sqlite":
        return "sqlite", str(tmp_path / "decisions.sqlite")
    import psycopg

    socket_dir = request.getfixturevalue("postgres_server")
    name = f"store_test_{next(_db_counter)}"
    with psycopg.connect(f"host={socket_dir} port=5432 user=postgres dbname=postgres", autocommit=True) as conn:
        conn.execute(f"CREATE DATABASE {name}")
    return "postgres", f"host={socket_dir} port=5432 user=postgres dbname={name}"


def open_store(location: tuple[str, str], **kwargs) -> SQLiteStore | PostgresStore:
    kind, where = location
    return SQLiteStore(where, **kwargs) if kind == "sqlite" else PostgresStore(where, **kwargs)


# --------------------------------------------------------------------------- behaviour, both backends


def test_record_and_read_back_with_nan_and_latency(location):
    with open_store(location, site="test-site") as store:
        assert store.last_decision() is None and store.decisions() == []
        decision = make_decision(P0)
        store.record(decision, make_readings(P0))
        assert_readings_equal(store.measurements(P0), make_readings(P0))
        got = store.decision(P0)
        assert_decisions_equal(got, decision)
        assert math.isnan(got.observation["obs"][1]) and got.observation["obs"][2] == -1.5
        assert got.latency_ms is None and not got.written
        # shadow: latency recorded without a write
        store.set_latency(P0, 12.5)
        assert store.decision(P0).latency_ms == 12.5 and not store.decision(P0).written
        # live: the write, its latency and heartbeat
        store.record(make_decision(P0 + 1, mode="live"), make_readings(P0 + 1))
        at = start_of(P0 + 1) + timedelta(seconds=3)
        store.mark_written(P0 + 1, at, latency_ms=48.0, heartbeat=7)
        live = store.decision(P0 + 1)
        assert (live.written, live.written_at, live.latency_ms, live.heartbeat) == (True, at, 48.0, 7)
        with pytest.raises(StoreError, match="marked written already"):
            store.mark_written(P0 + 1, at)
        with pytest.raises(StoreError, match="no decision"):
            store.mark_written(P0 + 5, at)
        with pytest.raises(StoreError, match="no decision"):
            store.set_latency(P0 + 5, 1.0)
        # a withheld decision: no setpoint, no proposal
        store.record(make_decision(P0 + 2, setpoint=None, proposed=None, source="none"), {})
        assert store.decision(P0 + 2).setpoint is None and store.measurements(P0 + 2) == {}
        assert store.last_decision().period == P0 + 2


def test_second_connection_sees_the_commit_at_once(location):
    with open_store(location) as writer, open_store(location) as reader:
        assert reader.decision(P0) is None
        writer.record(make_decision(P0), make_readings(P0))
        assert reader.decision(P0) is not None
        assert_readings_equal(reader.measurements(P0), make_readings(P0))


def test_reopen_rebuilds_everything(location):
    want = {}
    with open_store(location, site="s") as store:
        for p in (P0, P0 + 1, P0 + 2, P0 + 4, P0 + 5):
            want[p] = make_decision(p, latency_ms=float(p - P0))
            store.record(want[p], make_readings(p))
        store.mark_written(P0 + 4, start_of(P0 + 4), latency_ms=9.0, heartbeat=3)
        want[P0 + 4].written, want[P0 + 4].written_at, want[P0 + 4].latency_ms = True, start_of(P0 + 4), 9.0
        want[P0 + 4].heartbeat = 3
    with open_store(location) as store:
        assert store.site == "s"
        got = store.decisions()
        assert [d.period for d in got] == sorted(want)
        for d in got:
            assert_decisions_equal(d, want[d.period])
            assert_readings_equal(store.measurements(d.period), make_readings(d.period))
        assert store.last_decision().period == P0 + 5
        assert [d.period for d in store.decisions(P0 + 1, P0 + 5)] == [P0 + 1, P0 + 2, P0 + 4]
        assert [d.period for d in store.decisions(start=P0 + 2)] == [P0 + 2, P0 + 4, P0 + 5]
        assert [d.period for d in store.decisions(end=P0 + 1)] == [P0]
        # history for the observation: contiguous up to period - 1, stops at the gap (P0 + 3)
        assert [p for p, _ in store.observations_before(P0 + 6, 5)] == [P0 + 4, P0 + 5]
        assert [p for p, _ in store.observations_before(P0 + 3, 5)] == [P0, P0 + 1, P0 + 2]
        assert [p for p, _ in store.observations_before(P0 + 3, 2)] == [P0 + 1, P0 + 2]
        assert store.observations_before(P0 + 4, 5) == [] and store.observations_before(P0 + 3, 0) == []
        obs = dict(store.observations_before(P0 + 2, 1))[P0 + 1]
        assert obs["hour"] == float((P0 + 1) % 24) and math.isnan(obs["obs"][1])


def test_duplicate_decision_refused_and_nothing_written(location):
    with open_store(location) as store:
        first = make_decision(P0)
        store.record(first, make_readings(P0))
        other = {"outdoor_temp": Reading(11.0), "extra_signal": Reading(1.0)}
        with pytest.raises(DuplicateDecisionError, match=f"period {P0}"):
            store.record(make_decision(P0, setpoint=45.0, mode="live"), other)
        assert_decisions_equal(store.decision(P0), first)
        assert_readings_equal(store.measurements(P0), make_readings(P0))
        assert len(store.decisions()) == 1


@pytest.mark.parametrize("bad_value", ["abc", object()], ids=["text", "object"])
def test_exception_inside_record_leaves_no_partial_rows(location, bad_value):
    with open_store(location) as store:
        readings = make_readings(P0)
        readings["supply_temp"] = Reading(bad_value)  # the third signal: decision + two rows are in already
        with pytest.raises((ValueError, TypeError)):
            store.record(make_decision(P0), readings)
        assert store.decision(P0) is None and store.measurements(P0) == {} and store.last_decision() is None
        store.record(make_decision(P0), make_readings(P0))  # the period is still free
        assert_readings_equal(store.measurements(P0), make_readings(P0))


def test_invalid_decision_refused_before_writing(location):
    with open_store(location) as store:
        with pytest.raises(ValueError, match="timezone-aware"):
            store.record(make_decision(P0, decided_at=datetime(2021, 5, 4)), {})
        with pytest.raises(ValueError, match="period_start"):
            store.record(make_decision(P0, period_start=start_of(P0) + timedelta(minutes=1)), {})
        with pytest.raises(ValueError, match="mode"):
            store.record(make_decision(P0, mode="auto"), {})
        with pytest.raises(ValueError, match="source"):
            store.record(make_decision(P0, source="agent"), {})
        assert store.decisions() == []


class _DiesHalfway(Mapping):
    """Readings whose iteration kills the process after two rows (a crash inside ``record``)."""

    def __init__(self, readings):
        self._readings = readings

    def __getitem__(self, key):
        return self._readings[key]

    def __len__(self):
        return len(self._readings)

    def __iter__(self):
        for i, key in enumerate(self._readings):
            if i == 2:
                os._exit(3)
            yield key


_CRASH_SCRIPT = """
import sys
sys.path[:0] = [{root!r}, {tests!r}]
from test_deploy_store import P0, _DiesHalfway, make_decision, make_readings, open_store
store = open_store(({kind!r}, {where!r}))
store.record(make_decision(P0 - 1), make_readings(P0 - 1))
store.record(make_decision(P0), _DiesHalfway(make_readings(P0)))
"""


def test_process_killed_inside_record_leaves_no_partial_rows(location):
    kind, where = location
    script = _CRASH_SCRIPT.format(root=str(ROOT), tests=str(ROOT / "tests"), kind=kind, where=where)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 3, done.stderr
    with open_store(location) as store:
        assert [d.period for d in store.decisions()] == [P0 - 1]  # the committed one only
        assert store.measurements(P0) == {}
        assert_readings_equal(store.measurements(P0 - 1), make_readings(P0 - 1))


# --------------------------------------------------------------------------- export -> loader


def synthetic_hour(h: int) -> dict[str, float]:
    """The truth of hour h: current-hour weather, hour means of the water side, end-of-hour indoor."""
    k = h - P0
    return {
        "outdoor_temp": -8.0 + 0.25 * (k % 24),
        "ghi": max(0.0, 300.0 * math.sin(math.pi * ((k % 24) - 6) / 12)),
        "supply_temp": 38.0 + 0.1 * k,
        "return_temp": 29.0 + 0.05 * k,
        "mass_flow": 1.1 + 0.01 * (k % 5),
        "indoor_temp_1S": 20.0 + 0.02 * k,
        "indoor_temp_2N": 19.0 - 0.01 * k,
    }


def readings_at_decision(p: int) -> dict[str, Reading]:
    """What the controller reads at the start of hour p (module docstring of the store)."""
    now, before = synthetic_hour(p), synthetic_hour(p - 1)
    values = {s: now[s] for s in ("outdoor_temp", "ghi")}
    values |= {s: before[s] for s in measurement_signals(ROOMS) if s not in values}
    return {s: Reading(v, source_time=start_of(p)) for s, v in values.items()}


def test_export_measured_csv_loads_back_with_values_and_gap(location, tmp_path):
    from torchdh.surrogate.measured import SiteLocation, load_measured_csv

    with open_store(location) as store:
        for p in range(P0, P0 + 31):
            readings = readings_at_decision(p)
            if p == P0 + 12:  # no decision at all: rows 11 (its water side) and 12 (its weather) go
                continue
            if p == P0 + 20:  # an out-of-range supply (a spike): row 19 goes
                readings["supply_temp"] = Reading(180.0)
            if p == P0 + 25:  # the hour-24 flow mean marked bad: row 24 goes
                readings["mass_flow"] = Reading(readings["mass_flow"].value, good=False, status="Bad")
            store.record(make_decision(p), readings)
        path = store.export_measured_csv(tmp_path / "out" / "measured.csv", rooms=ROOMS, utc_offset_hours=8)
    lines = path.read_text().splitlines()
    assert lines[0] == "timestamp,outdoor_temp,ghi,supply_temp,mass_flow,return_temp,indoor_temp_1S,indoor_temp_2N"
    assert lines[1].startswith("2021-05-03T08:00+08:00,")  # P0 = 2021-05-03 00:00 UTC
    # rows: hours P0..P0+29 (hour P0+30 lacks its next period), without 11, 12, 19 and 24
    rows = [h for h in range(P0, P0 + 30) if h - P0 not in (11, 12, 19, 24)]
    assert len(lines) == 1 + len(rows)
    site = SiteLocation(latitude=39.8, longitude=116.47, elevation=32.0, utc_offset=8)
    data = load_measured_csv(path, site, n_rooms=2, min_segment_hours=4)
    assert data.room_names == ("1S", "2N")
    assert [len(s) for s in data.timestamps] == [11, 6, 4, 5]  # 0-10, 13-18, 20-23, 25-29
    starts = [P0, P0 + 13, P0 + 20, P0 + 25]
    for segment, stamps, first in zip(data.segments, data.timestamps, starts):
        assert stamps[0] == start_of(first)
        for i in range(len(stamps)):
            truth = synthetic_hour(first + i)
            for key in ("outdoor_temp", "ghi", "supply_temp", "return_temp", "mass_flow"):
                assert abs(float(segment[key][i]) - truth[key]) < 1e-3, (key, first + i)
            assert abs(float(segment["indoor_temp"][i, 0]) - truth["indoor_temp_1S"]) < 1e-3
            assert abs(float(segment["indoor_temp"][i, 1]) - truth["indoor_temp_2N"]) < 1e-3
            assert float(segment["hour_of_day"][i]) == (first + i + 8) % 24


def test_export_with_nothing_complete_is_an_error(tmp_path):
    with SQLiteStore(tmp_path / "s.sqlite") as store:
        store.record(make_decision(P0), readings_at_decision(P0))
        with pytest.raises(StoreError, match="nothing exported"):
            store.export_measured_csv(tmp_path / "x.csv", rooms=ROOMS)
    assert not (tmp_path / "x.csv").exists()
    with SQLiteStore(tmp_path / "m.sqlite", period_seconds=900) as store:
        with pytest.raises(StoreError, match="hourly"):
            store.export_measured_csv(tmp_path / "x.csv", rooms=ROOMS)


# --------------------------------------------------------------------------- SQLite specifics


def test_sqlite_is_wal_with_full_sync_and_visible_to_another_process(tmp_path):
    path = tmp_path / "d.sqlite"
    with SQLiteStore(path) as store:
        assert store._conn.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
        assert store._conn.execute("PRAGMA foreign_keys").fetchone()[0] == 1
        store.record(make_decision(P0), make_readings(P0))
        # another process, while this connection stays open: the commit is there
        script = (
            "import sqlite3, sys; c = sqlite3.connect(sys.argv[1]);"
            "print(c.execute('PRAGMA journal_mode').fetchone()[0],"
            " c.execute('SELECT setpoint FROM decisions WHERE period = ?', (int(sys.argv[2]),)).fetchone()[0],"
            " c.execute('SELECT count(*) FROM measurements').fetchone()[0])"
        )
        done = subprocess.run(
            [sys.executable, "-c", script, str(path), str(P0)], capture_output=True, text=True, timeout=30
        )
        assert done.returncode == 0, done.stderr
        assert done.stdout.split() == ["wal", str(make_decision(P0).setpoint), str(len(make_readings(P0)))]


def test_sqlite_refuses_foreign_newer_and_mismatched_files(tmp_path):
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is not a database, it is a text file of some length" * 40)
    with pytest.raises(StoreError, match="not a usable SQLite database"):
        SQLiteStore(junk)
    foreign = tmp_path / "foreign.sqlite"
    with sqlite3.connect(foreign) as conn:
        conn.execute("CREATE TABLE readings (t TEXT, v REAL)")
    with pytest.raises(StoreError, match="not a torchdh decision store"):
        SQLiteStore(foreign)
    path = tmp_path / "d.sqlite"
    SQLiteStore(path, site="plant-a").close()
    with pytest.raises(StoreError, match="period_seconds=3600.*period_seconds=900"):
        SQLiteStore(path, period_seconds=900)
    with pytest.raises(StoreError, match="belongs to site 'plant-a'"):
        SQLiteStore(path, site="plant-b")
    SQLiteStore(path).close()  # no site given: any site's store opens
    conn = sqlite3.connect(path)
    with conn:
        conn.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION + 1),))
    conn.close()
    with pytest.raises(StoreError, match="newer than this torchdh"):
        SQLiteStore(path)


def test_closed_store_says_so(tmp_path):
    store = SQLiteStore(tmp_path / "d.sqlite")
    store.close()
    store.close()
    with pytest.raises(StoreError, match="closed"):
        store.decision(P0)


# --------------------------------------------------------------------------- factory


def test_make_store_sqlite_and_postgres_config(tmp_path, monkeypatch):
    store = make_store({"kind": "sqlite", "path": str(tmp_path / "f.sqlite"), "site": "x"})
    assert isinstance(store, SQLiteStore) and store.site == "x" and store.period_seconds == 3600
    store.close()
    with pytest.raises(StoreError, match="unknown key"):
        make_store({"kind": "sqlite", "path": str(tmp_path / "f.sqlite"), "pth": 1})
    with pytest.raises(StoreError, match="path is required"):
        make_store({"kind": "sqlite"})
    with pytest.raises(StoreError, match="must be 'sqlite' or 'postgres'"):
        make_store({"kind": "mysql"})
    with pytest.raises(StoreError, match="url_env"):
        make_store({"kind": "postgres", "url": "postgresql://u:secret@h/db"})
    monkeypatch.delenv("TORCHDH_TEST_STORE_URL", raising=False)
    with pytest.raises(StoreError, match="TORCHDH_TEST_STORE_URL"):
        make_store({"kind": "postgres", "url_env": "TORCHDH_TEST_STORE_URL"})


def test_make_store_postgres_from_environment(monkeypatch, postgres_server):
    socket_dir = postgres_server
    url = f"host={socket_dir} port=5432 user=postgres dbname=postgres"
    monkeypatch.setenv("TORCHDH_TEST_STORE_URL", url)
    with make_store({"kind": "postgres", "url_env": "TORCHDH_TEST_STORE_URL", "site": "pg"}) as store:
        assert isinstance(store, PostgresStore)
        store.record(make_decision(P0), make_readings(P0))
        assert store.decision(P0).setpoint == make_decision(P0).setpoint


def test_a_store_another_process_creates_meanwhile_is_opened_not_refused(tmp_path, monkeypatch):
    """Two processes opening one new file: the one whose look found no tables and whose create then
    failed (the other's transaction won) checks the other's schema instead of raising (control.py
    and a reader, seen as ``table meta already exists`` in the kill-and-restart test under load)."""
    path = tmp_path / "decisions.sqlite"
    with SQLiteStore(path, period_seconds=3600, site="a") as first:
        first_created = first.created_at
    looks = {"n": 0}
    real = SQLiteStore._table_names

    def stale_first_looks(self):  # the look before the other's commit
        looks["n"] += 1
        return set() if looks["n"] <= 1 else real(self)

    monkeypatch.setattr(SQLiteStore, "_table_names", stale_first_looks)
    with SQLiteStore(path, period_seconds=3600) as second:
        assert second.site == "a" and second.created_at == first_created
    assert looks["n"] >= 2
    monkeypatch.setattr(SQLiteStore, "_table_names", real)
    with pytest.raises(StoreError, match="period_seconds=3600"):  # still checked like any existing store
        SQLiteStore(path, period_seconds=60)


# --------------------------------------------------------------------------- export: the loader's reading rules

_EXPORT_SITE = {"latitude": 39.8, "longitude": 116.47, "elevation": 32.0, "utc_offset": 8}


def _export_counts(caplog) -> dict[str, int]:
    """The counts of the export's log line: hours written, incomplete, out of range, swapped, frozen."""
    pattern = (
        r"exported (?P<written>\d+) hours to .* \((?P<incomplete>\d+) hours incomplete, (?P<out_of_range>\d+) "
        r"readings out of range skipped, (?P<return_above_supply>\d+) hours return above supply skipped, "
        r"(?P<frozen>\d+) frozen readings skipped in (?P<frozen_hours>\d+) hours\)"
    )
    (match,) = [m for r in caplog.records if (m := re.search(pattern, r.getMessage()))]
    return {k: int(v) for k, v in match.groupdict().items()}


def _export_and_load(store, path, caplog, rules=None):
    from torchdh.surrogate.measured import load_measured_csv

    given = {} if rules is None else {"rules": rules}
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="torchdh.deploy.store"):
        store.export_measured_csv(path, rooms=ROOMS, **given)
    return load_measured_csv(path, _EXPORT_SITE, n_rooms=2, min_segment_hours=1, **given), _export_counts(caplog)


def test_export_leaves_out_a_frozen_indoor_run_and_a_swapped_return(location, tmp_path, caplog):
    """A store where the 1S sensor stuck for 7 periods and supply/return were swapped for one (the loader
    refuses a whole file with either): the export leaves out the run from its 4th reading on and the
    swapped hour, and the loader accepts what it wrote."""
    stuck = 21.5  # never a synthetic 1S value (20 .. 20.6)
    with open_store(location) as store:
        for p in range(P0, P0 + 31):
            readings = readings_at_decision(p)
            if P0 + 5 <= p <= P0 + 11:  # the 1S sensor stuck: the indoor cells of rows 4 .. 10
                readings["indoor_temp_1S"] = Reading(stuck, source_time=start_of(p))
            if p == P0 + 20:  # supply and return swapped: row 19
                readings["supply_temp"], readings["return_temp"] = readings["return_temp"], readings["supply_temp"]
            store.record(make_decision(p), readings)
        data, counts = _export_and_load(store, tmp_path / "measured.csv", caplog)
    # rows 0 .. 29 (hour 30 lacks its next period): the run keeps rows 4 .. 6 (3 < 4 in a row), not 7 .. 10
    assert counts == {
        "written": 25, "incomplete": 1, "out_of_range": 0, "return_above_supply": 1, "frozen": 4, "frozen_hours": 4,
    }  # fmt: skip
    assert [len(s) for s in data.timestamps] == [7, 8, 10]  # 0-6, 11-18, 20-29
    for segment, stamps, first in zip(data.segments, data.timestamps, [P0, P0 + 11, P0 + 20]):
        assert stamps[0] == start_of(first)
        for i in range(len(stamps)):
            truth = synthetic_hour(first + i)
            want_1s = stuck if 4 <= first + i - P0 <= 6 else truth["indoor_temp_1S"]
            assert abs(float(segment["indoor_temp"][i, 0]) - want_1s) < 1e-3, first + i - P0
            for key in ("supply_temp", "return_temp", "outdoor_temp"):
                assert abs(float(segment[key][i]) - truth[key]) < 1e-3, (key, first + i - P0)
    lines = (tmp_path / "measured.csv").read_text().splitlines()
    assert sum(f",{stuck:.4f}," in line for line in lines) == 3


def test_export_counts_frozen_runs_as_the_loader_does_across_gaps_and_with_passed_rules(tmp_path, caplog):
    """The loader counts runs over the file's rows (a gap does not end one) on the values as written
    (4 decimals); an export with other thresholds leaves out what a loader with those refuses."""
    from torchdh.readings import ReadingRules
    from torchdh.surrogate.measured import MeasuredDataError, load_measured_csv

    with SQLiteStore(tmp_path / "s.sqlite") as store:
        for p in range(P0, P0 + 16):
            if p == P0 + 8:  # no decision: rows 7 and 8 go, rows 6 and 9 become neighbours in the file
                continue
            readings = readings_at_decision(p)
            if p in (P0 + 5, P0 + 6, P0 + 7, P0 + 10):  # equal as written: 20.3 and 20.30000004
                readings["indoor_temp_2N"] = Reading(20.3 + 4e-8 * (p % 2), source_time=start_of(p))
            store.record(make_decision(p), readings)
        data, counts = _export_and_load(store, tmp_path / "a.csv", caplog)
        # 13 complete rows (0-6, 9-14; hours 7 and 15 lack their next period); rows 4, 5, 6 and, after the
        # gap, 9 carry 20.3000: the fourth in a row, row 9, goes
        assert (counts["written"], counts["incomplete"], counts["frozen"], counts["frozen_hours"]) == (12, 2, 1, 1)
        assert [len(s) for s in data.timestamps] == [7, 5]  # rows 0-6, 10-14
        # frozen after 3 in a row, exported and loaded with those rules: rows 6 and 9 (3rd and 4th) go
        three = ReadingRules(frozen_periods=3)
        data, counts = _export_and_load(store, tmp_path / "b.csv", caplog, rules=three)
        assert (counts["written"], counts["frozen"], counts["frozen_hours"]) == (11, 2, 2)
        assert [len(s) for s in data.timestamps] == [6, 5]  # rows 0-5, 10-14
    # the default loader takes that file too; one refusing 2 equal readings in a row does not
    assert load_measured_csv(tmp_path / "b.csv", _EXPORT_SITE, n_rooms=2, min_segment_hours=1).hours == 11
    with pytest.raises(MeasuredDataError, match="rule frozen"):
        load_measured_csv(
            tmp_path / "b.csv", _EXPORT_SITE, n_rooms=2, min_segment_hours=1, rules=ReadingRules(frozen_periods=2)
        )


def test_export_repeats_the_frozen_rule_when_a_dropped_row_joins_two_runs(tmp_path, caplog):
    """Row 7 goes for the stuck 2N sensor; the outdoor readings of rows 5, 6 and 8, 9 are then 4 equal in a
    row in the file, so row 9 goes as well."""
    with SQLiteStore(tmp_path / "s.sqlite") as store:
        for p in range(P0, P0 + 14):
            readings = readings_at_decision(p)
            if p in (P0 + 5, P0 + 6, P0 + 8, P0 + 9):
                readings["outdoor_temp"] = Reading(-3.0, source_time=start_of(p))
            if P0 + 5 <= p <= P0 + 8:  # the indoor cells of rows 4 .. 7
                readings["indoor_temp_2N"] = Reading(18.0, source_time=start_of(p))
            store.record(make_decision(p), readings)
        data, counts = _export_and_load(store, tmp_path / "m.csv", caplog)
    assert (counts["written"], counts["frozen"], counts["frozen_hours"]) == (13 - 2, 2, 2)
    assert [len(s) for s in data.timestamps] == [7, 1, 3]  # rows 0-6, 8, 10-12
