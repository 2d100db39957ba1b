"""The supervisory control loop: read, observe, ask the policy, shield, record, write.

Every period (``clock.period_seconds``, hourly by default) :meth:`SupervisoryController.decide` reads the
measurements, checks them (:class:`~torchdh.deploy.shield.Shield`) into the raw observation and steps the site
env (the history rebuilt from the store after a (re)start), asks the policy within ``shield.policy_timeout_ms``,
shields its setpoint (fallback to the water curve, comfort floor, deviation, bounds, ramp), records readings and
decision in one transaction, and in ``live`` mode writes setpoint and heartbeat (``shadow`` writes nothing).

Restart safety: a stored period is never decided again; a setpoint recorded but not written before a crash is
written on restart (same row, same heartbeat). A bad measurement, an unreachable substation or a failing policy
never raises: each becomes a recorded rule and a safe setpoint (without any outdoor temperature: no setpoint and
no heartbeat, so the PLC returns to its own curve).
"""

from __future__ import annotations

import logging
import math
import statistics
import time
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from datetime import datetime, timedelta
from typing import Any, Protocol

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import step_mdp

from torchdh.deploy.clock import Clock, period_index, period_start
from torchdh.deploy.shield import Shield
from torchdh.deploy.signals import HEARTBEAT, SETPOINT, IOUnavailable, Measurements
from torchdh.deploy.store import MODES, Decision
from torchdh.supply import SETPOINT_KEY, water_curve

__all__ = ["SiteIO", "SupervisoryController", "summarize_decisions", "MODES"]

log = logging.getLogger(__name__)

_UINT32 = 2**32


class SiteIO(Protocol):
    """What the controller needs from an interface to the substation."""

    #: the measurement signals it delivers
    signals: Sequence[str]

    def read(self, signals: Sequence[str]) -> Measurements: ...

    def write(self, values: dict[str, float | int]) -> None: ...


