"""Unit tests of the LSTM surrogate's own machinery on a small known toy system.

Model shapes, normalisation, windowed == streaming after a fresh state, the TensorDict
modules, one-file checkpoints, training (error falls) and identical resume.
"""

from __future__ import annotations

import pytest
import torch
from surrogate_toy import toy_dataset
from tensordict import TensorDict

from torchdh.surrogate import (
    Normalizer,
    SequenceData,
    Surrogate,
    TrainingInterrupted,
    evaluate_streaming,
    evaluate_windowed,
    fit,
    input_keys_for,
    load_surrogate,
)
from torchdh.surrogate.sequences import hourly_view

N_ROOMS = 3
SMALL_FIT = dict(batch_size=16, seq_len=160, steps_per_epoch=50, max_epochs=4, patience=10, val_windows=128, lr=3e-3)


@pytest.fixture(scope="module")
def toy():
    td = toy_dataset(n_seasons=8, hours=360, n_rooms=N_ROOMS, seed=0)
    return hourly_view(td), SequenceData.from_tensordict(td, input_keys_for(True))


def fitted_normalisation(model: Surrogate, data: SequenceData) -> Surrogate:
    rows = data.rows("train")
    model.input_norm.fit(data.x[rows])
    model.output_norm.fit(data.y[rows])
    return model


def test_normalizer_round_trip_and_statistics():
    x = torch.randn(500, 5) * torch.tensor([1.0, 10.0, 0.1, 3.0, 1.0]) + torch.tensor([5.0, -3.0, 0.0, 20.0, 7.0])
    x[:, 4] = 7.0  # a constant column keeps std 1 (no division by zero)
    norm = Normalizer(5).fit(x)
    z = norm.normalize(x)
    torch.testing.assert_close(z[:, :4].mean(0), torch.zeros(4), atol=1e-5, rtol=0)
    torch.testing.assert_close(z[:, :4].std(0), torch.ones(4), atol=1e-4, rtol=0)
    assert float(norm.std[4]) == 1.0
    torch.testing.assert_close(norm.denormalize(z), x, atol=1e-4, rtol=1e-6)


def test_features_and_output_shapes(toy):
    td, data = toy
    model = Surrogate(N_ROOMS)
    assert model.n_features == 13 and data.x.shape == (8 * 360, 13)
    assert model.output_names[-1] == "return_temp" and len(model.output_names) == N_ROOMS + 1
    # hour encoding is periodic: hour 0 and hour 24 give the same features
    a = model.features({**{k: td[k][0, :1] for k in model.input_keys}, "hour_of_day": torch.tensor([0.0])})
    b = model.features({**{k: td[k][0, :1] for k in model.input_keys}, "hour_of_day": torch.tensor([24.0])})
    torch.testing.assert_close(a, b, atol=1e-6, rtol=0)
    out = model.predict_window(td[:4, :120])
    assert out.batch_size == torch.Size([4])
    assert out["indoor_temp"].shape == (4, N_ROOMS) and out["return_temp"].shape == (4,)
    with pytest.raises(ValueError, match="batch_size"):
        model.predict_window(td[:4, :100])
    small = Surrogate(N_ROOMS, input_keys=input_keys_for(False))
    assert small.n_features == 9 and "facade_irradiance" not in small.input_keys


def test_streaming_equals_windowed_after_fresh_state(toy):
    td, data = toy
    torch.manual_seed(0)
    model = fitted_normalisation(Surrogate(N_ROOMS), data).eval()
    window = td[:5, 30:150]
    with torch.no_grad():
        windowed = model.predict_window(window)
        state = model.initial_state(5)
        for k in range(120):
            out, state = model.step(window[:, k], state)
        seq, _ = model.predict_sequence(window)
    torch.testing.assert_close(out["indoor_temp"], windowed["indoor_temp"], atol=1e-5, rtol=0)
    torch.testing.assert_close(out["return_temp"], windowed["return_temp"], atol=1e-5, rtol=0)
    torch.testing.assert_close(seq["indoor_temp"][:, -1], windowed["indoor_temp"], atol=1e-5, rtol=0)
    # the state carries information: a stream started 10 h earlier differs
    with torch.no_grad():
        short, _ = model.predict_sequence(td[:5, 140:150])
    assert (short["indoor_temp"][:, -1] - windowed["indoor_temp"]).abs().max() > 1e-4


def test_precomputed_weather_columns_step_bit_for_bit_like_step(toy):
    """What an env precomputes once per season (``normalized_weather`` of the whole [N, T] pool) and
    completes every hour (``step_commands``) is exactly ``Surrogate.step`` on the hour's inputs."""
    td, data = toy
    torch.manual_seed(1)
    model = fitted_normalisation(Surrogate(N_ROOMS), data).eval()
    seasons = td[:4, :48]
    weather = seasons.exclude("supply_temp", "mass_flow")
    with torch.no_grad():
        columns = model.normalized_weather(weather)  # [4, 48, F - 2], one batched computation
        assert columns.shape == (4, 48, model.n_features - 2)
        state = model.initial_state(4)
        fast_state = tuple(x.transpose(0, 1) for x in model.initial_state(4))
        for hour in range(48):
            inputs = seasons[:, hour]
            out, state = model.step(inputs, state)
            y, fast_state = model.step_commands(
                columns[:, hour], inputs["supply_temp"], inputs["mass_flow"].expand(4), fast_state
            )
            assert torch.equal(y[:, :N_ROOMS], out["indoor_temp"]) and torch.equal(y[:, N_ROOMS], out["return_temp"])
            assert torch.equal(fast_state[0].transpose(0, 1), state[0])
            assert torch.equal(fast_state[1].transpose(0, 1), state[1])


