"""Evaluation metrics of a control policy, over a rollout (paper, Table 1 and appendix).

A *rollout* is the TensorDict that ``env.rollout(...)`` returns for a
:class:`torchdh.envs.DistrictHeatingEnv` with its reward transform: ``batch_size=[*B, T]``
(T controlled hours, the warm-up is not part of it) holding under ``"next"``:

- ``indoor_temp`` [*B, T, n_rooms] C, the indoor temperatures at the end of each hour;
- ``target_temp`` [*B, T, 1] C, the reward's target for them;
- ``supply_temp`` [*B, T, 1] C, the supply temperature applied during the hour;
- ``return_temp`` [*B, T, 1] C, the (hour-mean) return temperature from the backend that ran.

Every function reduces the time (and room) dimensions and returns one value per season,
a tensor of shape ``[*B]`` (float64), except the two scalar conversions at the end.

With a season that ends by rule (``env.heating_end``) the rollout also holds ``next.heated``
[*B, T, 1]; every metric then covers the heated hours only (:func:`heated_hours`): after the
season's end the circulation is off, nothing is bought and comfort is not the plant's to keep.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from torchdh import constants

__all__ = [
    "heated_hours",
    "indoor_error",
    "mae",
    "error_std",
    "energy_kwh",
    "energy_gain_pct",
    "co2_saved_g_m2",
    "thermal_discomfort_kh",
    "mean_error",
    "median_error",
    "hours_at_bound",
    "room_comfort",
    "network_metrics",
]


def heated_hours(rollout: TensorDictBase) -> torch.Tensor | None:
    """[*B, T] bool: the hours inside the heating season; None when every hour is (no season end)."""
    heated = rollout["next"].get("heated", None)
    if heated is None:
        return None
    heated = heated.reshape(heated.shape[:-1])
    return None if bool(heated.all()) else heated


def _room_mean(values: torch.Tensor, heated: torch.Tensor | None) -> torch.Tensor:
    """Mean over hours and rooms of ``values`` [*B, T, R], over the heated hours only."""
    if heated is None:
        return values.mean(dim=(-2, -1))
    weight = heated.unsqueeze(-1).double()
    return (values * weight).sum(dim=(-2, -1)) / (weight.sum(dim=(-2, -1)) * values.shape[-1])


def indoor_error(rollout: TensorDictBase) -> torch.Tensor:
    """Tin - target, [*B, T, n_rooms] in K (float64)."""
    nxt = rollout["next"]
    return nxt["indoor_temp"].double() - nxt["target_temp"].double()


def mae(rollout: TensorDictBase) -> torch.Tensor:
    """Mean absolute error of Tin vs the target over rooms and hours, C, shape [*B]."""
    return _room_mean(indoor_error(rollout).abs(), heated_hours(rollout))


def error_std(rollout: TensorDictBase) -> torch.Tensor:
    """Standard deviation of Tin - target over rooms and hours (pooled), C, shape [*B]."""
    err = indoor_error(rollout)
    heated = heated_hours(rollout)
    if heated is None:
        return err.flatten(-2).std(dim=-1, correction=0)
    mean = _room_mean(err, heated)
    return _room_mean((err - mean[..., None, None]).square(), heated).sqrt()


def energy_kwh(rollout: TensorDictBase, mass_flow: float | torch.Tensor) -> torch.Tensor:
    """Heat delivered over the rollout, sum_t m_dot cp (Ts_t - Tr_t) * 1 h, in kWh, shape [*B].

    Signed (the paper's metric): an hour whose return is warmer than its supply counts negative,
    where the plant's bill (``torchdh.plant.Plant.hourly``) counts it as 0.

    ``mass_flow`` (kg/s) is a scalar or a tensor broadcastable to ``[*B]`` (constant flow); a rollout that
    records each hour's ``plant_flow`` (a network's, whose valves vary it) uses that instead.
    """
    nxt = rollout["next"]
    dt = (nxt["supply_temp"].double() - nxt["return_temp"].double()).squeeze(-1)  # [*B, T]
    heated = heated_hours(rollout)
    if heated is not None:
        dt = dt * heated.double()
    if "plant_flow" in nxt.keys():
        flow = nxt["plant_flow"].double().squeeze(-1)  # [*B, T]
    else:
        flow = torch.as_tensor(mass_flow, dtype=torch.float64).unsqueeze(-1)
    watts_hours = (flow * constants.WATER_CP * dt).sum(-1)  # W * h
    return watts_hours * (constants.STEP_SECONDS / 3600.0) / 1000.0


def energy_gain_pct(energy: float | torch.Tensor, baseline_energy: float | torch.Tensor) -> torch.Tensor:
    """Energy saved vs the baseline water curve, % of the baseline's energy (positive = saves)."""
    energy = torch.as_tensor(energy, dtype=torch.float64)
    baseline_energy = torch.as_tensor(baseline_energy, dtype=torch.float64)
    return 100.0 * (baseline_energy - energy) / baseline_energy


