"""Registry of the paper's eight cities (appendix, Table 2).

Each :class:`City` holds the WMO station's location and the paper's season statistics, which are the *targets* the
synthetic generator is calibrated to (:mod:`torchdh.weather.synthetic`). One climatological prior per city
(``annual_temp_amplitude``) fixes the *shape* of the seasonal warming trend; its overall scale is fitted to the table's
std.

Shenyang's printed ``std To = 1.87`` (its mean's digits) is read as a typo: it is calibrated to 7.9 K, the printed value
kept in ``std_temp_paper`` (docs/results.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from torchdh.constants import fixed_offset_zone

__all__ = ["City", "CITIES", "CITY_NAMES", "TRAIN_CITIES", "TEST_CITY", "get_city", "validate_cities"]


@dataclass(frozen=True)
class City:
    """One weather station and the season statistics it is calibrated to (the paper's Table 2)."""

    name: str  # registry key, as spelled in Table 2 ("Xian" without apostrophe)
    latitude: float  # degrees North (WMO station)
    longitude: float  # degrees East
    elevation: float  # m
    mean_temp: float  # season mean outdoor temperature target, C
    std_temp: float  # season std of the hourly outdoor temperature, K (the calibration target)
    mean_daily_max_ghi: float  # mean over days of the daily maximum hourly GHI, Wh/m2
    std_daily_max_ghi: float  # std over a season's days of that daily maximum, Wh/m2
    #: half the difference of the July and January normal monthly mean temperatures, K (approximate 1991-2020 station
    #: normals): a prior for the shape of the seasonal trend only
    annual_temp_amplitude: float
    std_temp_paper: float | None = None  # the std printed in Table 2, K (differs only for Shenyang)
    utc_offset: float = 8.0  # local standard time zone, hours east of UTC (all China: +8)
    test_only: bool = False  # True for the held-out test city (Yuncheng)

    def __post_init__(self) -> None:
        if self.std_temp_paper is None:
            object.__setattr__(self, "std_temp_paper", self.std_temp)

    @property
    def tz(self) -> str:
        """POSIX-style fixed-offset zone name for pandas/pvlib (``Etc/GMT-8`` = UTC+8)."""
        return fixed_offset_zone(self.utc_offset)


_CITY_LIST = (
    City("Beijing", 39.80, 116.47, 32.0, 6.92, 7.58, 634.0, 186.0, 15.0),
    City("Chengdu", 30.67, 104.02, 506.0, 12.36, 4.78, 374.0, 261.0, 10.0),
    City("Harbin", 45.75, 126.77, 142.0, -3.37, 10.01, 533.0, 167.0, 20.4),
    City("Shenyang", 41.73, 123.45, 43.0, 1.87, 7.9, 582.0, 198.0, 18.0, std_temp_paper=1.87),
    City("Shijiazhuang", 38.03, 114.42, 81.0, 8.27, 7.20, 555.0, 211.0, 14.8),
    City("Xian", 34.30, 108.93, 398.0, 8.40, 6.67, 510.0, 226.0, 13.4),
    City("Yuncheng", 35.05, 111.05, 365.0, 2.53, 5.81, 631.0, 315.0, 14.2, test_only=True),
    City("Zhengzhou", 34.72, 113.65, 111.0, 8.81, 6.69, 580.0, 230.0, 13.2),
)

#: name -> City, in Table 2's (alphabetical) order. Read-only.
CITIES: Mapping[str, City] = MappingProxyType({c.name: c for c in _CITY_LIST})
#: City names in fixed order; ``city_index`` in datasets indexes this tuple.
CITY_NAMES: tuple[str, ...] = tuple(CITIES)
#: The held-out test city (paper: "Yuncheng's climate is used only for testing").
TEST_CITY: str = "Yuncheng"
#: The seven training cities, in CITY_NAMES order.
TRAIN_CITIES: tuple[str, ...] = tuple(n for n in CITY_NAMES if not CITIES[n].test_only)

assert CITIES[TEST_CITY].test_only and len(TRAIN_CITIES) == 7


def get_city(name: str) -> City:
    """Look a city up by name; unknown names raise ``KeyError`` listing the valid ones."""
    try:
        return CITIES[name]
    except (KeyError, TypeError):
        raise KeyError(f"unknown city {name!r}; valid names are: {', '.join(CITY_NAMES)}") from None


def validate_cities(cities: object) -> tuple[str, ...]:
    """Check a sequence of city names and return it as a tuple (errors list valid names)."""
    if isinstance(cities, str):
        raise TypeError(
            f"cities must be a sequence of names, not the string {cities!r}; wrap it in a list: [{cities!r}]"
        )
    names = tuple(cities)  # type: ignore[arg-type]
    for n in names:
        get_city(n)
    return names
