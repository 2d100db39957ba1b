"""The controller's decision store: every period's measurements and decision, durable and replayable.

**Periods.** ``p = floor(unix_seconds(period_start) / period_seconds)`` (3600 s by default, kept in ``meta``).
Decision ``p`` sees ``outdoor_temp`` and ``ghi`` of hour ``p``, the means of ``supply_temp``, ``return_temp``,
``mass_flow`` over hour ``p - 1`` and ``indoor_temp_<room>`` at its end; :meth:`~_SQLStore.export_measured_csv`
re-aligns them into hour rows.

**Schema** (version :data:`SCHEMA_VERSION`, one DDL for both backends): ``meta(key, value)`` (``schema_version``,
``period_seconds``, ``site``, ``created_at``); ``decisions``, one row per period with the fields of :class:`Decision`
(``rules``, ``observation`` as JSON, non-finite numbers null, read back NaN); ``measurements``, one row per
``(period, signal)``, NaN as NULL; ``lease``, created by the first write. Times are ISO 8601 UTC text, booleans 0/1.

**Durability.** :meth:`~_SQLStore.record` writes a period's measurements and decision in ONE transaction; a
second decision for a period is refused (:class:`DuplicateDecisionError`), nothing written. SQLite runs in WAL
mode with ``synchronous=FULL``; :class:`PostgresStore` keeps the same tables in PostgreSQL.

**One controller per store.** The first write takes the lease, each write renews its heartbeat in its transaction.
Another controller is refused while the lease is fresh; it is stale ``lease_seconds`` (default two periods) after its
last heartbeat, or at once when its process on this host has ended, and is then taken over (with a warning;
``taken_over`` names the old holder, who writes nothing more). :meth:`~_SQLStore.close` releases it; reads take none.
"""

from __future__ import annotations

import csv
import getpass
import io
import json
import logging
import math
import os
import socket
import sqlite3
import sys
import threading
import uuid
from collections.abc import Iterator, Mapping, Sequence
from contextlib import closing, contextmanager, nullcontext
from dataclasses import dataclass, field, fields
from datetime import UTC, datetime, timedelta, timezone
from pathlib import Path
from typing import Any

import numpy as np

from torchdh.deploy.clock import as_utc, period_start
from torchdh.deploy.signals import SCALAR_SIGNALS, Reading, indoor_signals
from torchdh.readings import DEFAULT_RULES, ReadingRules, same_value_runs
from torchdh.utils.io import atomic_write_text, to_plain

__all__ = [
    "SCHEMA_VERSION", "DuplicateDecisionError", "Decision", "PostgresStore", "SQLiteStore", "StoreError",
    "make_store",
]  # fmt: skip

log = logging.getLogger(__name__)

SCHEMA_VERSION = 1
MODES = ("shadow", "live")
SOURCES = ("policy", "fallback", "hold", "none")
#: Signals of an exported hour row taken from the row's own period, and from the next one.
_CURRENT_HOUR = ("outdoor_temp", "ghi")
_PAST_HOUR = ("supply_temp", "return_temp", "mass_flow")
#: How an exported CSV cell writes a reading (the rules are checked on the value as written).
_CSV_FORMAT = ".4f"


# One DDL for SQLite and PostgreSQL: these type names have the intended affinity in both.
_DDL = (
    "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
    f"""CREATE TABLE decisions (
        period BIGINT PRIMARY KEY, period_start TEXT NOT NULL, decided_at TEXT NOT NULL,
        mode TEXT NOT NULL CHECK (mode IN ({", ".join(f"'{m}'" for m in MODES)})),
        policy TEXT NOT NULL, proposed DOUBLE PRECISION, curve DOUBLE PRECISION, setpoint DOUBLE PRECISION,
        source TEXT NOT NULL CHECK (source IN ({", ".join(f"'{s}'" for s in SOURCES)})),
        rules TEXT NOT NULL, observation TEXT NOT NULL, latency_ms DOUBLE PRECISION, heartbeat BIGINT,
        written INTEGER NOT NULL CHECK (written IN (0, 1)), written_at TEXT
    )""",
    """CREATE TABLE measurements (
        period BIGINT NOT NULL REFERENCES decisions (period), signal TEXT NOT NULL, value DOUBLE PRECISION,
        good INTEGER NOT NULL CHECK (good IN (0, 1)), status TEXT NOT NULL, source_time TEXT,
        PRIMARY KEY (period, signal)
    )""",
)
_LEASE_DDL = """CREATE TABLE IF NOT EXISTS lease (
    id INTEGER PRIMARY KEY CHECK (id = 1), token TEXT NOT NULL, owner TEXT NOT NULL, host TEXT NOT NULL,
    pid BIGINT NOT NULL, taken_at TEXT NOT NULL, heartbeat_at TEXT NOT NULL, taken_over TEXT
)"""
_OUR_TABLES = ("meta", "decisions", "measurements")
_NOT_OURS = "not a torchdh decision store; point the store at a new file / database"


class StoreError(RuntimeError):
    """The store cannot be used as asked; the message says what was wrong and what to do."""


