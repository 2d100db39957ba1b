"""Tests of torchdh.weather: registry, calibrated synthetic seasons, EPW reader, loader."""

from __future__ import annotations

import dataclasses
import warnings
from datetime import timedelta
from pathlib import Path

import numpy as np
import pandas as pd
import pvlib
import pytest
import torch
from epw_rows import epw_row
from omegaconf import OmegaConf

from torchdh.constants import FACADES, SEASON_HOURS
from torchdh.weather import (
    CITIES,
    CITY_NAMES,
    TEST_CITY,
    TRAIN_CITIES,
    WEATHER_KEYS,
    SyntheticWeatherConfig,
    generate_seasons,
    load_weather,
    read_epw_season,
    season_statistics,
)
from torchdh.weather.epw import EPWError

CONF = Path(__file__).resolve().parents[1] / "conf" / "weather"
N_CAL_SEEDS = 50


# ----------------------------------------------------------------------------- registry
def test_registry_contents() -> None:
    assert CITY_NAMES == tuple(sorted(CITY_NAMES)) and len(CITY_NAMES) == 8
    assert TEST_CITY == "Yuncheng" and CITIES[TEST_CITY].test_only
    assert TRAIN_CITIES == tuple(n for n in CITY_NAMES if n != TEST_CITY)
    assert all(c.utc_offset == 8.0 and c.tz == "Etc/GMT-8" for c in CITIES.values())
    shenyang = CITIES["Shenyang"]
    assert shenyang.std_temp_paper == 1.87 and 7.0 < shenyang.std_temp < 9.0
    assert CITIES["Beijing"].std_temp_paper == CITIES["Beijing"].std_temp == 7.58
    with pytest.raises(dataclasses.FrozenInstanceError):
        CITIES["Beijing"].mean_temp = 0.0  # type: ignore[misc]


def test_synthetic_config_comes_from_the_yaml_only() -> None:
    yaml = OmegaConf.to_container(OmegaConf.load(CONF / "synthetic.yaml"))
    assert yaml.pop("kind") == "synthetic"
    assert dataclasses.asdict(SyntheticWeatherConfig.default()) == yaml
    assert all(f.default is dataclasses.MISSING for f in dataclasses.fields(SyntheticWeatherConfig))
    assert SyntheticWeatherConfig.with_options(n_hours=48).n_hours == 48
    with pytest.raises(TypeError, match=r"lacks \['coldest_day'\].*synthetic.yaml"):
        SyntheticWeatherConfig.from_mapping({k: v for k, v in yaml.items() if k != "coldest_day"})
    with pytest.raises(TypeError, match="lacks.*synthetic.yaml"):
        load_weather({"kind": "synthetic", "n_hours": 48}, ["Beijing"], [0])
    epw = OmegaConf.load(CONF / "epw.yaml")
    assert epw.kind == "epw" and epw.start == yaml["start"] and "files" in epw


# --------------------------------------------------------------------------- calibration
@pytest.fixture(scope="module")
def calibration_batch():
    names = [n for n in CITY_NAMES for _ in range(N_CAL_SEEDS)]
    seeds = [s for _ in CITY_NAMES for s in range(N_CAL_SEEDS)]
    return names, generate_seasons(names, seeds)


@pytest.fixture(scope="module")
def coupled_batch():
    coupled = OmegaConf.to_container(OmegaConf.load(CONF / "coupled.yaml"))
    names = [n for n in CITY_NAMES for _ in range(N_CAL_SEEDS)]
    seeds = [s for _ in CITY_NAMES for s in range(N_CAL_SEEDS)]
    return names, generate_seasons(names, seeds, anomaly_clearness_corr=coupled["anomaly_clearness_corr"])