def co2_saved_g_m2(gain_pct: float | torch.Tensor) -> torch.Tensor:
    """CO2 saved per m2 of heated floor and season, g/m2 (paper, appendix).

    ``930 x |(350-234)/(0-382)| x 80 x p`` with p the energy gain as a fraction
    (``gain_pct / 100``): saved primary heat (80 kWh/m2 x p) lets a coal-fired CHP plant
    make ``Delta`` kWh more electricity per kWh of heat, each saving 930 g CO2.
    """
    fraction = torch.as_tensor(gain_pct, dtype=torch.float64) / 100.0
    return (
        constants.CO2_G_PER_KWH_ELECTRICITY
        * constants.CHP_POWER_PER_HEAT
        * constants.PRIMARY_HEAT_KWH_PER_M2
        * fraction
    )


def thermal_discomfort_kh(rollout: TensorDictBase, below: float = 1.0, above: float = 1.0) -> torch.Tensor:
    """Thermal discomfort, K h per zone, shape [*B] (as BOPTEST's ``tdis_tot`` reports it).

    Each zone (occupied apartment) accumulates, hour by hour, how far its temperature lies
    outside the comfort band ``[target - below, target + above]`` (K x 1 h); the result is
    the sum over zones divided by the number of zones.
    """
    if below < 0 or above < 0:
        raise ValueError(f"comfort band widths must be >= 0 K, got below={below}, above={above}")
    err = indoor_error(rollout)  # [*B, T, R]
    outside = (-below - err).clamp(min=0.0) + (err - above).clamp(min=0.0)
    heated = heated_hours(rollout)
    if heated is not None:
        outside = outside * heated.unsqueeze(-1).double()
    hours = constants.STEP_SECONDS / 3600.0
    return outside.sum(dim=-2).mean(dim=-1) * hours


def mean_error(rollout: TensorDictBase) -> torch.Tensor:
    """Signed mean of Tin - target over rooms and hours, K, shape [*B] (> 0: warmer than the target)."""
    return _room_mean(indoor_error(rollout), heated_hours(rollout))


def median_error(rollout: TensorDictBase) -> torch.Tensor:
    """Median of Tin - target over rooms and hours, K, shape [*B]: an absolute-error reward centres this one
    (the mean of the two middle values for an even count; torch's ``median`` takes the lower one)."""
    err = indoor_error(rollout)
    heated = heated_hours(rollout)
    if heated is not None:
        err = torch.where(heated.unsqueeze(-1), err, torch.full_like(err, float("nan")))
    return err.flatten(-2).double().nanquantile(0.5, dim=-1).to(err.dtype)


def _supply_steps(rollout: TensorDictBase) -> torch.Tensor:
    """|Ts_t - Ts_{t-1}| [*B, T], K: the applied supply temperature against the previous hour's."""
    return (rollout["next"]["supply_temp"] - rollout["supply_temp"]).double().abs().squeeze(-1)


