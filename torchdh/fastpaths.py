"""Private-API fast paths, each with a guarded fallback to the public call (one place).

Hot calls of the training and the env's step on small tensors, where the public call's overhead dominates:
:func:`adam_step` (``torch.optim.adam.adam``, Adam's functional form, instead of ``Optimizer.step()``),
:func:`clip_grad_norm_` (``torch._foreach_norm`` / ``_foreach_mul_``), :func:`lstm_cell`
(``torch._VF.lstm_cell``), :func:`lerp_` (``torch._foreach_lerp_``) and :func:`tensordict`
(``TensorDict._new_unsafe``). Each is checked once per process, on first use, against its public fallback;
if the private symbol is missing, its signature changed or its result differs, the public call is used from
then on with a warning. ``TORCHDH_FAST_PATHS=0`` always uses the public calls.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Callable, Sequence

import torch
from tensordict import TensorDict

__all__ = ["adam_step", "clip_grad_norm_", "lstm_cell", "lerp_", "tensordict", "fast_path_enabled", "public_lstm_cell"]

_DISABLED = os.environ.get("TORCHDH_FAST_PATHS", "1") == "0"


# ----------------------------------------------------------------------------- Adam
def _adam_functional() -> Callable[..., None]:
    """The private functional Adam (``Adam.step`` calls it too, after its hooks and state lookups)."""
    import torch.optim.adam as adam_module

    return adam_module.adam


def _private_adam(optimizer: torch.optim.Adam, params: Sequence[torch.Tensor]) -> None:
    group, state = optimizer.param_groups[0], optimizer.state
    max_exp_avg_sqs = [state[p]["max_exp_avg_sq"] for p in params] if group["amsgrad"] else []
    _adam_functional()(
        list(params),
        [p.grad for p in params],
        [state[p]["exp_avg"] for p in params],
        [state[p]["exp_avg_sq"] for p in params],
        max_exp_avg_sqs,
        [state[p]["step"] for p in params],
        foreach=False,
        fused=bool(group.get("fused")),
        amsgrad=group["amsgrad"],
        beta1=group["betas"][0],
        beta2=group["betas"][1],
        lr=group["lr"],
        weight_decay=group["weight_decay"],
        eps=group["eps"],
        maximize=group["maximize"],
    )


def _probe_adam() -> bool:
    def make() -> tuple[list[torch.Tensor], torch.optim.Adam]:
        g = torch.Generator().manual_seed(0)
        params = [torch.randn(3, 2, generator=g).requires_grad_(), torch.randn(2, generator=g).requires_grad_()]
        return params, torch.optim.Adam(params, lr=1e-2, fused=True)

    (fast, fast_opt), (ref, ref_opt) = make(), make()
    for k in range(3):
        for ps in (fast, ref):
            for p in ps:
                p.grad = torch.full_like(p, 0.1 * (k + 1))
        ref_opt.step()
        if k == 0:
            fast_opt.step()  # the first step creates Adam's state
        else:
            _private_adam(fast_opt, fast)
    return all(torch.equal(a, b) for a, b in zip(fast, ref))


def adam_step(optimizer: torch.optim.Adam, params: Sequence[torch.Tensor]) -> None:
    """``optimizer.step()`` for an Adam over exactly ``params`` (one parameter group): Adam's functional form on
    its own state (bitwise the same step), else (the first step, several groups, no fast path) ``step()``."""
    state = optimizer.state
    if len(optimizer.param_groups) != 1 or not _fast("adam", _probe_adam) or any(p not in state for p in params):
        optimizer.step()
        return
    _private_adam(optimizer, params)


# ----------------------------------------------------------------------------- gradient clipping
def _private_clip(grads: list[torch.Tensor], max_norm: float) -> None:
    total = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads)))
    torch._foreach_mul_(grads, (max_norm / (total + 1e-6)).clamp(max=1.0))


def _probe_clip() -> bool:
    g = torch.Generator().manual_seed(0)
    a = [torch.randn(4, 3, generator=g) * 5, torch.randn(3, generator=g) * 5]
    b = [t.clone() for t in a]
    _private_clip(a, 1.0)
    params = [torch.zeros_like(t, requires_grad=True) for t in b]
    for p, t in zip(params, b):
        p.grad = t
    torch.nn.utils.clip_grad_norm_(params, 1.0, foreach=False)
    return all(torch.equal(x, p.grad) for x, p in zip(a, params))


def clip_grad_norm_(params: Sequence[torch.Tensor], max_norm: float) -> None:
    """``torch.nn.utils.clip_grad_norm_(params, max_norm)`` (2-norm over all gradients, in place)."""
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return
    if _fast("clip", _probe_clip):
        _private_clip(grads, max_norm)
    else:
        # foreach=False: per-tensor norms, no private call (bitwise the same result here)
        torch.nn.utils.clip_grad_norm_([p for p in params if p.grad is not None], max_norm, foreach=False)


# ----------------------------------------------------------------------------- LSTM cell
def public_lstm_cell(
    x: torch.Tensor,
    state: tuple[torch.Tensor, torch.Tensor],
    w_ih: torch.Tensor,
    w_hh: torch.Tensor,
    b_ih: torch.Tensor,
    b_hh: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """One LSTM cell step in public ops (PyTorch's gate order i, f, g, o); ``x`` [B, in], ``h``/``c`` [B, hidden]."""
    h, c = state
    gates = torch.nn.functional.linear(x, w_ih, b_ih) + torch.nn.functional.linear(h, w_hh, b_hh)
    i, f, g, o = gates.chunk(4, dim=-1)
    c_next = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
    return torch.sigmoid(o) * torch.tanh(c_next), c_next


def _probe_lstm_cell() -> bool:
    g = torch.Generator().manual_seed(0)
    x, h, c = (torch.randn(2, n, generator=g) for n in (3, 4, 4))
    weights = tuple(torch.randn(*shape, generator=g) for shape in ((16, 3), (16, 4), (16,), (16,)))
    fast = torch._VF.lstm_cell(x, (h, c), *weights)
    ref = public_lstm_cell(x, (h, c), *weights)
    return all(torch.allclose(a, b, rtol=1e-5, atol=1e-6) for a, b in zip(fast, ref))


def lstm_cell(
    x: torch.Tensor,
    state: tuple[torch.Tensor, torch.Tensor],
    w_ih: torch.Tensor,
    w_hh: torch.Tensor,
    b_ih: torch.Tensor,
    b_hh: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """One LSTM cell step ``(h', c')``: the fused cell ``nn.LSTM`` runs, or :func:`public_lstm_cell`."""
    if _fast("lstm_cell", _probe_lstm_cell):
        return torch._VF.lstm_cell(x, state, w_ih, w_hh, b_ih, b_hh)
    return public_lstm_cell(x, state, w_ih, w_hh, b_ih, b_hh)


# ----------------------------------------------------------------------------- lerp
def _probe_lerp() -> bool:
    g = torch.Generator().manual_seed(0)
    targets = [torch.randn(5, 3, generator=g), torch.randn(3, generator=g)]
    sources = [torch.randn(t.shape, generator=g) for t in targets]  # never the global RNG: training draws from it
    fast, ref = [t.clone() for t in targets], [t.clone() for t in targets]
    torch._foreach_lerp_(fast, sources, 0.005)
    for t, s in zip(ref, sources):
        t.lerp_(s, 0.005)
    return all(torch.equal(a, b) for a, b in zip(fast, ref))


@torch.no_grad()
def lerp_(targets: Sequence[torch.Tensor], sources: Sequence[torch.Tensor], weight: float) -> None:
    """``target.lerp_(source, weight)`` for every pair, in place (no gradient)."""
    if _fast("lerp", _probe_lerp):
        torch._foreach_lerp_(list(targets), list(sources), weight)
        return
    for t, s in zip(targets, sources):
        t.lerp_(s, weight)


# ----------------------------------------------------------------------------- TensorDict
def _probe_tensordict() -> bool:
    source = {"a": torch.zeros(2, 3), "b": torch.ones(2, 1, dtype=torch.bool)}
    fast = TensorDict._new_unsafe(source, batch_size=torch.Size([2]), device=torch.device("cpu"))
    ref = TensorDict(source, batch_size=[2], device=torch.device("cpu"))
    return (
        fast.batch_size == ref.batch_size
        and fast.device == ref.device
        and set(fast.keys()) == set(ref.keys())
        and all(fast[k] is source[k] for k in source)
    )


def tensordict(
    source: dict[str, torch.Tensor], batch_size: Sequence[int], device: torch.device | None = None
) -> TensorDict:
    """``TensorDict(source, batch_size=batch_size, device=device)`` for entries already of that batch
    size and on that device (the caller's guarantee: the fast path does not check them)."""
    if _fast("tensordict", _probe_tensordict):
        # torch.Size: _new_unsafe keeps the batch size as given, a list as a list
        return TensorDict._new_unsafe(source, batch_size=torch.Size(batch_size), device=device)
    return TensorDict(source, batch_size=batch_size, device=device)


# ----------------------------------------------------------------------------- the guard
def fast_path_enabled(name: str) -> bool:
    """Whether the fast path ``name`` (``adam``, ``clip``, ``lstm_cell``, ``lerp`` or ``tensordict``) is in use
    in this process."""
    return _fast(name, _PROBES[name])


@functools.cache
def _fast(name: str, probe: Callable[[], bool]) -> bool:
    if _DISABLED:
        return False
    try:
        with torch.no_grad():
            ok = probe()
        reason = "its result differs from the public call"
    except (AttributeError, TypeError, RuntimeError, KeyError) as err:  # missing symbol / changed signature
        ok, reason = False, f"{type(err).__name__}: {err}"
    if not ok:
        warnings.warn(
            f"torchdh.fastpaths: the private fast path {name!r} is unavailable ({reason}); "
            "using the public call (slower, same result)",
            RuntimeWarning,
            stacklevel=3,
        )
    return ok


_PROBES: dict[str, Callable[[], bool]] = {
    "adam": _probe_adam,
    "clip": _probe_clip,
    "lstm_cell": _probe_lstm_cell,
    "lerp": _probe_lerp,
    "tensordict": _probe_tensordict,
}
