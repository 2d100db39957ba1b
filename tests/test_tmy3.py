"""Real weather in the env's format: pvlib's TMY3 files written as EPW (torchdh.weather.tmy3)."""

from __future__ import annotations

import pvlib
import pytest
import torch

from torchdh.weather.epw import read_epw_season
from torchdh.weather.tmy3 import main, pvlib_tmy3_path, tmy3_to_epw


@pytest.mark.parametrize("name", ["sand_point", "greensboro"])
def test_the_epw_season_holds_the_tmy3_file_s_values(name, tmp_path):
    """Read back through the env's EPW reader, the season equals pvlib's reading of the TMY3 file, row for
    row from Feb 1 (Greensboro's February is from 1996: its Feb 29 must stay a Feb 29 row)."""
    path = tmp_path / f"{name}.epw"
    main([name, str(path)])
    data, meta = pvlib.iotools.read_tmy3(pvlib_tmy3_path(name), map_variables=True)
    season = read_epw_season(path, start="02-01", n_hours=24 * 30)
    first = 31 * 24  # the file's row of Feb 1, hour 01:00 (hour-ending): our hour [00:00, 01:00)
    expected = data.iloc[first : first + 24 * 30]
    torch.testing.assert_close(
        season["outdoor_temp"][0].double(), torch.tensor(expected["temp_air"].to_numpy()), atol=0.051, rtol=0
    )
    torch.testing.assert_close(season["ghi"][0].double(), torch.tensor(expected["ghi"].to_numpy(), dtype=torch.float64),
                               atol=0.51, rtol=0)  # fmt: skip
    assert season["ghi"].max() > 300  # a winter with sun in it
    head = path.read_text().splitlines()[0].split(",")
    assert [float(v) for v in head[6:10]] == [meta["latitude"], meta["longitude"], meta["TZ"], meta["altitude"]]


def test_a_malformed_tmy3_file_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="TMY3 file not found"):
        tmy3_to_epw(tmp_path / "none.csv", tmp_path / "out.epw")
    bad_head = tmp_path / "head.csv"
    bad_head.write_text("703165,SAND POINT\nDate (MM/DD/YYYY),Time (HH:MM)\n")
    with pytest.raises(ValueError, match="the first line must be"):
        tmy3_to_epw(bad_head, tmp_path / "out.epw")
    no_column = tmp_path / "columns.csv"
    lines = pvlib_tmy3_path("sand_point").read_text().splitlines()
    no_column.write_text("\n".join([lines[0], lines[1].replace("Dry-bulb (C)", "Dry bulb"), *lines[2:]]) + "\n")
    with pytest.raises(ValueError, match="Dry-bulb"):
        tmy3_to_epw(no_column, tmp_path / "out.epw")
    assert not (tmp_path / "out.epw").exists()
    with pytest.raises(KeyError, match="sand_point"):
        pvlib_tmy3_path("nowhere")