def supply_change(rollout: TensorDictBase) -> torch.Tensor:
    """Mean absolute hourly change of the applied supply temperature, K/h, shape [*B] (over the
    heated hours): how hard a policy works the substation (a bang-bang policy scores high at
    any comfort; the ramp limit, ``substation.max_ramp``, bounds it in deployment)."""
    change = _supply_steps(rollout)
    heated = heated_hours(rollout)
    if heated is None:
        return change.mean(-1)
    return (change * heated).sum(-1) / heated.sum(-1).clamp(min=1)


def hours_over_ramp(rollout: TensorDictBase, max_ramp: float, tol: float = 1e-3) -> torch.Tensor:
    """Hours whose supply temperature moved by more than ``max_ramp`` K from the previous hour,
    shape [*B]: what the deployed controller's ramp guard would have cut (the env does not
    limit an agent's step; the MPC plans within the limit)."""
    over = _supply_steps(rollout) > max_ramp + tol
    heated = heated_hours(rollout)
    if heated is not None:
        over = over & heated
    return over.sum(-1).double() * (constants.STEP_SECONDS / 3600.0)


def hours_at_bound(rollout: TensorDictBase, bound: float, tol: float = 1e-3) -> torch.Tensor:
    """Hours whose applied supply temperature sits on ``bound`` (C, within ``tol`` K), shape [*B].

    On the lower bound (20 C) the building is overheated whatever the policy does: those hours
    cannot be controlled and inflate every policy's error.
    """
    supply = rollout["next"]["supply_temp"].double().squeeze(-1)
    on_bound = (supply - bound).abs() <= tol
    heated = heated_hours(rollout)
    if heated is not None:
        on_bound = on_bound & heated
    return on_bound.sum(-1).double() * (constants.STEP_SECONDS / 3600.0)


def room_comfort(rollout: TensorDictBase, below: float = 1.0, above: float = 1.0) -> dict[str, torch.Tensor]:
    """Per room (a network's building) over the heated hours, each [*B, R]: ``mae`` (K), ``underheating_kh``
    (K h below ``target - below``), ``overheating_kh`` (K h above ``target + above``)."""
    err = indoor_error(rollout)  # [*B, T, R]
    heated = heated_hours(rollout)
    weight = torch.ones_like(err[..., :1]) if heated is None else heated.unsqueeze(-1).double()
    hours = constants.STEP_SECONDS / 3600.0
    return {
        "mae": (err.abs() * weight).sum(-2) / weight.sum(-2).clamp_min(1.0),
        "underheating_kh": ((-below - err).clamp(min=0.0) * weight).sum(-2) * hours,
        "overheating_kh": ((err - above).clamp(min=0.0) * weight).sum(-2) * hours,
    }


def network_metrics(rollout: TensorDictBase, below: float = 1.0, above: float = 1.0) -> dict[str, torch.Tensor]:
    """A network's season, each [*B]: comfort over its buildings (``underheating_kh`` and ``overheating_kh``
    their means, ``worst_mae`` the largest building MAE, K) and, from the plant's records, ``loss_pct`` (pipe
    losses, % of the heat produced) and ``pumping_kwh``."""
    rooms = room_comfort(rollout, below, above)
    nxt = rollout["next"]
    heated = heated_hours(rollout)
    weight = torch.ones_like(nxt["pipe_loss"].double().squeeze(-1)) if heated is None else heated.double()
    hours = constants.STEP_SECONDS / 3600.0
    produced = nxt["plant_flow"].double() * constants.WATER_CP * (nxt["supply_temp"] - nxt["return_temp"]).double()
    lost = (nxt["pipe_loss"].double().squeeze(-1) * weight).sum(-1)
    return {
        "underheating_kh": rooms["underheating_kh"].mean(-1),
        "overheating_kh": rooms["overheating_kh"].mean(-1),
        "worst_mae": rooms["mae"].amax(-1),
        "loss_pct": 100.0 * lost / (produced.squeeze(-1) * weight).sum(-1).clamp_min(1e-9),
        "pumping_kwh": (nxt["pump_power"].double().squeeze(-1) * weight).sum(-1) * hours / 1000.0,
    }
