"""Physics checks of the detailed building model."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from torchdh.building import BuildingModel, build_network
from torchdh.config import CONF_DIR, group_option
from torchdh.constants import STEP_SECONDS

MULTI = OmegaConf.load(CONF_DIR / "building" / "multi_apartment.yaml")


def simple_weather(batch: int, hours: int, mean_to: float = 0.0, seed: int = 0) -> TensorDict:
    """Deterministic test weather: diurnal and synoptic To swings, a clear-sky-like sun."""
    g = torch.Generator().manual_seed(seed)
    t = torch.arange(hours, dtype=torch.float32)
    hour = t % 24
    offset = 3.0 * torch.randn(batch, 1, generator=g)
    outdoor = mean_to + offset + 5 * torch.sin(2 * math.pi * t / 168) + 3 * torch.sin(2 * math.pi * (hour - 9) / 24)
    sun = torch.clamp(torch.sin(2 * math.pi * (hour - 6) / 24), min=0)
    # E in the morning, W in the afternoon, S around noon, N diffuse only
    facade = torch.stack([300 * sun * (hour < 12), 450 * sun, 300 * sun * (hour >= 12), 60 * sun], dim=-1)
    return TensorDict(
        {
            "hour_of_day": hour.expand(batch, hours).clone(),
            "outdoor_temp": outdoor,
            "facade_irradiance": facade.expand(batch, hours, 4).clone(),
        },
        batch_size=[batch, hours],
    )


def water_curve(outdoor: torch.Tensor) -> torch.Tensor:
    return (33.5 - 0.95 * outdoor).clamp(20, 50)


@pytest.fixture(scope="module")
def model() -> BuildingModel:
    return BuildingModel.from_config(MULTI)


def test_layout(model: BuildingModel) -> None:
    assert model.network.n_apartments == 18
    assert model.n_rooms == 11
    assert model.n_states == 54
    assert len(set(model.room_names)) == 11
    weights = model.network.flow_weights
    assert torch.isclose(weights.sum(), torch.tensor(1.0, dtype=torch.float64))
    assert (weights[~model.network.occupied] == 0).all() and (weights[model.network.occupied] > 0).all()
    # the network is a passive RC circuit: symmetric conductances, strictly dissipative
    lap = model.network.laplacian
    assert torch.allclose(lap, lap.T)
    eig = torch.linalg.eigvals(model.continuous(torch.tensor([1.32]))[0][0]).real
    assert (eig < 0).all()
    time_constants_h = -1 / eig / 3600
    assert time_constants_h.max() > 24 and time_constants_h.min() < 0.5  # stiff: minutes to days


def test_seeded_spread() -> None:
    a, b = build_network(MULTI), build_network(MULTI)
    assert torch.equal(a.laplacian, b.laplacian) and torch.equal(a.flow_weights, b.flow_weights)
    c = build_network(OmegaConf.merge(MULTI, {"seed": 7}))
    assert not torch.equal(a.emitter_ua, c.emitter_ua)


def test_energy_balance_closes_over_a_season(model: BuildingModel) -> None:
    weather = simple_weather(4, 2002)
    supply = water_curve(weather["outdoor_temp"]) + 4 * torch.sin(torch.arange(2002) / 50.0)
    out, balance = model.simulate(weather, supply, torch.tensor([1.0, 1.32, 1.6, 2.4]), return_balance=True)
    assert balance["rel_error"].max() < 1e-3
    # the delivered heat is what the water gives the screeds: positive for a heated building
    assert (balance["water_heat"] > 0).all()
    assert torch.allclose(out["heat_delivered"].sum(1).double() * STEP_SECONDS, balance["water_heat"], rtol=1e-5)


def _reference_rk4(model: BuildingModel, x0: torch.Tensor, u: torch.Tensor, flow: torch.Tensor, substeps: int):
    """Fine explicit RK4 of the continuous system; returns end states and hour-mean Tf."""
    a, b, _ = model.continuous(flow)
    dt = STEP_SECONDS / substeps
    xs, floor_means = [x0], []
    x = x0
    for t in range(u.shape[1]):
        bu = (b @ u[:, t, :, None]).squeeze(-1)

        def f(z: torch.Tensor, bu: torch.Tensor = bu) -> torch.Tensor:
            return (a @ z[..., None]).squeeze(-1) + bu

        acc = torch.zeros_like(x)
        for _ in range(substeps):
            k1 = f(x)
            k2 = f(x + dt / 2 * k1)
            k3 = f(x + dt / 2 * k2)
            k4 = f(x + dt * k3)
            x_new = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            acc += (x + x_new) / 2  # trapezoid of the hour mean
            x = x_new
        xs.append(x)
        floor_means.append(acc / substeps)
    return torch.stack(xs, 1), torch.stack(floor_means, 1)


def test_exact_discretisation_matches_fine_integration(model: BuildingModel) -> None:
    hours = 48
    weather = simple_weather(2, hours)
    supply = torch.tensor([[20.0], [50.0]]).expand(2, hours).clone()  # both ends of the range
    flow = torch.tensor([0.5, 2.5])  # both ends of the flow range
    u = model.inputs(weather, supply)
    x0 = model.steady_state(u[:, 0], flow) - 3.0
    out = model.simulate(weather, supply, flow, initial_state=x0)
    ref_states, ref_floor = _reference_rk4(model, x0, u, flow, substeps=360)
    assert (out["indoor_temp"].double() - ref_states[:, 1:, model._air_idx]).abs().max() < 2e-3
    ops = model.operators(flow)
    ref_tf = ref_floor[..., model._floor_idx]
    loop_out = ref_tf + (supply[..., None].double() - ref_tf) * ops.bypass[:, None, :]
    ref_return = (loop_out * model.network.flow_weights[model._occupied_idx]).sum(-1)
    assert (out["return_temp"].double() - ref_return).abs().max() < 2e-3


def test_step_matches_simulate(model: BuildingModel) -> None:
    weather = simple_weather(3, 30)
    supply = water_curve(weather["outdoor_temp"])
    flow = torch.tensor([1.1, 1.32, 1.5])
    full = model.simulate(weather, supply, flow)
    state = model.initial_state(weather[:, :24], supply[:, :24], flow)
    for t in range(30):
        state, out = model.step(state, weather[:, t], supply[:, t], flow)
        for key in ("indoor_temp", "return_temp", "heat_delivered"):
            assert torch.allclose(out[key], full[key][:, t], atol=1e-4), key


def test_long_run_reaches_the_analytic_steady_state(model: BuildingModel) -> None:
    hours = 24 * 40
    weather = TensorDict(
        {
            "hour_of_day": torch.zeros(1, hours),  # constant internal gains
            "outdoor_temp": torch.full((1, hours), -5.0),
            "facade_irradiance": torch.zeros(1, hours, 4),
        },
        batch_size=[1, hours],
    )
    supply = torch.full((1, hours), 40.0)
    flow = torch.tensor([1.32])
    out = model.simulate(weather, supply, flow, initial_state=torch.full((1, model.n_states), 10.0))
    x_ss = model.steady_state(model.inputs(weather[:, 0], supply[:, 0]), flow)
    assert (out["indoor_temp"][0, -1].double() - x_ss[0, model._air_idx]).abs().max() < 1e-3


def test_single_apartment_steady_state_by_hand() -> None:
    """Independent check of the assembly: the textbook nodal equations of one apartment."""
    cfg = group_option("building", "single_apartment")
    cfg = OmegaConf.merge(
        cfg,
        {
            "spread": 0.0,
            "emitter_spread": 0.0,
            "ventilation_spread": 0.0,
            "hydraulic_sigma": 0.0,
            "internal_gains": 0.0,
        },
    )
    model = BuildingModel.from_config(cfg)
    assert model.n_rooms == 1 and model.n_states == 3
    to, tn, ts, m = -4.0, float(cfg.neighbour_temp), 38.0, 0.12
    c = cfg.conductance
    win = sum(cfg.windows.S.values()) * cfg.u_value.window
    h_out_air = c.ventilation + win + 0  # air to outdoor
    h_nbr_air = 2 * c.party_wall  # two heated side neighbours
    h_out_mass = cfg.opaque_wall_area * cfg.u_value.wall
    h_nbr_mass = c.slab  # heated flat above
    h_nbr_floor = c.slab  # heated flat below
    ua = cfg.emitter_ua
    g_w = m * 4180 * (1 - math.exp(-ua / (m * 4180)))
    # unknowns Ta, Tm, Tf: sum of flows into each node = 0
    mat = np.array(
        [
            [-(c.air_mass + c.floor_air + h_out_air + h_nbr_air), c.air_mass, c.floor_air],
            [c.air_mass, -(c.air_mass + h_out_mass + h_nbr_mass), 0.0],
            [c.floor_air, 0.0, -(c.floor_air + h_nbr_floor + g_w)],
        ]
    )
    rhs = -np.array([h_out_air * to + h_nbr_air * tn, h_out_mass * to + h_nbr_mass * tn, h_nbr_floor * tn + g_w * ts])
    ta, tm, tf = np.linalg.solve(mat, rhs)
    u = torch.tensor([[to, cfg.ground_temp, tn, ts, 0, 0, 0, 0, 1.0]], dtype=torch.float64)
    x = model.steady_state(u, torch.tensor([m]))[0].numpy()
    np.testing.assert_allclose(x, [ta, tm, tf], atol=1e-9)
    # and the return temperature / heat of the effectiveness emitter
    ops = model.operators(torch.tensor([m]))
    out = model._outputs(ops, torch.as_tensor(x)[None], torch.as_tensor(x)[None], u)
    assert abs(out["heat_delivered"].item() - g_w * (ts - tf)) < 1e-6 * g_w * (ts - tf)


def test_indoor_temperatures_rise_monotonically_with_supply(model: BuildingModel) -> None:
    weather = simple_weather(2, 500)
    base = water_curve(weather["outdoor_temp"])
    low = model.simulate(weather, base, torch.tensor([1.32, 1.32]))
    high = model.simulate(weather, base + 1.0, torch.tensor([1.32, 1.32]))
    diff = high["indoor_temp"] - low["indoor_temp"]
    assert (diff > 0).all()
    assert (high["heat_delivered"] > low["heat_delivered"]).all()


def test_stable_over_the_whole_command_range(model: BuildingModel) -> None:
    weather = simple_weather(4, 2002, mean_to=-5.0)
    supply = torch.tensor([[20.0], [50.0], [20.0], [50.0]]).expand(4, 2002).clone()
    supply[:, ::7] = 35.0  # abrupt steps every few hours
    out = model.simulate(weather, supply, torch.tensor([0.5, 0.5, 2.5, 2.5]))
    tin = out["indoor_temp"]
    assert torch.isfinite(tin).all()
    lo = min(weather["outdoor_temp"].min().item(), model.network.ground_temp)
    assert tin.min() > lo - 1 and tin.max() < 50.0
    assert (out["return_temp"] <= supply + 1e-4).all()


def test_apartments_spread_over_a_few_kelvin_under_a_water_curve(model: BuildingModel) -> None:
    weather = simple_weather(8, 2002, mean_to=2.0)
    out = model.simulate(weather, water_curve(weather["outdoor_temp"]), torch.full((8,), 1.32))
    season_mean = out["indoor_temp"].mean(1)  # [B, 11]
    spread = season_mean.max(-1).values - season_mean.min(-1).values
    assert (spread > 1.0).all() and (spread < 6.0).all()
    hourly_std = out["indoor_temp"].std(-1).mean()
    assert 0.3 < hourly_std < 2.0


@pytest.mark.parametrize(
    "change, message",
    [
        ({"spread": 1.5}, "spread"),
        ({"empty": [[9, "E"]]}, "not in the building"),
        ({"facades": ["X"]}, "facades"),
        ({"internal_profile": [1.0]}, "24"),
        ({"mass_flow_range": [2.0, 1.0]}, "mass_flow_range"),
        ({"floor_area": -1}, "floor_area"),
        # unknown shares were dropped with their gains (review, 2026-12-22)
        ({"internal_split": {"air": 0.4, "mass": 0.4, "floor": 0.2}}, r"internal_split has unknown keys \['floor'\]"),
        ({"solar_split": {"air": 0.1, "mass": 0.5, "flor": 0.4}}, r"solar_split has unknown keys \['flor'\]"),
        ({"scale": {"envelop": 1.2}}, r"building.scale has unknown keys \['envelop'\]"),
    ],
)
def test_bad_config_fails_loudly(change: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        build_network(OmegaConf.merge(MULTI, change))


def test_bad_inputs_fail_loudly(model: BuildingModel) -> None:
    weather = simple_weather(1, 5)
    supply = torch.full((1, 5), 35.0)
    with pytest.raises(ValueError, match="mass_flow_range"):
        model.simulate(weather, supply, torch.tensor([9.0]))
    bad = supply.clone()
    bad[0, 2] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        model.simulate(weather, bad, torch.tensor([1.32]))
    with pytest.raises(KeyError, match="outdoor_temp"):
        model.simulate(weather.exclude("outdoor_temp"), supply, torch.tensor([1.32]))


def test_shared_flows_build_their_operators_once_and_identically(model: BuildingModel) -> None:
    flows = torch.tensor([1.32, 1.1, 1.32, 1.32])
    shared = model.operators(flows)
    model._ops_cache = None
    single = model._build_operators(flows)
    assert torch.allclose(shared.phi, single.phi, atol=1e-12)
    assert torch.allclose(shared.mean_floor_u, single.mean_floor_u, atol=1e-9)