class SupervisoryController:
    """One site's supervisory controller.

    Args:
        env: the site env with the training transforms (:func:`torchdh.deploy.make_site_env`).
        policy: a TorchRL policy for ``env`` (an agent's greedy actor, a baseline module).
        policy_name: its name in the records.
        curve: the fallback water curve ``(alpha, beta)`` (C, K/K).
        shield, io, store, clock: the parts of the loop (see the module docstring).
        mode: ``shadow`` (record only) or ``live`` (write setpoint and heartbeat).
        history_hours: past periods the observation holds (``env.history.hours``).
        utc_offset_hours: the site's local standard time, whole hours (the observation's hour of day).
        season_start: the heating season's start (the observation's ``season_hour``).
    """

    def __init__(
        self, *, env: Any, policy: Any, policy_name: str, curve: tuple[float, float], shield: Shield, io: SiteIO,
        store: Any, clock: Clock, mode: str, history_hours: int, utc_offset_hours: float, season_start: datetime,
    ):  # fmt: skip
        if mode not in MODES:
            raise ValueError(f"control.mode must be one of {MODES}, got {mode!r}")
        if float(utc_offset_hours) != round(float(utc_offset_hours)):  # the model's hour of day is a whole hour
            raise ValueError(
                "control.site.utc_offset_hours must be whole hours (the observation's clock hour), "
                f"got {utc_offset_hours}"
            )
        self.env, self.policy, self.policy_name = env, policy, policy_name
        self.curve = torch.tensor([[float(curve[0]), float(curve[1])]], dtype=torch.float32)
        self.shield, self.io, self.store, self.clock = shield, io, store, clock
        self.mode = mode
        self.history_hours = int(history_hours)
        self.utc_offset = timedelta(hours=float(utc_offset_hours))
        self.season_start = season_start
        self.low, self.high = shield.config.supply_temp_min, shield.config.supply_temp_max
        self.signals = list(io.signals)
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="torchdh-policy")
        #: the TensorDict of the last decision (with the policy's output) and its period
        self._last: tuple[TensorDictBase, int] | None = None
        self._frames = 0
        # the last heartbeat sent, also across withheld or shadow periods (whose rows hold none)
        self._heartbeat = store.last_heartbeat() or 0
        self._primed = False
        self.write_failures = 0

    def _curve_value(self, outdoor_temp: float) -> float:
        """The water curve at ``outdoor_temp``, computed as the env's warm-up does (float32)."""
        to = torch.tensor([[outdoor_temp]], dtype=torch.float32)
        return float(water_curve(to, self.curve[:, :1], self.curve[:, 1:], self.low, self.high).reshape(()))

    def _prime(self, period: int) -> None:
        """Rebuild the shield's state from the stored readings of the last periods (after a restart)."""
        # up to ``period`` itself: a decided period's own readings were assessed before the restart
        stored = ((p, self.store.measurements(p)) for p in range(period - self.shield.memory_periods, period + 1))
        self.shield.prime([(p, period_start(p, self.clock.period_seconds), r) for p, r in stored if r])
        self._primed = True

    def _observe(self, observation: dict[str, Any], period: int) -> TensorDictBase:
        """Step (or, after a gap or a restart, reset) the site env with this period's observation."""
        if self._last is not None and self._last[1] == period - 1:
            self.env.base_env.feed(observation)
            self._frames = min(self._frames + 1, self.history_hours)
            return step_mdp(self.env.step(self._last[0]))
        past = self.store.observations_before(period, self.history_hours)
        self.env.base_env.feed(observation, [o for _, o in past])
        self._frames = len(past)
        return self.env.reset()

    def _policy_setpoint(self, tensordict: TensorDictBase) -> tuple[float, TensorDictBase]:
        with torch.no_grad():
            out = self.policy(tensordict)
            setpoint = self.env.transform.inv(out)[SETPOINT_KEY]
        return float(setpoint.reshape(-1)[0]), out

    def _ask_policy(self, tensordict: TensorDictBase) -> tuple[float | None, TensorDictBase, str | None]:
        """The policy's setpoint within the time budget, or (None, input, the failure)."""
        budget = self.shield.config.policy_timeout_ms / 1000.0
        future = self._executor.submit(self._policy_setpoint, tensordict.clone())
        try:
            value, out = future.result(timeout=budget)
        except FutureTimeout:
            log.warning("the policy gave no answer within %.0f ms: water curve", budget * 1000)
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="torchdh-policy")
            return None, tensordict, f"policy_timeout: no answer within {budget * 1000:.0f} ms"
        except Exception as err:  # a policy may fail in any way; the shield falls back and says why
            log.warning("the policy raised %s: water curve", err)
            return None, tensordict, f"policy_error: {type(err).__name__}: {err}"
        return value, out, None

    def _previous_setpoint(self, period: int, measured_supply: float) -> float | None:
        """Where the ramp starts: the last period's setpoint if the plant got it (live: written; shadow: the
        recorded path), else the measured supply temperature (a failed write left the plant elsewhere)."""
        previous = self.store.decision(period - 1)
        applied = previous is not None and (previous.written or (self.mode == "shadow" and previous.mode == "shadow"))
        if applied and previous.setpoint is not None:
            return float(previous.setpoint)
        return measured_supply if math.isfinite(measured_supply) else None

    def _write(self, period: int, setpoint: float, heartbeat: int, started: float) -> None:
        """Write the setpoint and heartbeat to the plant and record the outcome."""
        try:
            self.io.write({SETPOINT: setpoint, HEARTBEAT: heartbeat})
        except IOUnavailable as err:
            self.write_failures += 1
            log.warning("period %d: the setpoint %.2f C could not be written: %s", period, setpoint, err)
            self.store.set_latency(period, (time.perf_counter() - started) * 1000)
            return
        latency_ms = (time.perf_counter() - started) * 1000
        self.store.mark_written(period, self.clock.now(), latency_ms=latency_ms, heartbeat=heartbeat)

    def _resume(self, period: int, existing: Decision, started: float) -> None:
        """Restarted inside a decided period: write its recorded setpoint if it was not (live mode, and only
        when this controller's shield, whose limits may have been tightened for the restart, lets it through)."""
        if self.mode == "live" and existing.mode != "live":
            message = "period %d was decided in %s mode before the restart: nothing written until the next period"
            log.info(message, period, existing.mode)
        elif self.mode == "live" and existing.setpoint is not None and not existing.written:
            recorded = float(existing.setpoint)
            previous = self._previous_setpoint(period, math.nan)
            limited, _, rules = self.shield.decide(
                proposed=recorded, curve=None, previous=previous, fallback_reason=None
            )
            if abs(limited - recorded) > 1e-9:
                message = "period %d: recorded but not written before the restart, and the limits now refuse its "
                message += "setpoint (%s): not written, the next period decides"
                log.warning(message, period, "; ".join(r["reason"] for r in rules))
            else:
                log.info("period %d was recorded but not written before the restart: writing it now", period)
                self._write(period, recorded, int(existing.heartbeat), started)

    def _propose(
        self, td: TensorDictBase, fallback: str | None, recorded: bool
    ) -> tuple[float | None, TensorDictBase, str | None]:
        """The policy's setpoint and output, or (None, ``td``, why the policy was not asked or failed)."""
        if recorded:  # the measurement rules of the assessment say why
            fallback = "measurement: an input of the policy is invalid"
        if fallback is None and self._frames < self.history_hours:
            fallback = f"history: {self._frames} of {self.history_hours} past periods stored"
        if fallback is None and "observation" in td.keys() and not torch.isfinite(td["observation"]).all():
            fallback = "observation_nonfinite: the history holds a value never measured valid"
        if fallback is not None:
            return None, td, fallback
        return self._ask_policy(td)

    def _commit(self, decision: Decision, readings: Measurements, started: float) -> None:
        """Record the decision with its readings, then (live, with a setpoint) write it to the plant."""
        self.store.record(decision, readings)
        if decision.heartbeat is not None:
            self._heartbeat = decision.heartbeat
            self._write(decision.period, decision.setpoint, decision.heartbeat, started)
        else:
            self.store.set_latency(decision.period, (time.perf_counter() - started) * 1000)

    def _keep_step(self, out: TensorDictBase, setpoint: float | None, period: int) -> None:
        """Keep the TensorDict the next period's step starts from, with the setpoint applied."""
        if "action" in self.env.full_action_spec.keys() and "action" not in out.keys():
            out.set("action", self.env.full_action_spec["action"].zero())
        applied = setpoint if setpoint is not None else self.low
        out.set(SETPOINT_KEY, torch.full((1, 1), applied, dtype=torch.float32))
        self._last = (out, period)

    def decide(self) -> Any:
        """Decide the current period (see the module docstring); returns its stored decision."""
        started = time.perf_counter()
        now = self.clock.now()
        period = period_index(now, self.clock.period_seconds)
        if not self._primed:
            self._prime(period)
        existing = self.store.decision(period)
        if existing is not None:  # restarted inside a period already decided: never decide twice
            self._resume(period, existing, started)
            self._last = None
            return self.store.decision(period)
        fallback = None
        try:
            readings = dict(self.io.read(self.signals))
        except IOUnavailable as err:
            readings, fallback = {}, f"io: {err}"
        assessment = self.shield.assess(readings, now, period)
        # a period is one hour of the model (hourly: the wall clock's); season_hour: periods since the season start
        hour_of_day = float((period + round(self.utc_offset.total_seconds() / 3600)) % 24)
        season_hour = period - period_index(self.season_start, self.clock.period_seconds)
        observation = {**assessment.observation, "hour_of_day": hour_of_day, "season_hour": season_hour}
        td = self._observe(observation, period)
        recorded = fallback is None and not assessment.policy_allowed
        proposed, out, fallback = self._propose(td, fallback, recorded)
        curve = None if assessment.outdoor_temp is None else self._curve_value(assessment.outdoor_temp)
        setpoint, source, shield_rules = self.shield.decide(
            proposed=proposed, curve=curve, fallback_reason=fallback, outdoor_held=assessment.outdoor_held,
            previous=self._previous_setpoint(period, float(assessment.observation["supply_temp"])),
            reason_recorded=recorded,
        )  # fmt: skip
        live = self.mode == "live" and setpoint is not None
        decision = Decision(
            period=period, period_start=period_start(period, self.clock.period_seconds), decided_at=now,
            mode=self.mode, policy=self.policy_name, proposed=proposed, curve=curve, setpoint=setpoint,
            source=source, rules=assessment.rules + shield_rules, observation=observation,
            heartbeat=(self._heartbeat + 1) % _UINT32 if live else None,
        )  # fmt: skip
        self._commit(decision, readings, started)
        self._keep_step(out, setpoint, period)
        return self.store.decision(period)

    def run(self, periods: int, progress: bool = False) -> list[Any]:
        """Decide ``periods`` periods, sleeping to each period start; returns the decisions.

        Ctrl-C stops the loop between decisions and returns those made (each is already stored).
        """
        from tqdm.auto import tqdm

        decisions = []
        seconds = self.clock.period_seconds
        desc = f"control ({self.mode}, {self.policy_name})"
        bar = tqdm(total=int(periods), desc=desc, unit="period", disable=not progress)
        try:
            for _ in range(int(periods)):
                decisions.append(self.decide())
                bar.update(1)
                # to the next period start: the last decision holds over its whole period too
                self.clock.sleep_until(period_start(period_index(self.clock.now(), seconds) + 1, seconds))
        except KeyboardInterrupt:
            log.warning("stopped after %d periods (every decision made is in the store)", len(decisions))
        finally:
            bar.close()
        return decisions

    def close(self) -> None:
        self._executor.shutdown(wait=False, cancel_futures=True)


