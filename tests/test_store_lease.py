"""One controller per decision store (the lease), a damaged SQLite store refused, the substation on loopback.

The lease tests run on SQLite and PostgreSQL (the fixtures of tests/test_deploy_store.py; PostgreSQL
is skipped with the reason when its server cannot start).
"""

from __future__ import annotations

import logging
import os
import socket
import sqlite3
import subprocess
import sys
import time
from datetime import timedelta

import pytest
import test_deploy_store
from test_deploy_store import P0, ROOT, make_decision, make_readings, open_store, start_of

from torchdh.deploy.store import SQLiteStore, StoreError

HOST = socket.gethostname()
location = test_deploy_store.location  # the fixture (postgres_server: conftest)


def _lease_row(store) -> tuple:
    return store._fetchall("SELECT owner, host, pid, taken_over FROM lease WHERE id = 1")[0]


def test_a_second_controller_is_refused_while_the_lease_is_fresh(location):
    with open_store(location) as first, open_store(location) as second:
        first.record(make_decision(P0), make_readings(P0))
        holder = rf"is held by another controller: .* on host {HOST}, process {os.getpid()}, since .*heartbeat 0 s ago"
        with pytest.raises(StoreError, match=holder):
            second.record(make_decision(P0 + 1), make_readings(P0 + 1))
        with pytest.raises(StoreError, match="is held by another controller"):
            second.mark_written(P0, start_of(P0))  # the first's setpoint is not written twice
        assert second.decision(P0 + 1) is None and not second.decision(P0).written  # nothing written; reads work
        first.mark_written(P0, start_of(P0) + timedelta(seconds=2))
        first.record(make_decision(P0 + 1), make_readings(P0 + 1))
    with open_store(location) as third:  # closed: the lease was released, the next controller takes it
        third.record(make_decision(P0 + 2), make_readings(P0 + 2))
        assert [d.period for d in third.decisions()] == [P0, P0 + 1, P0 + 2] and _lease_row(third)[3] is None


def test_a_stale_lease_is_taken_over_and_its_old_holder_writes_nothing(location, caplog):
    with open_store(location) as first, open_store(location, lease_seconds=0.2) as second:
        first.record(make_decision(P0), make_readings(P0))
        time.sleep(0.3)
        with caplog.at_level(logging.WARNING, logger="torchdh.deploy.store"):
            second.record(make_decision(P0 + 1), make_readings(P0 + 1))
        assert "took over the controller lease of" in caplog.text and "no heartbeat for 0 s" in caplog.text
        assert "stale after 0.2 s" in _lease_row(second)[3]
        with pytest.raises(StoreError, match="this controller's lease was taken over .*nothing was written"):
            first.mark_written(P0, start_of(P0))
        with pytest.raises(StoreError, match="is held by another controller"):  # and it cannot take it back
            first.record(make_decision(P0 + 2), make_readings(P0 + 2))
        assert not second.decision(P0).written and second.decision(P0 + 2) is None


_DIES_HOLDING = """
import os, sys
sys.path[:0] = [{root!r}, {tests!r}]
from test_deploy_store import P0, make_decision, make_readings, open_store
store = open_store(({kind!r}, {where!r}))
store.record(make_decision(P0), make_readings(P0))
print(os.getpid(), flush=True)
os._exit(0)  # killed: the lease is never released
"""


def test_a_dead_controllers_lease_on_this_host_is_taken_over_at_once(location, caplog):
    kind, where = location
    script = _DIES_HOLDING.format(root=str(ROOT), tests=str(ROOT / "tests"), kind=kind, where=where)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    pid = int(done.stdout.split()[-1])
    with open_store(location) as restarted:  # default lease: two hours, yet no wait
        assert _lease_row(restarted)[2] == pid
        with caplog.at_level(logging.WARNING, logger="torchdh.deploy.store"):
            restarted.record(make_decision(P0 + 1), make_readings(P0 + 1))
        assert f"its process {pid} on this host has ended" in caplog.text
        owner, host, got_pid, taken_over = _lease_row(restarted)
        assert (host, got_pid) == (HOST, os.getpid()) and f"process {pid}" in taken_over


def _damage_pages(path) -> None:
    raw = bytearray(path.read_bytes())
    raw[-8 * 4096 : -4 * 4096] = os.urandom(4 * 4096)  # measurement pages: the header and meta still read fine
    path.write_bytes(bytes(raw))


def test_a_damaged_sqlite_page_is_refused_with_the_path_at_open_and_while_running(tmp_path):
    path = tmp_path / "decisions.sqlite"
    with SQLiteStore(path) as store:
        for p in range(P0, P0 + 300):
            store.record(make_decision(p), make_readings(p))
    refused = f"{path} is not a usable SQLite database .*point control.store.path at a new file"
    running = SQLiteStore(path)
    _damage_pages(path)
    with pytest.raises(StoreError, match=refused):
        SQLiteStore(path)
    with sqlite3.connect(path) as other:  # another connection's write: the running store rereads the pages
        other.execute("PRAGMA user_version = 1")
    with pytest.raises(StoreError, match=refused):
        for p in range(P0, P0 + 300):
            running.measurements(p)
    running.close()


def test_the_substation_warns_when_it_serves_beyond_loopback(caplog):
    from torchdh.deploy.opcua import SubstationServer, free_port
    from torchdh.deploy.substation import DEFAULT_ENDPOINT

    assert DEFAULT_ENDPOINT.startswith("opc.tcp://127.0.0.1:")
    with caplog.at_level(logging.WARNING, logger="torchdh.deploy.opcua"):
        SubstationServer(f"opc.tcp://127.0.0.1:{free_port()}/torchdh/", ["outdoor_temp"])
        assert "WITHOUT security" not in caplog.text
        SubstationServer(f"opc.tcp://0.0.0.0:{free_port()}/torchdh/", ["outdoor_temp"])
    assert "opc.tcp://0.0.0.0" in caplog.text and "WITHOUT security" in caplog.text