@pytest.mark.parametrize("batch", ["calibration_batch", "coupled_batch"])
def test_calibration_matches_table_over_50_seeds(batch, request) -> None:
    """Mean To within 0.3 K, std To within 10 %, mean daily max GHI within 5 %, its std within 20 %
    (today's independent weather and weather=coupled)."""
    _, weather = request.getfixturevalue(batch)
    per_season = season_statistics(weather).reshape(len(CITY_NAMES), N_CAL_SEEDS)
    stats = {k: v.mean(1) for k, v in per_season.items()}
    failures = []
    for i, name in enumerate(CITY_NAMES):
        c = CITIES[name]
        got = {k: float(v[i]) for k, v in stats.items()}
        print(
            f"{name:13s} To {c.mean_temp:6.2f}/{got['mean_temp']:6.2f}  std {c.std_temp:5.2f}/{got['std_temp']:5.2f}"
            f"  maxGHI {c.mean_daily_max_ghi:4.0f}/{got['mean_daily_max_ghi']:5.0f}"
            f"  std {c.std_daily_max_ghi:4.0f}/{got['std_daily_max_ghi']:5.0f}"
        )
        if abs(got["mean_temp"] - c.mean_temp) > 0.3:
            failures.append(f"{name} mean To {got['mean_temp']:.2f} vs {c.mean_temp}")
        if abs(got["std_temp"] / c.std_temp - 1) > 0.10:
            failures.append(f"{name} std To {got['std_temp']:.2f} vs {c.std_temp}")
        if abs(got["mean_daily_max_ghi"] / c.mean_daily_max_ghi - 1) > 0.05:
            failures.append(f"{name} max GHI {got['mean_daily_max_ghi']:.0f} vs {c.mean_daily_max_ghi}")
        if abs(got["std_daily_max_ghi"] / c.std_daily_max_ghi - 1) > 0.20:
            failures.append(f"{name} std max GHI {got['std_daily_max_ghi']:.0f} vs {c.std_daily_max_ghi}")
    assert not failures, failures


def test_shapes_dtypes_keys(calibration_batch) -> None:
    names, w = calibration_batch
    B = len(names)
    assert set(w.keys()) == set(WEATHER_KEYS)
    assert tuple(w.batch_size) == (B, SEASON_HOURS)
    for k in WEATHER_KEYS:
        assert w[k].dtype == torch.float32, k
        assert torch.isfinite(w[k]).all(), k
    assert w["facade_irradiance"].shape == (B, SEASON_HOURS, len(FACADES))
    expected_hours = torch.arange(SEASON_HOURS) % 24
    assert torch.equal(w["hour_of_day"], expected_hours.float().expand(B, -1))


def test_the_coupling_and_the_persistence_are_the_configured_ones() -> None:
    """Over 2,000 seasons x 84 days: the latent anomaly-clearness correlation within 0.02 of the
    configured value, each lag-1 autocorrelation within 0.02 of its AR coefficient, and the Beta
    clearness keeps the copula's rank correlation (Spearman = 6/pi asin(corr / 2))."""
    from scipy import stats

    from torchdh.utils.random import season_keys
    from torchdh.weather.synthetic import _daily_latents, _simulate, calibrate

    corr = -0.5
    cfg = SyntheticWeatherConfig.with_options(anomaly_clearness_corr=corr)
    keys = season_keys(["Beijing"] * 2000, list(range(2000)))
    anomaly, latent = _daily_latents(keys, 84, cfg)
    assert np.corrcoef(anomaly.ravel(), latent.ravel())[0, 1] == pytest.approx(corr, abs=0.02)
    for series, phi in ((anomaly, cfg.anomaly_ar), (latent, cfg.clearness_ar)):
        lag1 = (series[:, 1:] * series[:, :-1]).mean() / (series**2).mean()
        assert lag1 == pytest.approx(phi, abs=0.02)
    # the generated daily clearness (the value each day's hours carry) against the same anomaly
    out = _simulate(["Beijing"] * 200, keys[:200], cfg, calibrate(cfg))
    daily_clearness = out["clearness"][:, 12::24][:, :80]  # noon of days 0..79 = latent entries 1..80
    rho = stats.spearmanr(anomaly[:200, 1:81].ravel(), daily_clearness.ravel())[0]
    assert rho == pytest.approx(6 / np.pi * np.arcsin(corr / 2), abs=0.03)
    # today's default stays independent, bit for bit the streams it always drew
    independent, latent0 = _daily_latents(keys[:10], 84, SyntheticWeatherConfig.default())
    from torchdh.utils.random import standard_normals
    from torchdh.weather.generator import _STREAM_CLEAR, _ar1

    assert np.array_equal(latent0, _ar1(standard_normals(keys[:10], _STREAM_CLEAR, 84), 0.4))
    with pytest.raises(ValueError, match="out of reach"):
        SyntheticWeatherConfig.with_options(anomaly_clearness_corr=-0.99)