def test_tensordict_modules_match_methods(toy):
    td, data = toy
    model = fitted_normalisation(Surrogate(N_ROOMS), data).eval()
    step_module = model.as_module("step")
    h, c = model.initial_state(4)
    obs = td[:4, 0].select(*model.input_keys)
    obs["surrogate_h"] = h.transpose(0, 1).contiguous()
    obs["surrogate_c"] = c.transpose(0, 1).contiguous()
    with torch.no_grad():
        for k in range(3):
            obs.update(td[:4, k].select(*model.input_keys))
            obs = step_module(obs)
        expected, state = model.predict_sequence(td[:4, :3])
    torch.testing.assert_close(obs["indoor_temp"], expected["indoor_temp"][:, -1], atol=1e-5, rtol=0)
    torch.testing.assert_close(obs["surrogate_h"], state[0].transpose(0, 1), atol=1e-5, rtol=0)
    window_module = model.as_module("window")
    windows = TensorDict({k: td[k][:4, :120] for k in model.input_keys}, batch_size=[4])
    with torch.no_grad():
        out = window_module(windows)
        ref = model.predict_window(td[:4, :120])
    torch.testing.assert_close(out["return_temp"], ref["return_temp"], atol=1e-6, rtol=0)


def test_checkpoint_round_trip_is_identical(toy, tmp_path):
    td, data = toy
    model = fitted_normalisation(Surrogate(N_ROOMS, room_names=["a", "b", "c"], config={"note": "x"}), data).eval()
    model.metrics = {"test_mae": 1.23}
    path = model.save(tmp_path / "surrogate.pt")
    assert [p.name for p in tmp_path.iterdir()] == ["surrogate.pt"]  # one file, no temporaries left
    loaded = load_surrogate(path)
    assert loaded.input_keys == model.input_keys and loaded.output_names == model.output_names
    assert loaded.config == {"note": "x"} and loaded.metrics == {"test_mae": 1.23}
    torch.testing.assert_close(loaded.input_norm.mean, model.input_norm.mean, atol=0, rtol=0)
    with torch.no_grad():
        a, b = model.predict_window(td[:, :120]), loaded.predict_window(td[:, :120])
    assert torch.equal(a["indoor_temp"], b["indoor_temp"]) and torch.equal(a["return_temp"], b["return_temp"])
    with pytest.raises(FileNotFoundError, match="fit_surrogate"):
        load_surrogate(tmp_path / "missing.pt")


def test_training_lowers_error_and_writes_log(toy, tmp_path):
    _, data = toy
    torch.manual_seed(0)
    model = Surrogate(N_ROOMS)
    fitted_normalisation(model, data)
    before = evaluate_windowed(model, data, "test").mae
    result = fit(model, data, SMALL_FIT, tmp_path, progress=False)
    after_w = evaluate_windowed(result.model, data, "test")
    after_s = evaluate_streaming(result.model, data, "test")
    assert after_w.mae < 0.5 * before
    assert after_s.n_predictions == after_w.n_predictions == 360 - 119
    assert set(after_w.per_output) == set(model.output_names)
    lines = (tmp_path / "losses.csv").read_text().splitlines()
    assert lines[0].startswith("epoch,steps,lr,train_loss") and len(lines) == 1 + SMALL_FIT["max_epochs"]
    losses = [float(line.split(",")[3]) for line in lines[1:]]
    assert losses[-1] < losses[0]
    assert result.best_epoch == 1 + min(range(len(result.history)), key=lambda i: result.history[i]["val_metric"])


def test_resume_after_interruption_continues_identically(toy, tmp_path):
    _, data = toy
    torch.manual_seed(1)
    straight = fit(Surrogate(N_ROOMS), data, SMALL_FIT, tmp_path / "straight", progress=False)
    torch.manual_seed(1)
    with pytest.raises(TrainingInterrupted):
        fit(Surrogate(N_ROOMS), data, SMALL_FIT, tmp_path / "cut", progress=False, stop_after_epochs=1)
    assert len((tmp_path / "cut" / "losses.csv").read_text().splitlines()) == 2
    torch.manual_seed(123)  # a different init: resume must overwrite it from the checkpoint
    resumed = fit(Surrogate(N_ROOMS), data, SMALL_FIT, tmp_path / "cut", progress=False)
    assert [h["train_loss"] for h in resumed.history] == [h["train_loss"] for h in straight.history]
    for (k, a), b in zip(straight.model.state_dict().items(), resumed.model.state_dict().values()):
        assert torch.equal(a, b), k
    # a checkpoint from another config is refused, not silently reused
    with pytest.raises(ValueError, match="another fit config"):
        fit(Surrogate(N_ROOMS), data, {**SMALL_FIT, "lr": 1e-4}, tmp_path / "cut", progress=False)


def test_fit_defaults_are_the_default_config():
    """fit()'s defaults for missing keys are the composed default config's surrogate.fit, key for key."""
    from omegaconf import OmegaConf

    from torchdh.config import compose_config
    from torchdh.surrogate.train import fit_defaults

    assert fit_defaults() == OmegaConf.to_container(compose_config(config_name="fit_surrogate").surrogate.fit)
    fit_defaults()["lr"] = -1.0  # callers get a copy
    assert fit_defaults()["lr"] > 0
