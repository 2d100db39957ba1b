"""Write a NREL TMY3 typical-year file as an EnergyPlus EPW file (real weather in the format the env reads).

TMY3 rows are hour-ending (``Time`` 01:00 .. 24:00, local standard time), as EPW rows are (hour 1 .. 24), so row ``k``
of a day keeps its hour number. pvlib reads the file, this module writes it: dry-bulb and dew-point temperature (C) and
GHI / DNI / DHI (Wh/m2 over the hour) are copied; every other EPW field gets the format's missing-value code, which
:func:`torchdh.weather.epw.read_epw_season` ignores. The months of a TMY3 file come from different years; EPW
typical-year files keep them, and the reader reads such a file by calendar position.

pvlib ships two real TMY3 files (``pvlib/data/703165TY.csv``, Sand Point, Alaska, 55.3 N, a cold
maritime winter; ``723170TYA.CSV``, Greensboro, North Carolina): real weather no one here wrote,
for testing policies off the synthetic generator. Nothing is committed; the file is written where
you ask::

    python -m torchdh.weather.tmy3 sand_point outputs/weather/sand_point.epw
    python evaluate.py evaluation.weather=epw evaluation.weather.files.Beijing=outputs/weather/sand_point.epw \\
        evaluation.city=Beijing evaluation.num_seasons=1
"""

from __future__ import annotations

import argparse
import io
import os
from pathlib import Path

import pandas as pd

from torchdh.utils.io import atomic_write_text
from torchdh.weather.epw import EPW_FIELDS

__all__ = ["PVLIB_TMY3", "pvlib_tmy3_path", "tmy3_to_epw"]

PVLIB_TMY3 = {"sand_point": "703165TY.csv", "greensboro": "723170TYA.CSV"}
"""The real TMY3 files in pvlib's ``data/`` folder, by name."""

#: The values copied (pvlib's names -> the TMY3 column they come from, for error messages).
_COPIED = {
    "temp_air": "Dry-bulb (C)",
    "temp_dew": "Dew-point (C)",
    "ghi": "GHI (W/m^2)",
    "dni": "DNI (W/m^2)",
    "dhi": "DHI (W/m^2)",
}
#: Every other EPW field: its missing-value code (EnergyPlus Auxiliary Programs, the weather format).
_NOT_COPIED = {
    "minute": 60, "data_source_unct": "?9?9?9?9E0?9?9?9?9?9?9?9?9?9?9?9?9?9?9?9*9*9?9?9?9", "relative_humidity": 999,
    "atmospheric_pressure": 999999, "etr": 9999, "etrn": 9999, "ghi_infrared": 9999, "global_hor_illum": 999999,
    "direct_normal_illum": 999999, "diffuse_horizontal_illum": 999999, "zenith_luminance": 9999, "wind_direction": 999,
    "wind_speed": 999.0, "total_sky_cover": 99, "opaque_sky_cover": 99, "visibility": 9999, "ceiling_height": 99999,
    "present_weather_observation": 9, "present_weather_codes": 999999999, "precipitable_water": 999,
    "aerosol_optical_depth": 0.999, "snow_depth": 999, "days_since_last_snowfall": 99, "albedo": 999,
    "liquid_precipitation_depth": 999, "liquid_precipitation_quantity": 99,
}  # fmt: skip


def pvlib_tmy3_path(name: str) -> Path:
    """The installed pvlib's TMY3 file ``name`` (a key of :data:`PVLIB_TMY3`)."""
    import pvlib

    if name not in PVLIB_TMY3:
        raise KeyError(f"no pvlib TMY3 file {name!r}; choose among {sorted(PVLIB_TMY3)} or pass a path")
    path = Path(pvlib.__file__).parent / "data" / PVLIB_TMY3[name]
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing from the installed pvlib: reinstall pvlib")
    return path


def tmy3_to_epw(tmy3: str | os.PathLike, epw: str | os.PathLike) -> Path:
    """Write the TMY3 file ``tmy3`` (read by ``pvlib.iotools.read_tmy3``) as the EPW file ``epw``.

    Raises:
        FileNotFoundError: no such TMY3 file.
        ValueError: a malformed TMY3 file (its first line must hold USAF, name, state, TZ, latitude, longitude,
            elevation; its table the columns this module copies; 8,760 rows).
    """
    import pvlib

    tmy3 = Path(tmy3)
    if not tmy3.is_file():
        raise FileNotFoundError(f"TMY3 file not found: {str(tmy3)!r}")
    try:
        data, meta = pvlib.iotools.read_tmy3(tmy3, map_variables=True)
    except (KeyError, IndexError, ValueError) as err:
        raise ValueError(
            f"{tmy3}: not a TMY3 file ({type(err).__name__}: {err}); the first line must be "
            "'USAF,name,state,TZ,latitude,longitude,elevation', the second the table's column names"
        ) from err
    missing = [column for key, column in _COPIED.items() if key not in data.columns]
    if missing:
        raise ValueError(f"{tmy3}: the TMY3 table lacks the column(s) {missing}")
    if len(data) != 8760:
        raise ValueError(f"{tmy3}: a TMY3 file holds 8,760 hourly rows, this one {len(data)}")
    # EPW labels a row with its own date and the hour-ending number 1..24, which are the TMY3 file's
    # Date and Time columns (pvlib keeps them). pvlib's index cannot carry them: it moves 24:00 to the
    # next day and a leap day to Mar 1 (so a 1996 February, as in Greensboro's file, would lose Feb 29).
    date = pd.to_datetime(data["Date (MM/DD/YYYY)"], format="%m/%d/%Y")
    rows = pd.DataFrame(
        {
            "year": date.dt.year.to_numpy(),
            "month": date.dt.month.to_numpy(),
            "day": date.dt.day.to_numpy(),
            "hour": data["Time (HH:MM)"].str.split(":").str[0].astype(int).to_numpy(),
            **_NOT_COPIED,
            "temp_air": data["temp_air"].round(1).to_numpy(),
            "temp_dew": data["temp_dew"].round(1).to_numpy(),
            **{key: data[key].round().astype(int).to_numpy() for key in ("ghi", "dni", "dhi")},
        }
    )[list(EPW_FIELDS)]
    name = str(meta["Name"]).strip('"')
    header = [
        f"LOCATION,{name},{meta['State']},USA,TMY3,{meta['USAF']},{meta['latitude']},{meta['longitude']},"
        f"{meta['TZ']},{meta['altitude']}",
        "DESIGN CONDITIONS,0",
        "TYPICAL/EXTREME PERIODS,0",
        "GROUND TEMPERATURES,0",
        "HOLIDAYS/DAYLIGHT SAVINGS,No,0,0,0",
        f"COMMENTS 1,written by torchdh.weather.tmy3 from {tmy3.name} (NREL TMY3)",
        "COMMENTS 2,",
        "DATA PERIODS,1,1,Data,Sunday,1/1,12/31",
    ]
    table = io.StringIO()
    rows.to_csv(table, header=False, index=False, lineterminator="\n")
    out = Path(epw)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, "\n".join(header) + "\n" + table.getvalue())
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tmy3", help=f"a TMY3 CSV, or the name of one of pvlib's: {sorted(PVLIB_TMY3)}")
    parser.add_argument("epw", help="the EPW file to write")
    args = parser.parse_args(argv)
    source = pvlib_tmy3_path(args.tmy3) if args.tmy3 in PVLIB_TMY3 else Path(args.tmy3)
    print(tmy3_to_epw(source, args.epw))


if __name__ == "__main__":
    main()
