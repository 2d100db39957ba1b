"""torchdh.fastpaths: each private fast path equals its public fallback, and a missing symbol falls back."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from torchdh import fastpaths


@pytest.fixture
def fresh_guard():
    """Forget the once-per-process probe results (the test changes what the probes see)."""
    fastpaths._fast.cache_clear()
    yield
    fastpaths._fast.cache_clear()


def _params(seed: int) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(64, 8, generator=g).requires_grad_(), torch.randn(64, generator=g).requires_grad_()]


def _run_adam(step, amsgrad: bool, n_steps: int = 6) -> list[torch.Tensor]:
    params = _params(0)
    opt = torch.optim.Adam(params, lr=1e-2, amsgrad=amsgrad, weight_decay=0.01, fused=True)
    g = torch.Generator().manual_seed(1)
    for _ in range(n_steps):
        for p in params:
            p.grad = torch.randn(p.shape, generator=g)
        step(opt, params)
    return params


@pytest.mark.parametrize("amsgrad", [False, True])
def test_adam_fast_path_is_bitwise_optimizer_step(amsgrad):
    assert fastpaths.fast_path_enabled("adam")
    fast = _run_adam(fastpaths.adam_step, amsgrad)
    public = _run_adam(lambda opt, params: opt.step(), amsgrad)
    for a, b in zip(fast, public):
        assert torch.equal(a, b)


def test_clip_fast_path_is_bitwise_clip_grad_norm():
    assert fastpaths.fast_path_enabled("clip")
    for scale in (0.01, 3.0, 100.0):  # below, near and above the max norm
        a, b = _params(2), _params(2)
        for params in (a, b):
            (sum((p * scale).pow(2).sum() for p in params)).backward()
        fastpaths.clip_grad_norm_(a, 1.5)
        torch.nn.utils.clip_grad_norm_(b, 1.5)  # foreach (the default here)
        for x, y in zip(a, b):
            assert torch.equal(x.grad, y.grad)


def test_lstm_cell_fast_path_equals_public_cell_and_nn_lstm():
    assert fastpaths.fast_path_enabled("lstm_cell")
    torch.manual_seed(0)
    lstm = torch.nn.LSTM(5, 16, num_layers=1, batch_first=True)
    x, h, c = torch.randn(7, 5), torch.randn(7, 16), torch.randn(7, 16)
    weights = (lstm.weight_ih_l0, lstm.weight_hh_l0, lstm.bias_ih_l0, lstm.bias_hh_l0)
    with torch.no_grad():
        fast = fastpaths.lstm_cell(x, (h, c), *weights)
        public = fastpaths.public_lstm_cell(x, (h, c), *weights)
        out, (h_ref, c_ref) = lstm(x.unsqueeze(1), (h.unsqueeze(0), c.unsqueeze(0)))
    for a, b in zip(fast, public):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(fast[0], h_ref[0], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(fast[1], c_ref[0], rtol=1e-5, atol=1e-6)


def _lerped(lerp, weight: float = 0.005) -> list[torch.Tensor]:
    targets, sources = _params(4), _params(5)  # parameters (requires_grad), as the target networks' are
    lerp(targets, sources, weight)
    return targets


def _each_lerp(targets, sources, weight):
    with torch.no_grad():
        for t, s in zip(targets, sources):
            t.lerp_(s, weight)


def test_lerp_fast_path_is_bitwise_each_tensors_lerp():
    assert fastpaths.fast_path_enabled("lerp")
    for a, b in zip(_lerped(fastpaths.lerp_), _lerped(_each_lerp)):
        assert torch.equal(a, b)


def test_tensordict_fast_path_is_the_constructors_tensordict():
    assert fastpaths.fast_path_enabled("tensordict")
    source = {"x": torch.randn(4, 3), "done": torch.zeros(4, 1, dtype=torch.bool)}
    fast = fastpaths.tensordict(source, [4], torch.device("cpu"))
    public = TensorDict(source, batch_size=[4], device="cpu")
    assert fast.batch_size == public.batch_size and fast.device == public.device
    assert set(fast.keys()) == set(public.keys()) and all(fast[k] is source[k] for k in source)  # no copies
    assert (fast == public).all()


def test_disabled_fast_paths_run_the_public_calls(monkeypatch, fresh_guard):
    """TORCHDH_FAST_PATHS=0: every call takes its public fallback, with the same results."""
    source = {"x": torch.randn(4, 3)}
    fast_lerp, fast_td = _lerped(fastpaths.lerp_), fastpaths.tensordict(source, [4])
    monkeypatch.setattr(fastpaths, "_DISABLED", True)
    fastpaths._fast.cache_clear()
    monkeypatch.setattr(torch, "_foreach_lerp_", lambda *a: (_ for _ in ()).throw(AssertionError("private call")))
    assert not any(fastpaths.fast_path_enabled(name) for name in fastpaths._PROBES)
    for a, b in zip(fast_lerp, _lerped(fastpaths.lerp_)):
        assert torch.equal(a, b)
    public_td = fastpaths.tensordict(source, [4])
    assert public_td.batch_size == fast_td.batch_size and public_td["x"] is fast_td["x"]


def test_missing_private_symbols_fall_back_to_the_public_calls(monkeypatch, fresh_guard):
    monkeypatch.delattr(torch, "_foreach_norm")
    monkeypatch.delattr(torch, "_foreach_lerp_")
    monkeypatch.setattr(
        torch._VF, "lstm_cell", lambda *a: (_ for _ in ()).throw(TypeError("new signature")), raising=False
    )
    with pytest.warns(RuntimeWarning, match="'clip' is unavailable"):
        assert not fastpaths.fast_path_enabled("clip")
    with pytest.warns(RuntimeWarning, match="'lstm_cell' is unavailable.*new signature"):
        assert not fastpaths.fast_path_enabled("lstm_cell")
    with pytest.warns(RuntimeWarning, match="'lerp' is unavailable"):
        assert not fastpaths.fast_path_enabled("lerp")
    # the public fallbacks still give the right result
    a, b = _params(3), _params(3)
    for params in (a, b):
        (sum((p * 10).pow(2).sum() for p in params)).backward()
    fastpaths.clip_grad_norm_(a, 1.0)
    torch.nn.utils.clip_grad_norm_(b, 1.0, foreach=False)  # the foreach path needs the missing symbol
    for x, y in zip(a, b):
        assert torch.equal(x.grad, y.grad)
    x, h, c = torch.randn(2, 3), torch.zeros(2, 4), torch.zeros(2, 4)
    w = (torch.randn(16, 3), torch.randn(16, 4), torch.zeros(16), torch.zeros(16))
    h1, c1 = fastpaths.lstm_cell(x, (h, c), *w)
    torch.testing.assert_close(h1, fastpaths.public_lstm_cell(x, (h, c), *w)[0])
    for a, b in zip(_lerped(fastpaths.lerp_), _lerped(_each_lerp)):
        assert torch.equal(a, b)


def test_changed_adam_signature_falls_back_to_optimizer_step(monkeypatch, fresh_guard):
    def renamed(params, grads, exp_avgs, exp_avg_sqs, max_exp_avg_sqs, state_steps, *, betas, lr, **kw):
        raise TypeError("adam() got an unexpected keyword argument 'beta1'")

    # Adam.step itself calls torch.optim.adam.adam: replace it only where the fast path looks it up
    monkeypatch.setattr(fastpaths, "_adam_functional", lambda: renamed)
    with pytest.warns(RuntimeWarning, match="'adam' is unavailable"):
        fast = _run_adam(fastpaths.adam_step, amsgrad=False)
    public = _run_adam(lambda opt, params: opt.step(), amsgrad=False)
    for a, b in zip(fast, public):
        assert torch.equal(a, b)


def test_no_probe_draws_from_the_global_random_generator():
    """A probe runs at a fast path's first use, mid-training: a draw from the global RNG there changed every later
    draw of the run (TD3's networks differed from the same run without the probe)."""
    import torchdh.fastpaths as fp

    probes = [getattr(fp, name) for name in dir(fp) if name.startswith("_probe")]
    assert len(probes) >= 4
    for probe in probes:
        before = torch.get_rng_state()
        probe()
        assert torch.equal(torch.get_rng_state(), before), probe.__name__
