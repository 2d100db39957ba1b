"""Heat sources, distribution pipes, tariffs and the season bill (torchdh.plant)."""

from __future__ import annotations

import math
from datetime import datetime, timedelta, timezone

import pytest
import torch

from tests.tiny import TINY_RUN
from torchdh.artifacts import prepare
from torchdh.config import compose_config
from torchdh.constants import WATER_CP
from torchdh.evaluation import EvaluationSettings, run_evaluation
from torchdh.plant import DistributionPipe, GasBoiler, HeatPump, Plant, TariffError, interp, make_tariff
from torchdh.utils.io import to_plain

LOCAL = timezone(timedelta(hours=8))


def _option(group: str, name: str) -> dict:
    return to_plain(compose_config([f"{group}={name}"])[group])


def test_interp_is_piecewise_linear_and_flat_outside():
    x = torch.tensor([-10.0, 0.0, 1.0, 2.5, 9.0])
    assert interp(x, [0.0, 2.0, 4.0], [1.0, 3.0, 2.0]).tolist() == [1.0, 1.0, 2.0, 2.75, 2.0]
    with pytest.raises(ValueError, match="increasing"):
        interp(x, [0.0, 0.0], [1.0, 2.0])


@pytest.mark.parametrize("plant", ["heat_pump", "gas_boiler", "ground_heat_pump"])
def test_a_plants_hourly_bill_stays_on_the_temperatures_device(plant):
    """The interpolation tables were built on the CPU: a cost reward on a GPU crashed at its first step
    (review, 2026-12-22). The ``meta`` device shows it without a GPU."""
    from omegaconf import OmegaConf

    from torchdh.config import compose_config
    from torchdh.plant import Plant

    source = Plant.from_config(OmegaConf.to_container(compose_config([f"plant={plant}"]).plant, resolve=True))
    temps = [torch.full((3, 1), t, dtype=torch.float64, device="meta") for t in (4000.0, 45.0, 35.0, -5.0)]
    assert source.hourly(*temps)["final"].device.type == "meta"


def test_heat_pump_cop_matches_the_notes_table_and_falls_with_the_supply_temperature():
    source = Plant.from_config(_option("plant", "heat_pump")).source
    no_frost = HeatPump(carnot_fraction=0.5, condenser_approach=4.0, evaporator_approach=6.0)
    # control-levers.md 1.1, eta_C 0.5, +4/-6 K, before frost: To 0 C -> 3.84 / 3.47 / 2.73 at Ts 30 / 35 / 50
    cop = no_frost.cop(torch.tensor([30.0, 35.0, 50.0]), torch.tensor(0.0))
    torch.testing.assert_close(cop, torch.tensor([3.84, 3.47, 2.73], dtype=torch.float64), atol=0.01, rtol=0)
    slope = no_frost.cop(torch.tensor(36.0), torch.tensor(-5.0)) / no_frost.cop(torch.tensor(35.0), torch.tensor(-5.0))
    assert -0.023 < float(slope) - 1 < -0.015  # the notes: -1.5 to -2.3 % per K
    # NTA 8800 defrost: 0.75 at +2 C, none at -7 and +7 C
    frost = source.cop(torch.tensor([35.0] * 3), torch.tensor([-7.0, 2.0, 7.0])) / no_frost.cop(
        torch.tensor([35.0] * 3), torch.tensor([-7.0, 2.0, 7.0])
    )
    torch.testing.assert_close(frost, torch.tensor([1.0, 0.75, 1.0], dtype=torch.float64))
    # a lift below min_lift (a warm source): the COP is Carnot's at the 5 K floor, finite
    warm = HeatPump(
        carnot_fraction=0.5, condenser_approach=0.0, evaporator_approach=0.0, source="fixed", source_temp=40.0
    )
    assert float(warm.cop(torch.tensor(42.0), torch.tensor(0.0))) == pytest.approx(0.5 * (42.0 + 273.15) / 5.0)


def test_heat_pump_capacity_hands_the_rest_to_the_backup_heater():
    hp = HeatPump(carnot_fraction=0.5, condenser_approach=4.0, evaporator_approach=6.0, capacity=5000.0)
    cop = hp.cop(torch.tensor(40.0), torch.tensor(0.0))
    final = hp.final_power(torch.tensor([3000.0, 8000.0]), torch.tensor(40.0), torch.tensor(30.0), torch.tensor(0.0))
    torch.testing.assert_close(final, torch.stack([3000.0 / cop, 5000.0 / cop + 3000.0]))
    with pytest.raises(ValueError, match="carnot_fraction"):
        HeatPump(carnot_fraction=1.5, condenser_approach=4.0, evaporator_approach=6.0)


