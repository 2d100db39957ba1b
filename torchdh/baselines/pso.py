"""Particle Swarm Optimization (Eberhart & Kennedy 1995), global-best, batched.

The cost function receives the whole swarm at once, ``positions [P, D] -> costs [P]``, so that a caller can evaluate
every particle in one batched environment (B = particles x seasons) instead of a Python loop over particles.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import torch
from tqdm.auto import tqdm

__all__ = ["PSOResult", "particle_swarm"]


@dataclass
class PSOResult:
    """Outcome of :func:`particle_swarm`."""

    best_position: torch.Tensor  # [D]
    best_cost: float  # in the cost's unit
    history: list[float] = field(default_factory=list)  # best cost after each iteration (0: the initial swarm)
    mean_history: list[float] = field(default_factory=list)  # the swarm's mean cost per iteration
    evaluations: int = 0  # cost-function calls (each one batch of P)


def particle_swarm(
    cost_fn: Callable[[torch.Tensor], torch.Tensor],
    lower: Sequence[float] | torch.Tensor,
    upper: Sequence[float] | torch.Tensor,
    *,
    n_particles: int,
    n_iterations: int,
    inertia: float = 0.72,
    cognitive: float = 1.49,
    social: float = 1.49,
    max_velocity: float = 0.5,
    seed: int = 0,
    initial: torch.Tensor | None = None,
    progress: bool = True,
    desc: str = "PSO",
) -> PSOResult:
    """Minimise ``cost_fn`` (``[P, D] -> [P]``, float64 positions) over the box ``[lower, upper]`` [D] with a swarm
    of P = ``n_particles`` and ``n_iterations`` velocity updates. ``inertia``, ``cognitive``, ``social``: the usual
    w, c1, c2 (Clerc's constriction values by default); ``max_velocity``: speed limit per iteration, a fraction of
    the box width; ``seed``: of the initial swarm and the random coefficients; ``initial``: optional [k, D] positions
    (k <= P) the swarm starts from (e.g. a known good point), the other particles uniform in the box."""
    lower, upper = torch.as_tensor(lower, dtype=torch.float64), torch.as_tensor(upper, dtype=torch.float64)
    if lower.shape != upper.shape or lower.ndim != 1:
        raise ValueError(f"lower and upper must be [D] vectors, got {tuple(lower.shape)}, {tuple(upper.shape)}")
    if not (upper > lower).all():
        raise ValueError(f"need upper > lower, got lower={lower.tolist()}, upper={upper.tolist()}")
    if n_particles < 1 or n_iterations < 0:
        raise ValueError(f"need n_particles >= 1 and n_iterations >= 0, got {n_particles}, {n_iterations}")
    gen = torch.Generator().manual_seed(int(seed))
    vmax = max_velocity * (upper - lower)
    pos, vel = _initial_swarm(lower, upper, n_particles, initial, vmax, gen)
    cost = _evaluate(cost_fn, pos, n_particles)
    best_pos, best_cost = pos.clone(), cost.clone()
    g = int(torch.argmin(best_cost))
    result = PSOResult(best_pos[g].clone(), float(best_cost[g]), [float(best_cost[g])], [float(cost.mean())], 1)
    bar = tqdm(range(n_iterations), desc=desc, disable=not progress)
    for _ in bar:
        r1 = torch.rand(n_particles, lower.numel(), generator=gen, dtype=torch.float64)
        r2 = torch.rand(n_particles, lower.numel(), generator=gen, dtype=torch.float64)
        vel = inertia * vel + cognitive * r1 * (best_pos - pos) + social * r2 * (best_pos[g] - pos)
        pos, vel = _move(pos, vel, lower, upper, vmax)
        cost = _evaluate(cost_fn, pos, n_particles)
        better = cost < best_cost
        best_pos[better] = pos[better]
        best_cost[better] = cost[better]
        g = int(torch.argmin(best_cost))
        result.history.append(float(best_cost[g]))
        finite = torch.isfinite(cost)
        result.mean_history.append(float(cost[finite].mean()) if finite.any() else float("inf"))
        result.evaluations += 1
        bar.set_postfix(best=f"{best_cost[g]:.4g}")
    result.best_position = best_pos[g].clone()
    result.best_cost = float(best_cost[g])
    return result


def _initial_swarm(
    lower: torch.Tensor,
    upper: torch.Tensor,
    n_particles: int,
    initial: torch.Tensor | None,
    vmax: torch.Tensor,
    gen: torch.Generator,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Positions uniform in the box (the first ones ``initial``, clipped to it) and velocities within ``vmax / 2``."""
    dim = lower.numel()
    pos = lower + (upper - lower) * torch.rand(n_particles, dim, generator=gen, dtype=torch.float64)
    if initial is not None:
        initial = torch.as_tensor(initial, dtype=torch.float64).reshape(-1, dim)
        if initial.shape[0] > n_particles:
            raise ValueError(f"{initial.shape[0]} initial positions for {n_particles} particles")
        pos[: initial.shape[0]] = torch.maximum(torch.minimum(initial, upper), lower)
    vel = (torch.rand(n_particles, dim, generator=gen, dtype=torch.float64) * 2 - 1) * vmax * 0.5
    return pos, vel


def _move(
    pos: torch.Tensor, vel: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor, vmax: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """One step at the speed limit ``vmax``; a particle leaving the box stops on its wall."""
    vel = torch.maximum(torch.minimum(vel, vmax), -vmax)
    pos = pos + vel
    out = (pos < lower) | (pos > upper)
    pos = torch.maximum(torch.minimum(pos, upper), lower)
    return pos, torch.where(out, torch.zeros_like(vel), vel)


def _evaluate(cost_fn: Callable[[torch.Tensor], torch.Tensor], x: torch.Tensor, n_particles: int) -> torch.Tensor:
    """The swarm's costs [P], float64, non-finite ones as +inf."""
    cost = torch.as_tensor(cost_fn(x.clone()), dtype=torch.float64).reshape(-1)
    if cost.shape != (n_particles,):
        raise ValueError(f"cost_fn must return [P={n_particles}] costs, got shape {tuple(cost.shape)}")
    return torch.where(torch.isfinite(cost), cost, torch.full_like(cost, float("inf")))
