"""The shield: each measurement rule and setpoint rule, and properties over random inputs."""

from __future__ import annotations

import math
from datetime import UTC, datetime, timedelta

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from torchdh.config import compose_config
from torchdh.deploy.shield import Shield, ShieldConfig
from torchdh.deploy.signals import Reading, indoor_signals
from torchdh.utils.io import to_plain

ROOMS = ["1S", "1W", "2E", "3E", "3W", "4W", "5E", "5S", "6E", "6S", "6W"]
NOW = datetime(2019, 2, 10, 12, tzinfo=UTC)


@pytest.fixture(scope="module")
def shield_cfg() -> dict:
    return to_plain(compose_config([], config_name="control").control.shield)


def _shield(shield_cfg: dict, **changes) -> Shield:
    return Shield(ShieldConfig.from_mapping({**shield_cfg, **changes}), ROOMS)


def _readings(indoor: float = 18.0, when: datetime = NOW, **values) -> dict[str, Reading]:
    base = {"outdoor_temp": -3.0, "ghi": 100.0, "supply_temp": 36.0, "return_temp": 29.0, "mass_flow": 1.3}
    base.update(values)
    out = {k: Reading(v, True, when) for k, v in base.items()}
    for i, signal in enumerate(indoor_signals(ROOMS)):
        out[signal] = Reading(indoor + 0.01 * i, True, when)
    return out


def _rules(assessment) -> dict[str, str]:
    return {r["rule"]: r["reason"] for r in assessment.rules}


def test_the_default_config_is_read_and_clean_readings_pass(shield_cfg):
    shield = _shield(shield_cfg)
    a = shield.assess(_readings(), NOW, 0)
    assert a.policy_allowed and a.rules == [] and a.outdoor_temp == -3.0
    assert a.observation["indoor_temp"][3] == pytest.approx(18.03)


@pytest.mark.parametrize(
    ("reading", "expect"),
    [
        (None, "missing"),
        (Reading(math.nan, False, NOW, "BadSensorFailure"), "bad_status: BadSensorFailure"),
        (Reading(math.nan, True, NOW), "nan"),
        (Reading(-3.0, True, NOW - timedelta(hours=3)), "stale"),
        (Reading(-3.0, True, None), "stale: no source timestamp"),
        (Reading(77.0, True, NOW), "out_of_range"),
    ],
)
def test_an_invalid_outdoor_reading_blocks_the_policy_and_holds_the_last_value(shield_cfg, reading, expect):
    shield = _shield(shield_cfg)
    shield.assess(_readings(outdoor_temp=-4.5), NOW - timedelta(hours=1), -1)
    readings = _readings()
    if reading is None:
        del readings["outdoor_temp"]
    else:
        readings["outdoor_temp"] = reading
    a = shield.assess(readings, NOW, 0)
    assert not a.policy_allowed
    assert expect in _rules(a)["measurement"]
    assert a.observation["outdoor_temp"] == -4.5 and a.outdoor_temp == -4.5  # held


def test_the_held_outdoor_temperature_expires_and_then_nothing_is_written(shield_cfg):
    shield = _shield(shield_cfg, outdoor_hold_periods=2)
    shield.assess(_readings(), NOW, 0)
    for period in (1, 2, 3):
        readings = _readings()
        del readings["outdoor_temp"]
        a = shield.assess(readings, NOW, period)
        assert (a.outdoor_temp is not None) == (period <= 2)
    setpoint, source, rules = shield.decide(proposed=None, curve=None, previous=35.0, fallback_reason="measurement: x")
    assert setpoint is None and source == "none" and "no_outdoor_temp" in {r["rule"] for r in rules}


def test_a_bad_unused_signal_is_recorded_but_does_not_block(shield_cfg):
    shield = _shield(shield_cfg)
    readings = _readings()
    readings["ghi"] = Reading(math.nan, False, NOW, "BadNoCommunication")
    a = shield.assess(readings, NOW, 0)
    assert a.policy_allowed and "ghi bad_status" in _rules(a)["measurement_unused"]


def test_a_few_bad_indoor_sensors_are_imputed_too_many_block(shield_cfg):
    shield = _shield(shield_cfg, min_valid_indoor=6)
    readings = _readings()
    readings["indoor_temp_1S"] = Reading(18.0 + 80.0, True, NOW)  # a spike
    readings["indoor_temp_2E"] = Reading(math.nan, False, NOW, "BadSensorFailure")
    a = shield.assess(readings, NOW, 0)
    assert a.policy_allowed and "indoor_imputed" in _rules(a)
    valid = [v for v, ok in zip(a.observation["indoor_temp"], a.valid_rooms) if ok]
    assert a.observation["indoor_temp"][0] == pytest.approx(sum(valid) / len(valid))
    for room in ROOMS[:6]:
        readings[f"indoor_temp_{room}"] = Reading(math.nan, False, NOW, "BadNoCommunication")
    a = shield.assess(readings, NOW, 1)
    assert not a.policy_allowed and "5 of 11 valid" in _rules(a)["indoor_sensors"]


def test_a_stuck_sensor_is_found_after_the_configured_periods(shield_cfg):
    shield = _shield(shield_cfg, frozen={"signals": ["outdoor_temp"], "periods": 3})
    found = [("measurement" in _rules(shield.assess(_readings(outdoor_temp=-2.25), NOW, p))) for p in range(4)]
    assert found == [False, False, True, True]
    assert shield.assess(_readings(outdoor_temp=-2.5), NOW, 4).policy_allowed  # moving again


def test_a_return_above_the_supply_is_implausible(shield_cfg):
    a = _shield(shield_cfg).assess(_readings(return_temp=39.0), NOW, 0)
    assert not a.policy_allowed and "return_above_supply" in _rules(a)["measurement"]