# -------------------------------------------------------------------- seeding / batching
def test_same_seed_same_season_whatever_the_batch() -> None:
    alone = generate_seasons(["Beijing"], [3], n_hours=24 * 20)
    mixed = generate_seasons(["Harbin", "Beijing", "Beijing", "Yuncheng"], [1, 3, 4, 3], n_hours=24 * 20)
    for k in WEATHER_KEYS:
        assert torch.equal(alone[k][0], mixed[k][1]), k
    assert not torch.equal(mixed["outdoor_temp"][1], mixed["outdoor_temp"][2])  # other seed
    # another city with the same seed gets independent weather, not a rescaled copy
    a = mixed["outdoor_temp"][1].double()
    b = mixed["outdoor_temp"][3].double()
    daily_a = a.reshape(20, 24).mean(1).diff()
    daily_b = b.reshape(20, 24).mean(1).diff()
    assert abs(torch.corrcoef(torch.stack([daily_a, daily_b]))[0, 1]) < 0.8
    # a short season is the prefix of the long one (same calibration, same streams)
    full = generate_seasons(["Beijing"], [3])
    for k in WEATHER_KEYS:
        assert torch.equal(full[k][0, : 24 * 20], alone[k][0]), k


# ----------------------------------------------------------------------- physical sanity
def test_physical_sanity(calibration_batch) -> None:
    names, w = calibration_batch
    ghi, alt, fac = w["ghi"], w["solar_altitude"], w["facade_irradiance"]
    assert (ghi >= 0).all() and (fac >= 0).all()
    assert (ghi[alt <= 0] == 0).all()
    assert (ghi[alt > 20] > 0).all()
    assert (alt > 0).any(1).all() and (alt < -30).any(1).all()
    # facades at the hour containing solar noon of clear days: South beats North
    B, T = ghi.shape
    days = T // 24
    daily = ghi[:, : days * 24].reshape(B, days, 24)
    noon = daily.argmax(-1, keepdim=True)
    clear = daily.amax(-1) > 0.8 * daily.amax(-1).amax(-1, keepdim=True)
    f_day = fac[:, : days * 24].reshape(B, days, 24, 4)
    s_noon = torch.gather(f_day[..., 1], 2, noon).squeeze(-1)
    n_noon = torch.gather(f_day[..., 3], 2, noon).squeeze(-1)
    assert clear.sum() > 1000
    assert (s_noon[clear] > n_noon[clear] + 50).all()
    assert s_noon[clear].mean() > 2.5 * n_noon[clear].mean()
    # morning sun on East, afternoon on West
    e_w = f_day[..., 0] - f_day[..., 2]
    hours = torch.arange(24)
    assert e_w[..., (hours >= 8) & (hours <= 10)].mean() > 50
    assert e_w[..., (hours >= 14) & (hours <= 16)].mean() < -50
    # warmest in the afternoon, coldest around dawn; spring warms up
    temp = w["outdoor_temp"][:, : days * 24].reshape(B, days, 24)
    assert (temp[..., 14].mean(1) > temp[..., 5].mean(1) + 3).all()
    warming = temp[:, -14:].mean((1, 2)) - temp[:, :14].mean((1, 2))  # last vs first fortnight
    assert (warming > 0).all() and warming.mean() > 8


def test_solar_geometry_matches_pvlib() -> None:
    w = generate_seasons(["Harbin"], [0], n_hours=24 * 40)
    city = CITIES["Harbin"]
    t = 24 * 37 + 11  # 2019-03-10, hour 11:00-12:00, angles at 11:30 UTC+8
    when = pd.DatetimeIndex([pd.Timestamp("2019-03-10 11:30", tz="Etc/GMT-8")])
    ref = pvlib.solarposition.get_solarposition(when, city.latitude, city.longitude, altitude=city.elevation)
    assert float(w["solar_altitude"][0, t]) == pytest.approx(float(ref["apparent_elevation"].iloc[0]), abs=0.05)
    assert float(w["solar_azimuth"][0, t]) == pytest.approx(float(ref["azimuth"].iloc[0]), abs=0.05)


