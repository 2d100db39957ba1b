"""Counter-based random numbers: a draw is a pure function of (key, stream, index), whatever the batch.

splitmix64 of the key and the counter, so a season's weather (``torchdh.weather.synthetic``) or a
forecast's error (``torchdh.envs.forecast``) is the same wherever and with whatever else it is
drawn. Arrays are numpy (uint64 keys, float64 draws).
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence

import numpy as np
from scipy import special

__all__ = ["mix_keys", "season_keys", "splitmix64", "standard_normals", "uniforms"]

_MASK64 = (1 << 64) - 1
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def splitmix64(x: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser on uint64 arrays (wrapping arithmetic)."""
    with np.errstate(over="ignore"):
        z = x + _GOLDEN
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


def season_keys(cities: Sequence[str], seeds: Sequence[int]) -> np.ndarray:
    """One 64-bit key per season from (city name, seed); uint64 [B]."""
    seed_arr = np.array([int(s) & _MASK64 for s in seeds], dtype=np.uint64)
    city_arr = np.array([zlib.crc32(c.encode()) for c in cities], dtype=np.uint64)
    return splitmix64(splitmix64(seed_arr) ^ (city_arr << np.uint64(20)))


def mix_keys(keys: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Keys [B] combined with integers [B] (e.g. an hour) into new independent keys, uint64 [B]."""
    return splitmix64(np.asarray(keys, dtype=np.uint64) ^ splitmix64(np.asarray(values).astype(np.uint64)))


def uniforms(keys: np.ndarray, stream: int, n: int) -> np.ndarray:
    """Independent U(0, 1) draws [B, n] (never 0 or 1), a pure function of (key, stream, index)."""
    counters = (np.uint64(stream) << np.uint64(32)) | np.arange(n, dtype=np.uint64)
    bits = splitmix64(keys[:, None] ^ splitmix64(counters)[None, :])
    return ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53


def standard_normals(keys: np.ndarray, stream: int, n: int) -> np.ndarray:
    """Independent N(0, 1) draws [B, n], a pure function of (key, stream, index)."""
    return special.ndtri(uniforms(keys, stream, n))
