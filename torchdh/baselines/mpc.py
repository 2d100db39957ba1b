"""Model-predictive control of the supply temperature: a receding horizon over the surrogate or the building.

At every hour t (or every ``replan_every`` hours) the planner picks the supply temperatures ``u_t .. u_{t+H-1}``
(C) that maximise the env's own reward summed over the horizon (the env's :class:`~torchdh.envs.TargetReward` and
its ``reward.terms``, the same objects, so planner and env score an hour alike), within ``[supply_temp_min,
supply_temp_max]`` and the substation's ramp limit ``|u_k - u_{k-1}| <= max_ramp`` (K/h, from the supply temperature
applied last). It applies ``u_t`` and plans again an hour later, warm-started from the previous plan shifted by one
hour; with ``replan_every`` = k > 1 it applies the plan's next hours between plans (held to the range and the ramp
from what was applied), which divides the planning cost by k (the oracle on a network, whose physics plan costs
about a minute), and starts the k hours past the previous plan's end from the water curve, as the first plan. A
plan's last hours are free to fall (the delays and the rooms' mass carry the cost past the horizon): apply only
its start (``horizon`` >= 2 ``replan_every``), or give the plan a terminal value: with ``terminal_hours`` = N its
last supply temperature is held N hours past the horizon in the model and those hours are scored too (on the true
weather for the oracle, else on the horizon's last 24 h repeated), so a plan cannot buy its own hours by leaving
the next one colder rooms. Every row of the batch (the test seasons) is planned in the same tensors. Models and
solvers: :mod:`torchdh.baselines.planning`.

Prediction model (``baselines.<name>.model``):

* ``surrogate``: the LSTM surrogate, the MPC a site can run. Its state is streamed hour by hour on what was applied (the
  past hour's measured weather and supply temperature), after a warm-up that replays the env's (``env.warmup_hours``
  under the water curve). With ``bias_correction`` the last hour's measured - predicted indoor and return temperatures
  are added over the horizon (offset-free MPC).
* ``physics``: the detailed building, whose state the planner reproduces exactly (the same warm-up, the same inputs).
  With ``weather: truth``: the oracle, an upper bound no real controller reaches.

Weather over the horizon (``weather``): ``forecast`` reads the observation's ``forecast_outdoor_temp`` and
``forecast_ghi`` (``conf/forecast``; hours t+1 .. t+H-1; hour t is known, as the env observes it). The clock and the
solar angles are exact; the facade irradiances are the true ones scaled by forecast / true GHI. ``truth``: the season's
weather. Both need the season's key ``season_id``, which comes with a composed forecast.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer

from torchdh.baselines.controller import SEASONS_TYPE, Controller
from torchdh.baselines.planning import (
    GradientSolver,
    MPPISolver,
    Objective,
    PhysicsPredictor,
    PlanningWeather,
    SurrogatePredictor,
    project_plan,
)
from torchdh.envs import EnvArtifacts
from torchdh.envs.district_heating import INITIAL_STATE_HOURS
from torchdh.supply import SETPOINT_KEY, water_curve
from torchdh.utils.random import mix_keys

__all__ = ["MPC", "MPC_MODELS", "MPC_SOLVERS", "MPC_WEATHER", "MPCPolicy"]

MPC_MODELS = ("surrogate", "physics")
MPC_SOLVERS = ("gradient", "mppi")
MPC_WEATHER = ("forecast", "truth")
#: The planner's memory, carried from hour to hour in the TensorDict (``MPCPolicy.primer``).
STATE_KEYS = ("mpc_model_state", "mpc_plan", "mpc_bias", "mpc_started")
FORECAST_KEYS = ("forecast_outdoor_temp", "forecast_ghi")


class MPCPolicy(TensorDictModuleBase):
    """Receding-horizon MPC as a TorchRL policy: writes ``supply_temp_setpoint`` [B, 1] C.

    Run it on ``make_env(settings, ..., action_mode="absolute")`` with :meth:`primer` appended (it carries the planner's
    model state, plan and bias from hour to hour, and zeroes them at reset).

    Args:
        predictor: :class:`SurrogatePredictor` or :class:`PhysicsPredictor`.
        weather: the seasons the env runs (:class:`PlanningWeather`).
        reward: the env's reward transform and its terms (``torchdh.envs.reward_transforms``).
        solver: :class:`GradientSolver` or :class:`MPPISolver`.
        horizon: H, hours planned (>= 1).
        low, high, max_ramp: the supply range (C) and the ramp limit (K/h).
        warmup_hours, warmup_curve: the env's warm-up (hours, and the water curve (alpha, beta) run in it).
        bias_correction: add the last hour's measured - predicted temperatures over the horizon.
        use_forecast: plan on the observation's forecast (else on the season's true weather: the oracle).
        replan_every: hours between plans (1: every hour; at most ``horizon``).
        terminal_hours: h the plan's last hour is held past the horizon and scored (0: no terminal value).
    """

    def __init__(
        self,
        predictor: SurrogatePredictor | PhysicsPredictor,
        weather: PlanningWeather,
        reward: Any,
        solver: GradientSolver | MPPISolver,
        *,
        horizon: int,
        low: float,
        high: float,
        max_ramp: float,
        warmup_hours: int,
        warmup_curve: tuple[float, float],
        bias_correction: bool = True,
        use_forecast: bool = True,
        replan_every: int = 1,
        terminal_hours: int = 0,
    ):
        super().__init__()
        if horizon < 1:
            raise ValueError(f"the MPC horizon must be >= 1 h, got {horizon}")
        if not 1 <= replan_every <= horizon:
            raise ValueError(f"replan_every must lie in [1, horizon = {horizon}] h, got {replan_every}")
        if max_ramp <= 0:
            raise ValueError(f"max_ramp must be > 0 K/h, got {max_ramp}")
        if terminal_hours < 0:
            raise ValueError(f"terminal_hours must be >= 0 h (0: no terminal value), got {terminal_hours}")
        self.predictor, self.weather, self.solver = predictor, weather, solver
        self.reward = reward
        self.horizon = int(horizon)
        self.low, self.high, self.max_ramp = float(low), float(high), float(max_ramp)
        self.warmup_hours = int(warmup_hours)
        self.warmup_curve = (float(warmup_curve[0]), float(warmup_curve[1]))
        self.bias_correction, self.use_forecast = bool(bias_correction), bool(use_forecast)
        self.replan_every, self.terminal_hours = int(replan_every), int(terminal_hours)
        observed = ["outdoor_temp", "hour_of_day", "supply_temp", "indoor_temp", "return_temp", "season_hour"]
        self.in_keys = [*observed, "season_id", *(FORECAST_KEYS if use_forecast else ()), *STATE_KEYS]
        self.out_keys = [SETPOINT_KEY, *STATE_KEYS]
        #: seconds spent in the policy (planning, and advancing its model between plans), and the plans made
        self.plan_seconds, self.plans = 0.0, 0

    def primer(self) -> TensorDictPrimer:
        """The transform that adds the zeroed planner memory to the environment."""
        rooms = self.predictor.n_rooms
        spec = Composite(
            mpc_model_state=Unbounded(shape=(self.predictor.state_size,), dtype=self.predictor.dtype),
            mpc_plan=Unbounded(shape=(self.horizon,), dtype=torch.float32),
            mpc_bias=Unbounded(shape=(rooms + 1,), dtype=torch.float32),  # measured - predicted, last hour
            mpc_started=Unbounded(shape=(1,), dtype=torch.float32),
        )
        return TensorDictPrimer(spec, default_value=0.0, expand_specs=True)

    # ----------------------------------------------------------------------------- pieces
    def project(self, plan: torch.Tensor, previous: torch.Tensor) -> torch.Tensor:
        return project_plan(plan, previous, self.low, self.high, self.max_ramp)

    def _curve(self, outdoor_temp: torch.Tensor) -> torch.Tensor:
        return water_curve(outdoor_temp, self.warmup_curve[0], self.warmup_curve[1], self.low, self.high)

    def _warm_up(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The env's warm-up of pool ``rows`` replayed in the model: state, last indoor and return temperatures."""
        first = self.weather.hours(rows, torch.arange(INITIAL_STATE_HOURS).expand(rows.numel(), INITIAL_STATE_HOURS))
        hours = torch.arange(self.warmup_hours).expand(rows.numel(), self.warmup_hours)
        state = self.predictor.initial(first, self._curve(first["outdoor_temp"]))
        warm = self.weather.hours(rows, hours)
        indoor, back, final, _ = self.predictor.predict(
            state, self.predictor.context(warm), self._curve(warm["outdoor_temp"]).unsqueeze(1)
        )
        return final[:, 0], indoor[:, 0, -1], back[:, 0, -1]

    def _horizon_weather(self, td: TensorDictBase, rows: torch.Tensor, hour: torch.Tensor) -> dict[str, torch.Tensor]:
        """The weather the plan is made on, hours t .. t+H-1, [B, H]."""
        ahead = hour.unsqueeze(-1) + torch.arange(self.horizon)
        truth = self.weather.hours(rows, ahead)
        if not self.use_forecast or self.horizon == 1:
            return truth
        n = self.horizon - 1
        outdoor, ghi = td["forecast_outdoor_temp"], td["forecast_ghi"]
        if outdoor.shape[-1] < n:
            raise ValueError(
                f"the MPC plans {self.horizon} h but the forecast covers {outdoor.shape[-1]} h ahead: "
                f"set forecast.horizon >= {n}"
            )
        planned = dict(truth)
        planned["outdoor_temp"] = torch.cat([td["outdoor_temp"].to(torch.float32), outdoor[:, :n].float()], -1)
        true_ghi = truth["ghi"]
        forecast_ghi = torch.cat([true_ghi[:, :1], ghi[:, :n].to(true_ghi.dtype)], -1)
        ratio = torch.where(true_ghi > 0, forecast_ghi / true_ghi.clamp(min=1e-6), torch.ones_like(forecast_ghi))
        facade = truth["facade_irradiance"]
        planned.update(ghi=forecast_ghi, facade_irradiance=facade * ratio.unsqueeze(-1).to(facade.dtype))
        return planned

    def _with_held_hours(
        self, weather: Mapping[str, torch.Tensor], rows: torch.Tensor, hour: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """The horizon's weather [B, H] and that of the ``terminal_hours`` N after it, [B, H + N]: the truth for the
        oracle, else the horizon's last 24 h (all of it if shorter) repeated."""
        held = self.terminal_hours
        if not held:
            return dict(weather)
        if not self.use_forecast:
            after = self.weather.hours(rows, hour.unsqueeze(-1) + torch.arange(self.horizon, self.horizon + held))
        else:
            day = min(24, self.horizon)
            repeated = self.horizon - day + torch.arange(held) % day
            after = {k: v[:, repeated] for k, v in weather.items()}
        return {k: torch.cat([v, after[k].to(v.dtype)], 1) for k, v in weather.items()}

    def _objective(
        self,
        state: torch.Tensor,
        weather: Mapping[str, torch.Tensor],
        bias: torch.Tensor,
        hour_of_day: torch.Tensor,
        scored: torch.Tensor,
    ) -> Objective:
        """``plans [B, S, H] -> returns [B, S]``: the env's reward summed over the horizon's hours it rewards and,
        the plan's last hour held, the ``terminal_hours`` after them (``weather`` and ``scored`` [B, H + N]: not
        past the episode's or the heating season's end, whose hours the env counts 0)."""
        context = self.predictor.context(weather)
        held = self.terminal_hours
        counted = scored.unsqueeze(1)  # [B, 1, H + N]
        clock = (hour_of_day.long() + torch.arange(self.horizon + held)) % 24  # [B, H + N]: each hour's start
        start = clock.unsqueeze(1).unsqueeze(-1)  # [B, 1, H + N, 1]
        after = (start + 1) % 24  # the hour its indoor temp is read at
        bias_indoor, bias_return = bias[:, None, None, :-1], bias[:, None, None, -1]
        outdoor = weather["outdoor_temp"].unsqueeze(1).unsqueeze(-1)

        def objective(plans: torch.Tensor) -> torch.Tensor:
            if held:
                plans = torch.cat([plans, plans[..., -1:].expand(*plans.shape[:-1], held)], -1)
            indoor, back, _, flow = self.predictor.predict(state, context, plans)
            indoor = indoor + bias_indoor.to(indoor.dtype)
            back = back + bias_return.to(back.dtype)
            flow = None if flow is None else flow.unsqueeze(-1)
            hour = self.reward.hour(indoor, plans.unsqueeze(-1), back.unsqueeze(-1), outdoor, start, after, flow)
            reward = self.reward.reward(hour, torch.float64)[0].squeeze(-1)
            return torch.where(counted, reward, torch.zeros_like(reward)).sum(-1)

        return objective

    # ----------------------------------------------------------------------------- policy
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if "season_id" not in tensordict.keys() or (self.use_forecast and FORECAST_KEYS[0] not in tensordict.keys()):
            raise KeyError(
                "the MPC reads the season's key and the weather forecast from the observation: compose a forecast "
                "(forecast=perfect|low|medium|high; the oracle plans on the truth but needs the key too)"
            )
        start = time.perf_counter()
        B = tensordict.batch_size[0]
        hour = tensordict["season_hour"].reshape(B).long()
        rows = self.weather.rows(tensordict["season_id"].reshape(B))
        started = tensordict["mpc_started"].reshape(B) > 0
        state = tensordict["mpc_model_state"].clone()
        plan = tensordict["mpc_plan"].clone()
        previous = tensordict["supply_temp"].reshape(B).float()
        predicted = torch.zeros(B, self.predictor.n_rooms + 1)
        new, old = (~started).nonzero().squeeze(-1), started.nonzero().squeeze(-1)
        if new.numel():
            if bool((hour[new] != self.warmup_hours).any()):
                raise RuntimeError(
                    f"the MPC starts a season at hour {self.warmup_hours} (the env's warm-up), got hours "
                    f"{sorted(set(hour[new].tolist()))}: build it with the env's warmup_hours"
                )
            s, indoor, back = self._warm_up(rows[new])
            state[new] = s.to(state.dtype)
            predicted[new] = torch.cat([indoor, back.unsqueeze(-1)], -1).float()
        if old.numel():  # advance the model over the hour just run, on what was applied
            past = self.weather.hours(rows[old], (hour[old] - 1).unsqueeze(-1))
            indoor, back, s, _ = self.predictor.predict(
                state[old].to(self.predictor.dtype), self.predictor.context(past), previous[old].reshape(-1, 1, 1)
            )
            state[old] = s[:, 0].to(state.dtype)
            predicted[old] = torch.cat([indoor[:, 0, -1], back[:, 0, -1].unsqueeze(-1)], -1).float()
            plan[old] = torch.cat([plan[old, 1:], plan[old, -1:]], -1)  # warm start: shifted by an hour
        measured = torch.cat([tensordict["indoor_temp"], tensordict["return_temp"].reshape(B, 1)], -1).float()
        mismatch = measured - predicted  # the model's error on the hour just run (recorded either way)
        bias = mismatch if self.bias_correction else torch.zeros_like(mismatch)
        weather = self._horizon_weather(tensordict, rows, hour)
        curve = self._curve(weather["outdoor_temp"]).float()  # [B, H]: the water curve on the planning weather
        due = (hour - self.warmup_hours) % self.replan_every == 0  # [B]: rows whose plan is made this hour
        if new.numel():  # the first plan: the curve
            plan[new] = curve[new]
        if self.replan_every > 1:  # the hours past the previous plan's end start from the curve, not its last hour
            tail = slice(self.horizon - self.replan_every, None)
            plan[:, tail] = torch.where((started & due).unsqueeze(-1), curve[:, tail], plan[:, tail])
        initial = self.project(plan.to(self.predictor.dtype), previous.to(self.predictor.dtype))
        best = initial
        if bool(due.any()):
            ahead = hour.unsqueeze(-1) + torch.arange(self.horizon + self.terminal_hours)
            scored = ahead < self.weather.end_hours[rows].unsqueeze(-1)
            objective = self._objective(
                state.to(self.predictor.dtype),
                self._with_held_hours(weather, rows, hour),
                bias,
                tensordict["hour_of_day"].reshape(B, 1),
                scored,
            )
            keys = mix_keys(tensordict["season_id"].reshape(B).cpu().numpy().astype(np.uint64), hour.cpu().numpy())
            solved = self.solver.plan(objective, initial, lambda p: self.project(p, previous.to(p.dtype)), keys)
            best = torch.where(due.unsqueeze(-1), solved, initial)
            self.plans += 1
        tensordict.set(SETPOINT_KEY, best[:, :1].float())
        tensordict.set("mpc_model_state", state)
        tensordict.set("mpc_plan", best.float())
        tensordict.set("mpc_bias", mismatch)
        tensordict.set("mpc_started", torch.ones(B, 1))
        self.plan_seconds += time.perf_counter() - start
        return tensordict


def make_mpc_policy(
    cfg: Any,
    bcfg: Any,
    surrogate: Any,
    pool: TensorDictBase,
    season_ids: torch.Tensor,
    warmup_curve: tuple[float, float],
) -> MPCPolicy:
    """The MPC of config node ``bcfg`` (``conf/baseline/mpc.yaml``) for the seasons of ``pool``.

    ``surrogate``: a :class:`~torchdh.surrogate.Surrogate` or a checkpoint path (``model: surrogate``).
    """
    from torchdh.envs import EnvSettings, reward_transforms, scored_hours_end, supply_temp_bounds
    from torchdh.envs.factory import resolve_mass_flow

    model, weather, solver = str(bcfg.model), str(bcfg.weather), str(bcfg.solver)
    choices = ((model, MPC_MODELS, "model"), (weather, MPC_WEATHER, "weather"), (solver, MPC_SOLVERS, "solver"))
    for value, known, key in choices:
        if value not in known:
            raise ValueError(f"baselines.{bcfg.name}.{key} must be one of {known}, got {value!r}")
    settings = EnvSettings.from_config(cfg)
    flow = resolve_mass_flow(settings)  # env.mass_flow, or a network's design flow
    if model == "surrogate":
        if surrogate is None:
            raise ValueError(f"baselines.{bcfg.name} plans on the surrogate: prepare the artifacts with it first")
        if not hasattr(surrogate, "input_keys"):
            from torchdh.surrogate import load_surrogate

            surrogate = load_surrogate(surrogate)
        predictor: SurrogatePredictor | PhysicsPredictor = SurrogatePredictor(surrogate, flow)
    else:
        from torchdh.building import make_physics_model
        from torchdh.utils.io import to_plain

        predictor = PhysicsPredictor(make_physics_model(to_plain(cfg.building)), flow)
    if solver == "gradient":
        planner: GradientSolver | MPPISolver = GradientSolver(int(bcfg.gradient.iterations), float(bcfg.gradient.lr))
    else:
        m = bcfg.mppi
        planner = MPPISolver(int(m.samples), int(m.iterations), float(m.noise), float(m.temperature), int(m.seed))
    low, high = supply_temp_bounds(cfg.env)
    return MPCPolicy(
        predictor,
        PlanningWeather(pool, season_ids, scored_hours_end(settings, pool)),
        reward_transforms(settings),
        planner,
        horizon=int(bcfg.horizon),
        low=low,
        high=high,
        max_ramp=float(bcfg.max_ramp),
        warmup_hours=int(cfg.env.warmup_hours),
        warmup_curve=warmup_curve,
        bias_correction=bool(bcfg.bias_correction),
        use_forecast=weather == "forecast",
        replan_every=int(bcfg.replan_every),
        terminal_hours=int(bcfg.terminal_hours),
    )


class MPC(Controller):
    """Receding-horizon MPC (``conf/baseline/mpc.yaml``, ``mpc_oracle.yaml``): it plans online and fits nothing.

    Its policy reads the weather of the seasons the env runs (``seasons``), so it needs them: a site, which has no
    season to read ahead, cannot run it.
    """

    def policy(
        self,
        env: Any,
        record: Mapping[str, Any],
        *,
        cfg: Any,
        artifacts: EnvArtifacts | None = None,
        seasons: SEASONS_TYPE | None = None,
    ) -> MPCPolicy:
        from torchdh.envs import make_weather_pool, resolve_water_curve, season_ids

        if artifacts is None or seasons is None:
            raise ValueError(
                f"the {self.name} controller needs the artifacts and the (cities, seeds) of the seasons it runs: "
                "it reads their weather ahead (a supervisory controller on a site cannot run it)"
            )
        cities, seeds = seasons
        pool, curve = make_weather_pool(cfg.weather, cities, seeds), resolve_water_curve(cfg.env.water_curve, artifacts)
        policy = make_mpc_policy(cfg, self.node, artifacts.surrogate, pool, season_ids(cities, seeds), curve)
        env.append_transform(policy.primer())
        return policy
