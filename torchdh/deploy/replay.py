"""``control.io=csv``: replay a measured substation file (docs/measured-data.md) through the controller.

Row ``h`` of the file covers hour ``[h, h+1)``: ``outdoor_temp`` and ``ghi`` of that hour, the hour means of
``supply_temp``, ``return_temp``, ``mass_flow``, and the ``indoor_temp_<room>`` values at its end. At the decision of
period ``p`` (the start of hour ``p``) the controller would have read ``outdoor_temp`` and ``ghi`` of row ``p`` and the
rest of row ``p - 1``; this interface delivers exactly that, with the row times as source timestamps. An empty cell, or
an hour missing from the file, is delivered as a missing reading, for the shield to handle (nothing is filled in).
Writes (live mode) go to ``setpoints.csv`` beside the run.

The clock of a replay is a :class:`~torchdh.deploy.clock.SimulatedClock` from the file's second
hour (the first with a previous row).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pandas as pd

from torchdh.constants import fixed_offset_zone
from torchdh.deploy.clock import Clock, period_index, period_start
from torchdh.deploy.signals import INDOOR_PREFIX, SCALAR_SIGNALS, Reading

__all__ = ["CsvReplayIO"]

_NOW_SIGNALS = ("outdoor_temp", "ghi")


class CsvReplayIO:
    """Readings of a measured CSV, period by period, on its ``clock``."""

    def __init__(
        self, path: str | os.PathLike, *, utc_offset_hours: float = 8.0, setpoints_path: str | os.PathLike | None = None
    ):
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"control.io.path: no measured-data CSV at {self.path} (docs/measured-data.md)")
        table = pd.read_csv(self.path)
        if "timestamp" not in table.columns:
            raise ValueError(f"{self.path}: no 'timestamp' column (found {list(table.columns)}; docs/measured-data.md)")
        stamps = pd.to_datetime(table["timestamp"], errors="coerce", utc=False)
        if stamps.isna().any():
            row = int(stamps.isna().to_numpy().argmax())
            text = table["timestamp"].iloc[row]
            raise ValueError(f"{self.path}, line {row + 2}: the timestamp {text!r} does not parse (ISO 8601)")
        if stamps.dt.tz is None:
            stamps = stamps.dt.tz_localize(fixed_offset_zone(utc_offset_hours))
        self.rooms = [c[len(INDOOR_PREFIX) :] for c in table.columns if c.startswith(INDOOR_PREFIX)]
        if not self.rooms:
            raise ValueError(f"{self.path}: no indoor_temp_<room> column (docs/measured-data.md)")
        missing = [c for c in ("outdoor_temp", "supply_temp", "return_temp", "mass_flow") if c not in table.columns]
        if missing:
            raise ValueError(f"{self.path}: missing column(s) {missing} (found {list(table.columns)})")
        self.signals = [s for s in SCALAR_SIGNALS if s in table.columns] + [INDOOR_PREFIX + r for r in self.rooms]
        # hours since the epoch (whatever resolution pandas parsed the times at)
        periods = ((stamps.dt.tz_convert(UTC) - pd.Timestamp(0, tz="UTC")) // pd.Timedelta(hours=1)).to_numpy()
        values = table[self.signals].to_numpy(dtype=float)
        #: period -> the row's readings (one dict per file hour, built once)
        self._rows: dict[int, dict[str, float]] = {
            int(p): dict(zip(self.signals, row.tolist())) for p, row in zip(periods, values)
        }
        self.first_period, self.last_period = min(self._rows), max(self._rows)
        #: the clock that tells the period (set before the first read)
        self.clock: Clock | None = None
        self.setpoints_path = Path(setpoints_path) if setpoints_path is not None else None
        self.written: list[dict[str, Any]] = []

    def start_time(self) -> datetime:
        """The first decision time the file supports (its second hour)."""
        return period_start(self.first_period + 1, 3600)

    @property
    def hours(self) -> int:
        """Decision periods the file covers."""
        return self.last_period - self.first_period

    def read(self, signals: Sequence[str]) -> dict[str, Reading]:
        if self.clock is None:
            raise RuntimeError("CsvReplayIO needs its clock to know the period")
        period = period_index(self.clock.now(), 3600)
        when = period_start(period, 3600)  # the decision time: the end of the past row
        out: dict[str, Reading] = {}
        for signal in signals:
            row = self._rows.get(period if signal in _NOW_SIGNALS else period - 1)
            if row is None or signal not in row:
                continue  # not delivered: the hour is missing from the file
            out[signal] = Reading(row[signal], good=not math.isnan(row[signal]), source_time=when, status="Good")
        return out

    def write(self, values: Mapping[str, float | int]) -> None:
        when = self.clock.now() if self.clock is not None else datetime.now(UTC)
        row = {"timestamp": when.astimezone(UTC).isoformat(), **values}
        self.written.append(row)
        if self.setpoints_path is not None:
            new = not self.setpoints_path.exists()
            with self.setpoints_path.open("a") as fh:
                if new:
                    fh.write(",".join(row) + "\n")
                fh.write(",".join(str(v) for v in row.values()) + "\n")
