"""The surrogate's error on simulated seasons of a held-out city (default: the paper's test city, Yuncheng).

After a fit on the simulated dataset, ``surrogate.eval.holdout`` asks for ``seasons`` extra seasons of ``city``,
simulated like the dataset's (same building, weather model and command draws) with weather seeds
``weather_seed_base + i``, and scores the surrogate on every one of them, windowed and streaming
(:func:`holdout_metrics`). With the default dataset (``dataset.cities: train``) the city is one the surrogate has never
seen; when the dataset draws from it too (``dataset.cities: all``) the result is labelled in-distribution.

The holdout seasons are a dataset of their own (``torchdh.data.load_or_build``: cached, chunked, resumable, with a
progress bar). Their seeds must not overlap the dataset's ``[weather_seed_base, weather_seed_base + n_series)`` and stay
below ``torchdh.constants.TRAINING_POOL_SEED_BASE`` (checked before the fit starts).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch

from torchdh.constants import SPLITS, TRAINING_POOL_SEED_BASE
from torchdh.surrogate.model import Surrogate
from torchdh.surrogate.scoring import evaluate_streaming, evaluate_windowed
from torchdh.surrogate.sequences import SequenceData
from torchdh.utils.io import to_plain


@dataclass(frozen=True)
class HoldoutPlan:
    """Which seasons to score: ``n_seasons`` of ``city``, weather seeds ``[seed_start, seed_start + n_seasons)``."""

    city: str
    n_seasons: int
    seed_start: int
    in_distribution: bool  # the training dataset draws seasons from ``city`` too

    def dataset_config(self, cfg: Mapping[str, Any]) -> dict[str, Any]:
        """The ``building``/``weather``/``dataset`` (and ``paths``) config of the holdout seasons."""
        plain = {k: copy.deepcopy(to_plain(cfg[k])) for k in ("building", "weather", "dataset")}
        plain["dataset"].update(n_series=self.n_seasons, cities=[self.city], weather_seed_base=self.seed_start)
        if "paths" in cfg:
            plain["paths"] = cfg["paths"]  # resolved only when used (it may read the Hydra run)
        return plain


def holdout_plan(cfg: Mapping[str, Any]) -> HoldoutPlan | None:
    """The checked ``surrogate.eval.holdout`` of a simulated-data config (None when ``seasons`` is 0 or unset);
    ValueError for an unknown city, seeds overlapping the dataset's or the env's, or EPW weather without the city."""
    from torchdh.data.dataset import dataset_cities
    from torchdh.weather import CITY_NAMES

    hcfg = to_plain(cfg["surrogate"].get("eval", {}).get("holdout"))
    if not hcfg or int(hcfg["seasons"]) == 0:
        return None
    city, n, start = str(hcfg["city"]), int(hcfg["seasons"]), int(hcfg["weather_seed_base"])
    if city not in CITY_NAMES:
        raise ValueError(f"surrogate.eval.holdout.city: unknown {city!r}; valid names are {list(CITY_NAMES)}")
    if n < 0 or start < 0 or start + n > TRAINING_POOL_SEED_BASE:
        raise ValueError(
            f"surrogate.eval.holdout: seeds [{start}, {start + n}) must lie in [0, {TRAINING_POOL_SEED_BASE}) "
            "(the environment's training pool and evaluation seasons use the seeds above)"
        )
    dcfg = cfg["dataset"]
    lo, hi = int(dcfg["weather_seed_base"]), int(dcfg["weather_seed_base"]) + int(dcfg["n_series"])
    if start < hi and lo < start + n:
        raise ValueError(
            f"surrogate.eval.holdout seeds [{start}, {start + n}) overlap the dataset's [{lo}, {hi}); "
            "move surrogate.eval.holdout.weather_seed_base"
        )
    weather = cfg["weather"]
    if weather["kind"] == "epw" and city not in (weather.get("files") or {}):
        raise ValueError(
            f"surrogate.eval.holdout.city={city} needs an EPW file with weather=epw: set weather.files.{city}=<path> "
            "or turn the holdout off (surrogate.eval.holdout.seasons=0)"
        )
    return HoldoutPlan(city, n, start, in_distribution=city in dataset_cities(dcfg))


def holdout_metrics(
    model: Surrogate, cfg: Mapping[str, Any], plan: HoldoutPlan, stride: int = 1, progress: bool = True
) -> dict[str, Any]:
    """Windowed and streaming error (C) of ``model`` on the seasons of ``plan`` (keys ``holdout_*``), each scored whole
    as a test sequence: on every ``stride``-th ``window``-hour window, and streaming from a fresh state."""
    from torchdh.data import load_or_build

    seasons = load_or_build(plan.dataset_config(cfg), progress=progress)
    as_test = torch.full((plan.n_seasons,), SPLITS.index("test"), dtype=torch.int64)
    data = SequenceData.from_tensordict(seasons, model.input_keys, split=as_test)
    windowed = evaluate_windowed(model, data, "test", stride=stride)
    streaming = evaluate_streaming(model, data, "test")
    return {
        "holdout_city": plan.city,
        "holdout_in_distribution": plan.in_distribution,
        "holdout_n_seasons": plan.n_seasons,
        "holdout_weather_seeds": [plan.seed_start, plan.seed_start + plan.n_seasons],
        "holdout_mae": windowed.mae,
        "holdout_std": windowed.std,
        "holdout_mae_stream": streaming.mae,
        "holdout_std_stream": streaming.std,
        "holdout_per_output_mae": windowed.per_output,
        "holdout_n_predictions": windowed.n_predictions,
    }
