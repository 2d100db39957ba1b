"""The controller's decisions across failed writes, restarts and mode switches, and the shield's clock checks.

The project's own pieces throughout: the site env and policy of :func:`make_site_env` (the policy through the
agent loader extension point, proposing the setpoints of a plan file), the measured-file interface
(``control.io=csv``, :class:`CsvReplayIO`) with faults injected into its writes, the :class:`Shield`,
:class:`SupervisoryController` and :class:`SQLiteStore`; each case runs in well under a second. The loop on the
simulated substation over OPC UA is ``tests/test_deploy_loop.py``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path

import torch

from torchdh.artifacts import Artifacts
from torchdh.config import compose_config
from torchdh.deploy import SupervisoryController, make_site_env, open_site
from torchdh.deploy.build import PolicyChoice, SiteConnection
from torchdh.deploy.clock import period_index, period_start
from torchdh.deploy.shield import Shield, ShieldConfig
from torchdh.deploy.signals import HEARTBEAT, SETPOINT, IOUnavailable, Reading, indoor_signals
from torchdh.deploy.store import SQLiteStore
from torchdh.envs.factory import EnvArtifacts
from torchdh.supply import SETPOINT_KEY
from torchdh.utils.io import to_plain

ROOMS = ["1S", "1W", "2E", "3E", "3W", "4W", "5E", "5S", "6E", "6S", "6W"]
T0 = datetime(2019, 2, 10, 0, tzinfo=UTC)
SHIELD = to_plain(compose_config([], config_name="control").control.shield)
CURVE = (38.0, -0.6)  # the fallback water curve, C and K/K
SUPPLY = 36.0  # C, the measured supply of every row


def _shield(**changes) -> Shield:
    return Shield(ShieldConfig.from_mapping({**SHIELD, **changes}), ROOMS)


def _readings(when: datetime, supply: float = SUPPLY) -> dict[str, Reading]:
    """Valid readings; every indoor room moves a little each hour (never frozen)."""
    base = {"outdoor_temp": -3.0, "ghi": 100.0, "supply_temp": supply, "return_temp": 29.0, "mass_flow": 1.3}
    out = {name: Reading(value, True, when) for name, value in base.items()}
    for i, name in enumerate(indoor_signals(ROOMS)):
        out[name] = Reading(20.0 + 0.01 * i + 0.001 * when.hour, True, when)
    return out


def scripted_loader(checkpoint, env, cfg):
    """``control.policy.loader``: a policy proposing the setpoints of the JSON list ``checkpoint`` in turn."""
    setpoints = json.loads(Path(checkpoint).read_text())

    def policy(td):
        return td.set(SETPOINT_KEY, torch.full((1, 1), float(setpoints.pop(0))))

    return policy


@dataclass
class _Site:
    """A measured file replayed through ``control.io=csv``, the composed config and one store."""

    cfg: object
    connection: SiteConnection
    store: SQLiteStore
    folder: Path

    @property
    def io(self):
        return self.connection.io

    @property
    def clock(self):
        return self.connection.clock

    def period(self) -> int:
        """The decision's index in the replay (0: its first)."""
        return period_index(self.clock.now(), 3600) - period_index(self.io.start_time(), 3600)

    def next_period(self) -> None:
        self.clock.sleep_until(period_start(period_index(self.clock.now(), 3600) + 1, 3600))

    def sent(self) -> list[float]:
        return [row[SETPOINT] for row in self.io.written]