def test_gas_boiler_efficiency_falls_with_the_return_temperature():
    boiler = Plant.from_config(_option("plant", "gas_boiler")).source
    assert isinstance(boiler, GasBoiler)
    eff = boiler.efficiency(torch.tensor([21.0, 32.2, 40.0, 60.0, 90.0]))
    assert eff[0] == pytest.approx(0.988) and eff[1] == pytest.approx(0.969) and eff[-1] == pytest.approx(0.877)
    assert bool((eff[1:] <= eff[:-1]).all())
    heat = torch.tensor(10_000.0)
    # gas on the lower heating value, the basis of the tariff's price and carbon (review, 2026-12-22: 11 % high)
    assert float(boiler.final_power(heat, 40.0, 32.2, 0.0)) == pytest.approx(10_000.0 / 0.969 / 1.11)
    carbon = _option("tariff", "flat")["carbon"]["gas"]
    per_heat_kwh = float(boiler.final_power(torch.tensor(1.0), 40.0, 30.0, 0.0)) * carbon
    assert 0.18 < per_heat_kwh < 0.20  # the notes: 0.19-0.20 kg CO2 per kWh of heat at eta_LHV 1.0-1.05


def test_the_pipes_close_the_energy_balance():
    pipe = DistributionPipe(length=100.0, u=0.201, ground_temp=5.0)  # DN50 S2 (control-levers.md, section 3)
    assert float(pipe.loss(torch.tensor(45.0), torch.tensor(5.0))) == pytest.approx(804.0)  # the notes' example
    plant = Plant(HeatPump(carnot_fraction=0.5, condenser_approach=4.0, evaporator_approach=6.0), pipe)
    supply, back, outdoor = torch.tensor([40.0, 35.0]), torch.tensor([30.0, 28.0]), torch.tensor([-5.0, 3.0])
    delivered = torch.tensor([20_000.0, 12_000.0])
    hourly = plant.hourly(delivered, supply, back, outdoor)
    torch.testing.assert_close(hourly["produced"], delivered.double() + hourly["loss"])
    torch.testing.assert_close(hourly["final"] * plant.source.cop(supply, outdoor), hourly["produced"])
    assert bool((hourly["loss"] > 0).all())


def test_tariffs_by_the_hour():
    start = datetime(2019, 2, 1, 18, tzinfo=LOCAL)
    tou = make_tariff(_option("tariff", "time_of_use"))
    price, carbon = tou.series("electricity", start, 4)  # 18, 19, 20, 21 h
    assert price.tolist() == [0.49, 0.49, 0.30, 0.30] and carbon.tolist() == [0.5568] * 4
    assert tou.series("heat", start, 2)[0].tolist() == [0.16, 0.16]  # other carriers flat
    synthetic = make_tariff(_option("tariff", "synthetic")).series("electricity", start, 24 * 7)[0]
    assert synthetic.argmax() % 24 == 0 and synthetic.min() > 0  # the peak at 18:00 local = hour 0 here
    with pytest.raises(TariffError, match="overlap at hour 0"):
        make_tariff({**_option("tariff", "time_of_use"), "periods": [{"start": 0, "end": 5, "price": 0.1}] * 2})
    # hours no period covers are billed at the flat electricity price (0.4883)
    valley_only = make_tariff({**_option("tariff", "time_of_use"), "periods": [{"start": 20, "end": 8, "price": 0.3}]})
    assert valley_only.series("electricity", start, 4)[0].tolist() == [0.4883, 0.4883, 0.30, 0.30]


