"""Artifact helpers: config hashing, cache folders, atomic writes, manifests.

Every artifact is written under a temporary name and renamed into place only when complete. A cached one
also gets ``<name>.manifest`` (the size and sha256 of each file); :func:`verified_artifact` checks it on
every read and sets a mismatching artifact aside as ``<name>.damaged-<time>``, so the caller builds it again.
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
from datetime import datetime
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
    return _sha256(Path(path))[:16]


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
    configured = os.environ.get("TORCHDH_CACHE") or (cfg_paths or {}).get("cache_dir") or ".cache/torchdh"
    root = Path(str(configured)).expanduser().resolve()
    root.mkdir(parents=True, exist_ok=True)
    return root


@contextmanager
def _atomic_file(path: Path) -> Iterator[Path]:
    """Yield a temporary file beside ``path``, renamed to ``path`` when the block succeeds, removed otherwise."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike, text: str, *, manifest: bool = False) -> Path:
    """Write ``text`` to ``path`` through a temporary file and an atomic rename (``manifest``: with
    its manifest, written just before the rename)."""
    path = Path(path)
    with _atomic_file(path) as tmp:
        tmp.write_text(text)
        if manifest:
            _write_manifest(tmp, path)
    return path


def atomic_write_json(path: str | os.PathLike, obj: Any, *, manifest: bool = False) -> Path:
    """Write ``obj`` as indented JSON, atomically (``manifest``: as :func:`atomic_write_text`)."""
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=float) + "\n", manifest=manifest)


@contextmanager
def atomic_dir(final: str | os.PathLike, *, manifest: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling folder, renamed to ``final`` when the block succeeds (``manifest``: with its
    manifest), removed on an exception."""
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.", suffix=".tmp"))
    try:
        yield tmp
        if manifest:
            _write_manifest(tmp, final)
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def manifest_path(artifact: str | os.PathLike) -> Path:
    """Where the manifest of the cached folder or file ``artifact`` lies: ``<name>.manifest`` beside it."""
    artifact = Path(artifact)
    return artifact.with_name(artifact.name + ".manifest")


def _sha256(path: Path) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _files(artifact: Path, name: str) -> dict[str, Path]:
    """The files of a folder artifact by their path inside it, or a file artifact under ``name``."""
    if artifact.is_dir():
        return {p.relative_to(artifact).as_posix(): p for p in sorted(artifact.rglob("*")) if p.is_file()}
    return {name: artifact}


def _write_manifest(built: Path, final: Path) -> None:
    """Record the size and sha256 of the files of ``built`` (complete, to be renamed ``final``)."""
    files = {
        name: {"size": path.stat().st_size, "sha256": _sha256(path)} for name, path in _files(built, final.name).items()
    }
    atomic_write_json(manifest_path(final), {"files": files})


def manifest_problem(artifact: str | os.PathLike) -> str | None:
    """What is wrong with the cached folder or file ``artifact`` against its manifest, or None when its
    files are exactly those recorded, with their sizes and sha256 (sizes first: a truncated file costs no read)."""
    artifact = Path(artifact)
    manifest = manifest_path(artifact)
    try:
        entries = json.loads(manifest.read_text())["files"].items()
        recorded = {str(name): (int(entry["size"]), str(entry["sha256"])) for name, entry in entries}
    except FileNotFoundError:
        return f"it has no manifest {manifest} (written by an older torchdh, or its write was interrupted)"
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        return f"its manifest {manifest} is unreadable ({type(err).__name__}: {err})"
    files = _files(artifact, artifact.name)
    if set(files) != set(recorded):
        missing, extra = sorted(set(recorded) - set(files)), sorted(set(files) - set(recorded))
        return f"its files differ from its manifest {manifest}: missing {missing}, not recorded {extra}"
    for name, (size, _) in recorded.items():
        found = files[name].stat().st_size
        if found != size:
            return f"{files[name]} has {found} bytes, its manifest records {size}"
    for name, (_, digest) in recorded.items():
        if _sha256(files[name]) != digest:
            return f"{files[name]} does not match the sha256 its manifest records (changed since it was written)"
    return None


def verified_artifact(artifact: str | os.PathLike, what: str) -> bool:
    """Whether the cached folder or file ``artifact`` (a ``what``: "dataset", ...) is there and matches its
    manifest; one that does not is set aside as ``<name>.damaged-<time>`` with a warning (False: build it again)."""
    artifact = Path(artifact)
    if not artifact.exists():
        return False
    problem = manifest_problem(artifact)
    if problem is None:
        return True
    aside = artifact.with_name(f"{artifact.name}.damaged-{datetime.now().strftime('%Y%m%dT%H%M%S%f')}")
    try:
        os.replace(artifact, aside)
    except FileNotFoundError:  # another run set it aside first
        return False
    if manifest_path(artifact).exists():
        os.replace(manifest_path(artifact), manifest_path(aside))
    log.warning("the cached %s %s is not used: %s; set aside as %s, building it again", what, artifact, problem, aside)
    return False


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> Path:
    """``torch.save`` through a temporary file in the same folder and an atomic rename."""
    import torch

    path = Path(path)
    with _atomic_file(path) as tmp:
        torch.save(obj, tmp)
    return path


def load_torch_file(path: str | os.PathLike, what: str, remedy: str, *, weights_only: bool = False) -> Any:
    """``torch.load`` of ``path`` onto the CPU; a damaged file (truncated, empty, not a torch file) raises a
    ``ValueError`` naming ``what`` it is, the path, the library's error and ``remedy`` (what to do)."""
    import torch

    try:
        obj = torch.load(path, map_location="cpu", weights_only=weights_only)
    except Exception as err:
        raise ValueError(
            f"cannot read the {what} {path} ({type(err).__name__}: {str(err)[:300]}): it is damaged or not a torchdh "
            f"file; {remedy}"
        ) from err
    if not isinstance(obj, dict):
        raise ValueError(f"the {what} {path} holds a {type(obj).__name__}, not a torchdh file's mapping; {remedy}")
    return obj


def nonfinite_tensors(tree: Any, prefix: str = "") -> list[str]:
    """The names (dotted paths) of the floating-point tensors in a nested mapping (a state dict) that hold a NaN
    or an infinity; empty when every one is finite."""
    import torch

    if isinstance(tree, torch.Tensor):
        return [prefix or "tensor"] if tree.is_floating_point() and not bool(torch.isfinite(tree).all()) else []
    if isinstance(tree, Mapping):
        return [name for k, v in tree.items() for name in nonfinite_tensors(v, f"{prefix}.{k}" if prefix else str(k))]
    return []
