"""Write a NREL TMY3 typical-year file as an EnergyPlus EPW file (real weather in the format the env reads).

TMY3 rows are hour-ending (``Time`` 01:00 .. 24:00, local standard time), as EPW rows are (hour
1 .. 24), so row ``k`` of a day keeps its hour number. Dry-bulb and dew-point temperature (C) and
GHI / DNI / DHI (Wh/m2 over the hour) are copied; every other EPW field gets the format's
missing-value code, which :func:`torchdh.weather.epw.read_epw_season` ignores. The months of a TMY3
file come from different years; EPW typical-year files keep them, and the reader reads such a
file by calendar position.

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
import os
from pathlib import Path

import pandas as pd

from torchdh.utils.io import atomic_write_text

__all__ = ["PVLIB_TMY3", "pvlib_tmy3_path", "tmy3_to_epw"]

PVLIB_TMY3 = {"sand_point": "703165TY.csv", "greensboro": "723170TYA.CSV"}
"""The real TMY3 files in pvlib's ``data/`` folder, by name."""

_COLUMNS = {
    "temp_air": "Dry-bulb (C)",
    "temp_dew": "Dew-point (C)",
    "ghi": "GHI (W/m^2)",
    "dni": "DNI (W/m^2)",
    "dhi": "DHI (W/m^2)",
}
_SOURCE_FLAGS = "?9?9?9?9E0?9?9?9?9?9?9?9?9?9?9?9?9?9?9?9*9*9?9?9?9"


def pvlib_tmy3_path(name: str) -> Path:
    """The installed pvlib's TMY3 file ``name`` (a key of :data:`PVLIB_TMY3`)."""
    import pvlib

    if name not in PVLIB_TMY3:
        raise KeyError(f"no pvlib TMY3 file {name!r}; choose among {sorted(PVLIB_TMY3)} or pass a path")
    path = Path(pvlib.__file__).parent / "data" / PVLIB_TMY3[name]
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing from the installed pvlib: reinstall pvlib")
    return path


def _epw_row(when: tuple[int, int, int, int], values: dict[str, float]) -> str:
    """One 35-field EPW row: hour-ending ``hour`` 1..24; unused fields hold their missing-value codes."""
    year, month, day, hour = when
    fields = [year, month, day, hour, 60, _SOURCE_FLAGS, f"{values['temp_air']:.1f}", f"{values['temp_dew']:.1f}"]
    fields += [999, 999999, 9999, 9999, 9999]  # humidity, pressure, extraterrestrial and IR irradiance
    fields += [f"{values['ghi']:.0f}", f"{values['dni']:.0f}", f"{values['dhi']:.0f}"]
    fields += [999999] * 4 + [999, 999.0, 99, 99, 9999, 99999, 9, 999999999, 999, 0.999, 999, 99, 999, 0, 99]
    assert len(fields) == 35
    return ",".join(str(v) for v in fields)


def tmy3_to_epw(tmy3: str | os.PathLike, epw: str | os.PathLike) -> Path:
    """Write the TMY3 file ``tmy3`` (the format of NREL's TMY3 CSVs) as the EPW file ``epw``.

    Raises:
        FileNotFoundError: no such TMY3 file.
        ValueError: a malformed TMY3 file (its first line must hold USAF, name, state, TZ,
            latitude, longitude, elevation; its table the columns this module copies; 8,760 rows).
    """
    tmy3 = Path(tmy3)
    if not tmy3.is_file():
        raise FileNotFoundError(f"TMY3 file not found: {str(tmy3)!r}")
    head = tmy3.read_text(errors="replace").splitlines()[0].split(",")
    try:
        usaf, name, state = head[0], head[1].strip('"'), head[2]
        tz, lat, lon, elevation = (float(v) for v in head[3:7])
    except (IndexError, ValueError) as err:
        raise ValueError(
            f"{tmy3}: the first line must be 'USAF,name,state,TZ,latitude,longitude,elevation', got {head!r}"
        ) from err
    table = pd.read_csv(tmy3, skiprows=1)
    needed = ["Date (MM/DD/YYYY)", "Time (HH:MM)", *_COLUMNS.values()]
    missing = [c for c in needed if c not in table.columns]
    if missing:
        raise ValueError(f"{tmy3}: the TMY3 table lacks the column(s) {missing}")
    if len(table) != 8760:
        raise ValueError(f"{tmy3}: a TMY3 file holds 8,760 hourly rows, this one {len(table)}")
    dates = pd.to_datetime(table["Date (MM/DD/YYYY)"], format="%m/%d/%Y")
    hours = table["Time (HH:MM)"].str.split(":").str[0].astype(int)  # 1..24, hour-ending: EPW's numbering
    header = [
        f"LOCATION,{name},{state},USA,TMY3,{usaf},{lat},{lon},{tz},{elevation}",
        "DESIGN CONDITIONS,0",
        "TYPICAL/EXTREME PERIODS,0",
        "GROUND TEMPERATURES,0",
        "HOLIDAYS/DAYLIGHT SAVINGS,No,0,0,0",
        f"COMMENTS 1,written by torchdh.weather.tmy3 from {tmy3.name} (NREL TMY3)",
        "COMMENTS 2,",
        "DATA PERIODS,1,1,Data,Sunday,1/1,12/31",
    ]
    rows = [
        _epw_row(
            (int(date.year), int(date.month), int(date.day), int(hour)),
            {key: float(table[column].iat[i]) for key, column in _COLUMNS.items()},
        )
        for i, (date, hour) in enumerate(zip(dates, hours, strict=True))
    ]
    out = Path(epw)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, "\n".join(header + rows) + "\n")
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
