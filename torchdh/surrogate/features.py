"""Input features of the LSTM surrogate, built from the dataset's keys (docs/ARCHITECTURE.md).

The surrogate reads the same inputs as the detailed building model (paper, section 2.2): hour of day, outdoor
temperature, solar flux and angles, supply temperature and mass flow. Encodings (chosen so that every feature is
continuous in time):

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

Column order: see :func:`feature_names_for`. All features are then standardised with a mean/std fitted on the training
split (:class:`Normalizer`), stored inside the surrogate's checkpoint.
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
#: Outputs a dataset may add, predicted after the return when present: a network's plant flow (kg/s), which its
#: thermostatic valves vary.
EXTRA_OUTPUT_KEYS = ("plant_flow",)


def input_keys_for(use_facade_irradiance: bool) -> tuple[str, ...]:
    """Dataset keys read by a surrogate, in order."""
    facade = ("facade_irradiance",) if use_facade_irradiance else ()
    return BASE_INPUT_KEYS + facade + COMMAND_KEYS


TRIG_KEYS = {"hour_of_day": "hour", "solar_azimuth": "azimuth"}
#: angle = value * scale + offset (rad): mid-hour phase of the day; azimuth in radians.
_TRIG = {"hour_of_day": (2.0 * math.pi / 24.0, math.pi / 24.0), "solar_azimuth": (math.pi / 180.0, 0.0)}


def feature_names_for(input_keys: Sequence[str]) -> tuple[str, ...]:
    """Names of the feature columns built from ``input_keys``, in column order: the sines then the cosines of the
    periodic keys, the scalar keys in input order, then the four facade irradiances (a few fused ops to build)."""
    trig = [TRIG_KEYS[k] for k in input_keys if k in TRIG_KEYS]
    scalars = [k for k in input_keys if k not in TRIG_KEYS and k != "facade_irradiance"]
    facade = [f"facade_{f}" for f in FACADES] if "facade_irradiance" in input_keys else []
    return tuple([f"{t}_sin" for t in trig] + [f"{t}_cos" for t in trig] + scalars + facade)


def output_names_for(
    n_rooms: int, room_names: Sequence[str] | None = None, extra: Sequence[str] = ()
) -> tuple[str, ...]:
    """Names of the output columns: one per occupied room, then ``return_temp``, then the ``extra`` outputs."""
    if room_names is None:
        room_names = [f"room_{i + 1:02d}" for i in range(n_rooms)]
    if len(room_names) != n_rooms:
        raise ValueError(f"{len(room_names)} room names given for {n_rooms} rooms")
    return tuple(f"indoor_temp[{name}]" for name in room_names) + ("return_temp", *extra)


def build_features(td: TensorDictBase, input_keys: Sequence[str]) -> torch.Tensor:
    """Feature tensor ``[*batch, F]`` (float32, physical units) from ``td``'s ``input_keys`` of its batch shape (e.g.
    [B, T] or [B]; ``facade_irradiance`` with one more trailing dim of 4)."""
    try:
        values = {key: td[key] for key in input_keys}
    except KeyError:
        missing = [k for k in input_keys if k not in td.keys()]
        raise KeyError(f"surrogate inputs missing keys {missing}; it reads {list(input_keys)}") from None
    trig = [k for k in input_keys if k in TRIG_KEYS]
    scalars = [k for k in input_keys if k not in TRIG_KEYS and k != "facade_irradiance"]
    shapes = {v.shape for k, v in values.items() if k != "facade_irradiance"}
    if "facade_irradiance" in values:
        shapes.add(values["facade_irradiance"].shape[:-1])
    if len(shapes) > 1:  # e.g. a per-season mass flow [B, 1] beside hourly [B, T] inputs
        shape = torch.broadcast_shapes(*shapes)
        values = {k: v.expand(*shape, 4) if k == "facade_irradiance" else v.expand(shape) for k, v in values.items()}
    columns: list[torch.Tensor] = []
    if trig:
        device = values[trig[0]].device
        scale = torch.tensor([_TRIG[k][0] for k in trig], device=device)
        offset = torch.tensor([_TRIG[k][1] for k in trig], device=device)
        angle = torch.stack([values[k].to(torch.float32) for k in trig], -1) * scale + offset
        columns += [torch.sin(angle), torch.cos(angle)]
    if scalars:
        columns.append(torch.stack([values[k].to(torch.float32) for k in scalars], -1))
    if "facade_irradiance" in values:
        columns.append(values["facade_irradiance"].to(torch.float32))
    return torch.cat(columns, dim=-1)


def build_targets(td: TensorDictBase, extra: Sequence[str] = ()) -> torch.Tensor:
    """Target tensor ``[*batch, n_rooms + 1 + len(extra)]``: indoor temperatures (C), the return temp (C), then
    the ``extra`` outputs."""
    scalars = [td[k].to(torch.float32)[..., None] for k in ("return_temp", *extra)]
    return torch.cat([td["indoor_temp"].to(torch.float32), *scalars], -1)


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
        mean, std = flat.mean(0), flat.std(0)
        std = torch.where(std < min_std, torch.ones_like(std), std)
        self.mean.copy_(mean.to(self.mean.dtype))
        self.std.copy_(std.to(self.std.dtype))
        return self

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def denormalize(self, z: torch.Tensor) -> torch.Tensor:
        return z * self.std + self.mean
