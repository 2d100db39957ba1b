"""Backends of :class:`~torchdh.envs.DistrictHeatingEnv`: what predicts the building's response.

Both expose the same three-call contract, with the recurrent state held in a TensorDict of
``batch_size=[B]`` so that the environment can reset some rows and keep the others:

- ``initial_state(weather [B, T0], supply_temp [B, T0], mass_flow [B]) -> state``
  (the first hours of the season and the supply temperature planned for them);
- ``step(state, weather_t [B], supply_temp [B], mass_flow [B]) -> (state, outputs [B])``
  with ``outputs["indoor_temp"]`` [B, n_rooms] C (end of hour) and
  ``outputs["return_temp"]`` [B] C (hour mean), float32.

``physics``: the detailed building (:class:`torchdh.building.BuildingModel`), the "true"
building for evaluation. ``surrogate``: the LSTM surrogate (:mod:`torchdh.surrogate`), the
paper's training backend and the one a site's measured data can fine-tune. Measured here
(benchmarks/bench_surrogate.py, docs/results.md), stepped hour by hour it is about as fast as
our detailed model at B = 1 (0.9x) and 1.6x faster at B = 64: the paper's "30x" was against a
Dymola model, not this exactly discretised RC network.
"""

from __future__ import annotations

from typing import Any, Protocol

import torch
from tensordict import TensorDict, TensorDictBase

__all__ = ["Backend", "PhysicsBackend", "SurrogateBackend", "BACKENDS"]

BACKENDS = ("surrogate", "physics")


class Backend(Protocol):
    name: str
    n_rooms: int
    weather_keys: tuple[str, ...]  # weather keys ``step`` reads

    def initial_state(
        self, weather: TensorDictBase, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> TensorDictBase: ...

    def step(
        self,
        state: TensorDictBase,
        weather_t: TensorDictBase,
        supply_temp: torch.Tensor,
        mass_flow: torch.Tensor,
    ) -> tuple[TensorDictBase, TensorDictBase]: ...

    def to(self, device: torch.device | str) -> Backend: ...


class PhysicsBackend:
    """The detailed RC building; state ``x`` [B, n_states] float64."""

    name = "physics"

    def __init__(self, model: Any):
        from torchdh.building.model import WEATHER_KEYS

        self.model = model
        self.n_rooms = int(model.n_rooms)
        self.weather_keys = tuple(WEATHER_KEYS)

    def to(self, device: torch.device | str) -> PhysicsBackend:
        """The detailed building runs on the CPU only (float64 matrix exponentials and solves)."""
        if torch.device(device).type != "cpu":
            raise ValueError(
                f"the physics backend (the detailed building) runs on the CPU, not {device}: "
                "train on train.backend=surrogate for device=cuda|mps, or keep device=cpu"
            )
        return self

    def initial_state(
        self, weather: TensorDictBase, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> TensorDictBase:
        x = self.model.initial_state(weather, supply_temp, mass_flow)
        return TensorDict({"x": x}, batch_size=x.shape[:1])

    def step(
        self,
        state: TensorDictBase,
        weather_t: TensorDictBase,
        supply_temp: torch.Tensor,
        mass_flow: torch.Tensor,
    ) -> tuple[TensorDictBase, TensorDictBase]:
        x, out = self.model.step(state["x"], weather_t, supply_temp, mass_flow)
        return (
            TensorDict({"x": x}, batch_size=x.shape[:1]),
            TensorDict(
                {"indoor_temp": out["indoor_temp"], "return_temp": out["return_temp"]},
                batch_size=x.shape[:1],
            ),
        )


class SurrogateBackend:
    """The LSTM surrogate in streaming mode (``Surrogate.step``), one hour per call.

    Its recurrent state ``(h, c)`` ([layers, B, hidden], PyTorch's layout) is stored
    batch-first as ``state["h"]``, ``state["c"]`` [B, layers, hidden]. Its inputs are the
    weather of the hour plus ``supply_temp`` and ``mass_flow``; it reads ``input_keys``.
    """

    name = "surrogate"

    def __init__(self, surrogate: Any):
        self.surrogate = surrogate
        self.n_rooms = int(surrogate.n_rooms)
        self.input_keys = tuple(surrogate.input_keys)
        self.weather_keys = tuple(k for k in self.input_keys if k not in ("supply_temp", "mass_flow"))
        surrogate.eval()

    def to(self, device: torch.device | str) -> SurrogateBackend:
        """The surrogate's weights and normalisers on ``device``."""
        self.surrogate.to(device)
        return self

    @staticmethod
    def _pack(state: Any, batch: int) -> TensorDictBase:
        h, c = state
        return TensorDict({"h": h.transpose(0, 1), "c": c.transpose(0, 1)}, batch_size=[batch])

    @staticmethod
    def _unpack(state: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        return state["h"].transpose(0, 1).contiguous(), state["c"].transpose(0, 1).contiguous()

    def initial_state(
        self, weather: TensorDictBase, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> TensorDictBase:
        batch = int(weather.batch_size[0])
        return self._pack(self.surrogate.initial_state(batch), batch)

    def _inputs(self, weather_t: TensorDictBase, supply_temp: torch.Tensor, mass_flow: torch.Tensor) -> TensorDictBase:
        batch = weather_t.batch_size
        data = {"supply_temp": supply_temp.to(torch.float32), "mass_flow": mass_flow.to(torch.float32)}
        for key in self.input_keys:
            if key not in data:
                if key not in weather_t.keys():
                    raise KeyError(
                        f"the surrogate reads '{key}', which the weather does not provide "
                        f"(weather keys: {sorted(weather_t.keys())})"
                    )
                data[key] = weather_t[key]
        return TensorDict({k: data[k] for k in self.input_keys}, batch_size=batch)

    @torch.no_grad()
    def step(
        self,
        state: TensorDictBase,
        weather_t: TensorDictBase,
        supply_temp: torch.Tensor,
        mass_flow: torch.Tensor,
    ) -> tuple[TensorDictBase, TensorDictBase]:
        batch = int(weather_t.batch_size[0])
        out, new = self.surrogate.step(self._inputs(weather_t, supply_temp, mass_flow), self._unpack(state))
        return (
            self._pack(new, batch),
            TensorDict(
                {
                    "indoor_temp": out["indoor_temp"].to(torch.float32).reshape(batch, self.n_rooms),
                    "return_temp": out["return_temp"].to(torch.float32).reshape(batch),
                },
                batch_size=[batch],
            ),
        )
