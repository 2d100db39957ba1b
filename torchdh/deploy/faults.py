"""Scripted fault scenarios on the simulated substation over real OPC UA (docs/results.md, "The controller").

:func:`run_scenario` runs the controller live on the simulated substation over loopback OPC UA on a
simulated clock, with the plant-side faults of :class:`~torchdh.deploy.substation.Fault`, controller
crashes at chosen season hours (``kills``: ``before_record``, before the period's transaction commits,
or ``before_write``, after it and before the setpoint reaches the PLC; a new controller then starts from
the same store in the same period) and policy failures (``policy_errors``). It returns the decisions and
the plant's record for :func:`check_decisions` and the comfort metrics.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from torchdh import metrics
from torchdh.artifacts import Artifacts
from torchdh.deploy.build import PolicyChoice, SiteConnection, make_shield, make_site_env, open_simulated
from torchdh.deploy.clock import SimulatedClock, period_index, period_start
from torchdh.deploy.controller import SupervisoryController, summarize_decisions
from torchdh.deploy.store import SQLiteStore
from torchdh.deploy.substation import Fault, SimulatedSubstation
from torchdh.envs import supply_temp_bounds

__all__ = ["KILL_POINTS", "ControllerKilled", "FlakyPolicy", "ScenarioResult", "run_scenario", "check_decisions"]

KILL_POINTS = ("before_record", "before_write")


class ControllerKilled(BaseException):
    """The simulated death of the controller process (not an Exception: nothing in the loop may catch it)."""


class FlakyPolicy(TensorDictModuleBase):
    """``policy``, raising ``RuntimeError`` at the season hours in ``fail_hours``."""

    def __init__(self, policy: Any, fail_hours: Collection[int]):
        super().__init__()
        self.policy = policy
        self.fail_hours = {int(h) for h in fail_hours}
        self.in_keys = list(getattr(policy, "in_keys", ["observation"]))
        self.out_keys = list(getattr(policy, "out_keys", ["action"]))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        hour = int(tensordict["season_hour"].reshape(-1)[0])
        if hour in self.fail_hours:
            raise RuntimeError(f"injected policy failure at season hour {hour}")
        return self.policy(tensordict)


class _Crashing:
    """Wraps a store (``before_record``) or an interface (``before_write``) to die at chosen periods."""

    def __init__(self, inner: Any, periods: set[int], method: str, clock: SimulatedClock):
        # ``periods`` is shared by the wrappers of successive controllers: each kill happens once
        self._inner, self._periods, self._method, self._clock = inner, periods, method, clock

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._inner, name)
        if name != self._method:
            return attr

        def dying(*args: Any, **kwargs: Any) -> Any:
            period = period_index(self._clock.now(), self._clock.period_seconds)
            if period in self._periods:
                self._periods.discard(period)  # the restarted controller gets through
                raise ControllerKilled(f"killed {self._method} of period {period}")
            return attr(*args, **kwargs)

        return dying


@dataclass
class ScenarioResult:
    """What a scenario produced: the decisions, the plant's hours (a [1, T] rollout) and counts."""

    decisions: list[Any]
    rollout: TensorDictBase
    restarts: int
    plant: SimulatedSubstation
    store_path: Path
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def mae(self) -> float:
        """MAE of Tin vs the target over the plant's hours in the rollout, C."""
        return float(metrics.mae(self.rollout)[0])


def _controller_factory(
    cfg: Any, artifacts: Artifacts, choice: PolicyChoice, site: SiteConnection, store: SQLiteStore,
    kills: Mapping[int, str], policy_errors: Collection[int],
) -> Callable[[], SupervisoryController]:  # fmt: skip
    """A function starting a live controller on the plant's server, with its own connection, the store
    and interface wrapped to die at the kills, and the policy failing at ``policy_errors``."""
    from torchdh.deploy.opcua import OpcUaIO

    plant, clock, server = site.plant, site.clock, site.server
    to_period = {h: period_index(plant.time_of(h), 3600) for h in range(plant.season_hours + 1)}
    record_kills, write_kills = ({to_period[h] for h, k in kills.items() if k == point} for point in KILL_POINTS)
    dying_store = _Crashing(store, record_kills, "record", clock)

    def new_controller() -> SupervisoryController:
        env, policy = make_site_env(cfg, artifacts, choice, site.rooms)
        if policy_errors:
            policy = FlakyPolicy(policy, policy_errors)
        io = OpcUaIO(server.endpoint, server.node_ids(), timeout_s=float(cfg.control.io.timeout_s))
        io.connect()
        return SupervisoryController(
            env=env, policy=policy, policy_name=choice.name, curve=artifacts.env.water_curve,
            shield=make_shield(cfg, site.rooms), io=_Crashing(io, write_kills, "write", clock), store=dying_store,
            clock=clock, mode="live", history_hours=int(cfg.env.history.hours),
            utc_offset_hours=float(cfg.control.site.utc_offset_hours), season_start=site.season_start,
        )  # fmt: skip

    return new_controller


