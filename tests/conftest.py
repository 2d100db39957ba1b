"""Shared test set-up.

- One thread for small networks (measured faster on 2 cores).
- `postgres_server`: a temporary PostgreSQL server per test module (skipped without its binaries).
- Every test session gets its own artifact cache (``$TORCHDH_CACHE``), so tests never read
  or write a user's cached datasets and surrogates; tests in one session share it, so a
  small dataset is simulated once.
"""

import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)

if "TORCHDH_TEST_KEEP_CACHE" not in os.environ:
    os.environ["TORCHDH_CACHE"] = tempfile.mkdtemp(prefix="torchdh-test-cache-")


def _start_postgres() -> tuple[str, Path, list[str]]:
    """initdb + pg_ctl start in a temp dir as an unprivileged user; (socket dir, data dir, command prefix)."""
    initdb = shutil.which("initdb") or "/usr/local/bin/initdb"
    pg_ctl = shutil.which("pg_ctl") or "/usr/local/bin/pg_ctl"
    if not (os.path.exists(initdb) and os.path.exists(pg_ctl)):
        pytest.skip("PostgreSQL binaries (initdb, pg_ctl) not found")
    prefix: list[str] = []
    base = Path(tempfile.mkdtemp(prefix="torchdh-pg-"))
    if os.geteuid() == 0:  # initdb refuses root: run the server as 'nobody', in a folder it owns
        runuser = shutil.which("runuser")
        if runuser is None:
            shutil.rmtree(base)
            pytest.skip("running as root without runuser: cannot start PostgreSQL as an unprivileged user")
        try:
            shutil.chown(base, "nobody", "nogroup")
        except (LookupError, OSError) as err:
            shutil.rmtree(base)
            pytest.skip(f"cannot hand a folder to user nobody for PostgreSQL ({err})")
        prefix = [runuser, "-u", "nobody", "--"]
    data = base / "data"
    steps = [
        [*prefix, initdb, "-D", str(data), "-A", "trust", "-U", "postgres", "--no-sync"],
        [
            *prefix,
            pg_ctl,
            "-D",
            str(data),
            "-l",
            str(base / "log"),
            "-w",
            "-t",
            "30",
            "-o",
            f"-k {base} -c listen_addresses='' -p 5432",
            "start",
        ],
    ]
    for cmd in steps:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        if done.returncode != 0:
            log = (base / "log").read_text() if (base / "log").exists() else ""
            shutil.rmtree(base, ignore_errors=True)
            pytest.skip(f"PostgreSQL did not start ({Path(cmd[len(prefix)]).name}: {done.stderr[-300:]} {log[-300:]})")
    return str(base), data, [*prefix, pg_ctl]


@pytest.fixture(scope="module")
def postgres_server() -> Iterator[str]:
    """A temporary PostgreSQL server for this module; yields its socket directory."""
    pytest.importorskip("psycopg")
    socket_dir, data, pg_ctl = _start_postgres()
    try:
        yield socket_dir
    finally:
        subprocess.run([*pg_ctl, "-D", str(data), "-m", "fast", "-w", "stop"], capture_output=True, timeout=60)
        shutil.rmtree(socket_dir, ignore_errors=True)
