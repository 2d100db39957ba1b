"""``load_weather``: build the weather of a batch of seasons from the ``weather`` config group.

``conf/weather/synthetic.yaml`` (default) -> :func:`generate_seasons` (one season per (city, seed) pair).
``conf/weather/epw.yaml`` -> :func:`read_epw_season` on the file mapped to each city; a file holds one season, so
**seeds are ignored** for EPW weather and a city that appears several times in ``cities`` gets the same season each
time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from datetime import datetime, timedelta, timezone
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict

from torchdh.utils.io import to_plain

from .cities import validate_cities
from .epw import epw_season_clock, read_epw_season
from .synthetic import SyntheticWeatherConfig, _check_batch, _generate

__all__ = ["load_weather", "season_start_time"]

_EPW_KEYS = {"kind", "start", "n_hours", "year", "files", "albedo"}


def load_weather(
    weather_cfg: Mapping[str, Any],
    cities: Sequence[str],
    seeds: Sequence[int],
    randomize: Mapping[str, Sequence[float]] | None = None,
) -> TensorDict:
    """Weather TensorDict [B, T] for ``cities[b]`` (and ``seeds[b]``, synthetic only).

    Args:
        weather_cfg: the ``cfg.weather`` node (``kind: synthetic`` or ``kind: epw``).
        cities: one registry city name per season.
        seeds: one integer per season (ignored by ``kind: epw``, but must match in length).
        randomize: synthetic only, per-season parameter ranges (domain randomisation,
            :func:`torchdh.weather.synthetic.season_parameters`).
    """
    cfg = to_plain(weather_cfg)
    if not isinstance(cfg, Mapping) or "kind" not in cfg:
        raise ValueError(f"weather config needs a 'kind' (synthetic or epw), got {cfg!r}")
    names, seeds = _check_batch(cities, seeds)
    kind = cfg["kind"]
    if kind == "synthetic":
        return _generate(names, seeds, SyntheticWeatherConfig.from_mapping(cfg), randomize=to_plain(randomize))
    if randomize:
        raise ValueError(f"domain randomisation (env.seasons.randomize) needs weather=synthetic, not {kind!r}")
    if kind == "epw":
        return _load_epw(cfg, names)
    raise ValueError(f"unknown weather kind {kind!r}; choose 'synthetic' or 'epw' (conf/weather/)")


def _load_epw(cfg: Mapping[str, Any], names: Sequence[str]) -> TensorDict:
    unknown = sorted(set(cfg) - _EPW_KEYS)
    if unknown:
        raise TypeError(f"unknown epw weather option(s) {unknown}; valid: {sorted(_EPW_KEYS)}")
    files = cfg.get("files") or {}
    if not isinstance(files, Mapping):
        raise TypeError(f"weather.files must map city -> EPW path, got {files!r}")
    validate_cities(list(files))
    # options the node leaves out keep read_epw_season's defaults
    kwargs = {key: cfg[key] for key in ("start", "n_hours", "year", "albedo") if key in cfg}
    seasons: dict[str, TensorDict] = {}
    for name in dict.fromkeys(names):  # one read per distinct city
        path = files.get(name)
        if path is None:
            raise KeyError(f"weather.files has no EPW file for city {name!r} (mapped: {sorted(files)})")
        path = Path(str(path)).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"EPW file for {name} not found: {str(path)!r} (set weather.files.{name})")
        seasons[name] = read_epw_season(path, **kwargs)
    return torch.cat([seasons[n] for n in names], dim=0)


#: The synthetic weather's clock: China Standard Time.
CHINA_UTC_OFFSET_HOURS = 8.0


def season_start_time(
    weather_cfg: Mapping[str, Any], utc_offset_hours: float | None = None, city: str | None = None
) -> datetime:
    """Local time of a season's first hour: ``weather.start`` (MM-DD, 00:00) of ``weather.year``.

    EPW weather and a ``city``: the time zone of that city's file, and with ``year: null`` the year written on its start
    row (as :func:`torchdh.weather.epw.read_epw_season` reads it). Otherwise ``utc_offset_hours`` (default China's, +8)
    and the year 2019. A given ``utc_offset_hours`` wins. A clock, not a calendar: a typical-year season that skips Feb
    29 skips it in the weather, not here.
    """
    month, day = (int(v) for v in str(weather_cfg["start"]).split("-"))
    year = weather_cfg.get("year")
    files = weather_cfg.get("files") or {}
    if str(weather_cfg.get("kind")) == "epw" and city is not None and city in files:
        file_year, file_offset = epw_season_clock(str(files[city]), str(weather_cfg["start"]))
        year = file_year if year is None else year
        utc_offset_hours = file_offset if utc_offset_hours is None else utc_offset_hours
    offset = CHINA_UTC_OFFSET_HOURS if utc_offset_hours is None else float(utc_offset_hours)
    return datetime(2019 if year is None else int(year), month, day, tzinfo=timezone(timedelta(hours=offset)))
