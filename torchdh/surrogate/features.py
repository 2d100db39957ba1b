"""Input features of the LSTM surrogate, built from the dataset's keys (docs/ARCHITECTURE.md).

The surrogate reads the same inputs as the detailed building model (paper, section 2.2):
hour of day, outdoor temperature, solar flux and angles, supply temperature and mass flow.
Encodings (chosen so that every feature is continuous in time):

| feature | from key | encoding |
|---|---|---|
| `hour_sin`, `hour_cos` | `hour_of_day` (h, hour start) | sin/cos of 2 pi (h + 0.5) / 24 (mid-hour) |
| `outdoor_temp` | `outdoor_temp` (C) | as is |
| `ghi` | `ghi` (W/m2) | as is |
| `solar_altitude` | `solar_altitude` (deg) | as is (negative at night) |
| `azimuth_sin`, `azimuth_cos` | `solar_azimuth` (deg from North) | sin/cos (no jump at 0/360) |
| `facade_E` .. `facade_N` | `facade_irradiance` (W/m2, [.., 4]) | as is (optional) |
| `supply_temp` | `supply_temp` (C) | as is |
| `mass_flow` | `mass_flow` (kg/s) | as is |

All features are then standardised with a mean/std fitted on the training split
(:class:`Normalizer`), stored inside the surrogate's checkpoint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from torch import nn

from torchdh.constants import FACADES

#: Dataset keys the surrogate can read, in the order the features are built.
BASE_INPUT_KEYS = ("hour_of_day", "outdoor_temp", "ghi", "solar_altitude", "solar_azimuth")
COMMAND_KEYS = ("supply_temp", "mass_flow")
OUTPUT_KEYS = ("indoor_temp", "return_temp")


def input_keys_for(use_facade_irradiance: bool) -> tuple[str, ...]:
    """Dataset keys read by a surrogate, in order."""
    facade = ("facade_irradiance",) if use_facade_irradiance else ()
    return BASE_INPUT_KEYS + facade + COMMAND_KEYS


def feature_names_for(input_keys: Sequence[str]) -> tuple[str, ...]:
    """Names of the feature columns built from ``input_keys`` (see module docstring)."""
    names: list[str] = []
    for key in input_keys:
        if key == "hour_of_day":
            names += ["hour_sin", "hour_cos"]
        elif key == "solar_azimuth":
            names += ["azimuth_sin", "azimuth_cos"]
        elif key == "facade_irradiance":
            names += [f"facade_{f}" for f in FACADES]
        else:
            names.append(key)
    return tuple(names)


def output_names_for(n_rooms: int, room_names: Sequence[str] | None = None) -> tuple[str, ...]:
    """Names of the output columns: one per occupied room, then ``return_temp``."""
    if room_names is None:
        room_names = [f"room_{i + 1:02d}" for i in range(n_rooms)]
    if len(room_names) != n_rooms:
        raise ValueError(f"{len(room_names)} room names given for {n_rooms} rooms")
    return tuple(f"indoor_temp[{name}]" for name in room_names) + ("return_temp",)


def build_features(td: TensorDictBase, input_keys: Sequence[str]) -> torch.Tensor:
    """Feature tensor ``[*batch, F]`` (float32, physical units) from a TensorDict of inputs.

    ``td`` holds the keys in ``input_keys`` with the TensorDict's batch shape (e.g. [B, T] or
    [B]); ``facade_irradiance`` carries one more trailing dim of 4.
    """
    missing = [k for k in input_keys if k not in td.keys()]
    if missing:
        raise KeyError(f"surrogate inputs missing keys {missing}; it reads {list(input_keys)}")
    columns: list[torch.Tensor] = []
    for key in input_keys:
        value = td[key].to(torch.float32)
        if key == "hour_of_day":
            angle = 2.0 * math.pi * (value + 0.5) / 24.0
            columns += [torch.sin(angle), torch.cos(angle)]
        elif key == "solar_azimuth":
            angle = torch.deg2rad(value)
            columns += [torch.sin(angle), torch.cos(angle)]
        elif key == "facade_irradiance":
            columns += list(value.unbind(-1))
        else:
            columns.append(value)
    shape = torch.broadcast_shapes(*(c.shape for c in columns))
    return torch.stack([c.expand(shape) for c in columns], dim=-1)


def build_targets(td: TensorDictBase) -> torch.Tensor:
    """Target tensor ``[*batch, n_rooms + 1]``: indoor temperatures (C) then return temp (C)."""
    return torch.cat([td["indoor_temp"].to(torch.float32), td["return_temp"].to(torch.float32)[..., None]], -1)


class Normalizer(nn.Module):
    """Per-column standardisation ``(x - mean) / std`` with statistics kept as buffers."""

    def __init__(self, n_columns: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(n_columns))
        self.register_buffer("std", torch.ones(n_columns))

    @torch.no_grad()
    def fit(self, x: torch.Tensor, min_std: float = 1e-3) -> Normalizer:
        """Fit on ``x`` [..., n_columns] (float64 accumulation); constant columns get std 1."""
        flat = x.reshape(-1, x.shape[-1]).to(torch.float64)
        mean = flat.mean(0)
        std = flat.std(0)
        std = torch.where(std < min_std, torch.ones_like(std), std)
        self.mean.copy_(mean.to(self.mean.dtype))
        self.std.copy_(std.to(self.std.dtype))
        return self

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def denormalize(self, z: torch.Tensor) -> torch.Tensor:
        return z * self.std + self.mean
