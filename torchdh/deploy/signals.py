"""The substation's signals as the supervisory controller sees them, and one reading of each.

A *signal* is a measurement (``outdoor_temp``, ``indoor_temp_<room>``, ...) or a command (``supply_temp_setpoint``,
``heartbeat``). Every interface (``opcua``, ``csv``, the simulated substation) returns, per control period, a
:class:`Reading` for every measurement signal it maps; validating them (staleness, range, frozen values) is the
shield's job, not the interface's.

Units: temperatures C, ``ghi`` W/m2, ``mass_flow`` kg/s, times timezone-aware UTC datetimes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime

from torchdh.readings import INDOOR_PREFIX

__all__ = [
    "COMMANDS", "HEARTBEAT", "INDOOR_PREFIX", "SCALAR_SIGNALS", "SETPOINT", "Reading", "Measurements",
    "IOUnavailable", "indoor_signals", "measurement_signals",
]  # fmt: skip

#: The scalar measurements, in the order the store and the exports list them.
SCALAR_SIGNALS = ("outdoor_temp", "ghi", "supply_temp", "return_temp", "mass_flow")
#: The commands the controller writes (live mode only).
SETPOINT = "supply_temp_setpoint"
HEARTBEAT = "heartbeat"
COMMANDS = (SETPOINT, HEARTBEAT)


def indoor_signals(rooms: Sequence[str]) -> list[str]:
    """``["indoor_temp_<room>", ...]`` in room order."""
    return [f"{INDOOR_PREFIX}{room}" for room in rooms]


def measurement_signals(rooms: Sequence[str]) -> list[str]:
    """Every measurement signal of a substation with these rooms: the scalars, then the rooms."""
    return [*SCALAR_SIGNALS, *indoor_signals(rooms)]


@dataclass(frozen=True)
class Reading:
    """One measurement as the source delivered it.

    Attributes:
        value: the value in the signal's unit; NaN when the source gave none.
        good: the source's quality flag (OPC UA: StatusCode severity Good).
        source_time: when the source sampled it (UTC); None when the source gave no timestamp.
        status: the source's status text (e.g. ``"Good"``, ``"BadSensorFailure"``), for the record.
    """

    value: float
    good: bool = True
    source_time: datetime | None = None
    status: str = "Good"

    @property
    def usable(self) -> bool:
        """Good and a finite number (age and range are checked by the shield)."""
        return self.good and self.value is not None and math.isfinite(self.value)


#: One period's readings, signal name -> reading. A signal missing from the mapping was not delivered.
Measurements = Mapping[str, Reading]


class IOUnavailable(RuntimeError):
    """The substation cannot be read or written this period (connection lost, timeout, Bad write)."""