def test_hourly_tariff_csv_is_read_and_checked(tmp_path):
    path = tmp_path / "prices.csv"
    rows = [f"2019-02-01T{h:02d}:00+08:00,{0.2 + 0.01 * h:.2f},0.6" for h in range(24)]
    path.write_text("timestamp,price,carbon_intensity\n" + "\n".join(rows) + "\n")
    tariff = make_tariff({**_option("tariff", "hourly"), "path": str(path)})
    price, carbon = tariff.series("electricity", datetime(2019, 2, 1, 5, tzinfo=LOCAL), 3)
    assert price.tolist() == pytest.approx([0.25, 0.26, 0.27]) and carbon.tolist() == [0.6] * 3
    with pytest.raises(TariffError, match="no row for 2 of the season's 4 hours.*set weather.year"):
        tariff.series("electricity", datetime(2019, 2, 1, 22, tzinfo=LOCAL), 4)
    tariff.check_prices("electricity")  # a heat pump's carrier: billed from the file
    with pytest.raises(TariffError, match="prices electricity .* but the plant buys heat"):
        tariff.check_prices("heat")  # district heat would be billed flat, the file never read
    bad = tmp_path / "bad.csv"
    for text, match in [
        ("timestamp,price\n2019-02-01T00:00+08:00,0.2\n", "missing column"),
        ("timestamp,price,carbon_intensity\n2019-02-01 00:00,0.2,0.5\n", "line 2, column timestamp.*no UTC offset"),
        ("timestamp,price,carbon_intensity\n2019-02-01T00:30+08:00,0.2,0.5\n", "not on the hour"),
        ("timestamp,price,carbon_intensity\n2019-02-01T01:00+08:00,0.2,0.5\n2019-02-01T00:00+08:00,0.2,0.5\n",
         "line 3.*does not come after"),
        ("timestamp,price,carbon_intensity\n2019-02-01T00:00+08:00,-1,0.5\n", "line 2, column price"),
    ]:  # fmt: skip
        bad.write_text(text)
        with pytest.raises(TariffError, match=match):
            make_tariff({**_option("tariff", "hourly"), "path": str(bad)})


def test_the_evaluation_bills_each_policy_and_district_heat_leaves_table_1_unchanged():
    cfg = compose_config([*TINY_RUN, "evaluation.num_seasons=2"])
    artifacts = prepare(cfg, backends=["physics"], baselines=["water_curve", "pid"])
    base = run_evaluation(EvaluationSettings.from_config(cfg), artifacts)
    for row in base["policies"].values():
        assert row["physics"]["final_energy_kwh"] == pytest.approx(row["physics"]["energy_kwh"])
        assert row["physics"]["cost"] == pytest.approx(0.16 * row["physics"]["energy_kwh"])
    hp = compose_config([*TINY_RUN, "evaluation.num_seasons=2", "plant=heat_pump", "tariff=time_of_use"])
    billed = run_evaluation(EvaluationSettings.from_config(hp), artifacts)
    for name, row in billed["policies"].items():
        same = base["policies"][name]["physics"]
        assert row["physics"]["mae"] == same["mae"] and row["physics"]["energy_kwh"] == same["energy_kwh"]
        assert 2.0 < row["physics"]["energy_kwh"] / row["physics"]["final_energy_kwh"] < 5.0  # a seasonal COP
        # the paper's CO2 column is coal-CHP district heat's formula: not the heat pump's (its co2_kg is)
        assert math.isnan(row["physics"]["co2_saved_g_m2"]) and math.isfinite(same["co2_saved_g_m2"])


def test_equal_comfort_saving_reads_the_frontier_season_by_season():
    from torchdh.metrics import equal_comfort_saving_pct

    frontier_x = torch.tensor([[-1.0, -2.0], [0.0, -1.0], [1.0, 0.0]])  # [K=3 shifts, S=2 seasons]
    frontier_y = torch.tensor([[90.0, 80.0], [100.0, 90.0], [110.0, 100.0]])
    # season 0 at x=0.5: the frontier costs 105, the policy 100 -> 4.76 % saved; season 1 outside the frontier
    saving = equal_comfort_saving_pct(torch.tensor([0.5, 0.5]), torch.tensor([100.0, 95.0]), frontier_x, frontier_y)
    assert saving[0].item() == pytest.approx(100 * 5 / 105) and torch.isnan(saving[1])
    on_it = equal_comfort_saving_pct(frontier_x[1], frontier_y[1], frontier_x, frontier_y)
    assert on_it.tolist() == [0.0, 0.0]  # a point of the frontier saves nothing


def test_a_frontier_that_falls_then_rises_is_read_on_its_cold_cheap_side():
    from torchdh.metrics import frontier_value_at

    # discomfort over 4 shifts, one season: falls to 0 (held at 0 over two shifts), then rises
    discomfort = torch.tensor([[8.0], [2.0], [0.0], [0.0], [3.0]])
    cost = torch.tensor([[80.0], [90.0], [100.0], [110.0], [120.0]])
    at = frontier_value_at(torch.tensor([5.0, 2.0, 0.0, 9.0]).reshape(-1), discomfort.expand(5, 4), cost.expand(5, 4))
    assert at[:3].tolist() == [85.0, 90.0, 100.0]  # the first crossing; at 0 the coldest curve reaching it
    assert torch.isnan(at[3])  # more discomfort than the coldest shift: off the frontier


