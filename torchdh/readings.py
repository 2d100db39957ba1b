"""The plausibility rules for substation readings, shared by the controller's shield and the loader (a leaf).

The shield (:mod:`torchdh.deploy.shield`) applies them to each period's readings, the measured-data loader
(:mod:`torchdh.surrogate.measured`) to every column of a file, so a surrogate is never fine-tuned on readings
the controller refuses. Each rule takes a signal name and arrays (one reading, or a column ``[T]``) and returns
the mask of the readings it refuses: ``out_of_range`` (outside :data:`RANGES`), ``return_above_supply`` (by more
than ``return_above_supply_k`` K), ``frozen`` (the same value ``frozen_periods`` readings in a row, for the
watched quantities). The defaults are those of ``control.shield`` in conf/control/default.yaml.

Units: C, W/m2, kg/s, K; runs in readings (periods, or rows of an hourly file).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "DEFAULT_RULES", "FROZEN_PERIODS", "FROZEN_SIGNALS", "HINTS", "INDOOR_PREFIX", "RANGES", "RETURN_ABOVE_SUPPLY_K",
    "ReadingRules", "outside", "quantity", "same_value_runs",
]  # fmt: skip

#: Prefix of the indoor sensors, one per room: ``indoor_temp_<room>``.
INDOOR_PREFIX = "indoor_temp_"
#: Plausible range per quantity (docs/measured-data.md), in its unit.
RANGES: dict[str, tuple[float, float]] = {
    "outdoor_temp": (-50.0, 50.0),  # C
    "ghi": (0.0, 1400.0),  # W/m2
    "supply_temp": (5.0, 100.0),  # C
    "return_temp": (5.0, 100.0),  # C
    "mass_flow": (0.0, 500.0),  # kg/s
    "indoor_temp": (0.0, 40.0),  # C
}
#: The quantities whose sensors can stick, and after how many equal readings in a row they count as stuck.
FROZEN_SIGNALS = ("outdoor_temp", "return_temp", "indoor_temp")
FROZEN_PERIODS = 4
#: The return temperature may exceed the supply by this much (K) before it is implausible.
RETURN_ABOVE_SUPPLY_K = 2.0
#: What to check when a rule refuses a reading.
HINTS = {
    "out_of_range": "a wrong unit (kelvin?) or a broken sensor?",
    "return_above_supply": "supply and return columns (or sensors) swapped?",
    "frozen": "a stuck sensor, or a logger repeating its last value?",
}


def quantity(signal: str) -> str:
    """The quantity a signal measures: ``indoor_temp`` for every ``indoor_temp_<room>``, else the signal."""
    return "indoor_temp" if signal.startswith(INDOOR_PREFIX) else signal


def outside(values: Any, low: float, high: float) -> np.ndarray:
    """Readings outside ``[low, high]`` (NaN included): the ``out_of_range`` rule with explicit bounds."""
    v = np.atleast_1d(np.asarray(values, dtype=np.float64))
    return ~((low <= v) & (v <= high))


def same_value_runs(values: Any, last: float = math.nan, run: int = 0) -> np.ndarray:
    """Per reading, how many readings in a row (itself included) have had its value: int64 ``[T]``.

    ``last`` and ``run`` carry on a run from the readings before ``values`` (the shield's state
    between periods): the first reading extends it when it equals ``last``. NaN equals nothing.
    """
    v = np.atleast_1d(np.asarray(values, dtype=np.float64))
    same = v == np.concatenate([[last], v[:-1]])
    index = np.arange(len(v))
    start = np.maximum.accumulate(np.where(same, -1, index))  # the run's first reading, -1: carried on
    return np.where(start < 0, run + index + 1, index - start + 1).astype(np.int64)


@dataclass(frozen=True)
class ReadingRules:
    """The thresholds of the reading rules; each rule returns the mask of the readings it refuses."""

    ranges: Mapping[str, tuple[float, float]] = field(default_factory=lambda: dict(RANGES))
    frozen_signals: tuple[str, ...] = FROZEN_SIGNALS
    frozen_periods: int = FROZEN_PERIODS
    return_above_supply_k: float | None = RETURN_ABOVE_SUPPLY_K

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any], where: str = "control.shield") -> ReadingRules:
        """Read ``ranges``, ``frozen.signals``, ``frozen.periods`` and ``return_above_supply_k`` of ``where``."""
        ranges = {str(k): (float(v[0]), float(v[1])) for k, v in cfg["ranges"].items()}
        for key, (lo, hi) in ranges.items():
            if not lo < hi:
                raise ValueError(f"{where}.ranges.{key}: need low < high, got [{lo}, {hi}]")
        periods = int(cfg["frozen"]["periods"])
        if periods < 2:
            raise ValueError(f"{where}.frozen.periods must be >= 2 (readings in a row), got {periods}")
        tolerance = cfg.get("return_above_supply_k")
        return cls(
            ranges=ranges,
            frozen_signals=tuple(str(s) for s in cfg["frozen"]["signals"]),
            frozen_periods=periods,
            return_above_supply_k=None if tolerance is None else float(tolerance),
        )

    def range_of(self, signal: str) -> tuple[float, float] | None:
        """The plausible range of ``signal``'s quantity, or None when it has none."""
        return self.ranges.get(quantity(signal))

    def watches_frozen(self, signal: str) -> bool:
        return quantity(signal) in self.frozen_signals

    def out_of_range(self, signal: str, values: Any) -> np.ndarray:
        """Readings outside the range of their quantity (NaN included); none without a range."""
        bounds = self.range_of(signal)
        if bounds is None:
            return np.zeros(np.shape(np.atleast_1d(values)), dtype=bool)
        return outside(values, *bounds)

    def return_above_supply(self, return_temp: Any, supply_temp: Any) -> np.ndarray:
        """Return temperatures above the supply (C) by more than the tolerance; none when it is off."""
        r = np.atleast_1d(np.asarray(return_temp, dtype=np.float64))
        if self.return_above_supply_k is None:
            return np.zeros(r.shape, dtype=bool)
        return r > np.asarray(supply_temp, dtype=np.float64) + self.return_above_supply_k

    def frozen(self, signal: str, runs: Any) -> np.ndarray:
        """Readings whose run of equal values (:func:`same_value_runs`) is ``frozen_periods`` or longer."""
        n = np.atleast_1d(np.asarray(runs))
        if not self.watches_frozen(signal):
            return np.zeros(n.shape, dtype=bool)
        return n >= self.frozen_periods


#: The rules with the defaults of ``control.shield``.
DEFAULT_RULES = ReadingRules()
