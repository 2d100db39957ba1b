"""The district network's steady state against pandapipes, an independent district-heating solver.

The issue's bar: the same network at fixed flows and plant temperature in steady state, every node's
temperature within 0.1 K and the total heat loss within 1 %. torchdh runs the network (constant
valves, weather, ground and plant supply) until the pipes are steady; its substations' flows and
return temperatures of the last hour then drive a pandapipes model of the same network (supply and
return junction per node, supply and return pipe per trench, the plant a circulation pump at the
supply temperature, each substation a heat consumer with a fixed flow and return temperature),
solved in steady state. The buildings drift by ~1 mK/h by then, so the hour means compare with the
steady solution.

``python tests/test_district_pandapipes.py`` prints the figures the docs quote.
"""

from __future__ import annotations

import functools
import math

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from torchdh.config import CONF_DIR
from torchdh.constants import WATER_CP, WATER_DENSITY
from torchdh.district.model import DistrictNetwork

KELVIN = 273.15
PLANT_SUPPLY = 70.0  # C
GROUND = 8.0  # C, held (damping 0)
OUTDOOR = -2.0  # C
HOURS = 12  # > 6 x the longest supply delay of the default network at design flow (0.9 h)
NETWORKS = ("small", "default")


@functools.cache
def torchdh_steady(name: str) -> tuple[DistrictNetwork, dict[str, torch.Tensor]]:
    """Network ``conf/network/<name>.yaml`` in torchdh after ``HOURS`` constant hours: its last hour's outputs [1]."""
    node = OmegaConf.load(CONF_DIR / "network" / f"{name}.yaml")
    node.ground = {"damping": 0.0, "mean": GROUND}
    net = DistrictNetwork.from_config({"network": node, "valves": {"mode": "constant"}})
    weather = TensorDict(
        {
            "hour_of_day": torch.full((1, HOURS), 12, dtype=torch.long),
            "outdoor_temp": torch.full((1, HOURS), OUTDOOR, dtype=torch.float64),
            "facade_irradiance": torch.zeros(1, HOURS, 4, dtype=torch.float64),
        },
        batch_size=[1, HOURS],
    )
    supply = torch.full((1, HOURS), PLANT_SUPPLY, dtype=torch.float64)
    flow = torch.full((1,), net.nominal_mass_flow, dtype=torch.float64)
    state = net.initial_state(weather, supply, flow)
    for t in range(HOURS):
        state, out = net.hour(state, weather[:, t], supply[:, t], flow)
    return net, out


def pandapipes_steady(
    net: DistrictNetwork, out: dict[str, torch.Tensor], *, u_factor: float = 1.0, native_water: bool = False
) -> dict[str, object]:
    """The same network in pandapipes, driven by torchdh's substation flows and returns ``out`` (row 0).

    Node temperatures (C) of the supply and return junctions [n_nodes] and the pipes' total heat loss (W).
    ``u_factor`` scales every pipe's U (a mutation check); ``native_water``: pandapipes' own water
    (temperature-dependent cp) instead of torchdh's constants (cp 4180 J/(kg K), 983 kg/m3).
    """
    pp = pytest.importorskip("pandapipes")
    from pandapipes.properties.fluids import create_constant_property

    layout = net.layout
    pnet = pp.create_empty_network(fluid="water")
    if not native_water:
        create_constant_property(pnet, "heat_capacity", WATER_CP, warn_on_duplicates=False)
        create_constant_property(pnet, "density", WATER_DENSITY, warn_on_duplicates=False)
    plant_k = PLANT_SUPPLY + KELVIN
    ground_k = float(out["ground_temp"][0]) + KELVIN
    sup = [pp.create_junction(pnet, pn_bar=6.0, tfluid_k=plant_k, name=f"S {v}") for v in layout.nodes]
    ret = [pp.create_junction(pnet, pn_bar=3.0, tfluid_k=45.0 + KELVIN, name=f"R {v}") for v in layout.nodes]
    for k in range(layout.n_pipes):
        a, b = int(layout.pipe_from[k]), int(layout.pipe_to[k])
        d = float(layout.diameter[k])
        # pandapipes' U is per m2 of the wall at the outer diameter (u pi D_o W/(m K)); none given: D_o = D
        u = u_factor * float(layout.u_value[k]) / (math.pi * d)
        common = dict(length_km=float(layout.length[k]) / 1e3, inner_diameter_mm=d * 1e3, k_mm=0.1)
        common |= dict(u_w_per_m2k=u, text_k=ground_k)
        pp.create_pipe_from_parameters(pnet, sup[a], sup[b], name=f"supply {k}", **common)
        pp.create_pipe_from_parameters(pnet, ret[b], ret[a], name=f"return {k}", **common)  # flows up the tree
    flows, returns = out["substation_flow"][0], out["substation_return"][0]
    for i, node in enumerate(layout.substation_node.tolist()):
        pp.create_heat_consumer(
            pnet,
            sup[node],
            ret[node],
            controlled_mdot_kg_per_s=float(flows[i]),
            treturn_k=float(returns[i]) + KELVIN,
            name=layout.substations[i].node,
        )
    # the plant: fixed supply temperature and pressure, lift enough for any path; the flow follows the consumers
    pp.create_circ_pump_const_pressure(pnet, ret[0], sup[0], p_flow_bar=6.0, plift_bar=3.0, t_flow_k=plant_k)
    pp.pipeflow(pnet, mode="sequential", max_iter_hyd=100, max_iter_therm=100, tol_T=1e-6, tol_res=1e-6)
    junction = pnet.res_junction["t_k"].to_numpy() - KELVIN
    res = pnet.res_pipe
    cp = pnet.fluid.get_heat_capacity((res["t_from_k"].to_numpy() + res["t_outlet_k"].to_numpy()) / 2.0)
    lost = res["mdot_from_kg_per_s"].abs().to_numpy() * cp * (res["t_from_k"] - res["t_outlet_k"]).to_numpy()
    return {
        "node_supply_temp": junction[sup],
        "node_return_temp": junction[ret],
        "pipe_loss": float(lost.sum()),
        "plant_flow": float(pnet.res_circ_pump_pressure["mdot_from_kg_per_s"].abs().iloc[0]),
    }