class DuplicateDecisionError(StoreError):
    """A decision for this period is recorded already (nothing was written)."""


@dataclass
class Decision:
    """One period's decision as the controller took it (times UTC aware, temperatures C).

    ``proposed`` is the policy's supply temperature (None when it failed or was not asked), ``curve`` the water curve's
    (the fallback), ``setpoint`` the shielded one (None: nothing decided, heartbeat withheld); ``source`` one of
    :data:`SOURCES`; ``rules`` the shield rules that fired, ``[{"rule", "reason"}]``; ``observation`` the raw
    observation the policy saw (JSON-able); ``latency_ms`` filled after the write; ``heartbeat`` the value written with
    the setpoint (live mode); ``written``/``written_at``: whether and when the setpoint reached the PLC.
    """

    period: int
    period_start: datetime
    decided_at: datetime
    mode: str
    policy: str
    proposed: float | None
    curve: float | None
    setpoint: float | None
    source: str
    rules: list[dict[str, str]] = field(default_factory=list)
    observation: dict[str, Any] = field(default_factory=dict)
    latency_ms: float | None = None
    heartbeat: int | None = None
    written: bool = False
    written_at: datetime | None = None


_DECISION_COLUMNS = tuple(f.name for f in fields(Decision))
_SELECT_DECISIONS = f"SELECT {', '.join(_DECISION_COLUMNS)} FROM decisions"
_INSERT_DECISION = (
    f"INSERT INTO decisions ({', '.join(_DECISION_COLUMNS)}) VALUES ({', '.join('?' * len(_DECISION_COLUMNS))})"
)
_INSERT_MEASUREMENT = (
    "INSERT INTO measurements (period, signal, value, good, status, source_time) VALUES (?, ?, ?, ?, ?, ?)"
)


def _utc_text(when: datetime | None, what: str) -> str | None:
    """ISO 8601 UTC text of a timezone-aware datetime (None passes through)."""
    return None if when is None else as_utc(when, what).isoformat()


def _from_utc_text(text: str | None) -> datetime | None:
    return None if text is None else datetime.fromisoformat(text).astimezone(UTC)


def _optional_float(value: float | None) -> float | None:
    """A finite float, or None for None / NaN / inf."""
    return None if value is None or not math.isfinite(float(value)) else float(value)


def _measurement_value(value: Any, signal: str) -> float | None:
    """A reading's value as stored: a float, NaN as NULL (TypeError / ValueError when not a number)."""
    if isinstance(value, (str, bytes)):
        raise ValueError(f"measurement {signal!r}: value {value!r} is not a number")
    number = float(value)
    return None if math.isnan(number) else number


