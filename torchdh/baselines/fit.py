"""Fit the baselines with the batched PSO and turn the fits into policies.

Cost of a candidate (paper, section 2.3): ``sum_t -r_t`` over the controlled hours of the
training-city seasons (mean over seasons), ``r_t = -sum_j |Tin_j - target|``, K h.
The swarm is one batched environment: B = n_particles x n_seasons, row ``p * S + s`` runs
particle p on season s (``sampling="cycle"``), and every row warms up under its own curve.

Configs: ``conf/baseline/water_curve.yaml``, ``conf/baseline/pid.yaml``, composed as
``baselines.water_curve`` and ``baselines.pid`` (``- baseline@baselines.water_curve: water_curve``
in a primary config's defaults). The fits are pure functions of the config and the resolved
artifacts they run on (:class:`torchdh.envs.EnvArtifacts`); caching them is the artifact
stage's job (:func:`torchdh.artifacts.load_or_fit_baseline`).
"""

from __future__ import annotations

import time
from typing import Any

import torch
from torchrl.envs import TransformedEnv

from torchdh.baselines.policies import PIDPolicy, WaterCurvePolicy
from torchdh.baselines.pso import PSOResult, particle_swarm
from torchdh.envs import EnvArtifacts, make_env, resolve_baseline_curve, resolve_cities, supply_temp_bounds
from torchdh.utils.io import to_plain

__all__ = [
    "BASELINES",
    "FITTED_BASELINES",
    "baseline_config",
    "fit_baseline",
    "fit_water_curve",
    "fit_pid",
    "make_baseline_policy",
    "episode_cost",
]

BASELINES = ("water_curve", "pid", "mpc", "mpc_oracle")
#: The baselines with parameters to fit (PSO); the MPCs plan online and fit nothing.
FITTED_BASELINES = ("water_curve", "pid")


def baseline_config(cfg: Any, name: str) -> Any:
    """The ``baselines.<name>`` node of the config (conf/baseline/<name>.yaml)."""
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; known: {BASELINES}")
    node = cfg.get("baselines", None)
    if node is None or name not in node:
        raise KeyError(
            f"the config has no baselines.{name}; add '- baseline@baselines.{name}: {name}' "
            "to the primary config's defaults"
        )
    return node[name]


