"""A small, known dynamical system shaped like the dataset (docs/ARCHITECTURE.md), so the
surrogate's own machinery (model, normalisation, modes, checkpoints, training, resume) can be
tested without the detailed building model. Not a stand-in for torchdh components: the
integration tests use the real dataset."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict


def toy_dataset(n_seasons: int = 10, hours: int = 400, n_rooms: int = 3, seed: int = 0) -> TensorDict:
    """Hourly toy seasons: first-order rooms driven by supply, outdoor temperature and sun."""
    g = torch.Generator().manual_seed(seed)
    t = torch.arange(hours, dtype=torch.float32)
    hour = (t % 24).expand(n_seasons, hours).clone()
    day = 2 * math.pi * (hour + 0.5) / 24
    level = 2 * torch.randn(n_seasons, 1, generator=g)  # drawn before the drift (the generator's order)
    outdoor = level - 4 * torch.cos(day) + torch.cumsum(0.3 * torch.randn(n_seasons, hours, generator=g), 1)
    altitude = 40 * torch.sin(day - math.pi / 2)
    daily_cloud = torch.rand(n_seasons, hours // 24 + 1, generator=g).repeat_interleave(24, 1)[:, :hours]
    ghi = (6 * altitude).clamp(min=0) * (0.5 + 0.5 * daily_cloud)
    azimuth = (180 + 15 * (hour + 0.5 - 12)) % 360
    facade = torch.stack([ghi * 0.5, ghi * 0.8, ghi * 0.4, ghi * 0.1], -1)
    supply = 35 + 5 * torch.randn(n_seasons, hours // 6 + 1, generator=g).repeat_interleave(6, 1)[:, :hours]
    mass_flow = (1 + 0.5 * torch.rand(n_seasons, 1, generator=g)).expand(n_seasons, hours).clone()
    a = torch.linspace(0.05, 0.1, n_rooms)
    indoor = torch.empty(n_seasons, hours, n_rooms)
    state = torch.full((n_seasons, n_rooms), 18.0)
    for k in range(hours):
        heating = a * mass_flow[:, k : k + 1] * (supply[:, k : k + 1] - state) * 0.3
        state = state + heating + 0.02 * (outdoor[:, k : k + 1] - state) + 0.001 * facade[:, k, 1:2]
        indoor[:, k] = state
    ret = supply - 0.4 * (supply - indoor.mean(-1))
    split = torch.tensor([0, 1, 2] * (n_seasons // 3 + 1))[:n_seasons]
    split = torch.where(torch.arange(n_seasons) < n_seasons - 2, torch.zeros_like(split), split)
    split[-2], split[-1] = 1, 2
    return TensorDict(
        {
            "hour_of_day": hour,
            "outdoor_temp": outdoor,
            "ghi": ghi,
            "solar_altitude": altitude,
            "solar_azimuth": azimuth,
            "facade_irradiance": facade,
            "supply_temp": supply,
            "mass_flow": mass_flow,
            "indoor_temp": indoor,
            "return_temp": ret,
            "split": split,
        },
        batch_size=[n_seasons],
    )