def test_the_comfort_floor_raises_the_setpoint_after_the_configured_hours(shield_cfg):
    shield = _shield(shield_cfg, comfort_floor={"temp": 16.0, "hours": 2, "margin": 2.0})
    for period in range(2):
        readings = _readings()
        readings["indoor_temp_3E"] = Reading(15.5, True, NOW)
        shield.assess(readings, NOW, period)
    setpoint, source, rules = shield.decide(proposed=30.0, curve=33.0, previous=30.0, fallback_reason=None)
    assert source == "policy" and setpoint == 34.0  # the ramp (4 K) lets 35 reach 34 from 30
    assert {r["rule"] for r in rules} == {"comfort_floor", "ramp"}


def test_deviation_bounds_and_ramp_in_order(shield_cfg):
    shield = _shield(shield_cfg, max_deviation=3.0)
    setpoint, _, rules = shield.decide(proposed=41.0, curve=35.0, previous=37.0, fallback_reason=None)
    assert setpoint == 38.0 and [r["rule"] for r in rules] == ["max_deviation"]
    setpoint, _, rules = _shield(shield_cfg).decide(proposed=58.0, curve=35.0, previous=49.0, fallback_reason=None)
    assert setpoint == 50.0 and [r["rule"] for r in rules] == ["bounds"]
    setpoint, _, rules = _shield(shield_cfg).decide(proposed=44.0, curve=35.0, previous=36.0, fallback_reason=None)
    assert setpoint == 40.0 and [r["rule"] for r in rules] == ["ramp"]


@pytest.mark.parametrize("reason", ["policy_error: RuntimeError: boom", "policy_timeout: 1000 ms", "history: 3 of 24"])
def test_a_fallback_uses_the_curve_and_names_the_reason(shield_cfg, reason):
    setpoint, source, rules = _shield(shield_cfg).decide(
        proposed=None, curve=33.5, previous=34.0, fallback_reason=reason
    )
    assert setpoint == 33.5 and source == "fallback" and rules[0]["rule"] == reason.split(":")[0]


def test_a_non_finite_proposal_falls_back(shield_cfg):
    setpoint, source, rules = _shield(shield_cfg).decide(
        proposed=math.nan, curve=33.5, previous=34.0, fallback_reason=None
    )
    assert setpoint == 33.5 and source == "fallback" and rules[0]["rule"] == "policy_nonfinite"


def test_bad_config_values_are_refused_with_the_key(shield_cfg):
    with pytest.raises(ValueError, match="ramp_k_per_period"):
        ShieldConfig.from_mapping({**shield_cfg, "ramp_k_per_period": -1})
    with pytest.raises(ValueError, match="supply_temp_min < supply_temp_max"):
        ShieldConfig.from_mapping({**shield_cfg, "supply_temp_min": 60})
    with pytest.raises(ValueError, match="min_valid_indoor=12"):
        Shield(ShieldConfig.from_mapping({**shield_cfg, "min_valid_indoor": 12}), ROOMS)
    with pytest.raises(ValueError, match="min_valid_indoor >= 1"):
        ShieldConfig.from_mapping({**shield_cfg, "min_valid_indoor": 0})
    unset = ShieldConfig.from_mapping({**shield_cfg, "min_valid_indoor": None})  # 6, or all but one of fewer
    assert Shield(unset, ROOMS).config.min_valid_indoor == min(6, len(ROOMS) - 1)
    assert Shield(unset, ["a", "b", "c"]).config.min_valid_indoor == 2


finite = st.floats(-1e6, 1e6, allow_nan=False)
anything = st.one_of(finite, st.just(math.nan), st.just(math.inf), st.none())


@settings(max_examples=300, deadline=None)
@given(
    proposed=anything,
    curve=st.one_of(st.floats(20.0, 50.0), st.none()),
    previous=st.floats(20.0, 50.0),
    deviation=st.one_of(st.none(), st.floats(0.0, 10.0)),
    fail=st.booleans(),
)
def test_property_every_setpoint_is_in_bounds_and_ramp_limited(shield_cfg, proposed, curve, previous, deviation, fail):
    shield = _shield(shield_cfg, max_deviation=deviation)
    setpoint, source, _ = shield.decide(
        proposed=proposed, curve=curve, previous=previous, fallback_reason="policy_error: x" if fail else None
    )
    if setpoint is None:
        assert curve is None and source == "none"
        return
    assert 20.0 <= setpoint <= 50.0
    assert abs(setpoint - previous) <= 4.0 + 1e-9
    if source == "policy":
        assert not fail and proposed is not None and math.isfinite(proposed)


@pytest.mark.parametrize(
    ("proposed", "curve", "previous", "deviation", "expect", "rule"),
    [
        (52.0, 35.0, 49.0, None, 50.0, "bounds"),  # just above the top, within the ramp: clipped all the same
        (18.5, 22.0, 21.0, None, 20.0, "bounds"),  # just below the bottom
        (29.0, 35.0, 33.0, 3.0, 32.0, "max_deviation"),  # below the curve by more than the deviation
    ],
)
def test_a_setpoint_just_past_a_limit_is_held_at_it(shield_cfg, proposed, curve, previous, deviation, expect, rule):
    """The limits hold at their edges (a bound off by a few K, or a one-sided deviation, passed every test before)."""
    shield = _shield(shield_cfg, max_deviation=deviation)
    setpoint, source, rules = shield.decide(proposed=proposed, curve=curve, previous=previous, fallback_reason=None)
    assert setpoint == expect and source == "policy" and [r["rule"] for r in rules] == [rule]
