"""Weather for torchdh (contracts in docs/ARCHITECTURE.md): the city registry (:data:`CITIES`), batched seeded synthetic
seasons calibrated to the paper's Table 2 (:func:`generate_seasons`), an EnergyPlus EPW reader (:func:`read_epw_season`)
and :func:`load_weather`, which dispatches on the ``weather`` config group.
"""

from .cities import CITIES, CITY_NAMES, TEST_CITY, TRAIN_CITIES, City, get_city
from .epw import EPWError, read_epw_season
from .loader import load_weather, season_start_time
from .synthetic import WEATHER_KEYS, CityParams, SyntheticWeatherConfig, calibrate, generate_seasons, season_statistics

__all__ = [
    "CITIES", "CITY_NAMES", "TEST_CITY", "TRAIN_CITIES", "City", "EPWError", "CityParams", "SyntheticWeatherConfig",
    "WEATHER_KEYS", "calibrate", "generate_seasons", "get_city", "load_weather", "read_epw_season", "season_start_time",
    "season_statistics",
]  # fmt: skip
