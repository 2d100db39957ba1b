"""The PSO-fitted baselines: the water curve and the PID as :class:`~torchdh.baselines.Controller` s.

Cost of a candidate (paper, section 2.3): ``sum_t -r_t`` over the controlled hours of the training-city seasons (mean
over seasons), ``r_t = -sum_j |Tin_j - target|``, K h. The swarm is one batched environment: B = n_particles x
n_seasons, row ``p * S + s`` runs particle p on season s (``sampling="cycle"``), and every row warms up under its own
curve.

Configs: ``conf/baseline/water_curve.yaml``, ``conf/baseline/pid.yaml``, composed as ``baselines.water_curve`` and
``baselines.pid``. The fits are pure functions of the config and the resolved artifacts they run on
(:class:`torchdh.envs.EnvArtifacts`); caching them is the artifact stage's job
(:func:`torchdh.artifacts.load_or_fit_baseline`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import TransformedEnv

from torchdh.baselines.controller import SEASONS_TYPE, Controller
from torchdh.baselines.policies import PIDPolicy, WaterCurvePolicy
from torchdh.baselines.pso import particle_swarm
from torchdh.envs import EnvArtifacts, EnvSettings, make_env, resolve_cities, resolve_water_curve, supply_temp_bounds
from torchdh.utils.io import to_plain

__all__ = ["PID", "WaterCurve", "episode_cost", "swarm_env", "swarm_fit"]


def swarm_env(
    cfg: Any, artifacts: EnvArtifacts, node: Any, rows: int, curve: torch.Tensor | tuple[float, float]
) -> TransformedEnv:
    """An absolute-action env of ``rows`` candidates x the fit seasons of ``node.seasons`` (row ``p * S + s``) on
    ``node.model``; every row warms up under ``curve`` (one, or one per candidate [rows, 2])."""
    cities = resolve_cities(node.seasons.cities)
    seeds = [int(s) for s in node.seasons.seeds]
    n_seasons = len(cities) * len(seeds) if len(seeds) != len(cities) else len(cities)
    if isinstance(curve, torch.Tensor) and curve.ndim == 2:
        curve = curve.repeat_interleave(n_seasons, 0)
    return make_env(
        EnvSettings.from_config(cfg),
        artifacts,
        backend=str(node.model),
        action_mode="absolute",
        batch_size=rows * n_seasons,
        cities=cities,
        seeds=seeds,
        sampling="cycle",
        water_curve=curve,
        history=False,
    )


def episode_cost(env: TransformedEnv, policy: Any) -> torch.Tensor:
    """``sum_t -r_t`` over one episode of every row, [B] (K h summed over rooms)."""
    with torch.no_grad():
        rollout = env.rollout(env.base_env.control_hours, policy, break_when_any_done=False, auto_reset=True)
    return -rollout["next", "reward"].sum(dim=(-2, -1)).double()


def swarm_fit(
    controller: Controller,
    env: TransformedEnv,
    names: list[str],
    policy_of: Callable[[dict[str, torch.Tensor]], Any],
    progress: bool,
    initial: torch.Tensor | None = None,
) -> tuple[dict[str, float], dict[str, Any]]:
    """PSO over the parameters ``names`` in the box ``node.bounds``, each candidate run by ``policy_of`` (parameter
    -> [rows] tensor) on ``env`` (:func:`swarm_env`); returns the best parameters and the record."""
    node, p = controller.node, controller.node.pso
    lower = [float(node.bounds[n][0]) for n in names]
    upper = [float(node.bounds[n][1]) for n in names]
    n_particles = int(p.n_particles)
    seasons = env.batch_size[0] // n_particles

    def cost_fn(x: torch.Tensor) -> torch.Tensor:
        rows = x.float().repeat_interleave(seasons, 0)  # [P*S, n]
        return episode_cost(env, policy_of(dict(zip(names, rows.unbind(-1))))).reshape(n_particles, seasons).mean(1)

    start = time.perf_counter()
    options = {k: float(p[k]) for k in ("inertia", "cognitive", "social", "max_velocity")}
    options.update(n_iterations=int(p.n_iterations), seed=int(p.seed), initial=initial, progress=progress)
    pso = particle_swarm(cost_fn, lower, upper, n_particles=n_particles, desc=f"PSO {controller.name}", **options)
    params = dict(zip(names, (float(v) for v in pso.best_position)))
    rooms, hours = env.base_env.n_rooms, env.base_env.control_hours
    record = {
        "name": controller.name,
        "cost": pso.best_cost,
        "cost_per_room_hour": pso.best_cost / (rooms * hours),
        "cost_history": pso.history,
        "mean_cost_history": pso.mean_history,
        "model": controller.model,
        "fit_seconds": time.perf_counter() - start,
        "unit": "K h per season (sum over rooms and controlled hours)",
    }
    return params, record


class WaterCurve(Controller):
    """``Ts = clip(alpha + beta To)``, (alpha, beta) fitted by PSO (``conf/baseline/water_curve.yaml``).

    Every particle warms up under its own curve, so it needs no fitted curve; on ``model: surrogate`` it needs
    ``artifacts.surrogate``.
    """

    fitted = True

    def fit(self, cfg: Any, artifacts: EnvArtifacts, progress: bool = True) -> dict[str, Any]:
        low, high = supply_temp_bounds(cfg.env)
        n_particles = int(self.node.pso.n_particles)
        env = swarm_env(cfg, artifacts, self.node, n_particles, torch.zeros(n_particles, 2))

        def policy_of(rows: dict[str, torch.Tensor]) -> WaterCurvePolicy:
            env.base_env.water_curve = torch.stack([rows["alpha"], rows["beta"]], dim=1)
            return WaterCurvePolicy(rows["alpha"], rows["beta"], low, high)

        init = self.node.get("initial", None)
        initial = None if init is None else torch.tensor([to_plain(init)])
        params, record = swarm_fit(self, env, ["alpha", "beta"], policy_of, progress, initial)
        return {**record, **params}

    def policy(
        self,
        env: TransformedEnv,
        record: Mapping[str, Any],
        *,
        cfg: Any,
        artifacts: EnvArtifacts | None = None,
        seasons: SEASONS_TYPE | None = None,
    ) -> TensorDictModuleBase:
        low, high = supply_temp_bounds(cfg.env)
        return WaterCurvePolicy(record["alpha"], record["beta"], low, high)


class DesignCurve(WaterCurve):
    """The operators' design curve ``Ts = clip(alpha + beta To)`` through two points of
    ``conf/baseline/design_curve.yaml`` (the design point and a mild-weather point, each [To C, Ts C]); fitted on
    nothing."""

    fitted = False

    def fit(self, cfg: Any, artifacts: EnvArtifacts, progress: bool = True) -> dict[str, Any]:
        (cold, hot), (mild, warm) = (tuple(float(v) for v in self.node[k]) for k in ("design_point", "mild_point"))
        if not mild > cold:
            raise ValueError(
                f"baselines.{self.name}: mild_point's To ({mild} C) must lie above design_point's ({cold} C)"
            )
        beta = (warm - hot) / (mild - cold)
        return {**super(WaterCurve, self).fit(cfg, artifacts, progress), "alpha": hot - beta * cold, "beta": beta}


def _pid_policy(
    gains: Mapping[str, Any], low: float, high: float, curve: tuple[float, float] | None, measurement: str, signal: str
) -> PIDPolicy:
    """A PID from its gains (``kp``, ``ki``, ``kd`` and, without a curve, ``bias``): scalars or one per row."""
    options = dict(low=low, high=high, curve=curve, bias=gains.get("bias"), measurement=measurement, signal=signal)
    return PIDPolicy(gains["kp"], gains["ki"], gains["kd"], **options)


class PID(Controller):
    """PID on the indoor-temperature error, gains (and the bias without feed-forward) fitted by PSO.

    With ``feedforward: water_curve`` the PID trims the fitted water curve (``artifacts.water_curve``) and the swarm
    starts with the all-zero gains (the curve itself) as one particle, so on the fit seasons the tuned PID is never
    worse than the curve. With ``feedforward: constant`` the seasons still warm up under ``env.water_curve``.
    """

    fitted = True

    def _curve(self, artifacts: EnvArtifacts) -> tuple[float, float] | None:
        feedforward = str(self.node.feedforward)
        if feedforward == "constant":
            return None
        if feedforward != "water_curve":
            raise ValueError(
                f"baselines.{self.name}.feedforward must be 'water_curve' or 'constant', got {feedforward!r}"
            )
        if artifacts.water_curve is None:
            raise ValueError(
                f"baselines.{self.name}.feedforward=water_curve needs the fitted water curve: pass "
                "EnvArtifacts(water_curve=(alpha, beta)) (torchdh.artifacts.prepare does)"
            )
        return tuple(float(v) for v in artifacts.water_curve)

    def fit_key(self, cfg: Any, artifacts: EnvArtifacts) -> dict[str, Any]:
        key = super().fit_key(cfg, artifacts)
        curve = self._curve(artifacts)  # the curve it trims, or the one its seasons warm up under
        if curve is not None:
            key["water_curve"] = list(curve)
        else:
            key["warmup_curve"] = list(resolve_water_curve(cfg.env.water_curve, artifacts))
        return key

    def fit(self, cfg: Any, artifacts: EnvArtifacts, progress: bool = True) -> dict[str, Any]:
        low, high = supply_temp_bounds(cfg.env)
        curve = self._curve(artifacts)
        names = ["kp", "ki", "kd"] if curve is not None else ["kp", "ki", "kd", "bias"]
        warm = curve if curve is not None else resolve_water_curve(cfg.env.water_curve, artifacts)
        env = swarm_env(cfg, artifacts, self.node, int(self.node.pso.n_particles), warm)
        env.append_transform(PIDPolicy.primer())
        measurement, signal = str(self.node.measurement), str(self.node.get("signal", "indoor_temp"))
        lower = torch.tensor([float(self.node.bounds[n][0]) for n in names])
        initial = torch.maximum(torch.zeros(1, 3), lower) if curve is not None else None  # the curve itself
        params, record = swarm_fit(
            self, env, names, lambda rows: _pid_policy(rows, low, high, curve, measurement, signal), progress, initial
        )
        if curve is not None:
            params.update(alpha=curve[0], beta=curve[1])
        return {
            **record,
            **params,
            "measurement": measurement,
            "signal": signal,
            "feedforward": str(self.node.feedforward),
        }

    def policy(
        self,
        env: TransformedEnv,
        record: Mapping[str, Any],
        *,
        cfg: Any,
        artifacts: EnvArtifacts | None = None,
        seasons: SEASONS_TYPE | None = None,
    ) -> TensorDictModuleBase:
        low, high = supply_temp_bounds(cfg.env)
        curve = (record["alpha"], record["beta"]) if record["feedforward"] == "water_curve" else None
        env.append_transform(PIDPolicy.primer())
        return _pid_policy(record, low, high, curve, record["measurement"], record.get("signal", "indoor_temp"))