def _site(tmp_path: Path, *, hours: int = 10, drop_outdoor=(), frozen: bool = False, fail_writes=()) -> _Site:
    """A site whose file varies every signal by the hour (``frozen``: the outdoor and return temperatures never
    change) with the outdoor reading missing at the decisions ``drop_outdoor``, its writes refused by the PLC at
    the decisions ``fail_writes``; the policy needs one past period (``env.history.hours=1``)."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    rows = ["timestamp,outdoor_temp,ghi,supply_temp,return_temp,mass_flow," + ",".join(indoor_signals(ROOMS))]
    for h in range(hours + 1):  # decision k reads the outdoor temperature of row k + 1, the rest of row k
        outdoor = "" if h - 1 in drop_outdoor else f"{-3.0 + (0 if frozen else 0.1 * h):.2f}"
        back = 29.0 + (0 if frozen else 0.05 * h)
        indoor = ",".join(f"{20.0 + 0.01 * i + 0.001 * h:.3f}" for i in range(len(ROOMS)))
        rows.append(f"{(T0 + timedelta(hours=h)).isoformat()},{outdoor},100,{SUPPLY},{back:.2f},1.3,{indoor}")
    (tmp_path / "site.csv").write_text("\n".join(rows) + "\n")
    overrides = ["control.io=csv", f"control.io.path={tmp_path / 'site.csv'}", "env.history.hours=1",
                 f"env.water_curve=[{CURVE[0]},{CURVE[1]}]", "control.policy.action_mode=absolute",
                 "control.policy.loader=test_deploy_controller:scripted_loader"]  # fmt: skip
    cfg = compose_config(overrides, config_name="control")
    site = _Site(
        cfg, open_site(cfg, Artifacts(env=EnvArtifacts()), tmp_path), SQLiteStore(tmp_path / "s.sqlite"), tmp_path
    )
    if fail_writes:
        write = site.io.write

        def refusing(values):
            if site.period() in fail_writes:
                raise IOUnavailable("the PLC refused the write (test)")
            write(values)

        site.io.write = refusing
    return site


def _controller(
    site: _Site, setpoints=(40.0,) * 12, mode: str = "live", utc_offset_hours: float = 8, **shield
) -> SupervisoryController:
    """A controller (a start or a restart) on the site, its policy proposing ``setpoints`` in turn."""
    plan = site.folder / f"plan-{len(list(site.folder.glob('plan-*.json')))}.json"
    plan.write_text(json.dumps(list(setpoints)))
    env, policy = make_site_env(site.cfg, Artifacts(env=EnvArtifacts()), PolicyChoice("agent", plan, ""), ROOMS)
    return SupervisoryController(
        env=env, policy=policy, policy_name="scripted", curve=CURVE, shield=_shield(**shield), io=site.io,
        store=site.store, clock=site.clock, mode=mode, history_hours=int(site.cfg.env.history.hours),
        utc_offset_hours=utc_offset_hours, season_start=site.connection.season_start,
    )  # fmt: skip


def test_the_ramp_starts_from_the_setpoint_the_plant_got(tmp_path):
    site = _site(tmp_path, fail_writes={2})
    ramp = float(SHIELD["ramp_k_per_period"])
    decisions = _controller(site, setpoints=[40.0, 50.0, 50.0]).run(4)
    assert [d.source for d in decisions] == ["fallback", "policy", "policy", "policy"]  # one period of history first
    assert [d.written for d in decisions] == [True, True, False, True]
    sent = site.sent()
    # the third write failed: the fourth ramps from the measured supply (36 C), not from the unwritten setpoint
    assert sent[-1] == SUPPLY + ramp and decisions[2].setpoint == 40.0 + ramp
    assert sent[0] == decisions[0].setpoint  # the curve, while the history fills


def test_a_live_restart_inside_a_shadow_period_writes_nothing_until_the_next(tmp_path):
    site = _site(tmp_path)
    shadow = _controller(site, mode="shadow").decide()
    assert shadow.mode == "shadow" and shadow.heartbeat is None
    live = _controller(site, mode="live")
    assert live.decide().period == shadow.period and site.io.written == []  # raised a TypeError before
    site.next_period()
    assert live.decide().written and site.io.written[0][HEARTBEAT] == 1


def test_the_heartbeat_goes_on_across_a_withheld_period_and_a_restart(tmp_path):
    site = _site(tmp_path, drop_outdoor={2})
    controller = _controller(site, outdoor_hold_periods=0)
    for decision in range(4):
        if decision == 3:  # restarted after the withheld period (its row has no heartbeat)
            controller = _controller(site, outdoor_hold_periods=0)
        assert (controller.decide().heartbeat is None) == (decision == 2)
        site.next_period()
    assert [row[HEARTBEAT] for row in site.io.written] == [1, 2, 3]  # was [1, 2, 2]: the PLC saw no change


def test_a_restart_inside_a_decided_period_keeps_the_shields_counts(tmp_path):
    def run(restart_in: int | None) -> list[str]:
        site = _site(tmp_path / f"restart{restart_in}", frozen=True)  # the frozen rule fires
        controller, sources = _controller(site), []
        for decision in range(7):
            sources.append(controller.decide().source)
            if decision == restart_in:
                controller = _controller(site)
                assert site.store.decision(controller.decide().period).source == sources[-1]  # not decided again
            site.next_period()
        return sources

    uninterrupted = run(None)
    assert "policy" in uninterrupted and uninterrupted[-1] != "policy"  # the frozen rule fires
    assert run(3) == uninterrupted  # the restart replays the decided period's readings too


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
    site = _site(tmp_path)
    first = _controller(site, setpoints=[40.0, 44.0])
    for _ in range(2):  # the curve (the history fills), then 40 C written
        first.decide()
        site.next_period()
    write = site.io.write

    def crash(values):
        raise _Crash

    site.io.write = crash
    try:
        first.decide()  # 44 C recorded, then the process dies before the write
    except _Crash:
        pass
    period = period_index(site.clock.now(), 3600)
    assert site.store.decision(period).setpoint == 44.0 and not site.store.decision(period).written
    site.io.write = write
    restarted = _controller(site, setpoints=[41.0] * 3, supply_temp_max=42.0)
    restarted.decide()  # the same period: 44 C breaks the new bound, nothing written
    site.next_period()
    restarted.decide()
    ramp = float(SHIELD["ramp_k_per_period"])  # from the measured 36 C: the 44 C never reached the plant
    assert site.sent()[1:] == [40.0, min(41.0, SUPPLY + ramp)]
    # within the limits it is written on the restart, as before
    again = _site(tmp_path / "again")
    assert _controller(again, setpoints=[40.0]).decide().written


def test_shield_and_site_settings_that_would_fail_unsafe_are_refused(tmp_path):
    """A misspelt frozen signal switched its stuck-sensor check off; a half-hour UTC offset was rounded to
    even; a CSV replay at another period read the wrong hour of day (review, 2026-12-22)."""
    import pytest

    with pytest.raises(ValueError, match=r"frozen.signals names unknown signals \['outdoor'\]"):
        _shield(frozen={"signals": ["outdoor", "return_temp"], "periods": 4})
    with pytest.raises(ValueError, match=r"ranges names unknown signals \['outdoor'\]"):
        _shield(ranges={**SHIELD["ranges"], "outdoor": [-50.0, 50.0]})
    with pytest.raises(ValueError, match="utc_offset_hours must be whole hours"):
        _controller(_site(tmp_path / "site"), utc_offset_hours=5.5)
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