def test_unreachable_december_season_warns() -> None:
    with pytest.warns(UserWarning, match="Beijing"):
        generate_seasons(["Beijing"], [0], start="12-15", n_hours=48, calibration_seeds=32)


# ----------------------------------------------------------------------------- validation
def test_boundary_validation() -> None:
    with pytest.raises(KeyError, match="Beijing.*Zhengzhou"):
        generate_seasons(["Bejing"], [0])
    with pytest.raises(ValueError, match="n_hours"):
        generate_seasons(["Beijing"], [0], n_hours=0)
    with pytest.raises(ValueError, match="n_hours"):
        generate_seasons(["Beijing"], [0], n_hours=100_000)
    with pytest.raises(ValueError, match="MM-DD|valid date"):
        generate_seasons(["Beijing"], [0], start="02-30")
    with pytest.raises(ValueError, match="one seed per season"):
        generate_seasons(["Beijing", "Harbin"], [0])
    with pytest.raises(TypeError, match="seeds must be"):
        generate_seasons(["Beijing"], [0.5])
    with pytest.raises(TypeError, match="unknown synthetic weather option"):
        generate_seasons(["Beijing"], [0], nhours=48)


# ------------------------------------------------------------------------------------ EPW
def _write_epw(path: Path, city: str, weather, start: pd.Timestamp, *, year_of=None, order=None, edit=None) -> None:
    """Write a real-format EPW file (8 header lines + 35-field hourly rows) from synthetic
    weather: row for our hour [t, t+1) is EPW hour t.hour + 1 of that date. DNI/DHI come
    from pvlib's Erbs split of the GHI."""
    c = CITIES[city]
    T = weather.batch_size[1]
    hours = pd.date_range(start, periods=T, freq="h")
    ghi = weather["ghi"][0].double().numpy()
    zen = 90.0 - weather["solar_altitude"][0].double().numpy()
    split = pvlib.irradiance.erbs(ghi, zen, hours.dayofyear.to_numpy())
    dni = np.where(ghi > 0, split["dni"], 0.0)
    dhi = np.where(ghi > 0, split["dhi"], 0.0)
    temp = weather["outdoor_temp"][0].double().numpy()
    header = [
        f"LOCATION,{city},N/A,CHN,torchdh-test,000000,{c.latitude},{c.longitude},{c.utc_offset},{c.elevation}",
        "DESIGN CONDITIONS,0",
        "TYPICAL/EXTREME PERIODS,0",
        "GROUND TEMPERATURES,0",
        "HOLIDAYS/DAYLIGHT SAVINGS,No,0,0,0",
        "COMMENTS 1,written by tests/test_weather.py",
        "COMMENTS 2,",
        f"DATA PERIODS,1,1,Data,Sunday,{hours[0].month}/{hours[0].day},{hours[-1].month}/{hours[-1].day}",
    ]
    rows = []
    for i, h in enumerate(hours):
        yr = year_of(h) if year_of else h.year
        rows.append(
            epw_row(
                yr,
                h.month,
                h.day,
                h.hour,
                f"{temp[i]:.1f}",
                f"{temp[i] - 5:.1f}",
                f"{ghi[i]:.1f}",
                f"{dni[i]:.1f}",
                f"{dhi[i]:.1f}",
            )
        )
    if order is not None:
        rows = [rows[i] for i in order]
    if edit is not None:
        rows = edit(rows)
    path.write_text("\n".join(header + rows) + "\n")


@pytest.fixture(scope="module")
def epw_file(tmp_path_factory):
    w = generate_seasons(["Beijing"], [7], n_hours=24 * 10)
    path = tmp_path_factory.mktemp("epw") / "beijing.epw"
    _write_epw(path, "Beijing", w, pd.Timestamp("2019-02-01"))
    return path, w