def test_the_curve_sits_on_its_own_frontier():
    cfg = compose_config([*TINY_RUN, "evaluation.num_seasons=2", "plant=gas_boiler"])
    results = run_evaluation(
        EvaluationSettings.from_config(cfg), prepare(cfg, backends=["physics"], baselines=["water_curve", "pid"])
    )
    frontier = results["frontier"]["physics"]
    assert len(frontier["mean_error"]) == len(cfg.evaluation.frontier.shifts) and len(frontier["cost"][0]) == 2
    mean_error = torch.tensor(frontier["mean_error"])
    assert bool((mean_error[1:] > mean_error[:-1]).all())  # a warmer curve, a warmer building
    curve = results["per_season"]["water_curve"]["physics"]
    assert curve["saving_equal_comfort_pct"] == [0.0, 0.0] and curve["saving_equal_comfort_cost_pct"] == [0.0, 0.0]
    assert results["plant"] == "gas_boiler" and results["headline_metric"] == "cost"
    # at equal discomfort: on its own frontier too, unless its discomfort sits on a flat stretch of it
    discomfort = torch.tensor(frontier["discomfort_kh"])
    assert discomfort[0].min() > discomfort[4].min()  # 3 K colder: more discomfort
    for saving in curve["saving_equal_discomfort_pct"]:
        assert saving <= 1e-9 or math.isnan(saving)


