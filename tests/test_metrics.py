"""Metrics over rollouts: the paper's CO2 formula (Table 1) and hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from torchdh import constants, metrics


def make_rollout(indoor, target, supply, ret) -> TensorDict:
    """A rollout-shaped TensorDict [B, T] from arrays [B, T, R], [B, T], [B, T], [B, T]."""
    indoor = torch.as_tensor(indoor, dtype=torch.float32)
    B, T, _ = indoor.shape
    nxt = TensorDict(
        indoor_temp=indoor,
        target_temp=torch.as_tensor(target, dtype=torch.float32).reshape(B, T, 1),
        supply_temp=torch.as_tensor(supply, dtype=torch.float32).reshape(B, T, 1),
        return_temp=torch.as_tensor(ret, dtype=torch.float32).reshape(B, T, 1),
        batch_size=[B, T],
    )
    return TensorDict(next=nxt, batch_size=[B, T])


@pytest.mark.parametrize("gain_pct, table", [(2.19, 495), (0.95, 215), (2.15, 486), (0.0, 0)])
def test_co2_matches_paper_table1(gain_pct, table):
    assert round(float(metrics.co2_saved_g_m2(gain_pct))) == table


def test_co2_formula_constants():
    # 930 x |(350-234)/(0-382)| x 80 x p, p a fraction
    expected = 930.0 * abs((350 - 234) / (0 - 382)) * 80 * 0.0219
    assert float(metrics.co2_saved_g_m2(2.19)) == pytest.approx(expected, rel=1e-12)
    assert constants.CHP_POWER_PER_HEAT == pytest.approx(116 / 382)


def test_mae_std_and_discomfort_by_hand():
    rng = np.random.default_rng(0)
    indoor = 18 + rng.normal(0, 1.2, size=(2, 30, 4))
    target = np.where(np.arange(30) % 24 < 6, 17.0, 18.0)[None].repeat(2, 0)
    roll = make_rollout(indoor, target, np.full((2, 30), 40.0), np.full((2, 30), 30.0))
    err = indoor.astype(np.float32).astype(np.float64) - target[..., None]
    np.testing.assert_allclose(metrics.mae(roll).numpy(), np.abs(err).mean(axis=(1, 2)), rtol=1e-6)
    np.testing.assert_allclose(metrics.error_std(roll).numpy(), err.reshape(2, -1).std(axis=1), rtol=1e-6)
    below, above = 0.5, 1.0
    outside = np.clip(-below - err, 0, None) + np.clip(err - above, 0, None)
    np.testing.assert_allclose(
        metrics.thermal_discomfort_kh(roll, below, above).numpy(), outside.sum(1).mean(-1), rtol=1e-6
    )
    # inside the band everywhere -> no discomfort
    calm = make_rollout(np.full((1, 5, 3), 18.2), np.full((1, 5), 18.0), np.full((1, 5), 40.0), np.full((1, 5), 30.0))
    assert float(metrics.thermal_discomfort_kh(calm, 0.5, 0.5)) == 0.0
    with pytest.raises(ValueError):
        metrics.thermal_discomfort_kh(calm, -1.0, 1.0)


def test_energy_kwh_and_gain():
    T = 10
    supply = np.full((1, T), 40.0)
    ret = np.full((1, T), 32.0)
    roll = make_rollout(np.full((1, T, 2), 18.0), np.full((1, T), 18.0), supply, ret)
    flow = 1.5  # kg/s
    expected = flow * 4180.0 * 8.0 * T / 1000.0  # W * h -> kWh
    assert float(metrics.energy_kwh(roll, flow)) == pytest.approx(expected, rel=1e-9)
    # per-season flows broadcast over [B]
    roll2 = torch.cat([roll, roll], 0)
    per_season = metrics.energy_kwh(roll2, torch.tensor([1.0, 2.0]))
    np.testing.assert_allclose(per_season.numpy(), [expected / 1.5, expected / 0.75])
    assert float(metrics.energy_gain_pct(97.81, 100.0)) == pytest.approx(2.19)
    assert float(metrics.energy_gain_pct(110.0, 100.0)) == pytest.approx(-10.0)


def test_signed_errors_and_hours_on_the_bounds():
    indoor = torch.tensor([[[18.0, 19.0], [18.5, 21.0], [17.0, 18.0]]])  # [B=1, T=3, R=2]
    supply = torch.tensor([[[20.0], [35.0], [50.0]]])
    rollout = TensorDict(
        {
            "next": TensorDict(
                {"indoor_temp": indoor, "target_temp": torch.full((1, 3, 1), 18.0), "supply_temp": supply}, [1, 3]
            )
        },
        [1, 3],
    )
    errors = torch.tensor([0.0, 1.0, 0.5, 3.0, -1.0, 0.0], dtype=torch.float64)
    assert metrics.mean_error(rollout).item() == pytest.approx(errors.mean().item())
    assert metrics.median_error(rollout).item() == pytest.approx(0.25)  # the two middle values (0, 0.5) averaged
    assert metrics.hours_at_bound(rollout, 20.0).item() == 1 and metrics.hours_at_bound(rollout, 50.0).item() == 1
    assert metrics.hours_at_bound(rollout, 35.5).item() == 0


def test_supply_change_is_the_mean_absolute_hourly_step_over_the_heated_hours():
    applied = torch.tensor([[[36.0], [33.0], [34.0], [40.0]]])  # [B=1, T=4, 1]: the hour's supply
    before = torch.tensor([[[35.0], [36.0], [33.0], [34.0]]])  # the previous hour's (the observation)
    rollout = TensorDict({"supply_temp": before, "next": TensorDict({"supply_temp": applied}, [1, 4])}, [1, 4])
    assert metrics.supply_change(rollout).item() == pytest.approx((1 + 3 + 1 + 6) / 4)
    rollout["next", "heated"] = torch.tensor([[[True], [True], [True], [False]]])  # heating ended before hour 4
    assert metrics.supply_change(rollout).item() == pytest.approx((1 + 3 + 1) / 3)
    assert metrics.hours_over_ramp(rollout, 2.0).item() == 1  # the 3 K step; the 6 K one is after the season
    del rollout["next", "heated"]
    assert metrics.hours_over_ramp(rollout, 2.0).item() == 2 and metrics.hours_over_ramp(rollout, 6.0).item() == 0


def test_network_metrics_by_hand_per_building_and_for_the_plant():
    rng = np.random.default_rng(1)
    B, T, R = 2, 12, 3
    indoor = 18 + rng.normal(0, 1.5, size=(B, T, R))
    supply, ret = 60 + rng.normal(0, 2, size=(B, T)), 40 + rng.normal(0, 2, size=(B, T))
    roll = make_rollout(indoor, np.full((B, T), 18.0), supply, ret)
    err = indoor.astype(np.float32).astype(np.float64) - 18.0
    below, above = 0.5, 1.0
    rooms = metrics.room_comfort(roll, below, above)
    np.testing.assert_allclose(rooms["mae"].numpy(), np.abs(err).mean(axis=1), rtol=1e-6)
    np.testing.assert_allclose(rooms["underheating_kh"].numpy(), np.clip(-below - err, 0, None).sum(1), rtol=1e-6)
    np.testing.assert_allclose(rooms["overheating_kh"].numpy(), np.clip(err - above, 0, None).sum(1), rtol=1e-6)
    flow, loss, pump = rng.uniform(50, 100, (B, T)), rng.uniform(1e4, 3e4, (B, T)), rng.uniform(1e3, 2e3, (B, T))
    for key, value in (("plant_flow", flow), ("pipe_loss", loss), ("pump_power", pump)):
        roll["next", key] = torch.as_tensor(value, dtype=torch.float32).reshape(B, T, 1)
    net = metrics.network_metrics(roll, below, above)
    np.testing.assert_allclose(net["worst_mae"].numpy(), np.abs(err).mean(axis=1).max(-1), rtol=1e-6)
    np.testing.assert_allclose(
        net["underheating_kh"].numpy(), np.clip(-below - err, 0, None).sum(1).mean(-1), rtol=1e-6
    )
    f32 = lambda x: x.astype(np.float32).astype(np.float64)  # noqa: E731 (the rollout holds float32)
    produced = f32(flow) * constants.WATER_CP * (f32(supply) - f32(ret))
    np.testing.assert_allclose(net["loss_pct"].numpy(), 100 * f32(loss).sum(1) / produced.sum(1), rtol=1e-5)
    np.testing.assert_allclose(net["pumping_kwh"].numpy(), f32(pump).sum(1) / 1000.0, rtol=1e-6)
