"""Backends of :class:`~torchdh.envs.DistrictHeatingEnv`: what predicts the building's response.

Both hold the recurrent state in a TensorDict ``[B]`` (the env resets some rows, keeps the others) and
expose ``initial_state(weather [B, T0], supply_temp [B, T0], mass_flow [B]) -> state``,
``pool_inputs(weather_pool [N, T]) -> inputs`` (once per pool, indexed ``[season, hour]`` by the env) and
``step(state, inputs_t [B], supply_temp [B], mass_flow [B]) -> (state, outputs)``: ``indoor_temp``
[B, n_rooms] C (end of hour), ``return_temp`` [B] C (hour mean) and one [B] tensor per ``extra_keys`` name
(a network's ``plant_flow`` kg/s, ``pipe_loss`` W, ``pump_power`` W), float32. ``physics``: the detailed
building, the "true" building for evaluation; ``surrogate``: the LSTM surrogate, the paper's training backend.
"""

from __future__ import annotations

import copy
from typing import Any, Protocol

import torch
from tensordict import TensorDict, TensorDictBase

from torchdh import fastpaths
from torchdh.building import PhysicsModel

__all__ = ["Backend", "PhysicsBackend", "SurrogateBackend", "BACKENDS"]

BACKENDS = ("surrogate", "physics")


class Backend(Protocol):
    name: str
    n_rooms: int
    weather_keys: tuple[str, ...]  # weather keys ``step`` reads
    extra_keys: tuple[str, ...]  # outputs beyond indoor_temp and return_temp, each [B]

    def initial_state(
        self, weather: TensorDictBase, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> TensorDictBase: ...

    def pool_inputs(self, weather_pool: TensorDictBase) -> torch.Tensor | TensorDictBase: ...

    def step(
        self,
        state: TensorDictBase,
        inputs_t: torch.Tensor | TensorDictBase,
        supply_temp: torch.Tensor,
        mass_flow: torch.Tensor,
    ) -> tuple[TensorDictBase, dict[str, torch.Tensor]]: ...

    def to(self, device: torch.device | str) -> Backend: ...


class PhysicsBackend:
    """The detailed RC building; state ``x`` [B, n_states] float64."""

    name = "physics"

    def __init__(self, model: PhysicsModel):
        self.model = model
        self.n_rooms = int(model.n_rooms)
        self.weather_keys = tuple(model.weather_keys)
        self.extra_keys = tuple(getattr(model, "extra_outputs", ()))
        self._keys = ("indoor_temp", "return_temp", *self.extra_keys)

    def to(self, device: torch.device | str) -> PhysicsBackend:
        """The backend on ``device``: itself on the CPU; else over a copy of a model that moves (``model.to``, as the
        district network's); the detailed building runs on the CPU only (float64 matrix exponentials and solves)."""
        device = torch.device(device)
        if device.type == "cpu":
            return self
        if not hasattr(self.model, "to"):
            raise ValueError(
                f"the physics backend ({self.model.name}) runs on the CPU, not {device}: "
                "train on train.model=surrogate for device=cuda|mps, or keep device=cpu"
            )
        return PhysicsBackend(copy.deepcopy(self.model).to(device))

    def initial_state(
        self, weather: TensorDictBase, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> TensorDictBase:
        x = self.model.initial_state(weather, supply_temp, mass_flow)
        return TensorDict({"x": x}, batch_size=x.shape[:1])

    def pool_inputs(self, weather_pool: TensorDictBase) -> TensorDictBase:
        """The weather keys the building reads, [N, T]."""
        return weather_pool.select(*self.weather_keys)

    def step(
        self, state: TensorDictBase, inputs_t: TensorDictBase, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> tuple[TensorDictBase, dict[str, torch.Tensor]]:
        x, out = self.model.step(state["x"], inputs_t, supply_temp, mass_flow)
        return fastpaths.tensordict({"x": x}, x.shape[:1]), {k: out[k] for k in self._keys}


class SurrogateBackend:
    """The LSTM surrogate in streaming mode, one hour per call; its state ``(h, c)`` is stored batch-first,
    ``state["h"]``, ``state["c"]`` [B, layers, hidden]."""

    name = "surrogate"

    def __init__(self, surrogate: Any):
        self.surrogate = surrogate
        self.n_rooms = int(surrogate.n_rooms)
        self.extra_keys = tuple(getattr(surrogate, "extra_outputs", ()))  # a network's: its plant_flow
        self.input_keys = tuple(surrogate.input_keys)
        self.weather_keys = tuple(k for k in self.input_keys if k not in ("supply_temp", "mass_flow"))
        surrogate.eval()

    def to(self, device: torch.device | str) -> SurrogateBackend:
        """The backend with the surrogate on ``device``: itself when it is there, else over a copy (the loaded
        surrogate is shared by every env built from its checkpoint in this process)."""
        device, there = torch.device(device), next(self.surrogate.parameters()).device
        if there.type == device.type and device.index in (None, there.index):  # "cuda" is where "cuda:0" is
            return self
        return SurrogateBackend(copy.deepcopy(self.surrogate).to(device))

    def initial_state(
        self, weather: TensorDictBase, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> TensorDictBase:
        batch = int(weather.batch_size[0])
        h, c = self.surrogate.initial_state(batch)
        return TensorDict({"h": h.transpose(0, 1), "c": c.transpose(0, 1)}, batch_size=[batch])

    def pool_inputs(self, weather_pool: TensorDictBase) -> torch.Tensor:
        """The surrogate's normalised weather feature columns of every pool hour, [N, T, F - 2]."""
        with torch.no_grad():
            return self.surrogate.normalized_weather(weather_pool).contiguous()

    @torch.no_grad()
    def step(
        self, state: TensorDictBase, inputs_t: torch.Tensor, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> tuple[TensorDictBase, dict[str, torch.Tensor]]:
        y, (h, c) = self.surrogate.step_commands(inputs_t, supply_temp, mass_flow, (state["h"], state["c"]))
        return fastpaths.tensordict({"h": h, "c": c}, h.shape[:1]), self.surrogate.split_outputs(y)
