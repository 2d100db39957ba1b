"""Artifact helpers: config hashing, cache folders, atomic writes.

Every artifact (dataset, surrogate, fitted baselines, agents) is written under a temporary
name and renamed into place only when complete, so an interrupted job never leaves a
half-written artifact that a later run would mistake for a finished one.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import logging
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf

log = logging.getLogger(__name__)


def to_plain(cfg: Any) -> Any:
    """Resolve an OmegaConf node (or pass through plain data) into plain Python objects."""
    if isinstance(cfg, (DictConfig, ListConfig)):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg


def config_hash(*parts: Any, length: int = 12) -> str:
    """Stable short hash of (resolved) configs; the key of a cached artifact."""
    payload = json.dumps([to_plain(p) for p in parts], sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:length]


def file_digest(path: str | os.PathLike) -> str:
    """Short sha256 of a file's bytes: what a cache key holds for an input file (its path is not enough)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


def weather_identity(weather_cfg: Any) -> Any:
    """The ``weather`` group as a cache key holds it: with weather files (``weather=epw``) also the
    digest of each file that exists, so an edited file makes a new dataset, surrogate and baseline fit.
    Without files (synthetic weather) the group itself, unchanged."""
    plain = to_plain(weather_cfg)
    files = plain.get("files") if isinstance(plain, Mapping) else None
    if not files:
        return plain
    digests = {city: file_digest(path) for city, path in files.items() if path and Path(str(path)).is_file()}
    return {**plain, "file_sha256": digests}


@contextmanager
def cache_lock(final: Path, what: str) -> Iterator[None]:
    """One builder per cache entry ``final``: an exclusive lock beside it (``<name>.lock``); a second
    process asking for the same artifact waits for the first (saying so), then finds it built."""
    final.parent.mkdir(parents=True, exist_ok=True)
    with open(final.with_name(final.name + ".lock"), "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            log.warning("another process is building the %s %s; waiting for it", what, final.name)
            fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def cache_root(cfg_paths: Mapping[str, Any] | None = None) -> Path:
    """Folder that holds cached artifacts: ``$TORCHDH_CACHE`` or ``paths.cache_dir``."""
    env = os.environ.get("TORCHDH_CACHE")
    if env:
        root = Path(env)
    elif cfg_paths is not None and cfg_paths.get("cache_dir"):
        root = Path(str(cfg_paths["cache_dir"]))
    else:
        root = Path(".cache") / "torchdh"
    root = root.expanduser().resolve()
    root.mkdir(parents=True, exist_ok=True)
    return root


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=float) + "\n")


@contextmanager
def atomic_dir(final: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary sibling folder; rename it to ``final`` when the block succeeds.

    On an exception the temporary folder is removed and ``final`` is untouched.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.", suffix=".tmp"))
    try:
        yield tmp
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> Path:
    """``torch.save`` through a temporary file in the same folder and an atomic rename."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        torch.save(obj, tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
