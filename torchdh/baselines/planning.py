"""The MPC's parts (:mod:`torchdh.baselines.mpc`): the weather it plans on, its prediction models and its solvers.

Prediction models, ``initial / context / predict`` on batches of plans [B, S, H]:

* :class:`SurrogatePredictor`: the LSTM surrogate, its state ``(h, c)`` flattened;
* :class:`PhysicsPredictor`: the physics model (the detailed building or the district network), its state ``x``.

Each returns the plant's flow over the plan where it varies (a network's thermostatic valves), so the objective
bills the heat at the flow the valves set.

Solvers, one interface ``plan(objective, initial, project, keys) -> plan [B, H]``:

* :class:`GradientSolver`: projected Adam on the supply-temperature sequence (gradients through the LSTM or the
  building's linear operators), the plan projected onto the feasible set after every step; the best plan seen is kept.
* :class:`MPPISolver`: model-predictive path integral (Williams et al. 2017): ``samples`` plans drawn around the mean
  (the mean itself among them), all rolled out as one batch [B x samples, H], weighted by
  ``softmax(return / temperature)``. (TorchRL's ``MPPIPlanner`` restarts from N(0, 1) every call and steps a stateless
  env through ``env.rollout``: ``benchmarks/bench_mpc.py`` compares the two rollouts.)
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from torchdh.building import PhysicsModel
from torchdh.utils.random import mix_keys, standard_normals
from torchdh.weather import WEATHER_KEYS

Objective = Callable[[torch.Tensor], torch.Tensor]
#: The counter-based stream of MPPI's perturbations (torchdh.utils.random).
_MPPI_STREAM = 0x4D505049


def project_plan(plan: torch.Tensor, previous: torch.Tensor, low: float, high: float, max_ramp: float) -> torch.Tensor:
    """The plan [..., H] made feasible: hour-to-hour steps (from ``previous``, C, one per leading row) clipped to
    ``+-max_ramp`` K, then the supply range ``[low, high]``.

    Clipping to the range after the cumulative sum keeps the ramp (a clip is 1-Lipschitz) and ``previous`` lies in the
    range, so the result is feasible; a feasible plan is returned as is.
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

    With ``keys`` (one uint64 per row: the policy passes its season and hour) the perturbations are counter-based draws
    (:mod:`torchdh.utils.random`), so a season's plans do not depend on which other seasons share the batch; without
    them, one generator of ``seed`` draws the whole batch.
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
    ``season_ids`` [N] (the env's ``season_id``); ``end_hours`` [N]: the first season hour the env does not reward
    (:func:`torchdh.envs.scored_hours_end`; default T, the pool's end)."""

    def __init__(self, pool: TensorDictBase, season_ids: torch.Tensor, end_hours: torch.Tensor | None = None):
        ids = torch.as_tensor(season_ids, dtype=torch.long).reshape(-1)
        if ids.shape[0] != pool.batch_size[0]:
            raise ValueError(f"need one season id per pool season ({pool.batch_size[0]}), got {ids.shape[0]}")
        if end_hours is None:
            end_hours = torch.full(ids.shape, int(pool.batch_size[1]), dtype=torch.long)
        self.end_hours = torch.as_tensor(end_hours, dtype=torch.long).reshape(-1)
        if self.end_hours.shape != ids.shape:
            raise ValueError(f"need one end hour per pool season ({ids.shape[0]}), got {tuple(self.end_hours.shape)}")
        missing = [k for k in WEATHER_KEYS if k not in pool.keys()]
        if missing:
            raise KeyError(f"the planner's weather lacks {missing}")
        self.tensors = {k: pool[k] for k in WEATHER_KEYS}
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
        """From ``state`` [B, n], ``context`` [B, H, F], plans ``supply_temp`` [B, S, H]: ``indoor_temp`` [B, S, H,
        n_rooms], ``return_temp`` [B, S, H] (C), the final states [B, S, n] and the plant's flow [B, S, H] kg/s
        (``None``: the constant ``mass_flow``)."""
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
        out = self.model.split_outputs(y)
        return out["indoor_temp"], out["return_temp"], final, out.get("plant_flow")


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
        return self.model.initial_state(self.context(weather), supply_temp, self._flow)

    def context(self, weather: Mapping[str, torch.Tensor]) -> TensorDict:
        """The model's weather keys of ``weather`` [B, H] as a TensorDict (what a PhysicsModel reads)."""
        tensors = {k: weather[k] for k in self.model.weather_keys}
        return TensorDict(tensors, batch_size=tensors["outdoor_temp"].shape[:2])

    def predict(
        self, state: torch.Tensor, context: TensorDict, supply_temp: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
        B, S, H = supply_temp.shape
        weather = context.unsqueeze(1).expand(B, S, H).reshape(B * S, H)
        x = state.unsqueeze(1).expand(B, S, state.shape[-1]).reshape(B * S, -1)
        final, out = self.model.predict(x, weather, supply_temp.reshape(B * S, H), self._flow)
        indoor = out["indoor_temp"].reshape(B, S, H, self.n_rooms)
        flow = out.get("plant_flow")  # a network's valves vary it; a building's is the constant one
        flow = None if flow is None else flow.reshape(B, S, H)
        return indoor, out["return_temp"].reshape(B, S, H), final.reshape(B, S, -1), flow
