"""The controller's decisions across failed writes, restarts and mode switches, and the shield's clock checks.

A stand-in site env and policy (the loop's plumbing with the real :class:`Shield`,
:class:`SupervisoryController` and :class:`SQLiteStore`), so each case runs in milliseconds; the loop on
the simulated substation over OPC UA is ``tests/test_deploy_loop.py``.
"""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import torch
from tensordict import TensorDict

from torchdh.config import compose_config
from torchdh.deploy.clock import SimulatedClock, period_index, period_start
from torchdh.deploy.controller import SupervisoryController
from torchdh.deploy.shield import Shield, ShieldConfig
from torchdh.deploy.signals import HEARTBEAT, SETPOINT, IOUnavailable, Reading, indoor_signals
from torchdh.deploy.store import SQLiteStore
from torchdh.supply import SETPOINT_KEY
from torchdh.utils.io import to_plain

ROOMS = ["1S", "1W", "2E", "3E", "3W", "4W", "5E", "5S", "6E", "6S", "6W"]
T0 = datetime(2019, 2, 10, 0, tzinfo=UTC)
P0 = period_index(T0, 3600)
SHIELD = to_plain(compose_config([], config_name="control").control.shield)


def _shield(**changes) -> Shield:
    return Shield(ShieldConfig.from_mapping({**SHIELD, **changes}), ROOMS)


def _readings(when: datetime, supply: float = 36.0) -> dict[str, Reading]:
    """Valid readings; every indoor room moves a little each hour (never frozen)."""
    base = {"outdoor_temp": -3.0, "ghi": 100.0, "supply_temp": supply, "return_temp": 29.0, "mass_flow": 1.3}
    out = {name: Reading(value, True, when) for name, value in base.items()}
    for i, name in enumerate(indoor_signals(ROOMS)):
        out[name] = Reading(20.0 + 0.01 * i + 0.001 * when.hour, True, when)
    return out


class _SiteEnv:
    """What the controller asks of the site env: feed, reset, step, the action's inverse."""

    class base_env:  # noqa: N801 - TorchRL's attribute name
        @staticmethod
        def feed(observation, past=None) -> None:
            pass

    class full_action_spec:  # noqa: N801
        @staticmethod
        def keys():
            return []

    class transform:  # noqa: N801
        @staticmethod
        def inv(td):
            return td

    def reset(self):
        return TensorDict({"observation": torch.zeros(1, 3)}, [1])

    def step(self, td):
        return td.set("next", TensorDict({"observation": torch.zeros(1, 3)}, [1]))


class _Policy:
    """Proposes the given setpoints in turn."""

    def __init__(self, setpoints):
        self.setpoints = list(setpoints)

    def __call__(self, td):
        return td.clone().set(SETPOINT_KEY, torch.full((1, 1), float(self.setpoints.pop(0))))


class _IO:
    signals = ["outdoor_temp", "ghi", "supply_temp", "return_temp", "mass_flow", *indoor_signals(ROOMS)]

    def __init__(self, clock, fail_writes=(), drop_outdoor=()):
        self.clock, self.fail_writes, self.drop_outdoor = clock, set(fail_writes), set(drop_outdoor)
        self.written: list[tuple[int, dict]] = []

    def _period(self) -> int:
        return period_index(self.clock.now(), 3600) - P0

    def read(self, signals):
        readings = _readings(self.clock.now())
        if self._period() in self.drop_outdoor:
            del readings["outdoor_temp"]
        return readings

    def write(self, values):
        if self._period() in self.fail_writes:
            raise IOUnavailable("the PLC refused the write (test)")
        self.written.append((self._period(), dict(values)))


def _controller(store, io, clock, mode="live", setpoints=(40.0,) * 9, **shield) -> SupervisoryController:
    return SupervisoryController(
        env=_SiteEnv(), policy=_Policy(setpoints), policy_name="test", curve=(38.0, -0.6), shield=_shield(**shield),
        io=io, store=store, clock=clock, mode=mode, history_hours=0, utc_offset_hours=8, season_start=T0,
    )  # fmt: skip


def _next_period(clock) -> None:
    clock.sleep_until(period_start(period_index(clock.now(), 3600) + 1, 3600))


def test_the_ramp_starts_from_the_setpoint_the_plant_got(tmp_path):
    clock = SimulatedClock(T0)
    io = _IO(clock, fail_writes={1})
    ramp = float(SHIELD["ramp_k_per_period"])
    decisions = _controller(SQLiteStore(tmp_path / "s.sqlite"), io, clock, setpoints=[40.0, 50.0, 50.0]).run(3)
    assert [d.written for d in decisions] == [True, False, True]
    sent = [v[SETPOINT] for _, v in io.written]
    # the second write failed: the third ramps from the measured supply (36 C), not from the unwritten setpoint
    assert sent[1] == 36.0 + ramp and all(abs(b - a) <= ramp for a, b in zip(sent, sent[1:]))


def test_a_live_restart_inside_a_shadow_period_writes_nothing_until_the_next(tmp_path):
    clock = SimulatedClock(T0)
    store, io = SQLiteStore(tmp_path / "s.sqlite"), _IO(clock)
    shadow = _controller(store, io, clock, mode="shadow").decide()
    assert shadow.mode == "shadow" and shadow.heartbeat is None
    live = _controller(store, io, clock, mode="live")
    assert live.decide().period == shadow.period and io.written == []  # raised a TypeError before
    _next_period(clock)
    assert live.decide().written and io.written[0][1][HEARTBEAT] == 1


