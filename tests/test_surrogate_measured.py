"""Measured-data CSV: export -> load round trip, gap handling and every validation error."""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd
import pytest
import torch
from surrogate_toy import toy_dataset

from torchdh.surrogate.measured import (
    MeasuredDataError,
    SiteLocation,
    export_measured_csv,
    load_measured_csv,
    split_by_time,
)
from torchdh.surrogate.sequences import hourly_view

SITE = SiteLocation(latitude=39.80, longitude=116.47, elevation=32.0, utc_offset=8)


@pytest.fixture(scope="module")
def seasons():
    return hourly_view(toy_dataset(n_seasons=2, hours=200, n_rooms=3, seed=1))


@pytest.fixture()
def csv_path(seasons, tmp_path):
    starts = ["2021-02-01 00:00", "2022-02-01 00:00"]
    return export_measured_csv(tmp_path / "substation.csv", seasons, starts, SITE, room_names=["a", "b", "c"])


def rewrite(path, edit):
    df = pd.read_csv(path, dtype=str)
    df = edit(df)
    df.to_csv(path, index=False)
    return path


def test_round_trip_values_segments_and_angles(seasons, csv_path, caplog):
    with caplog.at_level(logging.WARNING):
        data = load_measured_csv(csv_path, SITE, n_rooms=3)
    assert data.room_names == ("a", "b", "c")
    assert len(data.segments) == 2 and [s.batch_size[0] for s in data.segments] == [200, 200]
    # the gap is logged with its size: 2021-02-09 07:00 -> 2022-02-01 00:00
    assert any("gap: 8560 missing hour(s)" in r.message and "line 202" in r.message for r in caplog.records)
    seg = data.segments[1]
    for key in ("outdoor_temp", "supply_temp", "mass_flow", "return_temp", "indoor_temp"):
        torch.testing.assert_close(seg[key], seasons[1][key].float(), atol=1e-3, rtol=0)
    assert torch.equal(seg["hour_of_day"], (torch.arange(200) % 24).float())
    # solar angles from the timestamps: Beijing (39.8 N), 1 Feb 2022, 12:30 local is near solar
    # noon: altitude ~ 90 - 39.8 - 17.2 (declination) = 33 deg, azimuth ~ 180
    assert 32.5 < float(seg["solar_altitude"][12]) < 34.0 and 175 < float(seg["solar_azimuth"][12]) < 185
    assert float(seg["solar_altitude"][0]) < -40  # past midnight
    facade = seg["facade_irradiance"]
    assert facade.shape == (200, 4) and float(facade.min()) >= 0
    assert float(facade[12, 1]) > float(facade[12, 3])  # at noon the south facade beats the north one
    assert torch.all(facade[seg["ghi"] == 0] == 0)


def test_split_by_time_fractions(csv_path):
    data = load_measured_csv(csv_path, SITE)
    pieces, labels = split_by_time(data, [0.4, 0.1, 0.5])
    assert labels == [0, 1, 2] and [p.batch_size[0] for p in pieces] == [160, 40, 200]
    with pytest.raises(ValueError, match="summing to 1"):
        split_by_time(data, [0.5, 0.5, 0.5])


def test_gap_error_policy_and_short_segments(csv_path, caplog):
    with pytest.raises(MeasuredDataError, match=r"line 202: gap of \d+ h"):
        load_measured_csv(csv_path, SITE, on_gap="error")
    rewrite(csv_path, lambda df: df.drop(index=range(100, 150)))  # a 50-hour hole in season 1
    with caplog.at_level(logging.WARNING):
        data = load_measured_csv(csv_path, SITE)
    # season 1 becomes segments of 100 h and 50 h: both shorter than 120 h, dropped and logged
    assert [s.batch_size[0] for s in data.segments] == [200]
    assert sum("dropped" in r.message for r in caplog.records) == 2


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda df: df.drop(columns=["supply_temp"]), r"missing column\(s\) \['supply_temp'\]"),
        (lambda df: df.drop(columns=[c for c in df.columns if c.startswith("indoor")]), "indoor_temp_<room>"),
        (
            lambda df: df.assign(mass_flow=df["mass_flow"].where(df.index != 7, None)),
            r"column 'mass_flow', line 9: empty/NaN",
        ),
        (
            lambda df: df.assign(outdoor_temp=df["outdoor_temp"].where(df.index != 3, "warm")),
            r"column 'outdoor_temp', line 5: 'warm' is not a number",
        ),
        (
            lambda df: df.assign(return_temp=df["return_temp"].where(df.index != 10, "303.1")),
            r"column 'return_temp', line 12: 303.1 C is outside .*kelvin",
        ),
        (
            lambda df: df.assign(indoor_temp_b=df["indoor_temp_b"].where(df.index != 4, "55")),
            r"column 'indoor_temp_b', line 6: 55 C is outside",
        ),
        (lambda df: df.assign(ghi=df["ghi"].where(df.index != 2, "-50")), r"column 'ghi', line 4: -50 W/m2 is outside"),
        (
            lambda df: df.assign(mass_flow=df["mass_flow"].where(df.index != 0, "0")),
            r"column 'mass_flow', line 2: 0 kg/s",
        ),
        (
            lambda df: df.assign(timestamp=df["timestamp"].where(df.index != 5, df["timestamp"][4])),
            r"line 7: .* repeats the previous row",
        ),
        (
            lambda df: df.assign(timestamp=df["timestamp"].where(df.index != 5, "2021-02-01T05:30+08:00")),
            r"line 7: .* not on the hour",
        ),
        (lambda df: df.assign(timestamp=df["timestamp"].where(df.index != 5, "yesterday")), r"column 'timestamp'"),
    ],
)
def test_validation_errors_name_file_column_and_line(csv_path, edit, message):
    rewrite(csv_path, edit)
    with pytest.raises(MeasuredDataError, match=message) as err:
        load_measured_csv(csv_path, SITE)
    assert str(csv_path) in str(err.value)


