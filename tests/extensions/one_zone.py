"""A new physics model from one file: one heated zone behind one radiator (a 1R1C building).

Used by docs/extending.md and tests/test_extending.py, with ``conf/building/one_zone.yaml``.
Physics (per row, C, W, kg/s): ``C dT/dt = Q_emitter - H (T - To) + g I_south``, the emitter an
effectiveness heat exchanger ``Tr = T + (Ts - T) exp(-UA / (m cp))``, ``Q = m cp (Ts - Tr)``;
explicit sub-steps within the hour, inputs held over it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from tensordict import TensorDict

from torchdh.constants import STEP_SECONDS, WATER_CP

SOUTH = 1  # index of the south facade in facade_irradiance (torchdh.constants.FACADES: E, S, W, N)


class OneZone:
    """One zone, state ``[B, 1]`` = its air-and-mass temperature (C); a :class:`torchdh.building.PhysicsModel`."""

    weather_keys = ("hour_of_day", "outdoor_temp", "facade_irradiance")
    n_rooms = n_states = 1
    room_names = ("zone",)

    def __init__(self, capacity: float, loss: float, emitter_ua: float, aperture: float, substeps: int, name: str):
        self.capacity, self.loss, self.ua, self.aperture = capacity, loss, emitter_ua, aperture
        self.substeps, self.name = substeps, name

    @classmethod
    def from_config(cls, node: Mapping[str, Any]) -> OneZone:
        return cls(float(node["capacity"]), float(node["loss"]), float(node["emitter_ua"]), float(node["aperture"]),
                   int(node["substeps"]), str(node["name"]))  # fmt: skip

    def _hour(self, temp, outdoor, solar, supply, flow):
        """One hour from ``temp`` [B]: the end temperature, the hour-mean return temperature and heat (W)."""
        effectiveness = 1.0 - torch.exp(-self.ua / (flow * WATER_CP))
        dt = STEP_SECONDS / self.substeps
        heat = torch.zeros_like(temp)
        for _ in range(self.substeps):
            q = flow * WATER_CP * effectiveness * (supply - temp)
            heat = heat + q / self.substeps
            temp = temp + dt / self.capacity * (q - self.loss * (temp - outdoor) + self.aperture * solar)
        return temp, supply - heat / (flow * WATER_CP), heat

    def _inputs(self, weather):
        return weather["outdoor_temp"].double(), weather["facade_irradiance"][..., SOUTH].double()

    def initial_state(self, weather: TensorDict, supply_temp: torch.Tensor, mass_flow: torch.Tensor) -> torch.Tensor:
        outdoor, solar = (x.mean(-1) for x in self._inputs(weather))
        ts, flow = supply_temp.double().mean(-1), mass_flow.double().reshape(-1)
        g = (
            flow * WATER_CP * (1.0 - torch.exp(-self.ua / (flow * WATER_CP)))
        )  # steady state: g (Ts - T) = H (T - To) - gI
        return ((g * ts + self.loss * outdoor + self.aperture * solar) / (g + self.loss)).unsqueeze(-1)

    def step(self, state, weather, supply_temp, mass_flow):
        outdoor, solar = self._inputs(weather)
        temp, back, heat = self._hour(state[..., 0], outdoor, solar, supply_temp.double(), mass_flow.double())
        out = {"indoor_temp": temp.unsqueeze(-1), "return_temp": back, "heat_delivered": heat}
        return temp.unsqueeze(-1), TensorDict({k: v.float() for k, v in out.items()}, batch_size=state.shape[:1])

    def predict(self, state, weather, supply_temp, mass_flow):
        outdoor, solar = self._inputs(weather)
        temp, temps, backs = state[..., 0], [], []
        for k in range(supply_temp.shape[1]):  # hours follow each other: the loop is the model's time
            temp, back, _ = self._hour(temp, outdoor[:, k], solar[:, k], supply_temp[:, k].double(), mass_flow.double())
            temps.append(temp)
            backs.append(back)
        return temp.unsqueeze(-1), {
            "indoor_temp": torch.stack(temps, 1).unsqueeze(-1),
            "return_temp": torch.stack(backs, 1),
        }

    def simulate(self, weather, supply_temp, mass_flow, **kwargs):
        state = self.initial_state(weather[:, :24], supply_temp[:, :24], mass_flow)
        _, out = self.predict(state, weather, supply_temp, mass_flow)
        return TensorDict(out, batch_size=supply_temp.shape[:2])
