"""One EPW data row as the tests write it (35 fields; the unused ones carry EPW's missing codes)."""

from __future__ import annotations

#: The EPW data-source flags field the tests write.
SOURCE_FLAGS = "?9?9?9?9E0?9?9?9?9?9?9?9?9?9?9?9?9?9?9?9*9*9?9?9?9"


def epw_row(
    year: int,
    month: int,
    day: int,
    hour: int,
    temp: float | str,
    dew_point: float | str,
    ghi: float | str,
    dni: float | str,
    dhi: float | str,
) -> str:
    """The row of clock hour ``hour`` (0..23; EPW numbers it 1..24): air and dew-point temperature (C),
    global, direct-normal and diffuse irradiance (Wh/m2); every other field its missing-value code."""
    fields = [
        year,
        month,
        day,
        hour + 1,
        60,
        SOURCE_FLAGS,
        temp,
        dew_point,
        60,
        101325,
        9999,
        9999,
        9999,
        ghi,
        dni,
        dhi,
        999999,
        999999,
        999999,
        9999,
        180,
        2.0,
        5,
        5,
        9999,
        99999,
        9,
        999999999,
        999,
        0.999,
        999,
        99,
        999,
        999,
        99,
    ]
    return ",".join(str(f) for f in fields)