def compare(name: str, *, u_factor: float = 1.0, native_water: bool = False) -> dict[str, float]:
    """torchdh against pandapipes on network ``name``: max |dT| (K) over the supply and the return nodes,
    and the relative error of the total pipe heat loss."""
    net, out = torchdh_steady(name)
    ref = pandapipes_steady(net, out, u_factor=u_factor, native_water=native_water)
    sup = abs(out["node_supply_temp"][0].numpy() - ref["node_supply_temp"]).max()
    ret = abs(out["node_return_temp"][0].numpy() - ref["node_return_temp"]).max()
    loss = float(out["pipe_loss"][0])
    return {
        "supply_dT": float(sup),
        "return_dT": float(ret),
        "loss_torchdh": loss,
        "loss_pandapipes": ref["pipe_loss"],
        "loss_error": abs(loss - ref["pipe_loss"]) / ref["pipe_loss"],
        "flow_error": abs(float(out["plant_flow"][0]) - ref["plant_flow"]) / ref["plant_flow"],
    }


@pytest.mark.parametrize("native_water", [False, True], ids=["torchdh-water", "pandapipes-water"])
@pytest.mark.parametrize("name", NETWORKS)
def test_steady_state_matches_pandapipes(name, native_water):
    """Every supply and return node within 0.1 K, the pipes' heat loss within 1 % (measured: < 2 mK, < 0.001 %)."""
    pytest.importorskip("pandapipes")
    r = compare(name, native_water=native_water)
    assert r["flow_error"] < 1e-6, r  # the same hydraulics: pandapipes' consumers take torchdh's flows
    assert r["supply_dT"] < 0.1 and r["return_dT"] < 0.1, r
    assert r["loss_error"] < 0.01, r


def test_the_comparison_catches_a_wrong_loss_coefficient():
    """A pipe U 10 % off (in the reference) breaks the 1 % bar on the loss: the check has teeth."""
    pytest.importorskip("pandapipes")
    assert compare("default", u_factor=1.1)["loss_error"] > 0.01


def main() -> None:
    for name in NETWORKS:
        for native in (False, True):
            r = compare(name, native_water=native)
            water = "pandapipes' water" if native else "torchdh's cp, rho"
            print(
                f"{name:8s} ({water}): max |dT| supply {r['supply_dT']:.1e} K, return {r['return_dT']:.1e} K; "
                f"loss {r['loss_torchdh'] / 1e3:.2f} kW vs {r['loss_pandapipes'] / 1e3:.2f} kW "
                f"({100 * r['loss_error']:.1e} %)"
            )


if __name__ == "__main__":
    main()