def test_epw_round_trip(epw_file) -> None:
    path, w = epw_file
    r = read_epw_season(path, start="02-01", n_hours=24 * 10)
    assert set(r.keys()) == set(WEATHER_KEYS) and tuple(r.batch_size) == (1, 240)
    assert all(r[k].dtype == torch.float32 for k in WEATHER_KEYS)
    assert torch.equal(r["hour_of_day"], w["hour_of_day"])
    torch.testing.assert_close(r["outdoor_temp"], w["outdoor_temp"], atol=0.051, rtol=0)
    torch.testing.assert_close(r["ghi"], w["ghi"], atol=0.051, rtol=0)
    torch.testing.assert_close(r["solar_altitude"], w["solar_altitude"], atol=1e-3, rtol=0)
    torch.testing.assert_close(r["solar_azimuth"], w["solar_azimuth"], atol=1e-3, rtol=0)
    # the reader transposes the file's GHI/DNI/DHI with pvlib directly; the generator uses
    # cached linear coefficients: both must agree (up to the file's 0.1 W/m2 rounding)
    torch.testing.assert_close(r["facade_irradiance"], w["facade_irradiance"], atol=0.3, rtol=1e-3)
    later = read_epw_season(path, start="02-03", n_hours=24)
    torch.testing.assert_close(later["outdoor_temp"][0], r["outdoor_temp"][0, 48:72])


def test_epw_season_wraps_the_year_end(tmp_path) -> None:
    with warnings.catch_warnings():  # December sun can hardly meet Table 2 (see README)
        warnings.simplefilter("ignore", UserWarning)
        w = generate_seasons(["Harbin"], [2], start="12-30", year=2019, n_hours=24 * 4, calibration_seeds=32)
    path = tmp_path / "typical.epw"
    # a typical-year file: January rows first (labelled with another year), December last
    _write_epw(
        path,
        "Harbin",
        w,
        pd.Timestamp("2019-12-30"),
        year_of=lambda h: 2007 if h.month == 1 else 2019,
        order=list(range(48, 96)) + list(range(48)),
    )
    r = read_epw_season(path, start="12-30", n_hours=24 * 4, year=2019)
    torch.testing.assert_close(r["outdoor_temp"], w["outdoor_temp"], atol=0.051, rtol=0)
    torch.testing.assert_close(r["solar_altitude"], w["solar_altitude"], atol=1e-3, rtol=0)
    r2 = read_epw_season(path, start="12-30", n_hours=24 * 4)  # year from the start row (2019)
    torch.testing.assert_close(r2["solar_azimuth"], w["solar_azimuth"], atol=1e-3, rtol=0)


def test_typical_year_file_skips_feb_29_of_a_leap_calendar(tmp_path) -> None:
    """Regression: a typical-year file has no Feb 29; the paper's window (Dec 15 + 2002 h)
    read in a calendar whose next February is a leap one used to fail ("no row for 02-29")."""
    with warnings.catch_warnings():  # December sun can hardly meet Table 2 (see README)
        warnings.simplefilter("ignore", UserWarning)
        w = generate_seasons(["Harbin"], [4], start="12-15", year=2018, calibration_seeds=32)
    path = tmp_path / "typical_leap_february.epw"
    labels = {12: 2003, 1: 2009, 2: 2004, 3: 2010}  # months from different years, February's a leap one
    n_december = 17 * 24
    _write_epw(
        path,
        "Harbin",
        w,
        pd.Timestamp("2018-12-15"),
        year_of=lambda h: labels[h.month],
        order=list(range(n_december, SEASON_HOURS)) + list(range(n_december)),
    )
    for year in (None, 2003):  # None: the start row's year, 2003: Feb 2004 is a leap February
        r = read_epw_season(path, start="12-15", n_hours=SEASON_HOURS, year=year)
        torch.testing.assert_close(r["outdoor_temp"], w["outdoor_temp"], atol=0.051, rtol=0)
        torch.testing.assert_close(r["ghi"], w["ghi"], atol=0.051, rtol=0)
        assert torch.equal(r["hour_of_day"], w["hour_of_day"])
        # Feb 29 is skipped, not filled: the row after Feb 28 23:00 is the file's Mar 1 00:00
        # and its sun is that of 2004-03-01 (one day of the calendar, not of the file, left out)
        mar1 = (31 - 15 + 1 + 31 + 28) * 24
        when = pd.DatetimeIndex([pd.Timestamp("2004-03-01 12:30", tz="Etc/GMT-8")])
        ref = pvlib.solarposition.get_solarposition(
            when, CITIES["Harbin"].latitude, CITIES["Harbin"].longitude, altitude=CITIES["Harbin"].elevation
        )
        expected = float(ref["apparent_elevation"].iloc[0])
        assert float(r["solar_altitude"][0, mar1 + 12]) == pytest.approx(expected, abs=0.01)


