"""The simulated dataset: seasons of random commands through the detailed building.

``load_or_build(cfg)`` returns the memory-mapped dataset of the ``building`` + ``weather`` + ``dataset``
configs from the cache, building it when missing: ``dataset.chunk_size`` seasons at a time, each chunk saved
under ``<hash>.partial/`` (an interrupted build resumes), the final folder renamed into place with its
manifest (:func:`torchdh.utils.io.verified_artifact`) when every season is done.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict
from tqdm.auto import tqdm

from torchdh.building import PhysicsModel, make_physics_model
from torchdh.constants import SPLITS, TRAINING_POOL_SEED_BASE
from torchdh.data.commands import draw_commands, supply_commands
from torchdh.utils.io import (
    atomic_dir,
    atomic_torch_save,
    atomic_write_json,
    cache_lock,
    cache_root,
    config_hash,
    to_plain,
    verified_artifact,
    weather_identity,
)
from torchdh.weather import CITY_NAMES, TEST_CITY, TRAIN_CITIES, load_weather, season_statistics

OUTPUT_KEYS = ("indoor_temp", "return_temp", "heat_delivered")


def dataset_key(cfg: Mapping[str, Any]) -> str:
    """Cache key of the dataset made by ``cfg`` (its building, weather (with its files' digests) and dataset groups)."""
    return config_hash(cfg["building"], weather_identity(cfg["weather"]), cfg["dataset"])


def dataset_dir(cfg: Mapping[str, Any]) -> Path:
    return cache_root(cfg.get("paths")) / "datasets" / dataset_key(cfg)


def _validate(dcfg: Mapping[str, Any]) -> None:
    n = int(dcfg["n_series"])
    if n < 1:
        raise ValueError(f"dataset.n_series must be >= 1, got {n}")
    if int(dcfg["weather_seed_base"]) < 0 or int(dcfg["weather_seed_base"]) + n > TRAINING_POOL_SEED_BASE:
        raise ValueError(
            f"dataset weather seeds must lie in [0, {TRAINING_POOL_SEED_BASE}) (the environment's training pool "
            "and the evaluation seasons use the seeds above); lower dataset.weather_seed_base or n_series"
        )
    split = dict(dcfg["split"])
    if set(split) != set(SPLITS) or any(v < 0 for v in split.values()) or not math.isclose(sum(split.values()), 1.0):
        raise ValueError(f"dataset.split needs train/val/test fractions summing to 1, got {split}")
    unknown = [c for c in dataset_cities(dcfg) if c not in CITY_NAMES]
    if unknown:
        raise ValueError(f"dataset.cities: unknown {unknown}; valid names are {list(CITY_NAMES)}")
    if int(dcfg["chunk_size"]) < 1:
        raise ValueError("dataset.chunk_size must be >= 1")


def dataset_cities(dcfg: Mapping[str, Any]) -> list[str]:
    """The city pool of ``dataset.cities``: ``"train"`` (the seven training cities), ``"test"`` (Yuncheng),
    ``"all"`` (the eight), one city name or a list of names (as ``env.seasons.cities``)."""
    cities = dcfg["cities"]
    if isinstance(cities, str):
        pools = {"train": list(TRAIN_CITIES), "test": [TEST_CITY], "all": list(CITY_NAMES)}
        if cities in CITY_NAMES:
            return [cities]
        if cities not in pools:
            raise ValueError(
                f'dataset.cities must be "train", "test", "all", a city name or a list of them, got {cities!r}; '
                f"cities: {list(CITY_NAMES)}"
            )
        return pools[cities]
    return [str(c) for c in cities]


def split_assignment(n: int, fractions: Mapping[str, float], generator: torch.Generator) -> torch.Tensor:
    """Split index per season (0 train, 1 val, 2 test), a seeded permutation by season."""
    n_train = round(n * float(fractions["train"]))
    n_val = round(n * float(fractions["val"]))
    if n >= 3:
        n_train, n_val = max(n_train, 1), max(n_val, 1)
        n_train = min(n_train, n - 2)
        n_val = min(n_val, n - n_train - 1)
    labels = torch.full((n,), 2, dtype=torch.int64)
    perm = torch.randperm(n, generator=generator)
    labels[perm[:n_train]] = 0
    labels[perm[n_train : n_train + n_val]] = 1
    return labels


def _read_chunk(path: Path) -> TensorDict:
    """One simulated chunk of a dataset being built; a damaged one is refused naming it and what to do."""
    try:
        return torch.load(path, weights_only=False)
    except Exception as err:
        raise ValueError(
            f"cannot read the dataset chunk {path} ({type(err).__name__}: {str(err)[:200]}): delete it and run "
            "again (that chunk is simulated again, the others are kept)"
        ) from err


def nominal_mass_flow(model: PhysicsModel, building: Mapping[str, Any]) -> float:
    """The flow (kg/s) the dataset's commands are drawn around: the model's own (a network's design flow), else
    the building config's ``nominal_mass_flow``."""
    nominal = getattr(model, "nominal_mass_flow", None) or building.get("nominal_mass_flow")
    if nominal is None:
        raise ValueError(
            f"the surrogate's dataset draws flows around the building's nominal mass flow: give "
            f"{building.get('name')} a nominal_mass_flow (kg/s, conf/building)"
        )
    return float(nominal)


def _plan(cfg: Mapping[str, Any], model: PhysicsModel) -> dict[str, Any]:
    """Everything random about the dataset, drawn once from ``dataset.seed``."""
    dcfg = cfg["dataset"]
    n = int(dcfg["n_series"])
    hours = int(cfg["weather"]["n_hours"])
    gen = torch.Generator().manual_seed(int(dcfg["seed"]))
    pool = [CITY_NAMES.index(c) for c in dataset_cities(dcfg)]
    city_index = torch.tensor(pool)[torch.randint(len(pool), (n,), generator=gen)]
    seeds = int(dcfg["weather_seed_base"]) + torch.arange(n)
    split = split_assignment(n, dcfg["split"], gen)
    draws = draw_commands(dcfg["command"], n, hours, gen, nominal_mass_flow(model, cfg["building"]))
    return {"city_index": city_index, "seed": seeds, "split": split, "draws": draws, "n": n, "hours": hours}


def _simulate_chunk(cfg: Mapping[str, Any], model: PhysicsModel, plan: dict[str, Any], sl: slice) -> TensorDict:
    cities = [CITY_NAMES[i] for i in plan["city_index"][sl].tolist()]
    weather = load_weather(cfg["weather"], cities, plan["seed"][sl].tolist())
    if weather.batch_size[1] != plan["hours"]:
        raise ValueError(f"weather gave {weather.batch_size[1]} hours, expected weather.n_hours={plan['hours']}")
    draws = plan["draws"][sl]
    supply = supply_commands(cfg["dataset"]["command"], draws, weather["outdoor_temp"])
    out, balance = model.simulate(weather, supply, draws.mass_flow, return_balance=True)
    td = weather.clone()
    td["supply_temp"] = supply
    td["mass_flow"] = draws.mass_flow[:, None].expand_as(supply).clone()
    network = "plant_flow" in getattr(model, "extra_outputs", ())  # a network: its valves vary the plant's flow
    for key in (*OUTPUT_KEYS, *(("plant_flow",) if network else ())):
        td[key] = out[key]
    bad = [k for k, v in td.items() if not torch.isfinite(v).all()]
    if bad:
        raise FloatingPointError(f"simulation produced NaN/inf in {bad} for seasons {sl.start}..{sl.stop - 1}")
    td = td.to_tensordict()
    td.batch_size = td.batch_size[:1]
    td["energy_balance_rel_error"] = balance["rel_error"].to(torch.float64)
    return td


def build_dataset(cfg: Mapping[str, Any], *, progress: bool = True) -> Path:
    """Build the dataset of ``cfg`` into the cache (resuming a partial build) and return its folder."""
    _validate(cfg["dataset"])
    final = dataset_dir(cfg)
    partial = final.with_name(final.name + ".partial")
    partial.mkdir(parents=True, exist_ok=True)
    plain = {k: to_plain(cfg[k]) for k in ("building", "weather", "dataset")}
    atomic_write_json(partial / "config.json", plain)
    model = make_physics_model(cfg["building"])
    plan = _plan(cfg, model)
    chunk = int(cfg["dataset"]["chunk_size"])
    chunks = {start: partial / f"chunk_{start:07d}.pt" for start in range(0, plan["n"], chunk)}
    bar = tqdm(total=plan["n"], desc="simulate seasons", unit="season", disable=not progress)
    t0 = time.perf_counter()
    for start, path in chunks.items():
        stop = min(start + chunk, plan["n"])
        if not path.exists():
            atomic_torch_save(_simulate_chunk(cfg, model, plan, slice(start, stop)), path)
        bar.update(stop - start)
    bar.close()
    data = torch.cat([_read_chunk(path) for path in chunks.values()])
    for key in ("city_index", "seed", "split"):
        data[key] = plan[key]
    with atomic_dir(final, manifest=True) as tmp:
        data.memmap_(tmp / "data")
        atomic_write_json(tmp / "config.json", plain)
        atomic_write_json(tmp / "summary.json", summarize(data, model.n_rooms, build_seconds=time.perf_counter() - t0))
    for p in partial.iterdir():
        p.unlink()
    partial.rmdir()
    return final


def load_dataset(path: str | Path) -> TensorDict:
    """Open a built dataset folder, memory-mapped from its files read-only (a private mapping: nothing written
    reaches a file; a file shorter than its tensor is refused). A ``ValueError`` names a damaged one."""
    path = Path(path)
    meta_file = path / "data" / "meta.json"
    if not meta_file.is_file():
        raise FileNotFoundError(f"{path} is not a torchdh dataset (no data/meta.json); build it with simulate.py")
    try:
        meta = json.loads(meta_file.read_text())
        tensors = {}
        for key, entry in meta.items():
            if isinstance(entry, dict):  # a tensor's entry (the others are the tensordict's own fields)
                shape, dtype = torch.Size(entry["shape"]), getattr(torch, str(entry["dtype"]).removeprefix("torch."))
                if not isinstance(dtype, torch.dtype):
                    raise TypeError(f"{key}: dtype {entry['dtype']!r} is not a torch dtype")
                file = str(path / "data" / f"{key}.memmap")
                tensors[key] = torch.from_file(file, shared=False, size=shape.numel(), dtype=dtype).view(shape)
        return TensorDict(tensors, batch_size=meta["shape"])
    except (ValueError, KeyError, TypeError, AttributeError, RuntimeError) as err:
        raise ValueError(
            f"the dataset {path} is damaged ({type(err).__name__}: {err}); delete the folder and build it again "
            "(simulate.py with the config that made it, or any run that needs it)"
        ) from err


def load_or_build(cfg: Mapping[str, Any], *, progress: bool = True, force: bool = False) -> TensorDict:
    """The dataset of ``cfg`` from the cache, built first when missing (or when ``force``)."""
    final = dataset_dir(cfg)
    with cache_lock(final, "dataset"):  # two runs of a sweep on a cold cache: one builds, the other waits
        if force and final.exists():
            shutil.rmtree(final)
        if not verified_artifact(final, "dataset"):
            build_dataset(cfg, progress=progress)
    return load_dataset(final)


def summarize(data: TensorDict, n_rooms: int, build_seconds: float | None = None) -> dict[str, Any]:
    """The dataset's summary: sizes, split counts, per-city Table 2 statistics, energy balance."""
    stats = season_statistics(data.select("hour_of_day", "outdoor_temp", "ghi"))
    cities: dict[str, Any] = {}
    for i, name in enumerate(CITY_NAMES):
        mask = data["city_index"] == i
        if not mask.any():
            continue
        s = stats[mask]
        cities[name] = {
            "n_series": int(mask.sum()),
            "mean_To": round(float(s["mean_temp"].mean()), 3),
            "std_To": round(float(s["std_temp"].mean()), 3),
            "max_phi_mean": round(float(s["mean_daily_max_ghi"].mean()), 1),
            "max_phi_std": round(float(s["std_daily_max_ghi"].mean()), 1),
        }
    split = data["split"]
    summary: dict[str, Any] = {
        "n_series": int(data.batch_size[0]),
        "n_hours": int(data["outdoor_temp"].shape[1]),
        "n_rooms": int(n_rooms),
        "split": {name: int((split == i).sum()) for i, name in enumerate(SPLITS)},
        "cities": cities,
        "energy_balance_max_rel_error": float(data["energy_balance_rel_error"].max()),
        "supply_temp_range": [round(float(data["supply_temp"].min()), 2), round(float(data["supply_temp"].max()), 2)],
        "indoor_temp_range": [round(float(data["indoor_temp"].min()), 2), round(float(data["indoor_temp"].max()), 2)],
    }
    if build_seconds is not None:
        summary["build_seconds"] = round(build_seconds, 2)
    return summary


def read_summary(path: str | Path) -> dict[str, Any]:
    return json.loads((Path(path) / "summary.json").read_text())