def _json_safe(obj: Any) -> Any:
    """Non-finite floats -> None, tuples -> lists, recursively (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy arrays / scalars, torch tensors
        return _json_safe(obj.tolist())
    return obj


def _nan_for_null(obj: Any) -> Any:
    """Inverse of :func:`_json_safe` for the observation: None -> NaN, recursively."""
    if obj is None:
        return math.nan
    if isinstance(obj, dict):
        return {k: _nan_for_null(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_nan_for_null(v) for v in obj]
    return obj


def _process_ended(pid: int) -> bool:
    """Whether no process ``pid`` runs on this host."""
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # someone else's process
        return False
    return False


def _lease_owner() -> str:
    try:
        user = getpass.getuser()
    except (KeyError, OSError):  # no name for this uid (a container)
        user = f"uid {os.getuid()}"
    return f"{user}: {Path(sys.argv[0]).name or 'python'}"


def _offset_zone(hours: float) -> timezone:
    """The fixed-offset zone ``hours`` east of UTC (a whole number of minutes)."""
    minutes = round(float(hours) * 60)
    if abs(minutes - float(hours) * 60) > 1e-6 or abs(minutes) >= 24 * 60:
        raise ValueError(f"utc_offset_hours must be a whole number of minutes within +-24 h, got {hours!r}")
    return timezone(timedelta(minutes=minutes))


def _export_ranges(indoor: Sequence[str], rules: ReadingRules) -> dict[str, tuple[float, float]]:
    """The measured-data loader's accepted range of each exported signal, with ``rules``' thresholds."""
    from torchdh.surrogate.measured import GHI_NIGHT_TOLERANCE, column_ranges

    ranges = {name: (lo, hi) for name, (_, lo, hi) in column_ranges(rules, indoor).items()}
    lo, hi = ranges["ghi"]
    if lo <= 0.0:  # the loader sets a night offset [-tolerance, 0) to 0 before it checks the range
        ranges["ghi"] = (min(lo, -GHI_NIGHT_TOLERANCE), hi)
    return ranges


@dataclass
class _ExportCounts:
    """What an export left out: hours without a complete row, readings / hours dropped by the reading rules."""

    incomplete: int = 0  # hours with a missing, bad or out-of-range reading of their row
    return_above_supply: int = 0  # hours (rows) whose return exceeds the supply by more than the tolerance
    frozen: int = 0  # readings of a frozen run, from the reading where the run reaches the frozen length
    frozen_hours: int = 0  # the rows those readings took with them


def _apply_reading_rules(
    rows: dict[int, dict[str, float]], rules: ReadingRules, counts: _ExportCounts
) -> dict[int, dict[str, float]]:
    """The rows the loader accepts under the rules beyond the ranges (:mod:`torchdh.readings`); the rest counted.

    ``return_above_supply`` drops its hours. ``frozen`` is counted as the loader counts it, over the file's
    rows in order (across gaps, on the written values): each reading whose run of equal values reaches
    ``frozen_periods`` drops its row, which can join other runs, so it repeats until no run reaches it.
    """
    hours = np.array(sorted(rows), dtype=np.int64)
    if not len(hours):
        return {}
    signals = list(rows[int(hours[0])])
    table = {s: np.array([rows[int(h)][s] for h in hours], dtype=np.float64) for s in signals}
    table["ghi"] = np.maximum(table["ghi"], 0.0)  # the loader reads a GHI night offset (negative) as 0
    swapped = rules.return_above_supply(table["return_temp"], table["supply_temp"])
    counts.return_above_supply += int(swapped.sum())
    keep = ~swapped
    watched = [s for s in signals if rules.watches_frozen(s)]
    while True:
        kept = np.flatnonzero(keep)
        hit = np.zeros(len(kept), dtype=bool)
        for signal in watched:
            frozen = rules.frozen(signal, same_value_runs(table[signal][kept]))
            counts.frozen += int(frozen.sum())
            hit |= frozen
        if not hit.any():
            break
        counts.frozen_hours += int(hit.sum())
        keep[kept[hit]] = False
    return {int(h): rows[int(h)] for h in hours[keep]}


def _measured_csv(
    usable: Mapping[int, Mapping[str, float]], indoor: Sequence[str], zone: timezone, rules: ReadingRules
) -> tuple[str, int, _ExportCounts]:
    """(CSV text, hours written, what was left out) of the complete hour rows of ``usable`` (period -> readings)
    that the loader accepts under ``rules``."""
    columns = ["timestamp", "outdoor_temp", "ghi", "supply_temp", "mass_flow", "return_temp", *indoor]
    later = (*_PAST_HOUR, *indoor)
    complete: dict[int, dict[str, float]] = {}  # hour -> its row, for the hours with every reading
    for hour in sorted(usable):
        now, after = usable[hour], usable.get(hour + 1, {})
        if all(s in now for s in _CURRENT_HOUR) and all(s in after for s in later):
            complete[hour] = {**{s: now[s] for s in _CURRENT_HOUR}, **{s: after[s] for s in later}}
    counts = _ExportCounts(incomplete=len(usable) - len(complete))
    rows = _apply_reading_rules(complete, rules, counts)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for hour, values in rows.items():
        stamp = datetime.fromtimestamp(hour * 3600, zone).isoformat(timespec="minutes")
        writer.writerow([stamp, *(f"{values[c]:{_CSV_FORMAT}}" for c in columns[1:])])
    return buffer.getvalue(), len(rows), counts


class _SQLStore:
    """The store's logic over a DB-API connection ``_conn``.

    A backend supplies ``_transaction()`` (a cursor in one transaction) and ``_table_names()``, and may
    wrap every statement in ``_guard()``. SQL is written with ``?``; ``_placeholder`` is the backend's.
    """

    _placeholder = "?"
    _integrity_errors: tuple[type[BaseException], ...] = ()
    _location: str = ""

    def __init__(self, *, period_seconds: int, site: str, lease_seconds: float | None = None) -> None:
        if int(period_seconds) != period_seconds or period_seconds <= 0:
            raise ValueError(f"period_seconds must be a positive whole number of seconds, got {period_seconds!r}")
        self.period_seconds = int(period_seconds)
        self.site = str(site)
        self.lease_seconds = 2.0 * self.period_seconds if lease_seconds is None else float(lease_seconds)
        if not self.lease_seconds > 0:
            raise ValueError(f"lease_seconds must be > 0 (s), got {lease_seconds!r}")
        self._lock = threading.RLock()
        self._token = uuid.uuid4().hex
        self._leased = False
        self._conn: Any = None

    def _guard(self) -> Any:
        return nullcontext()

    def _after_create(self, cur: Any) -> None:
        """Extra DDL of a backend, in the creating transaction."""

    def _connection(self) -> Any:
        if self._conn is None:
            raise StoreError(f"{self._location}: the store is closed")
        return self._conn

    def _execute(self, cur: Any, sql: str, params: Sequence[Any] = ()) -> None:
        cur.execute(sql if self._placeholder == "?" else sql.replace("?", self._placeholder), tuple(params))

    def _fetchall(self, sql: str, params: Sequence[Any] = ()) -> list[tuple]:
        with self._lock, self._guard(), closing(self._connection().cursor()) as cur:
            self._execute(cur, sql, params)
            return cur.fetchall()

    def close(self) -> None:
        """Release the lease and close the connection (idempotent)."""
        if self._conn is not None:
            self._release_lease()
            self._conn.close()
            self._conn = None

    def _open_schema(self) -> None:
        """Create the schema in an empty database, or check the one found (version, period, site)."""
        tables = self._table_names()
        if not tables:
            try:
                self._create_schema()
                return
            except Exception:
                # another process created the schema between our look and our (rolled back) transaction:
                # check theirs like any existing store; anything else is a real error
                tables = self._table_names()
                if not tables:
                    raise
        if "meta" not in tables:
            raise StoreError(f"{self._location} has tables {sorted(tables)} but no 'meta' table: {_NOT_OURS}")
        meta = dict(self._fetchall("SELECT key, value FROM meta"))
        if "schema_version" not in meta or "period_seconds" not in meta:
            raise StoreError(f"{self._location}: the 'meta' table lacks schema_version / period_seconds: {_NOT_OURS}")
        version = int(meta["schema_version"])
        if version > SCHEMA_VERSION:
            raise StoreError(
                f"{self._location} has schema version {version}, newer than this torchdh's {SCHEMA_VERSION}: "
                "upgrade torchdh to read it"
            )
        if version != SCHEMA_VERSION:
            raise StoreError(
                f"{self._location} has schema version {version}, this torchdh reads only {SCHEMA_VERSION} and "
                "has no migration for it: export it with the torchdh that wrote it and start a new store"
            )
        missing = set(_OUR_TABLES) - tables
        if missing:
            raise StoreError(f"{self._location} lacks the tables {sorted(missing)}: a damaged store; start a new one")
        stored_period = int(meta["period_seconds"])
        if stored_period != self.period_seconds:
            raise StoreError(
                f"{self._location} was created with period_seconds={stored_period}, the controller runs "
                f"period_seconds={self.period_seconds}: run with the store's period or use a new store"
            )
        stored_site = meta.get("site", "")
        if self.site and stored_site and stored_site != self.site:
            raise StoreError(
                f"{self._location} belongs to site {stored_site!r}, not {self.site!r}: "
                "point the store at this site's file / database"
            )
        self.site = self.site or stored_site
        self.created_at = _from_utc_text(meta.get("created_at"))

    def _create_schema(self) -> None:
        now = datetime.now(UTC)
        meta = {
            "schema_version": str(SCHEMA_VERSION),
            "period_seconds": str(self.period_seconds),
            "site": self.site,
            "created_at": _utc_text(now, "created_at"),
        }
        with self._transaction() as cur:
            for statement in _DDL:
                self._execute(cur, statement)
            for item in meta.items():
                self._execute(cur, "INSERT INTO meta (key, value) VALUES (?, ?)", item)
            self._after_create(cur)
        self.created_at = now

    def period_start(self, period: int) -> datetime:
        """Start of ``period`` (UTC)."""
        return period_start(int(period), self.period_seconds)

    def _decision_row(self, d: Decision) -> tuple:
        if d.mode not in MODES:
            raise ValueError(f"decision mode must be one of {MODES}, got {d.mode!r}")
        if d.source not in SOURCES:
            raise ValueError(f"decision source must be one of {SOURCES}, got {d.source!r}")
        start = _utc_text(d.period_start, "period_start")
        if d.period_start != self.period_start(d.period):
            raise ValueError(
                f"decision period {d.period} starts at {self.period_start(d.period).isoformat()}, "
                f"its period_start is {start} (period_seconds={self.period_seconds}): "
                "set period_start = store.period_start(period)"
            )
        rules = [{"rule": str(r["rule"]), "reason": str(r["reason"])} for r in d.rules]
        return (  # in _DECISION_COLUMNS order
            int(d.period), start, _utc_text(d.decided_at, "decided_at"), d.mode, str(d.policy),
            _optional_float(d.proposed), _optional_float(d.curve), _optional_float(d.setpoint), d.source,
            json.dumps(rules), json.dumps(_json_safe(dict(d.observation)), allow_nan=False),
            _optional_float(d.latency_ms), None if d.heartbeat is None else int(d.heartbeat),
            int(bool(d.written)), _utc_text(d.written_at, "written_at"),
        )  # fmt: skip

    @staticmethod
    def _decision_from_row(row: Sequence[Any]) -> Decision:
        r = dict(zip(_DECISION_COLUMNS, row))
        for key in ("period_start", "decided_at", "written_at"):
            r[key] = _from_utc_text(r[key])
        r["period"], r["written"] = int(r["period"]), bool(r["written"])
        r["rules"], r["observation"] = json.loads(r["rules"]), _nan_for_null(json.loads(r["observation"]))
        r["heartbeat"] = None if r["heartbeat"] is None else int(r["heartbeat"])
        return Decision(**r)

    def _lease(self, cur: Any, now: datetime) -> tuple[str | None, str, str | None]:
        """(token, holder in words, why it is stale or None while fresh); (None, "nobody", None) when free."""
        self._execute(cur, "SELECT token, owner, host, pid, taken_at, heartbeat_at FROM lease WHERE id = 1")
        row = cur.fetchone()
        if row is None:
            return None, "nobody", None
        token, owner, host, pid, taken_at, heartbeat_at = row
        age = (now - _from_utc_text(heartbeat_at)).total_seconds()
        holder = f"{owner} on host {host}, process {pid}, since {taken_at}, last heartbeat {age:.0f} s ago"
        stale = None
        if age > self.lease_seconds:
            stale = f"no heartbeat for {age:.0f} s (stale after {self.lease_seconds:g} s)"
        elif host == socket.gethostname() and int(pid) != os.getpid() and _process_ended(int(pid)):
            stale = f"its process {pid} on this host has ended"
        return token, holder, stale

    def take_lease(self) -> None:
        """Take the store's controller lease (module docstring); the first write takes it when not held.
        StoreError when another controller holds a fresh lease (the message names it)."""
        now = datetime.now(UTC)
        stamp = _utc_text(now, "now")
        me = (self._token, _lease_owner(), socket.gethostname(), os.getpid(), stamp, stamp)
        with self._lock, self._transaction() as cur:
            self._execute(cur, _LEASE_DDL)
            token, holder, stale = self._lease(cur, now)
            if token == self._token:
                self._leased = True
                return
            taken_over = None if token is None else f"{holder}: {stale}"
            if token is None:
                self._execute(
                    cur,
                    "INSERT INTO lease (id, token, owner, host, pid, taken_at, heartbeat_at) "
                    "VALUES (1, ?, ?, ?, ?, ?, ?) ON CONFLICT (id) DO NOTHING",
                    me,
                )
            elif stale is None:
                raise StoreError(
                    f"{self._location} is held by another controller: {holder}. One controller per store: "
                    f"stop that one first (its lease goes stale {self.lease_seconds:g} s after its last "
                    "heartbeat, at once when its process on this host ends), or point control.store at "
                    "another store"
                )
            else:
                self._execute(
                    cur,
                    "UPDATE lease SET token = ?, owner = ?, host = ?, pid = ?, taken_at = ?, heartbeat_at = ?, "
                    "taken_over = ? WHERE id = 1 AND token = ?",
                    (*me, taken_over, token),
                )
            if cur.rowcount != 1:  # another controller took it between our read and our write
                raise StoreError(
                    f"{self._location}: another controller took the store's lease at the same moment "
                    f"({self._lease(cur, now)[1]}); stop one of them"
                )
        self._leased = True
        if taken_over is not None:
            log.warning("%s: took over the controller lease of %s", self._location, taken_over)

    @contextmanager
    def _write(self) -> Iterator[Any]:
        """A write transaction under this store's lease: taken first when not held, its heartbeat renewed
        (and checked: a lease taken over refuses the write) inside the transaction."""
        with self._lock:
            if not self._leased:
                self.take_lease()
            with self._transaction() as cur:
                now = datetime.now(UTC)
                beat = (now.isoformat(), self._token)
                self._execute(cur, "UPDATE lease SET heartbeat_at = ? WHERE id = 1 AND token = ?", beat)
                if cur.rowcount != 1:
                    self._leased = False
                    raise StoreError(
                        f"{self._location}: this controller's lease was taken over (the holder now: "
                        f"{self._lease(cur, now)[1]}); nothing was written. Stop this controller: another one "
                        "runs the site"
                    )
                yield cur

    def _release_lease(self) -> None:
        """Give the lease back (at :meth:`close`); one that cannot be released goes stale by itself."""
        if not self._leased:
            return
        self._leased = False
        try:
            with self._transaction() as cur:
                self._execute(cur, "DELETE FROM lease WHERE id = 1 AND token = ?", (self._token,))
        except Exception as err:  # closing must not fail: the lease goes stale instead
            log.warning("%s: the controller lease was not released (%s); it goes stale by itself", self._location, err)

    def record(self, decision: Decision, measurements: Mapping[str, Reading]) -> None:
        """Store the period's measurements and its decision in one transaction.

        Raises:
            DuplicateDecisionError: the period has a decision already (nothing is written).
            StoreError: another controller holds the store's lease (nothing is written).
            ValueError / TypeError: a field or a measurement value that cannot be stored (nothing is written).
        """
        row = self._decision_row(decision)
        try:
            with self._write() as cur:
                self._execute(cur, "SELECT 1 FROM decisions WHERE period = ?", (decision.period,))
                if cur.fetchone() is not None:
                    raise DuplicateDecisionError(self._duplicate_message(decision.period))
                self._execute(cur, _INSERT_DECISION, row)
                for signal, reading in measurements.items():
                    value = _measurement_value(reading.value, str(signal))
                    stamp = _utc_text(reading.source_time, f"source_time of {signal!r}")
                    measured = (decision.period, str(signal), value, int(bool(reading.good)), str(reading.status))
                    self._execute(cur, _INSERT_MEASUREMENT, (*measured, stamp))
        except self._integrity_errors as err:  # a second writer recorded the period meanwhile
            if self.decision(decision.period) is not None:
                raise DuplicateDecisionError(self._duplicate_message(decision.period)) from err
            raise

    def _duplicate_message(self, period: int) -> str:
        return (
            f"{self._location}: period {period} ({_utc_text(self.period_start(period), 'start')}) has a decision "
            "already; a restarted controller must resume at the next undecided period"
        )

    def _update_decision(self, period: int, assignments: Mapping[str, Any], *, require_unwritten: bool) -> None:
        with self._write() as cur:
            self._execute(cur, "SELECT written, written_at FROM decisions WHERE period = ?", (int(period),))
            found = cur.fetchone()
            if found is None:
                raise StoreError(f"{self._location}: period {period} has no decision; record it first")
            if require_unwritten and found[0]:
                raise StoreError(
                    f"{self._location}: period {period} was marked written already (at {found[1]}); "
                    "a setpoint is written at most once per period"
                )
            columns = ", ".join(f"{name} = ?" for name in assignments)
            self._execute(cur, f"UPDATE decisions SET {columns} WHERE period = ?", (*assignments.values(), int(period)))

    def mark_written(
        self, period: int, written_at: datetime, latency_ms: float | None = None, heartbeat: int | None = None
    ) -> None:
        """Record that the period's setpoint was written at ``written_at`` (UTC aware), with latency (ms) and heartbeat.
        StoreError when the period has no decision, or was marked written already."""
        assignments: dict[str, Any] = {"written": 1, "written_at": _utc_text(written_at, "written_at")}
        if latency_ms is not None:
            assignments["latency_ms"] = _optional_float(latency_ms)
        if heartbeat is not None:
            assignments["heartbeat"] = int(heartbeat)
        self._update_decision(period, assignments, require_unwritten=True)

    def set_latency(self, period: int, latency_ms: float) -> None:
        """Record the decision's latency (ms) without a write (shadow mode, or a withheld heartbeat); StoreError when
        the period has no decision."""
        self._update_decision(period, {"latency_ms": _optional_float(latency_ms)}, require_unwritten=False)

    def decision(self, period: int) -> Decision | None:
        """The decision of ``period``, or None."""
        return next(iter(self.decisions(period, int(period) + 1)), None)

    def last_decision(self) -> Decision | None:
        """The decision of the latest recorded period, or None for an empty store."""
        rows = self._fetchall(f"{_SELECT_DECISIONS} ORDER BY period DESC LIMIT 1")
        return self._decision_from_row(rows[0]) if rows else None

    def last_heartbeat(self) -> int | None:
        """The heartbeat of the latest decision that carries one (a live decision), or None."""
        rows = self._fetchall(
            "SELECT heartbeat FROM decisions WHERE heartbeat IS NOT NULL ORDER BY period DESC LIMIT 1"
        )
        return int(rows[0][0]) if rows else None

    def decisions(self, start: int | None = None, end: int | None = None) -> list[Decision]:
        """The decisions of the periods ``start <= period < end`` (either bound optional), ascending."""
        bounds = {test: int(v) for test, v in {"period >= ?": start, "period < ?": end}.items() if v is not None}
        clause = f" WHERE {' AND '.join(bounds)}" if bounds else ""
        rows = self._fetchall(f"{_SELECT_DECISIONS}{clause} ORDER BY period", list(bounds.values()))
        return [self._decision_from_row(r) for r in rows]

    def measurements(self, period: int) -> dict[str, Reading]:
        """The readings stored for ``period``: the scalar signals first (in SCALAR_SIGNALS order), then by name."""
        rows = self._fetchall(
            "SELECT signal, value, good, status, source_time FROM measurements WHERE period = ?", (int(period),)
        )
        order = {name: i for i, name in enumerate(SCALAR_SIGNALS)}
        rows.sort(key=lambda r: (order.get(r[0], len(order)), r[0]))
        return {
            signal: Reading(math.nan if value is None else float(value), bool(good), _from_utc_text(when), status)
            for signal, value, good, status, when in rows
        }

    def observations_before(self, period: int, count: int) -> list[tuple[int, dict]]:
        """The stored observations of up to ``count`` periods ending at ``period - 1``, oldest first.

        Going back from ``period - 1`` it stops at the first period without a decision, so the result
        is contiguous and ends at ``period - 1`` (empty when ``period - 1`` has none).
        """
        if count <= 0:
            return []
        rows = self._fetchall(
            "SELECT period, observation FROM decisions WHERE period >= ? AND period < ? ORDER BY period DESC",
            (int(period) - int(count), int(period)),
        )
        out: list[tuple[int, dict]] = []
        for p, text in rows:  # newest first: stop at the first gap
            if p != int(period) - 1 - len(out):
                break
            out.append((int(p), _nan_for_null(json.loads(text))))
        return out[::-1]

    def export_measured_csv(
        self, path: str | os.PathLike, *, rooms: Sequence[str], utc_offset_hours: float = 8.0,
        rules: ReadingRules = DEFAULT_RULES,
    ) -> Path:  # fmt: skip
        """Write the stored measurements as a measured-data CSV (docs/measured-data.md), atomically; the path.

        Hour ``h``'s row (local start of hour h, ``utc_offset_hours`` east of UTC) takes ``outdoor_temp``, ``ghi``
        from period ``h`` and ``supply_temp``, ``return_temp``, ``mass_flow``, ``indoor_temp_<room>`` from
        ``h + 1``. It is written only when each reading exists, is good, finite, inside the loader's range, and
        the loader's reading rules (thresholds of ``rules``: those the file will be loaded with) accept it:
        hours with the return above the supply, and each hour with a reading of a frozen run, are left out
        (as the loader counts them). Other hours become gaps; the counts left out are logged.

        Raises:
            StoreError: the store's periods are not hours, or no hour has a complete row.
        """
        if self.period_seconds != 3600:
            raise StoreError(
                f"{self._location}: the measured-data CSV is hourly, this store's periods are "
                f"{self.period_seconds} s; export from an hourly store"
            )
        rooms = [str(r) for r in rooms]
        if not rooms:
            raise ValueError("export_measured_csv needs the rooms (the indoor_temp_<room> columns), got none")
        indoor = indoor_signals(rooms)
        wanted = (*_CURRENT_HOUR, *_PAST_HOUR, *indoor)
        usable, out_of_range = self._usable_readings(wanted, _export_ranges(indoor, rules))
        text, written, left_out = _measured_csv(usable, indoor, _offset_zone(utc_offset_hours), rules)
        if written == 0:
            raise StoreError(
                f"{self._location}: no hour has every reading needed for a measured-data row "
                f"({', '.join(wanted)}, good and finite, from two consecutive periods) that the loader's "
                f"reading rules accept ({left_out.return_above_supply} hours with the return above the supply, "
                f"{left_out.frozen} frozen readings left out); nothing exported"
            )
        log.info(
            "%s: exported %d hours to %s (%d hours incomplete, %d readings out of range skipped, "
            "%d hours return above supply skipped, %d frozen readings skipped in %d hours)",
            *(self._location, written, path, left_out.incomplete, out_of_range),
            *(left_out.return_above_supply, left_out.frozen, left_out.frozen_hours),
        )
        return atomic_write_text(path, text)

    def _usable_readings(
        self, wanted: Sequence[str], ranges: Mapping[str, tuple[float, float]]
    ) -> tuple[dict[int, dict[str, float]], int]:
        """Period -> signal -> value as written (what the loader reads back from the CSV cell) of the good,
        finite, in-range readings of ``wanted``; and how many were out of range."""
        marks = ", ".join("?" * len(wanted))
        rows = self._fetchall(
            f"SELECT period, signal, value, good FROM measurements WHERE signal IN ({marks}) ORDER BY period", wanted
        )
        usable: dict[int, dict[str, float]] = {}
        out_of_range = 0
        for period, signal, value, good in rows:
            if not good or value is None or not math.isfinite(value):
                continue
            written = float(f"{value:{_CSV_FORMAT}}")
            lo, hi = ranges[signal]
            if not lo <= written <= hi:  # as written: a flow of 1e-5 kg/s is a cell 0.0000, below the lowest
                out_of_range += 1
                continue
            usable.setdefault(int(period), {})[signal] = written
        return usable, out_of_range

    def __enter__(self) -> _SQLStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SQLiteStore(_SQLStore):
    """The decision store in one SQLite file ``path`` (WAL, ``synchronous=FULL``, foreign keys on), created
    with the schema when absent or empty.

    ``period_seconds`` (s) must match a file's stored value, ``site`` its stored name when both are given;
    ``lease_seconds``: how long (s) the controller lease stays fresh after its last write (default two periods).

    Raises:
        StoreError: the file is damaged or not a torchdh store, or has another schema version or period.
    """

    _integrity_errors = (sqlite3.IntegrityError,)

    def __init__(
        self, path: str | os.PathLike, *, period_seconds: int = 3600, site: str = "", lease_seconds: float | None = None
    ) -> None:
        super().__init__(period_seconds=period_seconds, site=site, lease_seconds=lease_seconds)
        self.path = Path(path)
        self._location = str(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            # isolation_level=None: no implicit transactions; _transaction() BEGINs and COMMITs
            self._conn = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False, timeout=30.0)
            mode = self._conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise StoreError(f"{self.path}: SQLite refused WAL journal mode (got {mode!r}); use a local disk")
            self._conn.execute("PRAGMA synchronous=FULL")
            self._conn.execute("PRAGMA foreign_keys=ON")
            problems = [r[0] for r in self._conn.execute("PRAGMA quick_check").fetchall()]
            if problems != ["ok"]:
                raise StoreError(self._damaged("; ".join(problems[:3])))
            self._open_schema()
        except sqlite3.DatabaseError as err:
            self.close()
            raise StoreError(self._damaged(err)) from err
        except BaseException:
            self.close()
            raise

    def _damaged(self, err: object) -> str:
        return (
            f"{self.path} is not a usable SQLite database ({err}): damaged, or not a store. Restore it from a "
            f"backup, or point control.store.path at a new file (`sqlite3 {self.path} .recover` salvages what "
            "is readable)"
        )

    @contextmanager
    def _guard(self) -> Iterator[None]:
        """A damaged page met after the open (SQLITE_CORRUPT, SQLITE_NOTADB) as a :class:`StoreError`."""
        try:
            yield
        except sqlite3.DatabaseError as err:
            if not str(getattr(err, "sqlite_errorname", "")).startswith(("SQLITE_CORRUPT", "SQLITE_NOTADB")):
                raise
            raise StoreError(self._damaged(err)) from err

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Cursor]:
        conn = self._connection()
        with self._lock, self._guard():
            cur = conn.cursor()
            cur.execute("BEGIN IMMEDIATE")
            try:
                yield cur
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")

    def _table_names(self) -> set[str]:
        """Every table of the file (a foreign one makes it no store of ours)."""
        return {r[0] for r in self._fetchall("SELECT name FROM sqlite_master WHERE type = 'table'")}


class PostgresStore(_SQLStore):
    """The decision store in the PostgreSQL database of ``url`` (a libpq connection string or URL, with its
    password: take it from the environment), via psycopg 3; tables, arguments and API as :class:`SQLiteStore`.
    With TimescaleDB available, ``measurements`` becomes a hypertable on ``period`` at creation.

    Raises:
        StoreError: no connection, or the database holds a foreign / other-version store.
    """

    _placeholder = "%s"

    def __init__(
        self, url: str, *, period_seconds: int = 3600, site: str = "", lease_seconds: float | None = None
    ) -> None:
        import psycopg

        super().__init__(period_seconds=period_seconds, site=site, lease_seconds=lease_seconds)
        self._psycopg = psycopg
        self._integrity_errors = (psycopg.errors.IntegrityError,)
        try:
            self._conn = psycopg.connect(url, autocommit=True)
        except psycopg.Error as err:
            raise StoreError(
                f"cannot connect to the PostgreSQL store ({type(err).__name__}: {err}); check the URL and the server"
            ) from err
        info = self._conn.info
        self._location = f"postgresql://{info.user}@{info.host}:{info.port}/{info.dbname}"
        try:
            self._open_schema()
        except BaseException:
            self.close()
            raise

    @contextmanager
    def _transaction(self) -> Iterator[Any]:
        conn = self._connection()
        with self._lock, conn.transaction(), conn.cursor() as cur:
            yield cur

    def _table_names(self) -> set[str]:
        """The store's own tables in the current schema (the database may hold others)."""
        rows = self._fetchall(
            "SELECT table_name FROM information_schema.tables WHERE table_schema = current_schema() "
            "AND table_name IN (?, ?, ?)",
            _OUR_TABLES,
        )
        return {r[0] for r in rows}

    def _after_create(self, cur: Any) -> None:
        self._execute(cur, "SELECT 1 FROM pg_available_extensions WHERE name = 'timescaledb'")
        if cur.fetchone() is None:
            return
        try:
            with self._connection().transaction():  # a savepoint: a refusal leaves the plain tables
                self._execute(cur, "CREATE EXTENSION IF NOT EXISTS timescaledb")
                # 744 periods (a month of hours) per chunk
                self._execute(cur, "SELECT create_hypertable('measurements', 'period', chunk_time_interval => 744)")
            log.info("%s: measurements is a TimescaleDB hypertable", self._location)
        except self._psycopg.Error as err:
            log.warning("%s: TimescaleDB is available but the hypertable failed (%s); plain table", self._location, err)