def test_epw_multi_year_file_reads_calendar_dates(tmp_path) -> None:
    w = generate_seasons(["Beijing"], [7], n_hours=48)
    path = tmp_path / "two_years.epw"
    other = generate_seasons(["Beijing"], [8], n_hours=48)
    _write_epw(
        path,
        "Beijing",
        other,
        pd.Timestamp("2018-02-01"),
        edit=lambda rows: rows + [r.replace("2018,", "2019,", 1) for r in _rows_of(w)],
    )
    first = read_epw_season(path, n_hours=48)  # year=None: the first year holding the start
    torch.testing.assert_close(first["outdoor_temp"], other["outdoor_temp"], atol=0.051, rtol=0)
    second = read_epw_season(path, n_hours=48, year=2019)
    torch.testing.assert_close(second["outdoor_temp"], w["outdoor_temp"], atol=0.051, rtol=0)
    with pytest.raises(EPWError, match="two_years.epw.*outside the file's dates.*2018-02-01"):
        read_epw_season(path, n_hours=48, year=2020)


def _rows_of(weather) -> list[str]:
    """The data rows _write_epw writes for a Feb 1 2018 season."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.epw"
        _write_epw(p, "Beijing", weather, pd.Timestamp("2018-02-01"))
        return p.read_text().splitlines()[8:]


def _broken(tmp_path, name: str, edit) -> Path:
    w = generate_seasons(["Beijing"], [1], n_hours=48)
    path = tmp_path / f"{name}.epw"
    _write_epw(path, "Beijing", w, pd.Timestamp("2019-02-01"), edit=edit)
    return path


def _set_field(rows, row, field, value):
    parts = rows[row].split(",")
    parts[field] = value
    rows[row] = ",".join(parts)
    return rows


def test_epw_errors(tmp_path, epw_file) -> None:
    good, _ = epw_file
    with pytest.raises(FileNotFoundError, match="nowhere.epw"):
        read_epw_season(tmp_path / "nowhere.epw")
    bad = tmp_path / "not_epw.epw"
    bad.write_text("year,month,day\n2019,1,1\n")
    with pytest.raises(EPWError, match="not_epw.epw.*malformed"):
        read_epw_season(bad, n_hours=24)
    truncated = tmp_path / "truncated.epw"
    truncated.write_text("\n".join(good.read_text().splitlines()[:3]) + "\n")
    with pytest.raises(EPWError, match="truncated.epw"):
        read_epw_season(truncated, n_hours=24)
    # malformed rows: (file name, how the rows are broken, what the error must say)
    cases = [
        (
            "short_row",
            lambda r: [*r[:5], ",".join(r[5].split(",")[:10]), *r[6:]],
            "line 14 has 10 fields, an EPW data row has 35",
        ),
        ("text", lambda r: _set_field(r, 30, 13, "bright"), "'ghi'.*not a number"),
        ("code_ghi", lambda r: _set_field(r, 12, 13, "9999"), "'ghi'.*missing-value code.*02-01 12:00"),
        ("code_temp", lambda r: _set_field(r, 40, 6, "99.9"), "'temp_air'.*missing-value code"),
        ("nan_dhi", lambda r: _set_field(r, 3, 15, "NaN"), "'dhi'"),
        (
            "cold",
            lambda r: _set_field(r, 7, 6, "-1e30"),
            r"'temp_air': -1e\+30 at 2019-02-01 07:00 is outside \[-70, 57\]",
        ),
        ("bad_date", lambda r: _set_field(r, 9, 2, "30"), "line 18: 2019-02-30 is not a date"),
    ]
    for name, edit, message in cases:
        with pytest.raises(EPWError, match=f"{name}.epw.*{message}"):
            read_epw_season(_broken(tmp_path, name, edit), n_hours=48)
    # the season must lie inside the file (10 days from Feb 1)
    with pytest.raises(EPWError, match="beijing.epw.*outside the file's dates"):
        read_epw_season(good, start="02-05", n_hours=24 * 7)
    with pytest.raises(EPWError, match="beijing.epw.*not in the file"):
        read_epw_season(good, start="03-01", n_hours=24)
    with pytest.raises(ValueError, match="n_hours"):
        read_epw_season(good, n_hours=-5)


# ---------------------------------------------------------------------------------- loader
def test_load_weather_synthetic_matches_generate() -> None:
    cfg = OmegaConf.load(CONF / "synthetic.yaml")
    cfg.n_hours = 72
    got = load_weather(cfg, ["Chengdu", "Yuncheng"], [5, 6])
    want = generate_seasons(["Chengdu", "Yuncheng"], [5, 6], n_hours=72)
    for k in WEATHER_KEYS:
        assert torch.equal(got[k], want[k]), k
    with pytest.raises(ValueError, match="unknown weather kind"):
        load_weather({"kind": "netcdf"}, ["Beijing"], [0])
    with pytest.raises(KeyError, match="valid names"):
        load_weather(cfg, ["Paris"], [0])


def test_load_weather_epw(epw_file, tmp_path) -> None:
    path, w = epw_file
    cfg = OmegaConf.load(CONF / "epw.yaml")
    cfg.n_hours = 240
    cfg.files = {"Beijing": str(path)}
    got = load_weather(cfg, ["Beijing", "Beijing"], [0, 99])  # seeds are ignored for EPW
    assert tuple(got.batch_size) == (2, 240)
    assert torch.equal(got["outdoor_temp"][0], got["outdoor_temp"][1])
    torch.testing.assert_close(got["ghi"][:1], w["ghi"], atol=0.051, rtol=0)
    with pytest.raises(KeyError, match="no EPW file for city 'Harbin'"):
        load_weather(cfg, ["Harbin"], [0])
    cfg.files = {"Beijing": str(tmp_path / "gone.epw")}
    with pytest.raises(FileNotFoundError, match="gone.epw"):
        load_weather(cfg, ["Beijing"], [0])


def test_domain_randomisation_draws_each_seasons_parameters_in_range() -> None:
    from torchdh.utils.random import season_keys
    from torchdh.weather.synthetic import RANDOMIZABLE, season_parameters

    ranges = OmegaConf.to_container(OmegaConf.load(CONF.parent / "randomize" / "weather.yaml"))
    assert set(ranges) == set(RANDOMIZABLE)
    cfg = SyntheticWeatherConfig.default()
    keys = season_keys(["Harbin"] * 500, list(range(500)))
    drawn = season_parameters(keys, cfg, ranges)
    for name, (low, high) in ranges.items():
        assert drawn[name].min() >= low and drawn[name].max() <= high, name
        assert drawn[name].std() > 0.2 * (high - low), name  # spread over the range (uniform: 0.29)
    # a season's draw is its own, whatever the batch
    assert season_parameters(keys[3:4], cfg, ranges)["temp_shift"][0] == drawn["temp_shift"][3]
    calm = season_parameters(keys, cfg, None)
    assert (calm["anomaly_ar"] == cfg.anomaly_ar).all() and (calm["temp_shift"] == 0).all()
    # the seasons' means move by their shift, their spreads by their factor (same streams otherwise)
    n_hours = 24 * 30
    plain = generate_seasons(["Harbin"] * 40, list(range(40)), n_hours=n_hours)["outdoor_temp"].double()
    shifted = ["temp_shift", "temp_scale"]
    only = {k: ranges[k] for k in shifted}
    from torchdh.weather.synthetic import _generate

    moved = _generate(["Harbin"] * 40, list(range(40)), cfg.with_options(n_hours=n_hours), only)["outdoor_temp"]
    d = season_parameters(keys[:40], cfg, only)
    torch.testing.assert_close(
        moved.double().mean(1), plain.mean(1) + torch.from_numpy(d["temp_shift"]), atol=1e-3, rtol=0
    )
    torch.testing.assert_close(
        moved.double().std(1), plain.std(1) * torch.from_numpy(d["temp_scale"]), atol=1e-3, rtol=1e-4
    )
    with pytest.raises(ValueError, match="unknown parameter"):
        season_parameters(keys, cfg, {"humidity": [0, 1]})
    with pytest.raises(ValueError, match="low <= high"):
        season_parameters(keys, cfg, {"temp_shift": [1.0, -1.0]})
    with pytest.raises(ValueError, match="out of reach"):
        season_parameters(keys, cfg, {"anomaly_ar": [0.95, 0.99], "anomaly_clearness_corr": [-0.9, -0.8]})
    with pytest.raises(ValueError, match="needs weather=synthetic"):
        load_weather({"kind": "epw", "files": {}}, ["Harbin"], [0], randomize=ranges)


def test_an_epw_seasons_clock_is_the_year_of_its_files_start_row(tmp_path):
    """The bill's clock (season_start_time) and the reader agree on the year of an actual-year file."""
    from torchdh.weather import season_start_time

    path = tmp_path / "CHN_Beijing_2021.epw"
    _write_epw(path, "Beijing", generate_seasons(["Beijing"], [123], n_hours=72), pd.Timestamp("2021-02-01"))
    weather = {"kind": "epw", "start": "02-01", "year": None, "files": {"Beijing": str(path)}}
    assert season_start_time(weather, city="Beijing").year == 2021  # an hourly 2021 tariff bills it
    assert season_start_time(weather).year == 2019  # no city: the synthetic calendar, as before
    assert season_start_time({**weather, "year": 2020}, city="Beijing").year == 2020
    assert season_start_time(weather, city="Beijing").utcoffset() == timedelta(hours=8)  # the file's TZ
    # the rows are the file's standard time: a file of another zone is billed on its own clock, not China's
    # (review, 2026-12-22: 17 h off for the Sand Point TMY3 file, TZ -9)
    lines = path.read_text().splitlines(keepends=True)
    fields = lines[0].split(",")
    fields[8] = "-9"
    path.write_text(",".join(fields) + "".join(lines[1:]))
    assert season_start_time(weather, city="Beijing").utcoffset() == timedelta(hours=-9)
    assert season_start_time(weather, 8.0, city="Beijing").utcoffset() == timedelta(hours=8)  # a given one wins