def test_the_heartbeat_goes_on_across_a_withheld_period_and_a_restart(tmp_path):
    clock = SimulatedClock(T0)
    store, io = SQLiteStore(tmp_path / "s.sqlite"), _IO(clock, drop_outdoor={1})
    controller = _controller(store, io, clock, outdoor_hold_periods=0)
    for period in range(3):
        if period == 2:  # restarted after the withheld period (its row has no heartbeat)
            controller = _controller(store, io, clock, outdoor_hold_periods=0)
        decision = controller.decide()
        assert (decision.heartbeat is None) == (period == 1)
        _next_period(clock)
    assert [v[HEARTBEAT] for _, v in io.written] == [1, 2]  # was [1, 1]: the PLC saw no change


def test_a_restart_inside_a_decided_period_keeps_the_shields_counts(tmp_path):
    def run(restart_in: int | None) -> list[str]:
        clock = SimulatedClock(T0)
        store = SQLiteStore(tmp_path / f"s{restart_in}.sqlite")
        io = _IO(clock)  # its outdoor and return temperatures never change: the frozen rule fires
        controller, sources = _controller(store, io, clock), []
        for period in range(6):
            sources.append(controller.decide().source)
            if period == restart_in:
                controller = _controller(store, io, clock)
                assert controller.decide().period - P0 == period  # the same period, not decided again
            _next_period(clock)
        return sources

    uninterrupted = run(None)
    assert "policy" in uninterrupted and uninterrupted[-1] != "policy"  # the frozen rule fires
    assert run(2) == uninterrupted  # the restart replays the decided period's readings too


def test_a_reading_stamped_ahead_of_the_clock_is_stale():
    shield = _shield()
    max_age = timedelta(seconds=float(SHIELD["max_age_s"]))
    now = T0 + timedelta(hours=5)
    for ahead, stale in [(timedelta(hours=24), True), (max_age / 2, False)]:
        readings = _readings(now)
        readings["supply_temp"] = Reading(36.0, True, now + ahead)
        rules = [r for r in shield.assess(readings, now, 5).rules if r["reason"].startswith("supply_temp")]
        assert bool(rules) == stale and (not stale or "ahead of the controller's clock" in rules[0]["reason"])


class _Crash(BaseException):
    """The process dies between recording a decision and writing it."""


def test_a_setpoint_recorded_before_a_crash_meets_the_restarted_limits(tmp_path):
    """Review, 2026-12-22: the restart wrote the recorded 44 C although the operator had lowered
    ``supply_temp_max`` to 42 C for the restart; it is checked against the new limits now and not written."""
    clock = SimulatedClock(T0)
    store = SQLiteStore(tmp_path / "s.sqlite")
    io = _IO(clock)
    first = _controller(store, io, clock, setpoints=[40.0, 44.0])
    first.decide()  # period 0: 40 C written
    _next_period(clock)

    def crash(values):
        raise _Crash

    io.write = crash
    try:
        first.decide()  # period 1: 44 C recorded, then the process dies before the write
    except _Crash:
        pass
    assert store.decision(P0 + 1).setpoint == 44.0 and not store.decision(P0 + 1).written
    io.write = _IO.write.__get__(io)
    restarted = _controller(store, io, clock, setpoints=[41.0] * 3, supply_temp_max=42.0)
    restarted.decide()  # the same period: 44 C breaks the new bound, nothing written
    _next_period(clock)
    restarted.decide()
    ramp = float(SHIELD["ramp_k_per_period"])  # from the measured 36 C: period 1 never reached the plant
    assert [v[SETPOINT] for _, v in io.written] == [40.0, min(41.0, 36.0 + ramp)]
    # within the limits it is written on the restart, as before
    again = _controller(SQLiteStore(tmp_path / "t.sqlite"), _IO(clock), clock, setpoints=[40.0])
    assert again.decide().written


def test_shield_and_site_settings_that_would_fail_unsafe_are_refused(tmp_path):
    """A misspelt frozen signal switched its stuck-sensor check off; a half-hour UTC offset was rounded to
    even; a CSV replay at another period read the wrong hour of day (review, 2026-12-22)."""
    import pytest

    with pytest.raises(ValueError, match=r"frozen.signals names unknown signals \['outdoor'\]"):
        _shield(frozen={"signals": ["outdoor", "return_temp"], "periods": 4})
    with pytest.raises(ValueError, match=r"ranges names unknown signals \['outdoor'\]"):
        _shield(ranges={**SHIELD["ranges"], "outdoor": [-50.0, 50.0]})
    clock = SimulatedClock(T0)
    with pytest.raises(ValueError, match="utc_offset_hours must be whole hours"):
        SupervisoryController(
            env=_SiteEnv(), policy=_Policy([]), policy_name="test", curve=(38.0, -0.6), shield=_shield(), io=_IO(clock),
            store=SQLiteStore(tmp_path / "s.sqlite"), clock=clock, mode="live", history_hours=0, utc_offset_hours=5.5,
            season_start=T0,
        )  # fmt: skip
    from torchdh.deploy.build import open_site

    cfg = compose_config(["control.io=csv", "control.io.path=unused.csv", "control.period_seconds=1800"], "control")
    with pytest.raises(ValueError, match="keep control.period_seconds=3600"):
        open_site(cfg, None, tmp_path)


def test_the_store_names_the_agent_file_that_decided(tmp_path):
    """``control.policy.checkpoint=latest`` is resolved at every start: a newer agent.pt went live after a restart
    and every row still said ``agent``; the record holds the file and its digest now (review, 2026-12-22)."""
    from torchdh.deploy.build import PolicyChoice

    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    a.write_bytes(b"one agent")
    b.write_bytes(b"another agent")
    names = [PolicyChoice("agent", path, "").record_name for path in (a, b)]
    assert names[0] != names[1] and names[0].startswith(f"agent:{a}@")
    assert PolicyChoice("water_curve", None, "").record_name == "water_curve"
