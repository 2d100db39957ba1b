"""Time the cache's check of what it reads: each cached artifact's manifest check (sizes, then sha256 of
every file) against reading the same bytes, warm in the page cache.

    python benchmarks/bench_cache_check.py [--cache DIR] [--repeats 5] [--json FILE]

DIR defaults to the cache the apps use (``TORCHDH_CACHE`` or ``outputs/cache``). Per artifact (datasets,
surrogates, controller fits): its size, the median ms of ``manifest_problem`` (what every read runs) and of
reading its files' bytes once, and their ratio (what the check costs against the least a load does).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from torchdh.utils.io import cache_root, manifest_problem


def cached_artifacts(root: Path) -> list[Path]:
    """The artifacts under ``root`` that have a manifest (datasets, surrogates, fits), sorted."""
    return sorted(p.with_name(p.name.removesuffix(".manifest")) for p in root.rglob("*.manifest"))


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(1000.0 * (time.perf_counter() - t0))
    return statistics.median(times)


def _read_bytes(artifact: Path) -> int:
    files = [p for p in artifact.rglob("*") if p.is_file()] if artifact.is_dir() else [artifact]
    return sum(len(p.read_bytes()) for p in files)


def measure(artifact: Path, repeats: int) -> dict[str, float | str]:
    """Size (MB), check and read times (ms, medians of ``repeats`` after one warm-up) of one artifact."""
    problem = manifest_problem(artifact)
    if problem is not None:
        raise SystemExit(f"{artifact}: {problem}; the benchmark times intact artifacts only")
    size_mb = _read_bytes(artifact) / 1e6  # also warms the page cache
    check_ms = _median_ms(lambda: manifest_problem(artifact), repeats)
    read_ms = _median_ms(lambda: _read_bytes(artifact), repeats)
    return {
        "artifact": str(artifact),
        "size_mb": size_mb,
        "check_ms": check_ms,
        "read_ms": read_ms,
        "check_over_read": check_ms / read_ms if read_ms > 0 else float("nan"),
    }


def main(argv: list[str] | None = None) -> list[dict[str, float | str]]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cache", type=Path, default=None, help="cache folder (default: the apps' cache)")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats per artifact (median)")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows to this file")
    args = parser.parse_args(argv)
    root = args.cache or cache_root()
    artifacts = cached_artifacts(root)
    if not artifacts:
        raise SystemExit(f"no cached artifact with a manifest under {root}: build one first (python simulate.py)")
    rows = [measure(a, args.repeats) for a in artifacts if a.exists()]  # (a manifest beside a set-aside entry: skipped)
    print(f"{'artifact':60s} {'MB':>9s} {'check ms':>9s} {'read ms':>9s} {'check/read':>10s}")
    for row in rows:
        name = str(Path(row["artifact"]).relative_to(root))
        print(
            f"{name[-60:]:60s} {row['size_mb']:9.2f} {row['check_ms']:9.2f} {row['read_ms']:9.2f} "
            f"{row['check_over_read']:10.2f}"
        )
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return rows


if __name__ == "__main__":
    main()