def summarize_decisions(decisions: Sequence[Any], supply_temp_min: float, supply_temp_max: float) -> dict[str, Any]:
    """``control_summary.json``'s fields over consecutive decisions (ascending periods).

    ``max_ramp_k_per_h``: the largest change between the setpoints of consecutive periods,
    per hour; ``out_of_bounds``: setpoints outside the supply range; ``lost_rows``: periods in
    the span without a decision; ``fallbacks``: how often each rule fired.
    """
    if not decisions:
        return {"hours": 0}
    periods = [d.period for d in decisions]
    span = range(min(periods), max(periods) + 1)
    fallbacks = Counter(rule for d in decisions for rule in {r["rule"] for r in d.rules})
    setpoint = {d.period: d.setpoint for d in decisions}  # the last decision of a period counts
    ramps = [abs(s - setpoint[p - 1]) for p, s in setpoint.items() if None not in (s, setpoint.get(p - 1))]
    latencies = [d.latency_ms for d in decisions if d.latency_ms is not None]
    setpoints = [d.setpoint for d in decisions if d.setpoint is not None]
    return {
        "hours": len(span),
        "decisions": len(set(periods)),
        "setpoints_written": sum(bool(d.written) for d in decisions),
        "fallbacks": dict(sorted(fallbacks.items())),
        "sources": {s: sum(d.source == s for d in decisions) for s in sorted({d.source for d in decisions})},
        "max_ramp_k_per_h": round(max(ramps), 4) if ramps else 0.0,
        "out_of_bounds": sum(not supply_temp_min <= s <= supply_temp_max for s in setpoints),
        "lost_rows": len(span) - len(set(periods)),
        "duplicated_rows": len(periods) - len(set(periods)),
        "decision_latency_ms": {
            "median": round(statistics.median(latencies), 3) if latencies else None,
            "max": round(max(latencies), 3) if latencies else None,
        },
    }