def test_the_time_of_use_curve_experiment_shifts_heat_into_the_cheap_hours(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "tou"
    cmd = [
        sys.executable,
        "experiments/tou_curve.py",
        "--out",
        str(out),
        "--offsets",
        "1",
        *TINY_RUN,
        "evaluation.num_seasons=2",
        "plant=heat_pump",
        "tariff=time_of_use",
    ]
    proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    assert results["tou_curve"]["signs"][2] == 1.0 and results["tou_curve"]["signs"][12] == -1.0  # valley at night
    tou, curve = results["policies"]["tou_curve_1K"]["physics"], results["policies"]["water_curve"]["physics"]
    assert "saving_equal_comfort_cost_pct" in tou and tou["cost"] != curve["cost"]
    assert (out / "fig_frontier_physics.png").read_bytes()[:4] == b"\x89PNG"
    flat = [*cmd[:3], str(tmp_path / "flat"), *TINY_RUN, "tariff=flat"]
    flat = subprocess.run(flat, cwd=root, capture_output=True, text=True, timeout=600)
    assert flat.returncode != 0 and "one price all day" in flat.stderr
    assert not (tmp_path / "flat").exists()  # refused before any fit or folder


#: One day at To = 7 C, Ts = 40 C, Tr = 32.2 C (a gas boiler table point); heat per hour m cp (Ts - Tr), kWh
#: (the rollout holds float32 temperatures: compared to 1e-6).
DAY = {"outdoor": 7.0, "supply": 40.0, "return": 32.2, "flow": 0.5}
HEAT_KWH = DAY["flow"] * WATER_CP * (DAY["supply"] - DAY["return"]) / 1000.0  # per hour
#: Per plant: final energy per kWh of heat from the published figures (conf/plant), computed here by hand.
FINAL_PER_HEAT = {
    "district_heat": 1.0,  # heat bought as heat
    "gas_boiler": 1.0 / 0.969 / 1.11,  # eta_HHV(32.2 C) = 0.969, billed on the LHV (HHV/LHV = 1.11)
    "heat_pump": 1.0 / (0.5 * (44.0 + 273.15) / (44.0 - 1.0)),  # Carnot 0.5, +4 / -6 K approaches, defrost 1 at 7 C
    "ground_heat_pump": 1.0 / (0.55 * (44.0 + 273.15) / (44.0 - 0.0)),  # brine 5 C - 5 K
}
CARRIER = {"district_heat": "heat", "gas_boiler": "gas", "heat_pump": "electricity", "ground_heat_pump": "electricity"}
#: The flat tariff's published price (CNY/kWh) and carbon factor (kg/kWh) per carrier (conf/tariff/flat.yaml).
PRICE = {"heat": 0.16, "electricity": 0.4883, "gas": 0.24}
CARBON = {"heat": 0.44, "electricity": 0.5568, "gas": 0.202}


@pytest.mark.parametrize("plant_name", sorted(FINAL_PER_HEAT))
@pytest.mark.parametrize("tariff_name", ["flat", "time_of_use"])
def test_each_plants_bill_is_its_efficiency_times_the_tariffs_price_and_carbon(plant_name, tariff_name):
    """The bill of one known day, against the sourced efficiencies, prices and carbon factors written out here."""
    from tensordict import TensorDict

    from torchdh.plant.accounting import season_bills

    hours = 24
    full = lambda v: torch.full((1, hours, 1), v)  # noqa: E731
    temps = {"supply_temp": full(DAY["supply"]), "return_temp": full(DAY["return"])}
    rollout = TensorDict({"outdoor_temp": full(DAY["outdoor"]), "next": temps}, batch_size=[1, hours])
    plant = Plant.from_config(_option("plant", plant_name))
    bill = season_bills(
        rollout, DAY["flow"], plant, make_tariff(_option("tariff", tariff_name)), datetime(2024, 1, 15, tzinfo=LOCAL)
    )
    final = hours * HEAT_KWH * FINAL_PER_HEAT[plant_name]
    carrier = CARRIER[plant_name]
    # time of use prices electricity 0.30 from 20:00 to 08:00 and 0.49 from 08:00 to 20:00 (12 h each over the day)
    price = (
        (12 * 0.30 + 12 * 0.49) / 24 if tariff_name == "time_of_use" and carrier == "electricity" else PRICE[carrier]
    )
    assert float(bill["final_energy_kwh"]) == pytest.approx(final, rel=1e-6)
    assert float(bill["cost"]) == pytest.approx(final * price, rel=1e-6)
    assert float(bill["co2_kg"]) == pytest.approx(final * CARBON[carrier], rel=1e-6)
    assert float(bill["loss_kwh"]) == 0.0  # pipe: null


def test_a_networks_bill_is_its_plants_heat_at_the_hours_flow_plus_the_pumps_electricity():
    """A physics network's day: heat at each hour's plant flow, the pipes' losses inside it, and the pump's
    electricity at the electricity tariff (time of use: 0.30 from 20:00 to 08:00, 0.49 from 08:00 to 20:00)."""
    from tensordict import TensorDict

    from torchdh.plant.accounting import season_bills

    hours = 24
    full = lambda v: torch.full((1, hours, 1), v)  # noqa: E731
    flow = torch.linspace(40.0, 80.0, hours).reshape(1, hours, 1)  # kg/s, the valves' flow
    pump_w = torch.linspace(2000.0, 6000.0, hours).reshape(1, hours, 1)
    nxt = {
        "supply_temp": full(DAY["supply"]), "return_temp": full(DAY["return"]), "plant_flow": flow,
        "pipe_loss": full(15_000.0), "pump_power": pump_w,
    }  # fmt: skip
    rollout = TensorDict({"outdoor_temp": full(DAY["outdoor"]), "next": nxt}, batch_size=[1, hours])
    plant = Plant.from_config(_option("plant", "district_heat"))
    bill = season_bills(
        rollout, None, plant, make_tariff(_option("tariff", "time_of_use")), datetime(2024, 1, 15, tzinfo=LOCAL)
    )
    heat = flow.squeeze().double() * WATER_CP * (DAY["supply"] - torch.tensor(DAY["return"]).float().double()) / 1000.0
    pump = pump_w.squeeze().double() / 1000.0  # kWh per hour
    clock = torch.arange(hours)
    electricity = torch.where((clock >= 8) & (clock < 20), 0.49, 0.30).double()
    assert float(bill["final_energy_kwh"]) == pytest.approx(float(heat.sum()), rel=1e-5)
    assert float(bill["loss_kwh"]) == pytest.approx(24 * 15.0, rel=1e-6)
    assert float(bill["pumping_kwh"]) == pytest.approx(float(pump.sum()), rel=1e-6)
    cost = PRICE["heat"] * heat.sum() + (pump * electricity).sum()
    assert float(bill["cost"]) == pytest.approx(float(cost), rel=1e-5)
    co2 = CARBON["heat"] * heat.sum() + CARBON["electricity"] * pump.sum()
    assert float(bill["co2_kg"]) == pytest.approx(float(co2), rel=1e-5)
