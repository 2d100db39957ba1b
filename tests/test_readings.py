"""One set of reading rules (torchdh.readings): the measured-data loader refuses what the shield refuses.

Also :func:`torchdh.supply.limit_setpoint`, the setpoint limits the shield and the environment share.
"""

from __future__ import annotations

import math
import re
from datetime import UTC, datetime, timedelta

import numpy as np
import pandas as pd
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchdh.config import compose_config
from torchdh.deploy.shield import Shield, ShieldConfig
from torchdh.deploy.signals import Reading
from torchdh.readings import DEFAULT_RULES, ReadingRules, same_value_runs
from torchdh.supply import limit_setpoint
from torchdh.surrogate.measured import MeasuredDataError, SiteLocation, load_measured_csv
from torchdh.utils.io import to_plain

SITE = SiteLocation(latitude=39.80, longitude=116.47, elevation=32.0, utc_offset=8)
ROWS = 24
TIMES = pd.date_range("2021-02-01", periods=ROWS, freq="h", tz=SITE.tz)
COLUMNS = ("outdoor_temp", "ghi", "supply_temp", "mass_flow", "return_temp", "indoor_temp_a", "indoor_temp_b")


@pytest.fixture(scope="module")
def shield_cfg() -> dict:
    return to_plain(compose_config([], config_name="control").control.shield)


def _table() -> pd.DataFrame:
    """A clean day: every value moves every hour, the return 8-10 K below the supply (exact binary steps)."""
    i = np.arange(ROWS, dtype=np.float64)
    ghi = np.where((TIMES.hour >= 8) & (TIMES.hour <= 16), 100.0 + 8 * i, 0.0)
    values = [-5 + 0.25 * i, ghi, 40 + 0.125 * i, 1 + 0.0625 * i, 31 + 0.0625 * i, 20 + 0.03125 * i, 21 - 0.03125 * i]
    table = pd.DataFrame(dict(zip(COLUMNS, values)))
    table.insert(0, "timestamp", [t.isoformat(timespec="minutes") for t in TIMES])
    return table


def _write(table: pd.DataFrame, path) -> str:
    path.write_text(table.to_csv(index=False, float_format="%.5f"))
    return str(path)


def _load(path):
    return load_measured_csv(path, SITE, min_segment_hours=4)


def _shield_firings(shield_cfg: dict, table: pd.DataFrame) -> list[list[str]]:
    """The table's rows fed to the shield, one period each: per row, the reasons of the rules that fired."""
    shield = Shield(ShieldConfig.from_mapping({**shield_cfg, "min_valid_indoor": 1}), ["a", "b"])
    out = []
    for period, row in enumerate(table.itertuples(index=False)):
        now = datetime(2021, 2, 1, tzinfo=UTC) + timedelta(hours=period)
        readings = {c: Reading(float(getattr(row, c)), True, now) for c in COLUMNS}
        out.append([r["reason"] for r in shield.assess(readings, now, period).rules])
    return out


def test_the_rules_defaults_are_the_controllers_config(shield_cfg):
    """The loader's default thresholds are those of control.shield (conf/control/default.yaml)."""
    assert ReadingRules.from_mapping(shield_cfg) == DEFAULT_RULES
    assert ShieldConfig.from_mapping(shield_cfg).readings == DEFAULT_RULES


def test_a_clean_file_passes_the_loader_and_the_shield(shield_cfg, tmp_path):
    table = _table()
    assert _load(_write(table, tmp_path / "clean.csv")).hours == ROWS
    assert all(not reasons for reasons in _shield_firings(shield_cfg, table))


def test_swapped_supply_and_return_columns_are_refused_naming_file_line_and_rule(tmp_path):
    table = _table().rename(columns={"supply_temp": "return_temp", "return_temp": "supply_temp"})
    path = _write(table, tmp_path / "swapped.csv")
    with pytest.raises(MeasuredDataError) as err:
        _load(path)
    message = str(err.value)
    assert message.startswith(f"{path}: column 'return_temp', line 2: rule return_above_supply at 2021-02-01T00:00")
    assert "(24 of 24 rows)" in message and "supply and return columns (or sensors) swapped?" in message


def test_a_frozen_indoor_sensor_is_refused_naming_its_run(tmp_path):
    table = _table()
    table.loc[5:10, "indoor_temp_b"] = 21.5  # rows 5-10: lines 7-12
    path = _write(table, tmp_path / "frozen.csv")
    with pytest.raises(MeasuredDataError) as err:
        _load(path)
    assert str(err.value).startswith(
        f"{path}: column 'indoor_temp_b', line 7: rule frozen: indoor sensor frozen at 21.5 from "
        "2021-02-01T05:00+08:00 to 2021-02-01T10:00+08:00 (lines 7-12, 6 equal readings in a row, >= 4)"
    )


