"""Weather for torchdh: the city registry, calibrated synthetic seasons, an EPW reader.

Public API (contracts in docs/ARCHITECTURE.md):

* :data:`CITIES` (name -> :class:`City`), :data:`CITY_NAMES`, :data:`TRAIN_CITIES`, :data:`TEST_CITY`
* :func:`generate_seasons` -- batched, seeded synthetic seasons calibrated to the paper's Table 2
* :func:`read_epw_season` -- one season from an EnergyPlus EPW file (a broken file: :class:`EPWError`)
* :func:`load_weather` -- dispatch on the ``weather`` Hydra config group (``synthetic`` / ``epw``);
  :func:`season_start_time` -- the local time of a season's first hour
* :func:`season_statistics` -- the Table 2 statistics of seasons; :func:`calibrate` -- fitted parameters
"""

from .cities import CITIES, CITY_NAMES, TEST_CITY, TRAIN_CITIES, City, get_city
from .epw import EPWError, read_epw_season
from .loader import load_weather, season_start_time
from .synthetic import WEATHER_KEYS, CityParams, SyntheticWeatherConfig, calibrate, generate_seasons, season_statistics

__all__ = [
    "CITIES",
    "CITY_NAMES",
    "TEST_CITY",
    "TRAIN_CITIES",
    "City",
    "EPWError",
    "CityParams",
    "SyntheticWeatherConfig",
    "WEATHER_KEYS",
    "calibrate",
    "generate_seasons",
    "get_city",
    "load_weather",
    "read_epw_season",
    "season_start_time",
    "season_statistics",
]
