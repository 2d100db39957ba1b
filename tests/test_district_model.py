"""The district network model: transport delay, energy balance, continuity with the single building, errors."""

from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from torchdh.building import BuildingModel, PhysicsModel
from torchdh.config import CONF_DIR, compose_config
from torchdh.district import DistrictNetwork, NetworkLayout, Substation, building_config
from torchdh.district.layout import supply_delay_hours
from torchdh.weather import load_weather


def _network(name: str, valves: str = "constant", **node) -> DistrictNetwork:
    network = OmegaConf.merge(OmegaConf.load(CONF_DIR / "network" / f"{name}.yaml"), node)
    return DistrictNetwork.from_config(
        {"network": network, "valves": OmegaConf.load(CONF_DIR / "valves" / f"{valves}.yaml")}
    )


def _constant_weather(batch: int, hours: int, outdoor: float = 0.0) -> TensorDict:
    return TensorDict(
        {
            "hour_of_day": (torch.arange(hours) % 24).expand(batch, hours),
            "outdoor_temp": torch.full((batch, hours), outdoor),
            "facade_irradiance": torch.zeros(batch, hours, 4),
        },
        batch_size=[batch, hours],
    )


@pytest.fixture(scope="module")
def season() -> TensorDict:
    """Two synthetic Yuncheng seasons, shortened to 600 h (weather [2, 600])."""
    cfg = compose_config(["weather.n_hours=600"], config_name="evaluate")
    return load_weather(cfg.weather, ["Yuncheng", "Yuncheng"], [2_000_000_000, 2_000_000_001])


def test_the_network_is_a_physics_model():
    net = _network("small")
    assert isinstance(net, PhysicsModel)
    assert net.n_rooms == 3 and net.room_names == ("S1", "S2", "S3")


@pytest.mark.parametrize("share", [1.0, 0.4])
def test_a_supply_step_reaches_each_substation_after_its_water_volume_over_the_flow(share):
    """Plug flow: a 10 K step at the plant arrives after sum(pipe water mass / pipe flow) along the path, within
    one sub-step, at design flow and at 40 % of it (the default network: delays of 0.1-2.2 h)."""
    net = _network("default")
    flow = torch.tensor([share * net.nominal_mass_flow], dtype=torch.float64)
    weather = _constant_weather(1, 8)
    state = net.initial_state(weather[:, :1], torch.full((1, 1), 60.0), flow)
    expected = supply_delay_hours(net.layout, net.buildings.design_flow * share)  # [S] h
    hours = int(expected.max().ceil()) + 2
    steps = []
    for t in range(hours):
        state, out = net.hour(state, _constant_weather(1, 1)[:, 0], torch.tensor([60.0 if t == 0 else 70.0]), flow)
        steps.append(out["substation_supply_steps"][0])
    series = torch.cat(steps, -1)  # [S, hours * n]: sub-step means
    before, after = series[:, : net.pipes.substeps - 1].mean(-1), series[:, -1]
    fraction = ((series - before[:, None]) / (after - before)[:, None]).clamp(0, 1)  # share of new water
    arrival = fraction.sum(-1).neg().add(series.shape[1]) / net.pipes.substeps  # h after the series' start
    dt = 1.0 / net.pipes.substeps
    assert float((arrival - 1.0 - expected).abs().max()) <= dt
    assert float(expected.max()) > (0.8 if share == 1.0 else 2.0)  # the far end is hours away


@pytest.mark.parametrize("valves", ["constant", "thermostatic"])
def test_heat_produced_is_delivered_lost_or_stored_over_a_season(season, valves):
    net = _network("small", valves)
    supply = (55.0 - 1.2 * season["outdoor_temp"]).clamp(40.0, 75.0)
    out, balance = net.simulate(season, supply, return_balance=True)
    # the bar is 1e-3; the bookkeeping closes to rounding but for water older than network.buffer_hours (taken as
    # the oldest kept): 1e-5 with 8 h when thermostatic valves shut, 1e-9 with 24 h
    assert float(balance["rel_error"].max()) < 1e-4
    assert float(balance["lost"].min()) > 0.0 and float(balance["delivered"].min()) > 0.0
    assert torch.isfinite(out["indoor_temp"]).all()
    if valves == "thermostatic":  # the valves throttle: less flow than the design flow in mild hours
        assert float(out["plant_flow"].min()) < 0.9 * net.nominal_mass_flow


def test_one_substation_on_a_zero_length_pipe_gives_the_single_building(season):
    """Continuity: the building of conf/building/multi_apartment.yaml on a 1 mm pipe without losses, at its
    constant nominal flow, against the single-building model: the network couples its emitters per 10-min
    sub-step (Heun's second-order predictor-corrector; the building model exactly per hour): they agree to float
    tolerance in the heat and to about 10 float32 steps (2e-5 K) in the indoor temperature."""
    cfg = building_config("multi_apartment")
    building = BuildingModel.from_config(cfg)
    t = torch.tensor
    layout = NetworkLayout(
        name="one",
        nodes=("plant", "A"),
        x=t([0.0, 1.0], dtype=torch.float64),
        y=t([0.0, 0.0], dtype=torch.float64),
        pipe_from=t([0]),
        pipe_to=t([1]),
        length=t([1e-3], dtype=torch.float64),
        diameter=t([0.05], dtype=torch.float64),
        u_value=t([0.0], dtype=torch.float64),
        substations=(Substation("A", "multi_apartment", 1.0, emitter="floor"),),
    )
    net = DistrictNetwork(layout)
    supply = (40.0 - 0.8 * season["outdoor_temp"]).clamp(20.0, 50.0)
    flow = torch.full((2,), float(cfg["nominal_mass_flow"]), dtype=torch.float64)
    reference = building.simulate(season, supply, flow)
    out = net.simulate(season, supply, flow)
    indoor = reference["indoor_temp"].mean(-1)  # the apartments have equal floor areas
    assert float((out["indoor_temp"][..., 0] - indoor).abs().max()) < 1e-4  # first-order coupling: 0.0017 K
    heat = out["building_heat"].sum(1) / reference["heat_delivered"].sum(1)
    assert float((heat - 1).abs().max()) < 1e-6
    assert float((out["return_temp"] - reference["return_temp"]).abs()[:, 24:].max()) < 5e-4


def test_valves_and_flows_are_checked():
    with pytest.raises(ValueError, match="valves must be one of"):
        DistrictNetwork.from_config(
            {"network": OmegaConf.load(CONF_DIR / "network" / "small.yaml"), "valves": {"mode": "x"}}
        )
    net = _network("small")
    weather = _constant_weather(1, 1)
    with pytest.raises(ValueError, match="plant flow"):
        net.initial_state(weather, torch.full((1, 1), 60.0), torch.tensor([0.0]))


def test_the_network_runs_on_another_device():
    """``device=``: every tensor of an hour is made on the network's device (the meta device: shapes only)."""
    net = _network("small").to("meta")
    weather = _constant_weather(2, 24).to("meta")
    flow = torch.full((2,), net.nominal_mass_flow, dtype=torch.float64, device="meta")
    state = net.initial_state(weather, torch.full((2, 24), 60.0, device="meta"), flow)
    assert state.device.type == "meta" and state.shape == (2, net.n_states)
    state, out = net.step(state, weather[:, 0], torch.full((2,), 60.0, device="meta"), flow)
    assert out["indoor_temp"].device.type == "meta" and out["indoor_temp"].shape == (2, 3)
    assert out["plant_flow"].shape == (2,)
