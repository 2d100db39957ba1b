"""Model-predictive control of the supply temperature: a receding horizon over the surrogate or the building.

At every hour t the planner picks the supply temperatures ``u_t .. u_{t+H-1}`` (C) that maximise
the env's own reward summed over the horizon (the env's :class:`~torchdh.envs.TargetReward` and its terms,
``reward.terms``: comfort, the bill with ``reward=comfort_cost``, any a user adds; the same objects, so planner
and env score an hour alike), within ``[supply_temp_min,
supply_temp_max]`` and the substation's ramp limit ``|u_k - u_{k-1}| <= max_ramp`` (K/h, from the
supply temperature applied last). It applies ``u_t`` and plans again an hour later, warm-started
from the previous plan shifted by one hour. Every row of the batch (the test seasons) is planned
in the same tensors.

Prediction model (``baselines.<name>.model``):

* ``surrogate``: the LSTM surrogate, the MPC a site can run (its model is fitted on data). Its
  state is streamed hour by hour on what was applied: the past hour's weather (measured) and the
  observed supply temperature, after a warm-up that replays the env's (``env.warmup_hours`` under
  the water curve). With ``bias_correction`` the difference between the measured and the
  predicted indoor and return temperatures of the last hour is added over the horizon (the
  constant-disturbance estimate of offset-free MPC). Evaluated on the physics backend, the
  plant-model mismatch is the surrogate's real error.
* ``physics``: the detailed building, whose state the planner reproduces exactly (the same warm-up,
  the same inputs). With ``weather: truth``: the oracle, an upper bound no real controller reaches.

Weather over the horizon (``weather``): ``forecast`` reads the observation's ``forecast_outdoor_temp``
and ``forecast_ghi`` (``conf/forecast``; they cover hours t+1 .. t+H-1); the hour about to be
controlled is taken as known, as the env's observation of its outdoor temperature is. The clock
and the solar angles are astronomical (exact); the facade irradiances are the true ones scaled by
forecast / true GHI (the forecast keeps the truth's beam/diffuse split). ``truth``: the season's
weather. The season's key ``season_id`` comes with a composed forecast, so both need one.

Solvers (``solver``), one interface ``plan(objective, initial, project) -> plan [B, H]``:

* ``gradient``: projected Adam on the supply-temperature sequence (gradients through the LSTM or
  the building's linear operators), the plan projected onto the feasible set after every step;
  the best plan seen is kept.
* ``mppi``: model-predictive path integral (Williams et al. 2017): ``samples`` plans drawn around
  the mean (the mean itself among them), all rolled out as one batch [B x samples, H], weighted
  by ``softmax(return / temperature)``. TorchRL's ``MPPIPlanner`` / ``CEMPlanner`` are not used:
  they restart every call from N(0, 1) in action units (no warm start), need a stateless env
  whose whole state rides in the TensorDict and an advantage module (MPPI), and step that env
  through ``env.rollout`` once per planned hour; ``benchmarks/bench_mpc.py`` measures what the
  TensorDict rollout costs per planned hour against this module's tensor rollout.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer

from torchdh.baselines.controller import SEASONS_TYPE, Controller
from torchdh.building import PhysicsModel
from torchdh.envs import EnvArtifacts
from torchdh.envs.district_heating import INITIAL_STATE_HOURS
from torchdh.supply import SETPOINT_KEY, water_curve
from torchdh.utils.random import mix_keys, standard_normals

__all__ = [
    "MPC",
    "MPC_MODELS",
    "MPC_SOLVERS",
    "MPC_WEATHER",
    "MPCPolicy",
    "GradientSolver",
    "MPPISolver",
    "PhysicsPredictor",
    "PlanningWeather",
    "SurrogatePredictor",
    "project_plan",
]

MPC_MODELS = ("surrogate", "physics")
MPC_SOLVERS = ("gradient", "mppi")
MPC_WEATHER = ("forecast", "truth")
#: The planner's memory, carried from hour to hour in the TensorDict (``MPCPolicy.primer``).
STATE_KEYS = ("mpc_model_state", "mpc_plan", "mpc_bias", "mpc_started")
FORECAST_KEYS = ("forecast_outdoor_temp", "forecast_ghi")
#: Weather keys the planner reads from the season (the union of what either model needs).
_WEATHER_KEYS = ("hour_of_day", "outdoor_temp", "ghi", "solar_altitude", "solar_azimuth", "facade_irradiance")

Objective = Callable[[torch.Tensor], torch.Tensor]
#: The counter-based stream of MPPI's perturbations (torchdh.utils.random).
_MPPI_STREAM = 0x4D505049


def project_plan(plan: torch.Tensor, previous: torch.Tensor, low: float, high: float, max_ramp: float) -> torch.Tensor:
    """The plan [..., H] made feasible: hour-to-hour steps (from ``previous``, C, one per leading row) clipped to
    ``+-max_ramp`` K, then the supply range ``[low, high]``.

    Clipping to the range after the cumulative sum keeps the ramp (a clip is 1-Lipschitz) and
    ``previous`` lies in the range, so the result is feasible; a feasible plan is returned as is.
    """
    extra = plan.dim() - 1 - previous.dim()  # previous [B] against plans [B, S, H]: one per leading row
    previous = previous.reshape(tuple(previous.shape) + (1,) * extra).expand(plan.shape[:-1]).unsqueeze(-1)
    steps = torch.diff(plan, dim=-1, prepend=previous).clamp(-max_ramp, max_ramp)
    return (previous + steps.cumsum(-1)).clamp(low, high)


class GradientSolver:
    """Projected Adam on the plan ``u`` [B, H] (C): ``iterations`` steps of ``lr`` K, warm-started."""

    def __init__(self, iterations: int, lr: float):
        if iterations < 1 or lr <= 0:
            raise ValueError(f"the gradient solver needs iterations >= 1 and lr > 0, got {iterations}, {lr}")
        self.iterations, self.lr = int(iterations), float(lr)

    def plan(
        self, objective: Objective, initial: torch.Tensor, project: Callable, keys: np.ndarray | None = None
    ) -> torch.Tensor:
        """The best plan [B, H] found; ``objective(plans [B, S, H]) -> returns [B, S]`` (higher is better),
        ``project(plans) -> feasible plans`` (``keys``: unused, no draws)."""
        best = initial.detach().clone()
        best_value = torch.full(best.shape[:1], -math.inf, dtype=torch.float64)
        with torch.enable_grad():
            u = initial.detach().clone().requires_grad_(True)
            optimizer = torch.optim.Adam([u], lr=self.lr)
            for _ in range(self.iterations):
                optimizer.zero_grad(set_to_none=True)
                value = objective(u.unsqueeze(1))[:, 0]
                with torch.no_grad():
                    better = value.detach().double() > best_value
                    best = torch.where(better.unsqueeze(-1), u.detach(), best)
                    best_value = torch.where(better, value.detach().double(), best_value)
                (-value.sum()).backward()
                optimizer.step()
                with torch.no_grad():
                    u.copy_(project(u))
        with torch.no_grad():  # the last step's plan has not been scored yet
            value = objective(u.detach().unsqueeze(1))[:, 0].double()
            return torch.where((value > best_value).unsqueeze(-1), u.detach(), best)


class MPPISolver:
    """Sampling around the mean plan: ``samples`` plans of N(0, ``noise``^2) K per hour, ``iterations`` rounds.

    With ``keys`` (one uint64 per row: the policy passes its season and hour) the perturbations are
    counter-based draws (:mod:`torchdh.utils.random`), so a season's plans do not depend on which other
    seasons share the batch; without them, one generator of ``seed`` draws the whole batch.
    """

    def __init__(self, samples: int, iterations: int, noise: float, temperature: float, seed: int = 0):
        if samples < 2 or iterations < 1 or noise <= 0 or temperature <= 0:
            raise ValueError(
                "mppi needs samples >= 2, iterations >= 1, noise > 0 and temperature > 0, got "
                f"{samples}, {iterations}, {noise}, {temperature}"
            )
        self.samples, self.iterations = int(samples), int(iterations)
        self.noise, self.temperature = float(noise), float(temperature)
        self.seed = int(seed)
        self.generator = torch.Generator().manual_seed(self.seed)

    def plan(
        self, objective: Objective, initial: torch.Tensor, project: Callable, keys: np.ndarray | None = None
    ) -> torch.Tensor:
        """The mean plan [B, H] after ``iterations`` rounds (arguments as :meth:`GradientSolver.plan`)."""
        mean = initial.detach()
        shape = (*mean.shape[:1], self.samples, mean.shape[-1])
        with torch.no_grad():
            for i in range(self.iterations):
                if keys is None:
                    noise = torch.randn(shape, generator=self.generator)
                else:
                    round_keys = mix_keys(keys ^ np.uint64(self.seed), np.full(shape[0], i))
                    draws = standard_normals(round_keys, _MPPI_STREAM, shape[1] * shape[2])
                    noise = torch.from_numpy(draws).reshape(shape).to(mean.device)
                noise[:, 0] = 0.0  # the mean itself is a candidate
                candidates = project(mean.unsqueeze(1) + self.noise * noise.to(mean.dtype))
                value = objective(candidates).double()  # [B, S]
                weights = torch.softmax((value - value.amax(1, keepdim=True)) / self.temperature, dim=1)
                mean = project((weights.unsqueeze(-1).to(candidates.dtype) * candidates).sum(1))
        return mean


class PlanningWeather:
    """The weather a planner knows of each season: ``pool`` [N, T] (``torchdh.weather`` keys), keyed by
    ``season_ids`` [N] (the env's ``season_id``); ``end_hours`` [N]: the first season hour the env does not
    reward (:func:`torchdh.envs.scored_hours_end`; default T, the pool's end)."""

    def __init__(self, pool: TensorDictBase, season_ids: torch.Tensor, end_hours: torch.Tensor | None = None):
        ids = torch.as_tensor(season_ids, dtype=torch.long).reshape(-1)
        if ids.shape[0] != pool.batch_size[0]:
            raise ValueError(f"need one season id per pool season ({pool.batch_size[0]}), got {ids.shape[0]}")
        if end_hours is None:
            end_hours = torch.full(ids.shape, int(pool.batch_size[1]), dtype=torch.long)
        self.end_hours = torch.as_tensor(end_hours, dtype=torch.long).reshape(-1)
        if self.end_hours.shape != ids.shape:
            raise ValueError(f"need one end hour per pool season ({ids.shape[0]}), got {tuple(self.end_hours.shape)}")
        missing = [k for k in _WEATHER_KEYS if k not in pool.keys()]
        if missing:
            raise KeyError(f"the planner's weather lacks {missing}")
        self.tensors = {k: pool[k] for k in _WEATHER_KEYS}
        self.n_hours = int(pool.batch_size[1])
        self._ids, self._order = torch.sort(ids)

    def rows(self, season_id: torch.Tensor) -> torch.Tensor:
        """Pool rows [B] of the seasons ``season_id`` [B] (each must be one of the pool's)."""
        season_id = season_id.reshape(-1).long().contiguous()
        pos = torch.searchsorted(self._ids, season_id).clamp(max=self._ids.numel() - 1)
        if not bool((self._ids[pos] == season_id).all()):
            raise KeyError(
                "a season the env runs is not among the planner's seasons (build both from the same cities and seeds)"
            )
        return self._order[pos]

    def hours(self, rows: torch.Tensor, hours: torch.Tensor) -> dict[str, torch.Tensor]:
        """The weather of ``hours`` [n, H] (past the season's end: its last hour) of pool ``rows`` [n]."""
        h = hours.clamp(0, self.n_hours - 1)
        r = rows.unsqueeze(-1).expand_as(h)
        return {k: v[r, h] for k, v in self.tensors.items()}


class SurrogatePredictor:
    """The LSTM surrogate as a planning model (a private copy, no parameter gradients); state ``(h, c)`` flattened."""

    dtype = torch.float32

    def __init__(self, surrogate: Any, mass_flow: float):
        self.model = copy.deepcopy(surrogate).eval().requires_grad_(False)
        self.n_rooms = int(surrogate.n_rooms)
        self.mass_flow = float(mass_flow)
        self._shape = (int(surrogate.num_layers), int(surrogate.hidden_size))
        self.state_size = 2 * self._shape[0] * self._shape[1]
        self._supply = list(surrogate.feature_names).index("supply_temp")

    def initial(self, weather: Mapping[str, torch.Tensor], supply_temp: torch.Tensor) -> torch.Tensor:
        """A fresh (zero) state [n, state_size]: the surrogate env's start of season."""
        return torch.zeros(supply_temp.shape[0], self.state_size)

    def context(self, weather: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Normalised features [n, H, F] of the weather [n, H] (the supply column is set per plan)."""
        shape = weather["outdoor_temp"].shape
        inputs = {k: weather[k] for k in self.model.input_keys if k not in ("supply_temp", "mass_flow")}
        inputs["supply_temp"] = torch.zeros(shape)
        inputs["mass_flow"] = torch.full(shape, self.mass_flow)
        return self.model.input_norm.normalize(self.model.features(inputs))

    def predict(
        self, state: torch.Tensor, context: torch.Tensor, supply_temp: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """From ``state`` [B, n], ``context`` [B, H, F], plans ``supply_temp`` [B, S, H]: ``indoor_temp``
        [B, S, H, n_rooms], ``return_temp`` [B, S, H] (C) and the final states [B, S, n]."""
        B, S, H = supply_temp.shape
        layers, hidden = self._shape
        mean, std = self.model.input_norm.mean[self._supply], self.model.input_norm.std[self._supply]
        z = context.unsqueeze(1).expand(B, S, H, context.shape[-1])
        column = ((supply_temp.to(torch.float32) - mean) / std).unsqueeze(-1)
        z = torch.cat([z[..., : self._supply], column, z[..., self._supply + 1 :]], -1).reshape(B * S, H, -1)
        hc = state.unsqueeze(1).expand(B, S, state.shape[-1]).reshape(B * S, 2, layers, hidden)
        h0, c0 = hc[:, 0].transpose(0, 1).contiguous(), hc[:, 1].transpose(0, 1).contiguous()
        y, (h, c) = self.model.forward_normalized(z, (h0, c0))
        y = self.model.output_norm.denormalize(y).reshape(B, S, H, -1)
        final = torch.stack([h.transpose(0, 1), c.transpose(0, 1)], 1).reshape(B, S, -1)
        return y[..., : self.n_rooms], y[..., self.n_rooms], final


class PhysicsPredictor:
    """The physics model as a planning model (its own :class:`~torchdh.building.PhysicsModel`); state ``x``."""

    dtype = torch.float64

    def __init__(self, model: PhysicsModel, mass_flow: float):
        self.model = model
        self.n_rooms = int(model.n_rooms)
        self.state_size = int(model.n_states)
        self._flow = torch.tensor([float(mass_flow)], dtype=torch.float64)  # one flow, broadcast over rows

    def initial(self, weather: Mapping[str, torch.Tensor], supply_temp: torch.Tensor) -> torch.Tensor:
        """The building env's start of season: the steady state under the mean of these hours' inputs."""
        return self.model.initial_state(weather, supply_temp, self._flow)

    def context(self, weather: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: weather[k] for k in self.model.weather_keys}

    def predict(
        self, state: torch.Tensor, context: Mapping[str, torch.Tensor], supply_temp: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        B, S, H = supply_temp.shape
        weather = {
            k: v.unsqueeze(1).expand(B, S, *v.shape[1:]).reshape(B * S, *v.shape[1:]) for k, v in context.items()
        }
        x = state.unsqueeze(1).expand(B, S, state.shape[-1]).reshape(B * S, -1)
        final, out = self.model.predict(x, weather, supply_temp.reshape(B * S, H), self._flow)
        indoor = out["indoor_temp"].reshape(B, S, H, self.n_rooms)
        return indoor, out["return_temp"].reshape(B, S, H), final.reshape(B, S, -1)


class MPCPolicy(TensorDictModuleBase):
    """Receding-horizon MPC as a TorchRL policy: writes ``supply_temp_setpoint`` [B, 1] C.

    Run it on ``make_env(settings, ..., action_mode="absolute")`` with :meth:`primer` appended (it
    carries the planner's model state, plan and bias from hour to hour, and zeroes them at reset).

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
    ):
        super().__init__()
        if horizon < 1:
            raise ValueError(f"the MPC horizon must be >= 1 h, got {horizon}")
        if max_ramp <= 0:
            raise ValueError(f"max_ramp must be > 0 K/h, got {max_ramp}")
        self.predictor, self.weather, self.solver = predictor, weather, solver
        self.reward = reward
        self.horizon = int(horizon)
        self.low, self.high, self.max_ramp = float(low), float(high), float(max_ramp)
        self.warmup_hours = int(warmup_hours)
        self.warmup_curve = (float(warmup_curve[0]), float(warmup_curve[1]))
        self.bias_correction, self.use_forecast = bool(bias_correction), bool(use_forecast)
        observed = [
            "outdoor_temp",
            "hour_of_day",
            "supply_temp",
            "indoor_temp",
            "return_temp",
            "season_hour",
            "season_id",
        ]
        self.in_keys = [*observed, *(FORECAST_KEYS if use_forecast else ()), *STATE_KEYS]
        self.out_keys = [SETPOINT_KEY, *STATE_KEYS]
        #: seconds spent planning, and plans made (the benchmark reads them)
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
    def _curve(self, outdoor_temp: torch.Tensor) -> torch.Tensor:
        return water_curve(outdoor_temp, self.warmup_curve[0], self.warmup_curve[1], self.low, self.high)

    def project(self, plan: torch.Tensor, previous: torch.Tensor) -> torch.Tensor:
        return project_plan(plan, previous, self.low, self.high, self.max_ramp)

    def _warm_up(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The env's warm-up of pool ``rows`` replayed in the model: state, last indoor and return temperatures."""
        first = self.weather.hours(rows, torch.arange(INITIAL_STATE_HOURS).expand(rows.numel(), INITIAL_STATE_HOURS))
        hours = torch.arange(self.warmup_hours).expand(rows.numel(), self.warmup_hours)
        state = self.predictor.initial(first, self._curve(first["outdoor_temp"]))
        warm = self.weather.hours(rows, hours)
        indoor, back, final = self.predictor.predict(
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
        forecast_ghi = torch.cat([truth["ghi"][:, :1], ghi[:, :n].to(truth["ghi"].dtype)], -1)
        ratio = torch.where(
            truth["ghi"] > 0, forecast_ghi / truth["ghi"].clamp(min=1e-6), torch.ones_like(forecast_ghi)
        )
        planned["ghi"] = forecast_ghi
        planned["facade_irradiance"] = truth["facade_irradiance"] * ratio.unsqueeze(-1).to(
            truth["facade_irradiance"].dtype
        )
        return planned

    def _objective(
        self,
        state: torch.Tensor,
        weather: Mapping[str, torch.Tensor],
        bias: torch.Tensor,
        hour_of_day: torch.Tensor,
        scored: torch.Tensor,
    ) -> Objective:
        """``plans [B, S, H] -> returns [B, S]``: the env's reward summed over the horizon's hours it rewards
        (``scored`` [B, H]: not past the episode's or the heating season's end, whose hours the env counts 0)."""
        context = self.predictor.context(weather)
        counted = scored.unsqueeze(1)  # [B, 1, H]
        clock = (hour_of_day.long() + torch.arange(self.horizon)) % 24  # [B, H]: the hour each plan hour starts
        start = clock.unsqueeze(1).unsqueeze(-1)  # [B, 1, H, 1]
        after = (start + 1) % 24  # the hour its indoor temp is read at
        bias_indoor, bias_return = bias[:, None, None, :-1], bias[:, None, None, -1]
        outdoor = weather["outdoor_temp"].unsqueeze(1).unsqueeze(-1)

        def objective(plans: torch.Tensor) -> torch.Tensor:
            indoor, back, _ = self.predictor.predict(state, context, plans)
            indoor = indoor + bias_indoor.to(indoor.dtype)
            back = back + bias_return.to(back.dtype)
            hour = self.reward.hour(indoor, plans.unsqueeze(-1), back.unsqueeze(-1), outdoor, start, after)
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
            indoor, back, s = self.predictor.predict(
                state[old].to(self.predictor.dtype), self.predictor.context(past), previous[old].reshape(-1, 1, 1)
            )
            state[old] = s[:, 0].to(state.dtype)
            predicted[old] = torch.cat([indoor[:, 0, -1], back[:, 0, -1].unsqueeze(-1)], -1).float()
            plan[old] = torch.cat([plan[old, 1:], plan[old, -1:]], -1)  # warm start: shifted by an hour
        measured = torch.cat([tensordict["indoor_temp"], tensordict["return_temp"].reshape(B, 1)], -1).float()
        mismatch = measured - predicted  # the model's error on the hour just run (recorded either way)
        bias = mismatch if self.bias_correction else torch.zeros_like(mismatch)
        weather = self._horizon_weather(tensordict, rows, hour)
        if new.numel():  # the first plan: the water curve on the planning weather
            plan[new] = self._curve(weather["outdoor_temp"][new]).float()
        scored = hour.unsqueeze(-1) + torch.arange(self.horizon) < self.weather.end_hours[rows].unsqueeze(-1)
        objective = self._objective(
            state.to(self.predictor.dtype), weather, bias, tensordict["hour_of_day"].reshape(B, 1), scored
        )
        initial = self.project(plan.to(self.predictor.dtype), previous.to(self.predictor.dtype))
        keys = mix_keys(tensordict["season_id"].reshape(B).cpu().numpy().astype(np.uint64), hour.cpu().numpy())
        best = self.solver.plan(objective, initial, lambda p: self.project(p, previous.to(p.dtype)), keys)
        tensordict.set(SETPOINT_KEY, best[:, :1].float())
        tensordict.set("mpc_model_state", state)
        tensordict.set("mpc_plan", best.float())
        tensordict.set("mpc_bias", mismatch)
        tensordict.set("mpc_started", torch.ones(B, 1))
        self.plan_seconds += time.perf_counter() - start
        self.plans += 1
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

    model, weather, solver = str(bcfg.model), str(bcfg.weather), str(bcfg.solver)
    for value, known, key in (
        (model, MPC_MODELS, "model"),
        (weather, MPC_WEATHER, "weather"),
        (solver, MPC_SOLVERS, "solver"),
    ):
        if value not in known:
            raise ValueError(f"baselines.{bcfg.name}.{key} must be one of {known}, got {value!r}")
    flow = float(cfg.env.mass_flow)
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
    settings = EnvSettings.from_config(cfg)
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
    )


class MPC(Controller):
    """Receding-horizon MPC (``conf/baseline/mpc.yaml``, ``mpc_oracle.yaml``): it plans online and fits nothing.

    Its policy reads the weather of the seasons the env runs (``seasons``), so it needs them: a site,
    which has no season to read ahead, cannot run it.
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
        pool = make_weather_pool(cfg.weather, cities, seeds)
        policy = make_mpc_policy(
            cfg,
            self.node,
            artifacts.surrogate,
            pool,
            season_ids(cities, seeds),
            resolve_water_curve(cfg.env.water_curve, artifacts),
        )
        env.append_transform(policy.primer())
        return policy