@pytest.mark.parametrize(
    ("name", "edit", "message"),
    [
        ("fahrenheit", "fahrenheit", r"averages .* C outdoors, no heating season: is the file written in Fahrenheit"),
        ("night_sun", "night_sun", r"irradiance .* W/m2 at 2019-02-0\d 0[0-3]:00, with the sun .* below the horizon"),
        ("west", "west", r"time zone TZ=8 h contradicts longitude -116"),
    ],
)
def test_implausible_weather_is_refused_naming_the_unit_or_field_to_check(tmp_path, name, edit, message):
    """Accepted before: a Fahrenheit file (a water-curve energy of -865 kWh), 1999 W/m2 at night, a west longitude
    under +8 h."""
    w = generate_seasons(["Beijing"], [7], n_hours=24 * 10)
    if edit == "fahrenheit":
        w["outdoor_temp"] = w["outdoor_temp"] * 9 / 5 + 32
    if edit == "night_sun":
        w["ghi"][0, 2] = 600.0  # 02:00 local
    path = tmp_path / f"{name}.epw"
    _write_epw(path, "Beijing", w, pd.Timestamp("2019-02-01"))
    if edit == "west":  # the LOCATION header's longitude with its sign lost to the west
        lines = path.read_text().splitlines()
        fields = lines[0].split(",")
        fields[7] = "-" + fields[7].lstrip("-")
        path.write_text("\n".join([",".join(fields), *lines[1:]]) + "\n")
    with pytest.raises(EPWError, match=message):
        read_epw_season(path, start="02-01", n_hours=24 * 10)
