"""Tariffs and carbon: the price and the CO2 of each hour's final energy, by carrier.

A tariff gives, for a season (its local start time and length), an hourly price [T] (currency per kWh of the carrier the
plant buys) and carbon intensity [T] (kg CO2 per kWh):

- ``flat``: one price and one carbon factor per carrier (``heat``, ``electricity``, ``gas``);
- ``time_of_use``: the electricity price by clock hour (e.g. a valley 20:00-08:00), the other carriers flat;
- ``synthetic``: an electricity price with a daily and a weekly shape around a mean (for experiments), the other
  carriers flat;
- ``hourly``: a CSV file ``timestamp,price,carbon_intensity`` (ISO 8601 with offset, one row per hour) for the carrier
  ``tariff.carrier`` (default electricity), the others flat; checked like the other readers (file, column and line in
  errors). Billing one plant whose carrier the file does not price is refused (:meth:`Tariff.check_prices`): the file
  would never be read.

Values and sources: ``conf/tariff/*.yaml`` (``../shared/notes/control-levers.md``, section 2).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import torch

from torchdh.plant.sources import CARRIERS

__all__ = ["TARIFF_KINDS", "TariffError", "Tariff", "make_tariff"]

TARIFF_KINDS = ("flat", "time_of_use", "synthetic", "hourly")


class TariffError(ValueError):
    """A tariff config or file is malformed; the message says where and what to do."""


class Tariff:
    """Hourly price and carbon of a carrier over a season (see the module docstring)."""

    def __init__(self, cfg: Mapping[str, Any]):
        self.kind = str(cfg["kind"])
        if self.kind not in TARIFF_KINDS:
            raise TariffError(f"tariff.kind must be one of {TARIFF_KINDS}, got {self.kind!r}")
        self.currency = str(cfg.get("currency", "CNY"))
        self.price = {c: float(cfg["price"][c]) for c in CARRIERS}
        self.carbon = {c: float(cfg["carbon"][c]) for c in CARRIERS}
        bad = {c: v for c, v in {**self.price, **{f"carbon.{k}": v for k, v in self.carbon.items()}}.items() if v < 0}
        if bad:
            raise TariffError(f"tariff: prices and carbon factors must be >= 0, got {bad}")
        self.cfg = dict(cfg)
        if self.kind == "time_of_use":
            self._by_hour = self._time_of_use(cfg["periods"])
        elif self.kind == "hourly":
            self.path = Path(str(cfg["path"]))
            self._table = _read_hourly_csv(self.path)

    def _time_of_use(self, periods: Sequence[Mapping[str, Any]]) -> torch.Tensor:
        by_hour = torch.full((24,), math.nan, dtype=torch.float64)
        for p in periods:
            start, end, price = int(p["start"]), int(p["end"]), float(p["price"])
            if not (0 <= start < 24 and 0 <= end <= 24) or price < 0:
                raise TariffError(f"tariff.periods: {dict(p)} needs 0 <= start < 24, 0 <= end <= 24 and price >= 0")
            hours = range(start, end) if start < end else [*range(start, 24), *range(0, end)]
            for h in hours:
                if not math.isnan(by_hour[h]):
                    raise TariffError(f"tariff.periods overlap at hour {h}")
                by_hour[h] = price
        by_hour[torch.isnan(by_hour)] = self.price["electricity"]  # hours no period covers: the flat price
        return by_hour

    def check_prices(self, carrier: str) -> None:
        """Refuse to bill a plant buying ``carrier`` from an hourly file that prices another carrier."""
        priced = str(self.cfg.get("carrier", "electricity"))
        if self.kind == "hourly" and carrier != priced:
            raise TariffError(
                f"tariff=hourly prices {priced} from {self.path} (tariff.carrier) but the plant buys {carrier}: "
                f"the file would never be used; set tariff.carrier={carrier} for a file of {carrier} prices, or "
                f"compose a plant that buys {priced} (e.g. plant=heat_pump for electricity)"
            )

    def series(self, carrier: str, start: datetime, hours: int) -> tuple[torch.Tensor, torch.Tensor]:
        """``(price [hours], carbon [hours])`` of ``carrier`` from the local time ``start``, float64."""
        if carrier not in CARRIERS:
            raise TariffError(f"unknown carrier {carrier!r}; known: {CARRIERS}")
        flat_price = torch.full((hours,), self.price[carrier], dtype=torch.float64)
        carbon = torch.full((hours,), self.carbon[carrier], dtype=torch.float64)
        if self.kind == "hourly" and carrier == str(self.cfg.get("carrier", "electricity")):
            return self._lookup(start, hours)
        if carrier != "electricity" or self.kind in ("flat", "hourly"):
            return flat_price, carbon
        hour = (torch.arange(hours, dtype=torch.int64) + start.hour) % 24
        if self.kind == "time_of_use":
            return self._by_hour[hour], carbon
        # synthetic: mean * (1 + a_d cos(2 pi (h - peak) / 24) + a_w (weekend ? -1 : +1 / 2.5))
        shape = self.cfg["shape"]
        daily = float(shape["daily_amplitude"]) * torch.cos(2 * math.pi * (hour - int(shape["peak_hour"])) / 24)
        day = (start.weekday() * 24 + start.hour + torch.arange(hours)) // 24 % 7  # 0 = Monday
        weekly = torch.where(day >= 5, -float(shape["weekly_amplitude"]), 0.4 * float(shape["weekly_amplitude"]))
        return (self.price["electricity"] * (1 + daily + weekly)).clamp(min=0.0), carbon

    def _lookup(self, start: datetime, hours: int) -> tuple[torch.Tensor, torch.Tensor]:
        stamps, values = self._table
        times = int(start.timestamp()) + 3600 * torch.arange(hours, dtype=torch.int64)
        index = torch.searchsorted(stamps, times).clamp(max=stamps.numel() - 1)
        missing = stamps[index] != times
        if bool(missing.any()):
            first = datetime.fromtimestamp(int(times[missing][0]), tz=start.tzinfo).isoformat()
            raise TariffError(
                f"{self.path}: no row for {int(missing.sum())} of the season's {hours} hours (first: {first}); "
                "the file must cover the evaluated season hour by hour (the season's calendar year is "
                "weather.year; with year: null an EPW season is billed in 2019: set weather.year to the file's year)"
            )
        return values[index, 0], values[index, 1]


def _read_hourly_csv(path: Path) -> tuple[torch.Tensor, torch.Tensor]:
    """A tariff CSV as ``(unix seconds [N] increasing, (price, carbon) [N, 2])``, every row checked."""
    import pandas as pd

    if not path.is_file():
        raise TariffError(f"tariff.path: no file {path} (columns: timestamp, price, carbon_intensity)")
    try:
        table = pd.read_csv(path)
    except (pd.errors.ParserError, UnicodeDecodeError) as err:
        raise TariffError(f"{path}: not a readable CSV ({err})") from err
    missing = [c for c in ("timestamp", "price", "carbon_intensity") if c not in table.columns]
    if missing:
        raise TariffError(f"{path}: missing column(s) {missing}; found {list(table.columns)}")
    out: dict[int, tuple[float, float]] = {}
    for i, row in enumerate(table.itertuples(index=False), start=2):
        try:
            when = datetime.fromisoformat(str(row.timestamp))
        except ValueError:
            raise TariffError(f"{path}, line {i}, column timestamp: {row.timestamp!r} is not ISO 8601") from None
        if when.tzinfo is None:
            raise TariffError(f"{path}, line {i}, column timestamp: {row.timestamp!r} has no UTC offset (+08:00)")
        if when.minute or when.second:
            raise TariffError(f"{path}, line {i}, column timestamp: {row.timestamp!r} is not on the hour")
        for column in ("price", "carbon_intensity"):
            value = getattr(row, column)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise TariffError(f"{path}, line {i}, column {column}: {value!r} is not a number >= 0")
        stamp = int(when.timestamp())
        if out and stamp <= next(reversed(out)):
            raise TariffError(f"{path}, line {i}: {row.timestamp} does not come after the previous row")
        out[stamp] = (float(row.price), float(row.carbon_intensity))
    if not out:
        raise TariffError(f"{path}: no rows")
    return torch.tensor(list(out), dtype=torch.int64), torch.tensor(list(out.values()), dtype=torch.float64)


def make_tariff(cfg: Mapping[str, Any]) -> Tariff:
    """The tariff of a ``tariff`` config node (``conf/tariff/*.yaml``)."""
    return Tariff(cfg)