def _swarm_env(
    cfg: Any, artifacts: EnvArtifacts, bcfg: Any, n_particles: int, curve: torch.Tensor | tuple[float, float]
) -> TransformedEnv:
    cities = resolve_cities(bcfg.seasons.cities)
    seeds = [int(s) for s in bcfg.seasons.seeds]
    n_seasons = len(cities) * len(seeds) if len(seeds) != len(cities) else len(cities)
    if isinstance(curve, torch.Tensor) and curve.ndim == 2:
        curve = curve.repeat_interleave(n_seasons, 0)
    return make_env(
        cfg,
        artifacts,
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
        rollout = env.rollout(env.base_env.control_hours, policy, break_when_any_done=False, auto_reset=True)
    return -rollout["next", "reward"].sum(dim=(-2, -1)).double()


def _result(
    name: str, params: dict[str, float], pso: PSOResult, bcfg: Any, seconds: float, n_rooms: int, hours: int
) -> dict[str, Any]:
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


def _pid_policy(
    gains: dict[str, Any], low: float, high: float, curve: tuple[float, float] | None, measurement: str
) -> PIDPolicy:
    """A PID from its gains (``kp``, ``ki``, ``kd`` and, without a curve, ``bias``): scalars or one per row."""
    return PIDPolicy(
        gains["kp"],
        gains["ki"],
        gains["kd"],
        low=low,
        high=high,
        curve=curve,
        bias=gains.get("bias"),
        measurement=measurement,
    )


def fit_water_curve(cfg: Any, artifacts: EnvArtifacts, progress: bool = True) -> dict[str, Any]:
    """PSO over (alpha, beta) of ``Ts = clip(alpha + beta To)``; returns the fit record.

    ``artifacts.surrogate`` is needed when ``baselines.water_curve.backend`` is ``surrogate``;
    every particle warms up under its own curve, so no fitted curve is needed.
    """
    bcfg = baseline_config(cfg, "water_curve")
    low, high = supply_temp_bounds(cfg.env)
    kw = _pso_kwargs(bcfg)
    P = kw["n_particles"]
    names = ["alpha", "beta"]
    lower = [float(bcfg.bounds[n][0]) for n in names]
    upper = [float(bcfg.bounds[n][1]) for n in names]
    env = _swarm_env(cfg, artifacts, bcfg, P, torch.zeros(P, 2))
    S = env.batch_size[0] // P

    def cost_fn(x: torch.Tensor) -> torch.Tensor:
        rows = x.float().repeat_interleave(S, 0)  # [P*S, 2]
        env.base_env.baseline_curve = rows
        policy = WaterCurvePolicy(rows[:, 0], rows[:, 1], low, high)
        return episode_cost(env, policy).reshape(P, S).mean(1)

    start = time.perf_counter()
    init = bcfg.get("initial", None)
    pso = particle_swarm(
        cost_fn,
        lower,
        upper,
        initial=None if init is None else torch.tensor([to_plain(init)]),
        progress=progress,
        desc="PSO water curve",
        **kw,
    )
    seconds = time.perf_counter() - start
    params = dict(zip(names, (float(v) for v in pso.best_position)))
    return _result("water_curve", params, pso, bcfg, seconds, env.base_env.n_rooms, env.base_env.control_hours)


def fit_pid(cfg: Any, artifacts: EnvArtifacts, progress: bool = True) -> dict[str, Any]:
    """PSO over the PID gains (and the bias without feed-forward); returns the fit record.

    With ``feedforward: water_curve`` the PID trims the fitted water curve
    (``artifacts.water_curve``) and the swarm starts with the all-zero gains (the curve
    itself) as one particle, so on the fit seasons the tuned PID is never worse than the
    curve. With ``feedforward: constant`` the seasons still warm up under ``env.baseline_curve``.
    """
    bcfg = baseline_config(cfg, "pid")
    low, high = supply_temp_bounds(cfg.env)
    kw = _pso_kwargs(bcfg)
    P = kw["n_particles"]
    feedforward = str(bcfg.feedforward)
    if feedforward == "water_curve":
        if artifacts.water_curve is None:
            raise ValueError(
                "baselines.pid.feedforward=water_curve needs the fitted water curve: "
                "pass EnvArtifacts(water_curve=(alpha, beta)) (torchdh.artifacts.prepare does)"
            )
        curve = tuple(float(v) for v in artifacts.water_curve)
        names = ["kp", "ki", "kd"]
        initial = torch.zeros(1, 3)
    elif feedforward == "constant":
        curve = None
        names = ["kp", "ki", "kd", "bias"]
        initial = None
    else:
        raise ValueError(f"baselines.pid.feedforward must be 'water_curve' or 'constant', got {feedforward!r}")
    lower = [float(bcfg.bounds[n][0]) for n in names]
    upper = [float(bcfg.bounds[n][1]) for n in names]
    if initial is not None:
        initial = torch.maximum(initial, torch.tensor(lower))
    warm_curve = curve if curve is not None else resolve_baseline_curve(cfg, artifacts)
    env = _swarm_env(cfg, artifacts, bcfg, P, warm_curve)
    env.append_transform(PIDPolicy.primer())
    S = env.batch_size[0] // P

    def cost_fn(x: torch.Tensor) -> torch.Tensor:
        rows = x.float().repeat_interleave(S, 0)
        policy = _pid_policy(dict(zip(names, rows.unbind(-1))), low, high, curve, str(bcfg.measurement))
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


def fit_baseline(cfg: Any, name: str, artifacts: EnvArtifacts, progress: bool = True) -> dict[str, Any]:
    """Fit the baseline ``name``: :func:`fit_water_curve`, :func:`fit_pid`; an MPC fits nothing (its record
    holds its settings)."""
    if name not in FITTED_BASELINES and name in BASELINES:
        bcfg = baseline_config(cfg, name)
        return {"name": name, "backend": str(bcfg.backend), "settings": to_plain(bcfg), "fit_seconds": 0.0}
    if name == "water_curve":
        return fit_water_curve(cfg, artifacts, progress)
    if name == "pid":
        return fit_pid(cfg, artifacts, progress)
    raise ValueError(f"unknown baseline {name!r}; known: {BASELINES}")


def make_baseline_policy(
    cfg: Any,
    name: str,
    fit: dict[str, Any],
    artifacts: EnvArtifacts | None = None,
    seasons: tuple[list[str], list[int]] | None = None,
):
    """The fitted baseline (its fit record) as a policy, and the transforms its environment needs.

    Returns ``(policy, transforms)``: run it on ``make_env(cfg, artifacts, action_mode="absolute")``
    with every transform of the list appended (the PID's and the MPC's state primers). The MPCs
    also need the ``artifacts`` (the surrogate, the warm-up curve) and the ``seasons``
    ``(cities, seeds)`` the env runs (their weather is the planner's).
    """
    low, high = supply_temp_bounds(cfg.env)
    if name in BASELINES and name not in FITTED_BASELINES:  # an MPC
        from torchdh.baselines.mpc import make_mpc_policy
        from torchdh.envs import make_weather_pool, season_ids

        if artifacts is None or seasons is None:
            raise ValueError(f"the {name} policy needs the artifacts and the (cities, seeds) of the env it runs on")
        cities, seeds = seasons
        pool = make_weather_pool(cfg, cities, seeds)
        curve = resolve_baseline_curve(cfg, artifacts)
        policy = make_mpc_policy(
            cfg, baseline_config(cfg, name), artifacts.surrogate, pool, season_ids(cities, seeds), curve
        )
        return policy, [policy.primer()]
    if name == "water_curve":
        return WaterCurvePolicy(fit["alpha"], fit["beta"], low, high), []
    if name == "pid":
        curve = (fit["alpha"], fit["beta"]) if fit["feedforward"] == "water_curve" else None
        return _pid_policy(fit, low, high, curve, fit["measurement"]), [PIDPolicy.primer()]
    raise ValueError(f"unknown baseline {name!r}; known: {BASELINES}")