def test_room_count_mismatch_and_night_offset(csv_path, caplog):
    with pytest.raises(MeasuredDataError, match="3 indoor temperature columns .* 11 rooms"):
        load_measured_csv(csv_path, SITE, n_rooms=11)
    rewrite(csv_path, lambda df: df.assign(ghi=df["ghi"].where(df.index != 1, "-3.0")))
    with caplog.at_level(logging.WARNING):
        data = load_measured_csv(csv_path, SITE)
    assert float(data.segments[0]["ghi"][1]) == 0.0
    assert any("set to 0" in r.message for r in caplog.records)


def test_facade_columns_used_when_given(seasons, tmp_path):
    path = export_measured_csv(tmp_path / "f.csv", seasons[:1], ["2021-02-01"], SITE, include_facade=True)
    data = load_measured_csv(path, SITE)
    np.testing.assert_allclose(
        data.segments[0]["facade_irradiance"].numpy(), seasons[0]["facade_irradiance"].numpy(), atol=1e-3
    )
    assert not any("computed from ghi" in n for n in data.notes)


def test_summer_time_offsets_load_and_broken_files_name_themselves(seasons, csv_path, tmp_path):
    """Regression: a file whose clock switches to UTC+9 with correct offsets (same instants) was
    refused with a bare pandas ValueError; empty and non-text files raised pandas' own errors."""
    reference = load_measured_csv(csv_path, SITE)

    def summer_time(df):  # from the 101st row on, local summer time written with its offset
        later = np.arange(len(df)) >= 100
        shifted = pd.to_datetime(df["timestamp"]).dt.tz_convert("Etc/GMT-9").dt.strftime("%Y-%m-%dT%H:%M%z")
        return df.assign(timestamp=df["timestamp"].where(~later, shifted.str.replace(r"00$", ":00", regex=True)))

    rewrite(csv_path, summer_time)
    assert "+09:00" in csv_path.read_text()
    data = load_measured_csv(csv_path, SITE)
    assert [list(t) for t in data.timestamps] == [list(t) for t in reference.timestamps]
    for got, want in zip(data.segments, reference.segments):
        assert torch.equal(got["outdoor_temp"], want["outdoor_temp"])
    broken = [("empty.csv", b""), ("binary.csv", b"\x80\x81\xfe junk"), ("nul.csv", b"timestamp\x00,ghi\n")]
    for name, content in broken:
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(MeasuredDataError, match=name):
            load_measured_csv(path, SITE)


def test_pieces_shorter_than_the_window_name_the_split_their_hours_and_what_to_set(csv_path):
    """Before: 'ValueError: no predictions to score', naming neither the short pieces nor data.split."""
    from torchdh.config import compose_config
    from torchdh.surrogate.api import build_sequence_data, input_keys_for
    from torchdh.utils.io import to_plain

    site = {"latitude": SITE.latitude, "longitude": SITE.longitude, "elevation": SITE.elevation, "utc_offset": 8}
    overrides = ["data=measured", f"data.path={csv_path}", "data.split=[0.8,0.1,0.1]"]
    overrides += [f"data.site.{k}={v}" for k, v in site.items()]
    cfg = to_plain(compose_config(overrides, config_name="fit_surrogate"))
    with pytest.raises(
        ValueError,
        match=r"the val split's pieces are \[\d+(, \d+)*\] h long, none as long as the .*120 h window.*data\.split",
    ):
        build_sequence_data(cfg, input_keys_for(False), n_rooms=3, progress=False)