def make_store(cfg: Mapping[str, Any]) -> SQLiteStore | PostgresStore:
    """The store of a ``control.store`` config node.

    ``{kind: sqlite, path: FILE}`` or ``{kind: postgres, url_env: TORCHDH_STORE_URL}`` (the URL, with
    its password, is read from that environment variable, never from the config); both take optional
    ``period_seconds`` (3600), ``site`` ("") and ``lease_seconds`` (null: two periods).

    Raises:
        StoreError: an unknown kind or key, a URL in the config, or the URL variable unset.
    """
    cfg = dict(to_plain(cfg))
    kind = str(cfg.pop("kind", "sqlite"))
    common = {
        "period_seconds": int(cfg.pop("period_seconds", 3600)),
        "site": str(cfg.pop("site", "") or ""),
        "lease_seconds": cfg.pop("lease_seconds", None),  # checked by the store
    }
    if kind == "sqlite":
        allowed, where = "path", cfg.pop("path", None)
        if not where:
            raise StoreError("control.store.path is required for kind=sqlite (the SQLite file)")
    elif kind == "postgres":
        if "url" in cfg:
            raise StoreError(
                "control.store.url is not read: the URL carries the password; put it in an environment "
                "variable and name that in control.store.url_env (default TORCHDH_STORE_URL)"
            )
        allowed, env = "url_env", str(cfg.pop("url_env", "TORCHDH_STORE_URL"))
        where = os.environ.get(env)
        if not where:
            raise StoreError(f"control.store.kind=postgres: environment variable {env} (the database URL) is not set")
    else:
        raise StoreError(f"control.store.kind must be 'sqlite' or 'postgres', got {kind!r}")
    if cfg:
        raise StoreError(
            f"control.store: unknown key(s) {sorted(cfg)} for kind={kind}; allowed: "
            f"{sorted({allowed, 'kind', 'period_seconds', 'site', 'lease_seconds'})}"
        )
    return (SQLiteStore if kind == "sqlite" else PostgresStore)(where, **common)
