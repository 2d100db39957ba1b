"""Clocks of the supervisory controller: the wall clock, and a simulated one for tests and replays.

The controller decides at every period start (hourly by default). It asks its clock for ``now()`` and
``sleep_until(t)``; nothing else reads the time, so a season runs in seconds on a :class:`SimulatedClock`. Times are
timezone-aware UTC datetimes; a period is ``floor(unix seconds / period_seconds)`` (the store's period index).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from typing import Protocol

__all__ = ["Clock", "WallClock", "SimulatedClock", "as_utc", "period_index", "period_start"]


def as_utc(when: datetime, what: str) -> datetime:
    """``when`` in UTC; ValueError naming ``what`` when it is not a timezone-aware datetime."""
    if not isinstance(when, datetime) or when.tzinfo is None or when.utcoffset() is None:
        raise ValueError(f"{what} must be a timezone-aware datetime (UTC), got {when!r}")
    return when.astimezone(UTC)


def period_index(when: datetime, period_seconds: int) -> int:
    """The period ``when`` falls in: ``floor(unix seconds / period_seconds)``."""
    return int(as_utc(when, "times").timestamp() // period_seconds)


def period_start(period: int, period_seconds: int) -> datetime:
    """The UTC start of period ``period``."""
    return datetime.fromtimestamp(period * period_seconds, tz=UTC)


class Clock(Protocol):
    period_seconds: int

    def now(self) -> datetime: ...

    def sleep_until(self, when: datetime) -> None: ...


class WallClock:
    """The real time; ``sleep_until`` sleeps (a site's hourly controller)."""

    def __init__(self, period_seconds: int = 3600):
        if period_seconds < 1:
            raise ValueError(f"period_seconds must be >= 1, got {period_seconds}")
        self.period_seconds = int(period_seconds)

    def now(self) -> datetime:
        return datetime.now(UTC)

    def sleep_until(self, when: datetime) -> None:
        delay = (when - self.now()).total_seconds()
        if delay > 0:
            time.sleep(delay)


class SimulatedClock:
    """A discrete-event clock: ``sleep_until`` jumps there at once.

    Listeners (``on_period(callback)``) run at every period start the jump crosses, in order,
    before ``sleep_until`` returns: the simulated substation steps its building there, so the
    controller always reads the values of the period it wakes up in.
    """

    def __init__(self, start: datetime, period_seconds: int = 3600):
        self.period_seconds = int(period_seconds)
        self._now = as_utc(start, "the SimulatedClock's start")
        self._listeners: list[Callable[[datetime], None]] = []

    def on_period(self, callback: Callable[[datetime], None]) -> None:
        """Call ``callback(period_start)`` at every period start the clock reaches from now on."""
        self._listeners.append(callback)

    def now(self) -> datetime:
        return self._now

    def sleep_until(self, when: datetime) -> None:
        when = when.astimezone(UTC)
        step = timedelta(seconds=self.period_seconds)
        boundary = period_start(period_index(self._now, self.period_seconds) + 1, self.period_seconds)
        while boundary <= when:
            self._now = boundary
            for callback in self._listeners:
                callback(boundary)
            boundary += step
        if when > self._now:
            self._now = when
