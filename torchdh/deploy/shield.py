"""The safety shield between a policy and the substation: measurement checks and setpoint rules.

Each period, each rule configurable (``control.shield``) and each firing recorded in the decision
as ``{"rule": name, "reason": text}``:

1. :meth:`Shield.assess` the readings. A reading is invalid when ``missing``, ``bad_status`` (quality not Good),
   ``nan``, ``stale`` (source timestamp absent, or more than ``max_age_s`` old or ahead of the controller's clock) or
   when it breaks a rule of :mod:`torchdh.readings`, which the measured-data loader applies to whole files:
   ``out_of_range``, ``frozen``, ``return_above_supply``. An invalid required signal blocks the policy (``measurement``)
   and its last valid value is held. Invalid indoor sensors read as the valid ones' mean (``indoor_imputed``) while
   ``min_valid_indoor`` are valid; fewer block (``indoor_sensors``).
2. :meth:`Shield.decide` the setpoint: the policy's finite proposal when allowed, else the water curve (the reason:
   ``measurement``, ``history``, ``policy_error``, ``policy_timeout``, ``policy_nonfinite``, ``io``), on the last valid
   outdoor temperature for ``outdoor_hold_periods`` (``outdoor_held``), then nothing (``no_outdoor_temp``: no heartbeat,
   the PLC returns to its own curve). Then, in order: ``comfort_floor`` (an apartment below ``temp`` for ``hours``: at
   least the curve + ``margin``), ``max_deviation`` from the curve, ``bounds`` and ``ramp`` (both by
   :func:`torchdh.supply.limit_setpoint`).

Units: C, K, seconds, periods.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime
from typing import Any

import torch

from torchdh.deploy.signals import INDOOR_PREFIX, SCALAR_SIGNALS, Measurements, Reading, indoor_signals
from torchdh.readings import ReadingRules, same_value_runs
from torchdh.supply import limit_setpoint

__all__ = ["ShieldConfig", "Assessment", "Shield", "fired"]

#: Signals the policies' observation reads besides the indoor sensors (a network's policy: the plant's flow too).
OBSERVED = ("outdoor_temp", "supply_temp", "return_temp", "mass_flow")


def fired(rule: str, reason: str) -> dict[str, str]:
    """One rule firing, as the store records it."""
    return {"rule": rule, "reason": reason}


@dataclass(frozen=True)
class ShieldConfig:
    """``control.shield`` (conf/control/default.yaml documents every field).

    ``readings`` holds the reading rules' thresholds (``ranges``, ``frozen``,
    ``return_above_supply_k``), shared with the measured-data loader.
    """

    supply_temp_min: float
    supply_temp_max: float
    ramp_k_per_period: float | None
    max_deviation: float | None
    max_age_s: float
    require_source_time: bool
    readings: ReadingRules
    required: tuple[str, ...]
    min_valid_indoor: int | None
    impute_indoor: bool
    outdoor_hold_periods: int
    comfort_floor_temp: float | None
    comfort_floor_hours: int
    comfort_floor_margin: float
    policy_timeout_ms: float

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any]) -> ShieldConfig:
        """Read and check the ``control.shield`` node; a bad value names the key and the fix."""
        low, high = float(cfg["supply_temp_min"]), float(cfg["supply_temp_max"])
        if not low < high:
            raise ValueError(f"control.shield: need supply_temp_min < supply_temp_max, got {low}, {high}")
        ramp = cfg.get("ramp_k_per_period")
        if ramp is not None and float(ramp) <= 0:
            raise ValueError(f"control.shield.ramp_k_per_period must be > 0 K or null, got {ramp}")
        deviation = cfg.get("max_deviation")
        if deviation is not None and float(deviation) < 0:
            raise ValueError(f"control.shield.max_deviation must be >= 0 K or null, got {deviation}")
        floor = cfg["comfort_floor"]
        out = cls(
            supply_temp_min=low, supply_temp_max=high, ramp_k_per_period=None if ramp is None else float(ramp),
            max_deviation=None if deviation is None else float(deviation), max_age_s=float(cfg["max_age_s"]),
            require_source_time=bool(cfg["require_source_time"]),
            readings=ReadingRules.from_mapping(cfg, "control.shield"), required=tuple(str(s) for s in cfg["required"]),
            min_valid_indoor=None if cfg["min_valid_indoor"] is None else int(cfg["min_valid_indoor"]),
            impute_indoor=bool(cfg["impute_indoor"]),
            outdoor_hold_periods=int(cfg["outdoor_hold_periods"]),
            comfort_floor_temp=None if floor.get("temp") is None else float(floor["temp"]),
            comfort_floor_hours=int(floor["hours"]), comfort_floor_margin=float(floor["margin"]),
            policy_timeout_ms=float(cfg["policy_timeout_ms"]),
        )  # fmt: skip
        known = (*SCALAR_SIGNALS, "indoor_temp")
        for key, names in (
            ("ranges", tuple(out.readings.ranges)),
            ("required", out.required),
            ("frozen.signals", out.readings.frozen_signals),
        ):
            unknown = sorted(set(names) - set(known))
            if unknown:  # a misspelt frozen signal would switch its stuck-sensor check off unseen
                raise ValueError(f"control.shield.{key} names unknown signals {unknown}; the signals are {list(known)}")
        too_few = out.min_valid_indoor is not None and out.min_valid_indoor < 1  # null: chosen by the site's sensors
        if out.max_age_s <= 0 or too_few or out.policy_timeout_ms <= 0:
            raise ValueError(
                "control.shield: need max_age_s > 0, min_valid_indoor >= 1 and policy_timeout_ms > 0; "
                f"got {out.max_age_s}, {out.min_valid_indoor}, {out.policy_timeout_ms}"
            )
        return out


@dataclass
class Assessment:
    """One period's readings, checked.

    Attributes:
        observation: the raw observation for the policy, C: ``outdoor_temp``, ``supply_temp``,
            ``return_temp`` (valid or held; NaN when never valid), ``indoor_temp`` [n_rooms]
            (valid, imputed or held).
        outdoor_temp: the outdoor temperature the water curve may use (valid or held), or None.
        policy_allowed: every required signal valid and enough indoor sensors.
        rules: the rules that fired.
        outdoor_held: ``outdoor_temp`` is the last valid value, not this period's.
        valid_rooms: per room, whether its sensor was valid.
    """

    observation: dict[str, Any]
    outdoor_temp: float | None
    policy_allowed: bool
    rules: list[dict[str, str]] = field(default_factory=list)
    valid_rooms: list[bool] = field(default_factory=list)
    outdoor_held: bool = False


class Shield:
    """Checks readings and shields setpoints; keeps the little state the rules need.

    The state (last valid values, frozen runs, the comfort-floor count) is rebuilt after a
    restart by assessing the stored readings of the last periods again (:meth:`prime`).
    """

    def __init__(self, config: ShieldConfig, rooms: Sequence[str]):
        self.rooms = list(rooms)
        if config.min_valid_indoor is None:  # 6, or on a site with fewer sensors (a network's sentinels) all but one
            config = replace(config, min_valid_indoor=min(6, max(1, len(self.rooms) - 1)))
        self.config = config
        if config.min_valid_indoor > len(self.rooms):
            raise ValueError(
                f"control.shield.min_valid_indoor={config.min_valid_indoor} but the site has "
                f"{len(self.rooms)} indoor sensors"
            )
        self._last_valid: dict[str, tuple[float, int]] = {}  # signal -> (value, period)
        self._last_raw: dict[str, float] = {}
        self._same_count: dict[str, int] = {}
        self._cold_periods = 0

    def prime(self, history: Sequence[tuple[int, datetime, Measurements]]) -> None:
        """Rebuild the state from stored ``(period, period_start, readings)``, oldest first."""
        for period, when, readings in history:
            self.assess(readings, when, period)

    @property
    def memory_periods(self) -> int:
        """How many past periods :meth:`prime` needs to rebuild the state."""
        c = self.config
        return max(c.readings.frozen_periods, c.comfort_floor_hours, c.outdoor_hold_periods) + 1

    def _stale(self, reading: Reading, now: datetime) -> str | None:
        """Why the source timestamp of ``reading`` makes it stale, or None."""
        c = self.config
        if reading.source_time is None:
            return "stale: no source timestamp" if c.require_source_time else None
        age = (now - reading.source_time).total_seconds()
        if age > c.max_age_s:
            return f"stale: sampled {age:.0f} s ago (> {c.max_age_s:.0f} s)"
        if -age > c.max_age_s:  # a source clock ahead (or ours stepped back): its age cannot be known
            return f"stale: stamped {-age:.0f} s ahead of the controller's clock (> {c.max_age_s:.0f} s)"
        return None

    def _frozen(self, signal: str, value: float) -> str | None:
        """The ``frozen`` rule on this period's value (carrying on the signal's run), or None."""
        rules = self.config.readings
        if not rules.watches_frozen(signal):
            return None
        runs = same_value_runs(value, self._last_raw.get(signal, math.nan), self._same_count.get(signal, 0))
        self._same_count[signal], self._last_raw[signal] = int(runs[0]), value
        if rules.frozen(signal, runs)[0]:
            return f"frozen: {value:.3f} for {self._same_count[signal]} periods"
        return None

    def _check(self, signal: str, reading: Reading | None, now: datetime) -> str | None:
        """Why ``reading`` is invalid, or None when it is valid (carries on the frozen run)."""
        if reading is None:
            return "missing: not delivered"
        if not reading.good:
            return f"bad_status: {reading.status}"
        if reading.value is None or not math.isfinite(reading.value):
            return f"nan: value {reading.value}"
        stale = self._stale(reading, now)
        if stale is not None:
            return stale
        rules = self.config.readings
        if rules.out_of_range(signal, reading.value)[0]:
            lo, hi = rules.range_of(signal)
            return f"out_of_range: {reading.value:.2f} outside [{lo:g}, {hi:g}]"
        return self._frozen(signal, reading.value)

    def _held(self, signal: str) -> float:
        """The last valid value of ``signal`` (NaN when never valid)."""
        return self._last_valid.get(signal, (math.nan, 0))[0]

    def _check_all(self, signals: Sequence[str], readings: Measurements, now: datetime, period: int) -> dict[str, str]:
        """Check each signal (a valid one becomes its last valid value); the invalid ones with why."""
        invalid: dict[str, str] = {}
        for signal in signals:
            why = self._check(signal, readings.get(signal), now)
            if why is None:
                self._last_valid[signal] = (float(readings[signal].value), period)
            else:
                invalid[signal] = why
        return invalid

    def _return_above_supply(self, readings: Measurements, invalid: dict[str, str]) -> None:
        """The ``return_above_supply`` rule, when both temperatures are valid otherwise."""
        tolerance = self.config.readings.return_above_supply_k
        if tolerance is None or "return_temp" in invalid or "supply_temp" in invalid:
            return
        ret, supply = readings["return_temp"].value, readings["supply_temp"].value
        if self.config.readings.return_above_supply(ret, supply)[0]:
            invalid["return_temp"] = f"return_above_supply: {ret:.2f} > supply {supply:.2f} + {tolerance:g} K"
            self._last_valid.pop("return_temp", None)

    def _scalar_rules(self, readings: Measurements, invalid: dict[str, str]) -> tuple[dict, bool, list]:
        """The observation's scalars (valid or held), whether the policy may run, the rules fired."""
        observation = {s: self._held(s) if s in invalid else float(readings[s].value) for s in OBSERVED}
        allowed, rules = True, []
        for signal, why in invalid.items():
            required = signal in self.config.required
            allowed &= not required
            held = f"; held at {self._held(signal):.2f}" if signal in OBSERVED else ""
            rules.append(fired("measurement" if required else "measurement_unused", f"{signal} {why}{held}"))
        return observation, allowed, rules

    def _indoor(
        self, readings: Measurements, now: datetime, period: int, rules: list
    ) -> tuple[list[float], list[bool], bool]:
        """The indoor temperatures for the observation, per room whether valid, and whether enough are."""
        c = self.config
        signals = indoor_signals(self.rooms)
        invalid = self._check_all(signals, readings, now, period)
        valid = [float(readings[s].value) for s in signals if s not in invalid]
        n_valid = len(valid)
        mean = sum(valid) / n_valid if n_valid else math.nan
        if c.comfort_floor_temp is not None:  # periods in a row with a valid apartment below the floor
            self._cold_periods = self._cold_periods + 1 if any(v < c.comfort_floor_temp for v in valid) else 0
        enough = True
        if invalid:
            details = "; ".join(f"{s[len(INDOOR_PREFIX) :]} {why}" for s, why in invalid.items())
            if n_valid >= c.min_valid_indoor and c.impute_indoor:
                rules.append(fired("indoor_imputed", f"{details}; replaced by the mean {mean:.2f} of {n_valid} valid"))
            else:
                enough = False
                why = (
                    f"< {c.min_valid_indoor}" if n_valid < c.min_valid_indoor else "imputation off: impute_indoor=false"
                )
                rules.append(fired("indoor_sensors", f"{n_valid} of {len(self.rooms)} valid ({why}): {details}"))
        indoor = [float(readings[s].value) if s not in invalid else mean if n_valid else self._held(s) for s in signals]
        return indoor, [s not in invalid for s in signals], enough

    def _usable_outdoor(self, observation: dict, invalid: dict[str, str], period: int) -> tuple[float | None, bool]:
        """The outdoor temperature the curve may use (this period's or held), and whether held."""
        if "outdoor_temp" not in invalid:
            return observation["outdoor_temp"], False
        value, seen = self._last_valid.get("outdoor_temp", (None, period))
        if value is not None and period - seen <= self.config.outdoor_hold_periods:
            return value, True
        return None, False

    def assess(self, readings: Measurements, now: datetime, period: int) -> Assessment:
        """Check one period's readings (step 1 of the module docstring)."""
        others = (s for s in readings if not s.startswith(INDOOR_PREFIX))
        scalars = dict.fromkeys([*OBSERVED, *self.config.required, *others])
        invalid = self._check_all(list(scalars), readings, now, period)
        self._return_above_supply(readings, invalid)
        observation, allowed, rules = self._scalar_rules(readings, invalid)
        observation["indoor_temp"], valid_rooms, enough = self._indoor(readings, now, period, rules)
        outdoor, held = self._usable_outdoor(observation, invalid, period)
        return Assessment(observation, outdoor, allowed and enough, rules, valid_rooms, held)

    def _comfort_and_deviation(self, setpoint: float, curve: float | None, rules: list) -> float:
        """The comfort floor, then the deviation from the curve (both need the curve)."""
        c = self.config
        if curve is None:
            return setpoint
        floor_active = c.comfort_floor_temp is not None and self._cold_periods >= c.comfort_floor_hours
        if floor_active and setpoint < curve + c.comfort_floor_margin:
            reason = (
                f"an apartment below {c.comfort_floor_temp:g} C for {self._cold_periods} periods: "
                f"{setpoint:.2f} raised to the curve + {c.comfort_floor_margin:g} K"
            )
            rules.append(fired("comfort_floor", reason))
            setpoint = curve + c.comfort_floor_margin
        if c.max_deviation is not None and abs(setpoint - curve) > c.max_deviation:
            limited = min(max(setpoint, curve - c.max_deviation), curve + c.max_deviation)
            reason = f"{setpoint:.2f} is more than {c.max_deviation:g} K from the curve {curve:.2f}"
            rules.append(fired("max_deviation", reason))
            setpoint = limited
        return setpoint

    def _bounds_and_ramp(self, setpoint: float, previous: float | None, rules: list) -> float:
        """The bounds, then the ramp from ``previous``: the rules that fired, the value of :func:`limit_setpoint`."""
        c = self.config
        low, high = c.supply_temp_min, c.supply_temp_max
        proposed = torch.tensor(setpoint, dtype=torch.float64)
        before = torch.tensor(math.nan if previous is None else previous, dtype=torch.float64)
        if not low <= setpoint <= high:
            rules.append(fired("bounds", f"{setpoint:.2f} outside [{low:g}, {high:g}] C"))
        bounded = float(limit_setpoint(proposed, before, low, high, None))
        ramp = c.ramp_k_per_period
        if ramp is None or previous is None or not math.isfinite(previous) or abs(bounded - previous) <= ramp:
            return bounded
        limited = float(limit_setpoint(proposed, before, low, high, ramp))
        reason = f"{bounded:.2f} is {bounded - previous:+.2f} K from {previous:.2f}: limited to {limited:.2f}"
        rules.append(fired("ramp", reason))
        return limited

    def decide(
        self, *, proposed: float | None, curve: float | None, previous: float | None, fallback_reason: str | None,
        outdoor_held: bool = False, reason_recorded: bool = False,
    ) -> tuple[float | None, str, list[dict[str, str]]]:  # fmt: skip
        """The setpoint (C, or None), its source and the rules that fired (step 2).

        Args:
            proposed: the policy's supply temperature, or None when it was not asked or failed.
            curve: the water curve at the usable outdoor temperature, or None without one.
            previous: the setpoint the ramp limit starts from (the last one applied), or None.
            fallback_reason: why the policy's value is not used (a rule name with its reason,
                ``"history: 12 of 24 past hours"``), None when it is.
            outdoor_held: the curve used a held outdoor temperature.
            reason_recorded: the reason is already among the rules (the measurement rules of
                :meth:`assess`): do not record it twice.
        """
        rules: list[dict[str, str]] = []
        if fallback_reason is None and proposed is not None and not math.isfinite(proposed):
            fallback_reason = f"policy_nonfinite: the policy returned {proposed}"
        if fallback_reason is None and proposed is not None:
            setpoint, source = float(proposed), "policy"
        else:
            if not reason_recorded:
                rule, _, reason = fallback_reason.partition(": ") if fallback_reason else ("fallback", "", "")
                rules.append(fired(rule, reason or "no policy value"))
            if curve is None:
                hold = self.config.outdoor_hold_periods
                reason = (
                    f"no valid outdoor temperature for {hold} periods: nothing written, "
                    "heartbeat withheld (the PLC returns to its own curve)"
                )
                return None, "none", [*rules, fired("no_outdoor_temp", reason)]
            setpoint, source = float(curve), "fallback"
            if outdoor_held:
                rules.append(fired("outdoor_held", "the curve uses the last valid outdoor temperature"))
        setpoint = self._comfort_and_deviation(setpoint, curve, rules)
        return self._bounds_and_ramp(setpoint, previous, rules), source, rules
