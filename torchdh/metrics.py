"""Evaluation metrics of a control policy, over a rollout (paper, Table 1 and appendix).

A *rollout* is what ``env.rollout(...)`` returns (``batch_size=[*B, T]``, T controlled hours) with under
``"next"``: ``indoor_temp`` [*B, T, n_rooms] C at each hour's end, ``target_temp``, ``supply_temp`` and the
hour-mean ``return_temp`` [*B, T, 1] C. Each metric reduces time (and rooms) to one float64 value per season,
[*B]; with ``next.heated`` (a season ending by rule, ``env.heating_end``) over the heated hours only.
"""

from __future__ import annotations

from collections.abc import Mapping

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
    "frontier_value_at",
    "equal_comfort_saving_pct",
    "frontier_savings",
    "check_finite",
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
    """Heat delivered, sum_t m_dot cp (Ts_t - Tr_t) * 1 h, kWh [*B]; signed (the paper's metric).

    ``mass_flow`` (kg/s): a scalar or broadcastable to ``[*B]``; a rollout's hourly ``plant_flow`` (a network's)
    is used instead when recorded.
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
    """CO2 saved per m2 of heated floor and season, g/m2 (paper, appendix): ``930 x |(350-234)/(0-382)| x 80 x p``
    with p = ``gain_pct / 100`` (saved heat lets a coal-fired CHP plant make more electricity)."""
    fraction = torch.as_tensor(gain_pct, dtype=torch.float64) / 100.0
    co2 = constants.CO2_G_PER_KWH_ELECTRICITY * constants.CHP_POWER_PER_HEAT * constants.PRIMARY_HEAT_KWH_PER_M2
    return co2 * fraction


def thermal_discomfort_kh(rollout: TensorDictBase, below: float = 1.0, above: float = 1.0) -> torch.Tensor:
    """Thermal discomfort, K h per zone [*B] (BOPTEST's ``tdis_tot``): how far each zone's temperature lies
    outside ``[target - below, target + above]``, summed over hours, averaged over zones."""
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
    """Median of Tin - target over rooms and hours, K [*B] (the mean of the two middle values)."""
    err = indoor_error(rollout)
    heated = heated_hours(rollout)
    if heated is not None:
        err = torch.where(heated.unsqueeze(-1), err, torch.full_like(err, float("nan")))
    return err.flatten(-2).double().nanquantile(0.5, dim=-1).to(err.dtype)


def _supply_steps(rollout: TensorDictBase) -> torch.Tensor:
    """|Ts_t - Ts_{t-1}| [*B, T], K: the applied supply temperature against the previous hour's."""
    return (rollout["next"]["supply_temp"] - rollout["supply_temp"]).double().abs().squeeze(-1)


def supply_change(rollout: TensorDictBase) -> torch.Tensor:
    """Mean absolute hourly change of the applied supply temperature, K/h [*B] (over the heated hours)."""
    change = _supply_steps(rollout)
    heated = heated_hours(rollout)
    if heated is None:
        return change.mean(-1)
    return (change * heated).sum(-1) / heated.sum(-1).clamp(min=1)


def hours_over_ramp(rollout: TensorDictBase, max_ramp: float, tol: float = 1e-3) -> torch.Tensor:
    """Hours whose supply temperature moved by more than ``max_ramp`` K from the previous hour, [*B]."""
    return _heated_hours_where(rollout, _supply_steps(rollout) > max_ramp + tol)


def _heated_hours_where(rollout: TensorDictBase, mask: torch.Tensor) -> torch.Tensor:
    """Hours [*B] of the heated hours where ``mask`` [*B, T] holds."""
    heated = heated_hours(rollout)
    if heated is not None:
        mask = mask & heated
    return mask.sum(-1).double() * (constants.STEP_SECONDS / 3600.0)


def hours_at_bound(rollout: TensorDictBase, bound: float, tol: float = 1e-3) -> torch.Tensor:
    """Hours whose applied supply temperature sits on ``bound`` (C, within ``tol`` K), [*B]."""
    supply = rollout["next"]["supply_temp"].double().squeeze(-1)
    return _heated_hours_where(rollout, (supply - bound).abs() <= tol)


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
    """A network's season, each [*B]: the buildings' mean ``underheating_kh`` and ``overheating_kh``, the largest
    building MAE ``worst_mae`` (K); on the physics network also pipe losses ``loss_pct`` (% of the heat produced) and
    ``pumping_kwh`` (a network surrogate predicts neither)."""
    rooms = room_comfort(rollout, below, above)
    comfort = {
        "underheating_kh": rooms["underheating_kh"].mean(-1),
        "overheating_kh": rooms["overheating_kh"].mean(-1),
        "worst_mae": rooms["mae"].amax(-1),
    }
    nxt = rollout["next"]
    if "pipe_loss" not in nxt.keys():
        return comfort
    heated = heated_hours(rollout)
    weight = torch.ones_like(nxt["pipe_loss"].double().squeeze(-1)) if heated is None else heated.double()
    hours = constants.STEP_SECONDS / 3600.0
    produced = nxt["plant_flow"].double() * constants.WATER_CP * (nxt["supply_temp"] - nxt["return_temp"]).double()
    lost = (nxt["pipe_loss"].double().squeeze(-1) * weight).sum(-1)
    return {
        **comfort,
        "loss_pct": 100.0 * lost / (produced.squeeze(-1) * weight).sum(-1).clamp_min(1e-9),
        "pumping_kwh": (nxt["pump_power"].double().squeeze(-1) * weight).sum(-1) * hours / 1000.0,
    }


def frontier_value_at(x: torch.Tensor, frontier_x: torch.Tensor, frontier_y: torch.Tensor) -> torch.Tensor:
    """Per season, the frontier's ``y`` where it first reaches ``x`` (the coldest, so cheapest, segment that
    contains it), linear between shifts; NaN where it never does. ``x`` [S]; ``frontier_x``, ``frontier_y``
    [K, S] in shift order."""
    fx, fy = frontier_x.double().T, frontier_y.double().T  # [S, K]
    x = x.double().reshape(-1, 1)
    x0, x1, y0, y1 = fx[:, :-1], fx[:, 1:], fy[:, :-1], fy[:, 1:]
    inside = (x >= torch.minimum(x0, x1)) & (x <= torch.maximum(x0, x1))
    span = x1 - x0
    t = torch.where(span != 0, (x - x0) / torch.where(span != 0, span, torch.ones_like(span)), torch.zeros_like(span))
    value = y0 + t * (y1 - y0)
    first = inside.double().argmax(dim=1, keepdim=True)  # the first segment that contains x
    picked = value.gather(1, first).squeeze(1)
    return torch.where(inside.any(dim=1), picked, torch.full_like(picked, float("nan")))


def equal_comfort_saving_pct(
    policy_x: torch.Tensor, policy_y: torch.Tensor, frontier_x: torch.Tensor, frontier_y: torch.Tensor
) -> torch.Tensor:
    """Per season, % of the frontier's ``y`` (energy, cost, CO2) the policy saves at its own comfort ``x``
    (read by :func:`frontier_value_at`); ``policy_x``, ``policy_y`` [S]."""
    at = frontier_value_at(policy_x, frontier_x, frontier_y)
    return 100.0 * (at - policy_y.double()) / at


#: Comfort measures a saving is read at: results key suffix -> the metric held equal.
EQUAL = {"comfort": "mean_error", "discomfort": "discomfort_kh"}


def frontier_savings(row: Mapping[str, torch.Tensor], frontier: Mapping[str, torch.Tensor], headline: str) -> dict:
    """A policy's savings (%) read off the frontier (energy, final energy, cost, CO2) at equal mean indoor
    temperature (``saving_equal_comfort_*``) and equal discomfort (``saving_equal_discomfort_*``); ``headline``
    (``energy_kwh`` | ``cost``): the resource of ``saving_equal_{comfort,discomfort}_pct``."""
    out = {}
    headline = headline.removesuffix("_kwh")
    for equal, x in EQUAL.items():
        for key in ("energy_kwh", "final_energy_kwh", "cost", "co2_kg"):
            if key in frontier and key in row:
                name = f"saving_equal_{equal}_" + key.removesuffix("_kwh").removesuffix("_kg") + "_pct"
                out[name] = equal_comfort_saving_pct(row[x], row[key], frontier[x], frontier[key])
        if f"saving_equal_{equal}_{headline}_pct" in out:
            out[f"saving_equal_{equal}_pct"] = out[f"saving_equal_{equal}_{headline}_pct"]
    return out


#: Metrics every policy's row must hold finite (the others are NaN by definition where they do not apply).
FINITE_METRICS = ("mae", "std", "energy_kwh", "discomfort_kh", "final_energy_kwh", "cost", "co2_kg")


def check_finite(name: str, backend: str, row: Mapping[str, torch.Tensor]) -> None:
    """Refuse to report policy ``name`` whose rollout on ``backend`` gave a non-finite comfort or energy in its
    season metrics ``row`` (a NaN network or model)."""
    for key in FINITE_METRICS:
        if key in row and not bool(torch.isfinite(row[key]).all()):
            seasons = (~torch.isfinite(row[key])).nonzero().reshape(-1).tolist()
            raise FloatingPointError(
                f"{name} on the {backend} model gave a non-finite {key} in test seasons {seasons[:5]}: its policy or "
                "the model is not finite (a diverged agent, a damaged surrogate); nothing is reported"
            )
