"""A rollout's bill: final energy, cost and CO2 of each season under a plant and a tariff.

For every controlled hour t of season b: the heat delivered ``m cp (Ts - Tr)`` (W, the backend's return temperature),
the plant's hourly balance (:meth:`Plant.hourly`: losses, heat produced, final energy bought), and the tariff's price
and carbon of that local hour.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

import torch
from tensordict import TensorDictBase

from torchdh import constants
from torchdh.metrics import heated_hours
from torchdh.plant.network import Plant
from torchdh.plant.tariff import Tariff

__all__ = ["season_bills"]


def season_bills(
    rollout: TensorDictBase, mass_flow: Any, plant: Plant, tariff: Tariff, start: datetime
) -> dict[str, torch.Tensor]:
    """Per season [B] (float64): ``final_energy_kwh``, ``cost`` (tariff currency), ``co2_kg``, ``loss_kwh``.

    ``rollout``: ``env.rollout`` of the controlled hours ([B, T]; ``outdoor_temp`` at the root, ``supply_temp`` and
    ``return_temp`` under ``next``); ``start``: local time of its first hour. A network's rollout (``plant_flow``,
    ``pipe_loss``, ``pump_power`` under ``next``) is billed for the heat its plant puts into the network at that hour's
    flow (its pipes' losses inside it: ``loss_kwh``) and for the pump's electricity (``pumping_kwh``, in the cost and
    CO2 at the electricity tariff).
    """
    nxt = rollout["next"]
    supply = nxt["supply_temp"].double().squeeze(-1)
    back = nxt["return_temp"].double().squeeze(-1)
    outdoor = rollout["outdoor_temp"].double().squeeze(-1)
    network = "pipe_loss" in nxt.keys()  # the physics network: its own pipes and pump (a network surrogate: neither)
    if network and plant.pipe is not None:
        raise ValueError("a network has its own pipes: compose a plant with pipe: null (conf/plant)")
    varying = "plant_flow" in nxt.keys()  # a network's valves set its flow
    flow = nxt["plant_flow"].double().squeeze(-1) if varying else torch.as_tensor(mass_flow).double().reshape(-1, 1)
    delivered = flow * constants.WATER_CP * (supply - back)
    hourly = plant.hourly(delivered, supply, back, outdoor)
    price, carbon = tariff.series(plant.carrier, start, supply.shape[-1])
    kwh = constants.STEP_SECONDS / 3600.0 / 1000.0  # W over one step -> kWh
    final = hourly["final"] * kwh
    loss = (nxt["pipe_loss"].double().squeeze(-1) if network else hourly["loss"]) * kwh
    pump = nxt["pump_power"].double().squeeze(-1) * kwh if network else torch.zeros_like(final)
    heated = heated_hours(rollout)
    if heated is not None:  # after the heating season's end the circulation is off: nothing bought, nothing lost
        final, loss, pump = final * heated.double(), loss * heated.double(), pump * heated.double()
    bills = {
        "final_energy_kwh": final.sum(-1),
        "cost": (final * price).sum(-1),
        "co2_kg": (final * carbon).sum(-1),
        "loss_kwh": loss.sum(-1),
    }
    if network:
        pump_price, pump_carbon = tariff.series("electricity", start, supply.shape[-1])
        bills["pumping_kwh"] = pump.sum(-1)
        bills["cost"] = bills["cost"] + (pump * pump_price).sum(-1)
        bills["co2_kg"] = bills["co2_kg"] + (pump * pump_carbon).sum(-1)
    return bills