def _stop(controller: SupervisoryController) -> None:
    controller.io._inner.close()
    controller.close()


def _drive(
    new_controller: Callable[[], SupervisoryController], clock: SimulatedClock, total: int, progress: bool
) -> int:
    """Decide ``total`` periods, restarting a killed controller in its period; returns the restarts."""
    from tqdm.auto import tqdm

    controller = new_controller()
    restarts, done = 0, 0
    bar = tqdm(total=total, desc="scenario", unit="period", disable=not progress)
    while done < total:
        try:
            controller.decide()
        except ControllerKilled:
            _stop(controller)
            controller = new_controller()  # restarted in the same period
            restarts += 1
            continue
        done += 1
        bar.update(1)
        clock.sleep_until(period_start(period_index(clock.now(), 3600) + 1, 3600))  # the plant runs the hour
    bar.close()
    _stop(controller)
    return restarts


def run_scenario(
    cfg: Any, artifacts: Artifacts, choice: PolicyChoice, store_path: str | Path, *, faults: Sequence[Fault] = (),
    kills: Mapping[int, str] | None = None, policy_errors: Collection[int] = (), periods: int | None = None,
    rollout_from: int | None = None, progress: bool = False,
) -> ScenarioResult:  # fmt: skip
    """Run the controller on the simulated substation (module docstring); ``store_path`` must be new.

    Args:
        cfg: the composed control config (``conf/control.yaml``); its ``control.io`` node gives
            city, seed, start hour, heartbeat timeout.
        artifacts: from :func:`torchdh.artifacts.prepare` (the physics backend, the water curve).
        choice: the policy (:func:`torchdh.deploy.resolve_policy` or a :class:`PolicyChoice`).
        kills: season hour -> ``before_record`` | ``before_write``.
        policy_errors: season hours at which the policy raises.
        periods: control periods to run (default: to the season's end).
        rollout_from: first season hour of the returned rollout (default ``env.warmup_hours``,
            the offline evaluation's first controlled hour).
    """
    kills = dict(kills or {})
    bad = {h: k for h, k in kills.items() if k not in KILL_POINTS}
    if bad:
        raise ValueError(f"kills: the kill points must be {KILL_POINTS}, got {bad}")
    site = open_simulated(cfg, artifacts, faults=list(faults))
    site.io.close()  # every (re)started controller opens its own connection
    plant = site.plant
    store = SQLiteStore(store_path)
    try:
        total = int(periods) if periods is not None else plant.season_hours - plant.hour
        new_controller = _controller_factory(cfg, artifacts, choice, site, store, kills, policy_errors)
        restarts = _drive(new_controller, site.clock, total, progress)
        decisions = store.decisions()
        first = int(cfg.env.warmup_hours) if rollout_from is None else int(rollout_from)
        summary = summarize_decisions(decisions, *supply_temp_bounds(cfg.env))
        return ScenarioResult(decisions, plant.rollout(first), restarts, plant, Path(store_path), summary)
    finally:
        store.close()
        site.server.stop()


def check_decisions(decisions: Sequence[Any], cfg: Any) -> dict[str, int]:
    """Counts that must be zero: setpoints out of bounds, ramp violations, lost and duplicated periods."""
    ramp = cfg.control.shield.ramp_k_per_period
    before = {d.period + 1: d.setpoint for d in decisions}  # period -> the setpoint of the period before
    steps = [abs(d.setpoint - before[d.period]) for d in decisions if None not in (d.setpoint, before.get(d.period))]
    violations = 0 if ramp is None else sum(step > float(ramp) + 1e-9 for step in steps)
    summary = summarize_decisions(decisions, *supply_temp_bounds(cfg.env))  # {"hours": 0} without decisions
    return {
        "out_of_bounds": summary.get("out_of_bounds", 0),
        "ramp_violations": int(violations),
        "lost_rows": summary.get("lost_rows", 0),
        "duplicated_rows": summary.get("duplicated_rows", 0),
    }
