"""Fit the baselines with the batched PSO, cache them, and turn them into policies.

Cost of a candidate (paper, section 2.3): ``sum_t -r_t`` over the controlled hours of the
training-city seasons (mean over seasons), ``r_t = -sum_j |Tin_j - target|``, K h.
The swarm is one batched environment: B = n_particles x n_seasons, row ``p * S + s`` runs
particle p on season s (``sampling="cycle"``), and every row warms up under its own curve.

Configs: ``conf/baseline/water_curve.yaml``, ``conf/baseline/pid.yaml``, composed as
``baselines.water_curve`` and ``baselines.pid`` (``- baseline@baselines.water_curve: water_curve``
in a primary config's defaults). Results are cached as JSON under
``<cache>/baselines/<name>/<config hash>.json`` (:func:`load_or_fit_baseline`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import torch
from torchrl.envs import TransformedEnv

from torchdh.baselines.policies import PIDPolicy, WaterCurvePolicy
from torchdh.baselines.pso import PSOResult, particle_swarm
from torchdh.utils.io import atomic_write_json, cache_root, config_hash, to_plain

__all__ = [
    "BASELINES",
    "fit_water_curve",
    "fit_pid",
    "load_or_fit_baseline",
    "baseline_cache_path",
    "make_baseline_policy",
    "episode_cost",
]

BASELINES = ("water_curve", "pid")


def _bcfg(cfg: Any, name: str) -> Any:
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; known: {BASELINES}")
    node = cfg.get("baselines", None)
    if node is None or name not in node:
        raise KeyError(
            f"the config has no baselines.{name}; add '- baseline@baselines.{name}: {name}' "
            "to the primary config's defaults"
        )
    return node[name]


def _fit_key(cfg: Any, name: str) -> dict[str, Any]:
    """Everything a fit depends on (its cache key)."""
    from torchdh.envs.factory import supply_temp_bounds

    bcfg = _bcfg(cfg, name)
    env = cfg.env
    key = {
        "baseline": to_plain(bcfg),
        "env": {
            "warmup_hours": int(env.warmup_hours),
            "control_hours": int(env.control_hours),
            "supply_temp_bounds": supply_temp_bounds(env),
            "mass_flow": float(env.mass_flow),
        },
        "reward": to_plain(cfg.reward),
        "weather": to_plain(cfg.weather),
        "building": to_plain(cfg.building),
    }
    if str(bcfg.backend) == "surrogate":
        key["surrogate"] = to_plain(cfg.surrogate)
    if name == "pid" and str(bcfg.feedforward) == "water_curve":
        curve = load_or_fit_baseline(cfg, "water_curve")
        key["water_curve"] = [curve["alpha"], curve["beta"]]
    return key


def baseline_cache_path(cfg: Any, name: str) -> Path:
    """Where the fitted ``name`` for this config is cached."""
    paths = cfg.get("paths", None)
    return cache_root(paths) / "baselines" / name / f"{config_hash(_fit_key(cfg, name))}.json"


def _swarm_env(cfg: Any, bcfg: Any, n_particles: int, curve: torch.Tensor | tuple[float, float]) -> TransformedEnv:
    from torchdh.envs.factory import make_env, resolve_cities

    cities = resolve_cities(bcfg.seasons.cities)
    seeds = [int(s) for s in bcfg.seasons.seeds]
    n_seasons = len(cities) * len(seeds) if len(seeds) != len(cities) else len(cities)
    if isinstance(curve, torch.Tensor) and curve.ndim == 2:
        curve = curve.repeat_interleave(n_seasons, 0)
    return make_env(
        cfg,
        backend=str(bcfg.backend),
        action_mode="absolute",
        batch_size=n_particles * n_seasons,
        cities=cities,
        seeds=seeds,
        sampling="cycle",
        baseline_curve=curve,
        history=False,
    )


def episode_cost(env: TransformedEnv, policy: Any) -> torch.Tensor:
    """``sum_t -r_t`` over one episode of every row, [B] (K h summed over rooms)."""
    with torch.no_grad():
        rollout = env.rollout(
            env.base_env.control_hours, policy, break_when_any_done=False, auto_reset=True
        )
    return -rollout["next", "reward"].sum(dim=(-2, -1)).double()


def _result(name: str, params: dict[str, float], pso: PSOResult, bcfg: Any, seconds: float, n_rooms: int, hours: int) -> dict[str, Any]:
    return {
        "name": name,
        **params,
        "cost": pso.best_cost,
        "cost_per_room_hour": pso.best_cost / (n_rooms * hours),
        "cost_history": pso.history,
        "mean_cost_history": pso.mean_history,
        "backend": str(bcfg.backend),
        "fit_seconds": seconds,
        "unit": "K h per season (sum over rooms and controlled hours)",
    }


def _pso_kwargs(bcfg: Any) -> dict[str, Any]:
    p = bcfg.pso
    return dict(
        n_particles=int(p.n_particles),
        n_iterations=int(p.n_iterations),
        inertia=float(p.inertia),
        cognitive=float(p.cognitive),
        social=float(p.social),
        max_velocity=float(p.max_velocity),
        seed=int(p.seed),
    )


def fit_water_curve(cfg: Any, progress: bool = True) -> dict[str, Any]:
    """PSO over (alpha, beta) of ``Ts = clip(alpha + beta To)``; returns the fit record."""
    from torchdh.envs.factory import supply_temp_bounds

    bcfg = _bcfg(cfg, "water_curve")
    low, high = supply_temp_bounds(cfg.env)
    kw = _pso_kwargs(bcfg)
    P = kw["n_particles"]
    names = ["alpha", "beta"]
    lower = [float(bcfg.bounds[n][0]) for n in names]
    upper = [float(bcfg.bounds[n][1]) for n in names]
    env = _swarm_env(cfg, bcfg, P, torch.zeros(P, 2))
    S = env.batch_size[0] // P

    def cost_fn(x: torch.Tensor) -> torch.Tensor:
        rows = x.float().repeat_interleave(S, 0)  # [P*S, 2]
        env.base_env.baseline_curve = rows
        policy = WaterCurvePolicy(rows[:, 0], rows[:, 1], low, high)
        return episode_cost(env, policy).reshape(P, S).mean(1)

    start = time.perf_counter()
    init = bcfg.get("initial", None)
    pso = particle_swarm(cost_fn, lower, upper, initial=None if init is None else torch.tensor([to_plain(init)]),
                         progress=progress, desc="PSO water curve", **kw)
    seconds = time.perf_counter() - start
    params = dict(zip(names, (float(v) for v in pso.best_position)))
    return _result("water_curve", params, pso, bcfg, seconds, env.base_env.n_rooms, env.base_env.control_hours)


def fit_pid(cfg: Any, progress: bool = True) -> dict[str, Any]:
    """PSO over the PID gains (and the bias without feed-forward); returns the fit record.

    With ``feedforward: water_curve`` the PID trims the fitted water curve and the swarm
    starts with the all-zero gains (the curve itself) as one particle, so on the fit
    seasons the tuned PID is never worse than the curve.
    """
    from torchdh.envs.factory import supply_temp_bounds

    bcfg = _bcfg(cfg, "pid")
    low, high = supply_temp_bounds(cfg.env)
    kw = _pso_kwargs(bcfg)
    P = kw["n_particles"]
    feedforward = str(bcfg.feedforward)
    if feedforward == "water_curve":
        fit = load_or_fit_baseline(cfg, "water_curve")
        curve = (float(fit["alpha"]), float(fit["beta"]))
        names = ["kp", "ki", "kd"]
        initial = torch.zeros(1, 3)
    elif feedforward == "constant":
        from torchdh.envs.factory import resolve_baseline_curve

        curve = None
        names = ["kp", "ki", "kd", "bias"]
        initial = None
    else:
        raise ValueError(f"baselines.pid.feedforward must be 'water_curve' or 'constant', got {feedforward!r}")
    lower = [float(bcfg.bounds[n][0]) for n in names]
    upper = [float(bcfg.bounds[n][1]) for n in names]
    if initial is not None:
        initial = torch.maximum(initial, torch.tensor(lower))
    warm_curve = curve if curve is not None else resolve_baseline_curve(cfg)
    env = _swarm_env(cfg, bcfg, P, warm_curve)
    env.append_transform(PIDPolicy.primer())
    S = env.batch_size[0] // P

    def cost_fn(x: torch.Tensor) -> torch.Tensor:
        rows = x.float().repeat_interleave(S, 0)
        gains = dict(zip(names, rows.unbind(-1)))
        policy = PIDPolicy(
            gains["kp"], gains["ki"], gains["kd"], low=low, high=high, curve=curve,
            bias=gains.get("bias"), measurement=str(bcfg.measurement),
        )
        return episode_cost(env, policy).reshape(P, S).mean(1)

    start = time.perf_counter()
    pso = particle_swarm(cost_fn, lower, upper, initial=initial, progress=progress, desc="PSO PID", **kw)
    seconds = time.perf_counter() - start
    params = dict(zip(names, (float(v) for v in pso.best_position)))
    if curve is not None:
        params.update(alpha=curve[0], beta=curve[1])
    params["measurement"] = str(bcfg.measurement)
    params["feedforward"] = feedforward
    return _result("pid", params, pso, bcfg, seconds, env.base_env.n_rooms, env.base_env.control_hours)


def load_or_fit_baseline(cfg: Any, name: str, progress: bool | None = None) -> dict[str, Any]:
    """The fitted baseline ``name`` (``water_curve`` | ``pid``) for this config, fitted once.

    ``progress`` (the PSO's progress bar) defaults to the root config's ``progress`` (true).

    Returns the fit record: the parameters (``alpha``, ``beta``; or ``kp``, ``ki``, ``kd``
    and the feed-forward curve), ``cost`` and ``cost_history`` (K h per season),
    ``fit_seconds``. Cached under :func:`baseline_cache_path`, keyed by the hash of every
    config value the fit depends on.
    """
    path = baseline_cache_path(cfg, name)
    if path.exists():
        return json.loads(path.read_text())
    if progress is None:
        progress = bool(cfg.get("progress", True))
    record = fit_water_curve(cfg, progress) if name == "water_curve" else fit_pid(cfg, progress)
    record["config"] = _fit_key(cfg, name)
    atomic_write_json(path, record)
    return record


def make_baseline_policy(cfg: Any, name: str, fit: dict[str, Any] | None = None):
    """The fitted baseline as a policy, and the transforms its environment needs.

    Returns ``(policy, transforms)``: run it on ``make_env(cfg, action_mode="absolute")``
    with every transform of the list appended (the PID's state primer).
    """
    from torchdh.envs.factory import supply_temp_bounds

    fit = fit if fit is not None else load_or_fit_baseline(cfg, name)
    low, high = supply_temp_bounds(cfg.env)
    if name == "water_curve":
        return WaterCurvePolicy(fit["alpha"], fit["beta"], low, high), []
    if name == "pid":
        curve = (fit["alpha"], fit["beta"]) if fit["feedforward"] == "water_curve" else None
        policy = PIDPolicy(
            fit["kp"], fit["ki"], fit["kd"], low=low, high=high, curve=curve,
            bias=fit.get("bias"), measurement=fit["measurement"],
        )
        return policy, [PIDPolicy.primer()]
    raise ValueError(f"unknown baseline {name!r}; known: {BASELINES}")
