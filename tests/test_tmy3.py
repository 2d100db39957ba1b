"""Real weather in the env's format: pvlib's TMY3 files written as EPW (torchdh.weather.tmy3)."""

from __future__ import annotations

import pvlib
import pytest
import torch

from torchdh.weather.epw import read_epw_season
from torchdh.weather.tmy3 import main, pvlib_tmy3_path, tmy3_to_epw


@pytest.fixture(scope="module")
def sand_point(tmp_path_factory):
    path = tmp_path_factory.mktemp("tmy3") / "sand_point.epw"
    main(["sand_point", str(path)])
    return path


def test_the_epw_season_holds_the_tmy3_file_s_values(sand_point):
    """Read back through the env's EPW reader, the season equals pvlib's own reading of the TMY3 file."""
    data, meta = pvlib.iotools.read_tmy3(pvlib_tmy3_path("sand_point"), map_variables=True)
    season = read_epw_season(sand_point, start="02-01", n_hours=24 * 30)
    first = 31 * 24  # pvlib's row of Feb 1 01:00 (hour-ending): our hour [00:00, 01:00)
    expected = data.iloc[first : first + 24 * 30]
    torch.testing.assert_close(
        season["outdoor_temp"][0].double(), torch.tensor(expected["temp_air"].to_numpy()), atol=0.051, rtol=0
    )
    torch.testing.assert_close(season["ghi"][0].double(), torch.tensor(expected["ghi"].to_numpy(), dtype=torch.float64),
                               atol=0.51, rtol=0)  # fmt: skip
    assert season["ghi"].max() > 300 and season["outdoor_temp"].mean() < 5  # a sunny-enough, cold season
    assert meta["latitude"] == pytest.approx(55.317)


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
