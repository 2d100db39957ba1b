"""The safety shield between a policy and the substation: measurement checks and setpoint rules.

Two steps per control period, each rule configurable (``control.shield``) and each firing
recorded as ``{"rule": name, "reason": text}`` in the decision:

1. :meth:`Shield.assess` the readings. A reading is *invalid* when it is ``missing`` (not
   delivered), ``bad_status`` (the source's quality is not Good), ``nan``, ``stale`` (its source
   timestamp is older than ``max_age_s``, more than ``max_age_s`` ahead of the controller's clock, or
   absent), ``out_of_range`` (outside the physical
   range of docs/measured-data.md), ``frozen`` (the same value ``frozen.periods`` periods in a
   row), or, for the return temperature, ``return_above_supply``. An invalid required signal
   blocks the policy (the water curve decides, ``measurement``); its last valid value is held in
   the observation (``held``). Invalid indoor sensors are replaced by the valid ones' mean
   (``indoor_imputed``) while at least ``min_valid_indoor`` are valid; fewer block the policy
   (``indoor_sensors``).
2. :meth:`Shield.decide` the setpoint: the policy's proposal when it is allowed and gave a
   finite value, else the water curve (``fallback`` with the reason: ``measurement``,
   ``history``, ``policy_error``, ``policy_timeout``, ``policy_nonfinite``, ``io``); the curve
   uses the last valid outdoor temperature for ``outdoor_hold_periods`` periods
   (``outdoor_held``), after that nothing is decided (``no_outdoor_temp``: the heartbeat is
   withheld and the PLC returns to its own curve). Then, in order: the ``comfort_floor`` (an
   apartment below ``temp`` for ``hours`` periods: at least the curve plus ``margin``), the
   ``max_deviation`` from the curve, the ``bounds`` [``supply_temp_min``, ``supply_temp_max``] C
   and the ``ramp`` limit (K per period from the previous setpoint).

Units: C, K, seconds, periods.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

from torchdh.deploy.signals import INDOOR_PREFIX, SCALAR_SIGNALS, Measurements, Reading

__all__ = ["ShieldConfig", "Assessment", "Shield", "fired"]

#: Signals the policies' observation reads besides the indoor sensors.
OBSERVED = ("outdoor_temp", "supply_temp", "return_temp")


def fired(rule: str, reason: str) -> dict[str, str]:
    """One rule firing, as the store records it."""
    return {"rule": rule, "reason": reason}


@dataclass(frozen=True)
class ShieldConfig:
    """``control.shield`` (conf/control/default.yaml documents every field)."""

    supply_temp_min: float
    supply_temp_max: float
    ramp_k_per_period: float | None
    max_deviation: float | None
    max_age_s: float
    require_source_time: bool
    ranges: Mapping[str, tuple[float, float]]
    required: tuple[str, ...]
    min_valid_indoor: int
    impute_indoor: bool
    frozen_signals: tuple[str, ...]
    frozen_periods: int
    return_above_supply_k: float | None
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
        ranges = {str(k): (float(v[0]), float(v[1])) for k, v in cfg["ranges"].items()}
        for key, (lo, hi) in ranges.items():
            if not lo < hi:
                raise ValueError(f"control.shield.ranges.{key}: need low < high, got [{lo}, {hi}]")
        floor = cfg["comfort_floor"]
        frozen = cfg["frozen"]
        out = cls(
            supply_temp_min=low,
            supply_temp_max=high,
            ramp_k_per_period=None if ramp is None else float(ramp),
            max_deviation=None if deviation is None else float(deviation),
            max_age_s=float(cfg["max_age_s"]),
            require_source_time=bool(cfg["require_source_time"]),
            ranges=ranges,
            required=tuple(str(s) for s in cfg["required"]),
            min_valid_indoor=int(cfg["min_valid_indoor"]),
            impute_indoor=bool(cfg["impute_indoor"]),
            frozen_signals=tuple(str(s) for s in frozen["signals"]),
            frozen_periods=int(frozen["periods"]),
            return_above_supply_k=None
            if cfg.get("return_above_supply_k") is None
            else float(cfg["return_above_supply_k"]),  # noqa: E501
            outdoor_hold_periods=int(cfg["outdoor_hold_periods"]),
            comfort_floor_temp=None if floor.get("temp") is None else float(floor["temp"]),
            comfort_floor_hours=int(floor["hours"]),
            comfort_floor_margin=float(floor["margin"]),
            policy_timeout_ms=float(cfg["policy_timeout_ms"]),
        )
        known = (*SCALAR_SIGNALS, "indoor_temp")
        for key, names in (
            ("ranges", tuple(out.ranges)),
            ("required", out.required),
            ("frozen.signals", out.frozen_signals),
        ):
            unknown = sorted(set(names) - set(known))
            if unknown:  # a misspelt frozen signal would switch its stuck-sensor check off unseen
                raise ValueError(f"control.shield.{key} names unknown signals {unknown}; the signals are {list(known)}")
        if out.max_age_s <= 0 or out.frozen_periods < 2 or out.min_valid_indoor < 1 or out.policy_timeout_ms <= 0:
            raise ValueError(
                "control.shield: need max_age_s > 0, frozen.periods >= 2, min_valid_indoor >= 1 and "
                f"policy_timeout_ms > 0; got {out.max_age_s}, {out.frozen_periods}, {out.min_valid_indoor}, "
                f"{out.policy_timeout_ms}"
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

    The state (last valid values, frozen counters, the comfort-floor count) is rebuilt after a
    restart by assessing the stored readings of the last periods again (:meth:`prime`).
    """

    def __init__(self, config: ShieldConfig, rooms: Sequence[str]):
        self.config = config
        self.rooms = list(rooms)
        if config.min_valid_indoor > len(self.rooms):
            raise ValueError(
                f"control.shield.min_valid_indoor={config.min_valid_indoor} but the site has "
                f"{len(self.rooms)} indoor sensors"
            )
        self._last_valid: dict[str, tuple[float, int]] = {}  # signal -> (value, period)
        self._last_raw: dict[str, float] = {}
        self._same_count: dict[str, int] = {}
        self._cold_periods = 0

    # ------------------------------------------------------------------ state
    def prime(self, history: Sequence[tuple[int, datetime, Measurements]]) -> None:
        """Rebuild the state from stored ``(period, period_start, readings)``, oldest first."""
        for period, when, readings in history:
            self.assess(readings, when, period)

    @property
    def memory_periods(self) -> int:
        """How many past periods :meth:`prime` needs to rebuild the state."""
        c = self.config
        return max(c.frozen_periods, c.comfort_floor_hours, c.outdoor_hold_periods) + 1

    # ------------------------------------------------------------------ step 1
    def _range(self, signal: str) -> tuple[float, float] | None:
        key = "indoor_temp" if signal.startswith(INDOOR_PREFIX) else signal
        return self.config.ranges.get(key)

    def _frozen_watch(self, signal: str) -> bool:
        key = "indoor_temp" if signal.startswith(INDOOR_PREFIX) else signal
        return key in self.config.frozen_signals

    def _check(self, signal: str, reading: Reading | None, now: datetime) -> str | None:
        """Why ``reading`` is invalid, or None when it is valid (updates the frozen counter)."""
        c = self.config
        if reading is None:
            return "missing: not delivered"
        if not reading.good:
            return f"bad_status: {reading.status}"
        if reading.value is None or not math.isfinite(reading.value):
            return f"nan: value {reading.value}"
        if reading.source_time is None:
            if c.require_source_time:
                return "stale: no source timestamp"
        else:
            age = (now - reading.source_time).total_seconds()
            if age > c.max_age_s:
                return f"stale: sampled {age:.0f} s ago (> {c.max_age_s:.0f} s)"
            if -age > c.max_age_s:  # a source clock ahead (or ours stepped back): its age cannot be known
                return f"stale: stamped {-age:.0f} s ahead of the controller's clock (> {c.max_age_s:.0f} s)"
        bounds = self._range(signal)
        if bounds is not None and not bounds[0] <= reading.value <= bounds[1]:
            return f"out_of_range: {reading.value:.2f} outside [{bounds[0]:g}, {bounds[1]:g}]"
        if self._frozen_watch(signal):
            same = self._last_raw.get(signal) == reading.value
            self._same_count[signal] = self._same_count.get(signal, 1) + 1 if same else 1
            self._last_raw[signal] = reading.value
            if self._same_count[signal] >= c.frozen_periods:
                return f"frozen: {reading.value:.3f} for {self._same_count[signal]} periods"
        return None

    def _held(self, signal: str, period: int) -> float:
        value, _ = self._last_valid.get(signal, (math.nan, period))
        return value

    def assess(self, readings: Measurements, now: datetime, period: int) -> Assessment:
        """Check one period's readings (step 1 of the module docstring)."""
        c = self.config
        rules: list[dict[str, str]] = []
        invalid: dict[str, str] = {}
        scalars = dict.fromkeys([*OBSERVED, *c.required, *(s for s in readings if not s.startswith(INDOOR_PREFIX))])
        for signal in scalars:
            why = self._check(signal, readings.get(signal), now)
            if why is None:
                self._last_valid[signal] = (float(readings[signal].value), period)
            else:
                invalid[signal] = why
        if (
            c.return_above_supply_k is not None
            and "return_temp" not in invalid
            and "supply_temp" not in invalid
            and readings["return_temp"].value > readings["supply_temp"].value + c.return_above_supply_k
        ):
            invalid["return_temp"] = (
                f"return_above_supply: {readings['return_temp'].value:.2f} > supply "
                f"{readings['supply_temp'].value:.2f} + {c.return_above_supply_k:g} K"
            )
            self._last_valid.pop("return_temp", None)
        allowed = True
        observation: dict[str, Any] = {}
        for signal in OBSERVED:
            if signal in invalid:
                observation[signal] = self._held(signal, period)
            else:
                observation[signal] = float(readings[signal].value)
        for signal, why in invalid.items():
            required = signal in c.required
            allowed &= not required
            held = f"; held at {self._held(signal, period):.2f}" if signal in OBSERVED else ""
            rules.append(fired("measurement" if required else "measurement_unused", f"{signal} {why}{held}"))
        # the indoor sensors
        indoor_values: list[float] = []
        valid_rooms: list[bool] = []
        for room in self.rooms:
            signal = f"{INDOOR_PREFIX}{room}"
            why = self._check(signal, readings.get(signal), now)
            valid_rooms.append(why is None)
            indoor_values.append(float(readings[signal].value) if why is None else math.nan)
            if why is None:
                self._last_valid[signal] = (float(readings[signal].value), period)
            else:
                invalid[signal] = why
        n_valid = sum(valid_rooms)
        valid_mean = sum(v for v, ok in zip(indoor_values, valid_rooms) if ok) / n_valid if n_valid else math.nan
        bad_rooms = [r for r, ok in zip(self.rooms, valid_rooms) if not ok]
        if bad_rooms:
            details = "; ".join(f"{r} {invalid[INDOOR_PREFIX + r]}" for r in bad_rooms)
            if n_valid >= c.min_valid_indoor and c.impute_indoor:
                imputed = f"{details}; replaced by the mean {valid_mean:.2f} of {n_valid} valid"
                rules.append(fired("indoor_imputed", imputed))
            else:
                allowed = False
                why = (
                    f"< {c.min_valid_indoor}" if n_valid < c.min_valid_indoor else "imputation off: impute_indoor=false"
                )
                rules.append(fired("indoor_sensors", f"{n_valid} of {len(self.rooms)} valid ({why}): {details}"))
        indoor = []
        for room, value, ok in zip(self.rooms, indoor_values, valid_rooms):
            if ok:
                indoor.append(value)
            elif n_valid:
                indoor.append(valid_mean)
            else:
                indoor.append(self._held(f"{INDOOR_PREFIX}{room}", period))
        observation["indoor_temp"] = indoor
        # the comfort floor counts periods with a valid apartment below the floor
        if c.comfort_floor_temp is not None:
            cold = any(ok and v < c.comfort_floor_temp for v, ok in zip(indoor_values, valid_rooms))
            self._cold_periods = self._cold_periods + 1 if cold else 0
        outdoor, held = None, False
        if "outdoor_temp" not in invalid:
            outdoor = observation["outdoor_temp"]
        elif "outdoor_temp" in self._last_valid:
            value, seen = self._last_valid["outdoor_temp"]
            if period - seen <= c.outdoor_hold_periods:
                outdoor, held = value, True
        return Assessment(observation, outdoor, allowed, rules, valid_rooms, held)

    # ------------------------------------------------------------------ step 2
    @property
    def comfort_floor_active(self) -> bool:
        c = self.config
        return c.comfort_floor_temp is not None and self._cold_periods >= c.comfort_floor_hours

    def decide(
        self,
        *,
        proposed: float | None,
        curve: float | None,
        previous: float | None,
        fallback_reason: str | None,
        outdoor_held: bool = False,
        reason_recorded: bool = False,
    ) -> tuple[float | None, str, list[dict[str, str]]]:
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
        c = self.config
        rules: list[dict[str, str]] = []
        if fallback_reason is None and proposed is not None and not math.isfinite(proposed):
            fallback_reason = f"policy_nonfinite: the policy returned {proposed}"
        if fallback_reason is None and proposed is not None:
            setpoint, source = float(proposed), "policy"
        elif curve is not None:
            setpoint, source = float(curve), "fallback"
            if not reason_recorded:
                rule, _, reason = fallback_reason.partition(": ") if fallback_reason else ("fallback", "", "")
                rules.append(fired(rule, reason or "no policy value"))
            if outdoor_held:
                rules.append(fired("outdoor_held", "the curve uses the last valid outdoor temperature"))
        else:
            if not reason_recorded:
                rule, _, reason = fallback_reason.partition(": ") if fallback_reason else ("fallback", "", "")
                rules.append(fired(rule, reason or "no policy value"))
            rules.append(
                fired(
                    "no_outdoor_temp",
                    f"no valid outdoor temperature for {c.outdoor_hold_periods} periods: nothing written, "
                    "heartbeat withheld (the PLC returns to its own curve)",
                )
            )
            return None, "none", rules
        if self.comfort_floor_active and curve is not None and setpoint < curve + c.comfort_floor_margin:
            rules.append(
                fired(
                    "comfort_floor",
                    f"an apartment below {c.comfort_floor_temp:g} C for {self._cold_periods} periods: "
                    f"{setpoint:.2f} raised to the curve + {c.comfort_floor_margin:g} K",
                )
            )
            setpoint = curve + c.comfort_floor_margin
        if c.max_deviation is not None and curve is not None and abs(setpoint - curve) > c.max_deviation:
            limited = min(max(setpoint, curve - c.max_deviation), curve + c.max_deviation)
            rules.append(
                fired("max_deviation", f"{setpoint:.2f} is more than {c.max_deviation:g} K from the curve {curve:.2f}")
            )
            setpoint = limited
        if not c.supply_temp_min <= setpoint <= c.supply_temp_max:
            rules.append(fired("bounds", f"{setpoint:.2f} outside [{c.supply_temp_min:g}, {c.supply_temp_max:g}] C"))
            setpoint = min(max(setpoint, c.supply_temp_min), c.supply_temp_max)
        if c.ramp_k_per_period is not None and previous is not None and math.isfinite(previous):
            step = setpoint - previous
            if abs(step) > c.ramp_k_per_period:
                limited = previous + math.copysign(c.ramp_k_per_period, step)
                limited = min(max(limited, c.supply_temp_min), c.supply_temp_max)
                rules.append(
                    fired("ramp", f"{setpoint:.2f} is {step:+.2f} K from {previous:.2f}: limited to {limited:.2f}")
                )
                setpoint = limited
        return setpoint, source, rules