#: rule -> (the signal, the column's edit that breaks it, the edit that just keeps it). The shield's
#: defaults: ranges (supply 5..100 C, indoor 0..40 C), 2 K return above supply, 4 equal readings.
CASES = {
    "return_above_supply": (
        "return_temp",
        lambda t: t.loc[6, "supply_temp"] + 2.25,
        lambda t: t.loc[6, "supply_temp"] + 2.0,
    ),
    "frozen_indoor": ("indoor_temp_b", (7, 4, 19.5), (7, 3, 19.5)),
    "frozen_outdoor": ("outdoor_temp", (3, 4, -4.0), (3, 3, -4.0)),
    "frozen_return": ("return_temp", (10, 4, 31.5), (10, 3, 31.5)),
    "out_of_range_supply": ("supply_temp", 100.25, 100.0),
    "out_of_range_indoor": ("indoor_temp_a", 40.5, 40.0),
}


def _edit(table: pd.DataFrame, signal: str, edit) -> tuple[pd.DataFrame, int]:
    """Apply one case's edit; returns the table and the row where the shield should fire."""
    table = table.copy()
    if isinstance(edit, tuple):  # (first row, run length, value): a stuck sensor
        first, length, value = edit
        table.loc[first : first + length - 1, signal] = value
        return table, first + length - 1  # the shield finds it at the run's last reading
    table.loc[6, signal] = edit(table) if callable(edit) else edit
    return table, 6


@pytest.mark.parametrize("case", list(CASES))
def test_the_loader_and_the_shield_refuse_the_same_rows_by_the_same_rule(shield_cfg, tmp_path, case):
    signal, broken, kept = CASES[case]
    rule = case.rpartition("_")[0] if case.startswith(("frozen", "out_of_range")) else case
    table, row = _edit(_table(), signal, broken)
    path = _write(table, tmp_path / f"{case}.csv")
    with pytest.raises(MeasuredDataError, match=rf"column '{signal}', line \d+: .*rule {rule}") as err:
        _load(path)
    lines = [int(n) for n in re.findall(r"line (\d+)", str(err.value))[:1]]
    assert lines == [2 + (row - broken[1] + 1 if isinstance(broken, tuple) else row)]  # the first line at fault
    firings = _shield_firings(shield_cfg, table)
    first = next(p for p, reasons in enumerate(firings) if any(f"{rule}:" in r for r in reasons))
    assert first == row and signal.removeprefix("indoor_temp_") in next(r for r in firings[row] if rule in r)
    # one step short of the rule: both accept
    table, _ = _edit(_table(), signal, kept)
    assert _load(_write(table, tmp_path / f"{case}_kept.csv")).hours == ROWS
    assert all(not reasons for reasons in _shield_firings(shield_cfg, table))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.sampled_from([1.0, 2.0, math.nan]), min_size=1, max_size=12))
def test_one_reading_at_a_time_counts_the_runs_of_the_whole_column(values):
    """The shield counts run by run, the loader over the column: the same counts."""
    last, run, counts = math.nan, 0, []
    for v in values:
        (run,) = same_value_runs(v, last, run)
        last = v
        counts.append(int(run))
    assert counts == same_value_runs(values).tolist()


# ------------------------------------------------------------------ limit_setpoint
def test_limit_setpoint_ramps_bounds_and_batches():
    t = lambda *x: torch.tensor(x, dtype=torch.float64)  # noqa: E731
    # ramp up and down by at most 4 K, then the bounds [25, 75]; no ramp with None or no previous setpoint
    got = limit_setpoint(
        t(50.0, 30.0, 41.0, 90.0, 10.0, 60.0), t(40.0, 40.0, 40.0, 74.0, 30.0, math.nan), 25.0, 75.0, 4.0
    )
    assert got.tolist() == [44.0, 36.0, 41.0, 75.0, 26.0, 60.0]
    assert limit_setpoint(t(50.0, 80.0, 10.0), t(40.0, 40.0, 40.0), 25.0, 75.0, None).tolist() == [50.0, 75.0, 25.0]
    # a previous setpoint more than the ramp outside the bounds: the nearer bound
    assert limit_setpoint(t(90.0, 10.0), t(90.0, 10.0), 25.0, 75.0, 4.0).tolist() == [75.0, 25.0]
    batched = limit_setpoint(torch.full((3, 2), 60.0), torch.full((3, 1), 50.0), 25.0, 75.0, 2.5)
    assert batched.shape == (3, 2) and bool((batched == 52.5).all())
    with pytest.raises(ValueError, match="max_ramp"):
        limit_setpoint(t(50.0), t(40.0), 25.0, 75.0, -1.0)


@settings(max_examples=300, deadline=None)
@given(st.floats(-50, 150), st.floats(-50, 150), st.floats(0, 20))
def test_limit_setpoint_gives_the_shields_order_bounds_ramp_bounds(setpoint, previous, ramp):
    """The shield clips to the bounds, then limits the ramp, then clips again: the same value."""
    low, high = 25.0, 75.0
    bounded = min(max(setpoint, low), high)
    shield = min(max(min(max(bounded, previous - ramp), previous + ramp), low), high)
    got = limit_setpoint(
        torch.tensor(setpoint, dtype=torch.float64), torch.tensor(previous, dtype=torch.float64), low, high, ramp
    )
    assert float(got) == shield
