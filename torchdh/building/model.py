"""The detailed building model: a batched, exactly discretised RC network (the paper's Dymola building, s. 2.2).

A six-storey, 18-apartment block heated by a radiant floor from one substation; three thermal nodes per
apartment (``network.py``); each occupied apartment's water loop is an effectiveness emitter:

    G_w(m_i) = m_i cp (1 - exp(-UA_i / (m_i cp)))      heat to the screed: G_w (Ts - Tf_i)
    T_out,i  = Tf_i + (Ts - Tf_i) exp(-UA_i / (m_i cp))
    Tr       = sum_i m_i T_out,i / m,    Q = m cp (Ts - Tr)

with m_i = w_i m. For a given flow the network is linear time-invariant, so with inputs held over the hour
the hourly step ``x_{t+1} = Phi x_t + Gamma u_t`` is exact (the matrix exponential of the augmented system,
float64), and the hour-mean screed temperatures follow from ``int x dt = A^-1 (x_{t+1} - x_t - h B u)``.
Inputs per hour (``INPUTS``): outdoor, ground and neighbour temperatures, supply temperature, irradiance on
the E, S, W, N facades, the internal-gain profile value.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import torch
from tensordict import TensorDict

from torchdh.building.network import BOUNDARIES, FLUXES, BuildingNetwork, build_network
from torchdh.constants import STEP_SECONDS, WATER_CP

#: Order of the per-hour input vector u.
INPUTS = BOUNDARIES + ("supply",) + FLUXES
_SUPPLY = INPUTS.index("supply")
#: Weather keys the building reads (see docs/ARCHITECTURE.md).
WEATHER_KEYS = ("hour_of_day", "outdoor_temp", "facade_irradiance")


@runtime_checkable
class PhysicsModel(Protocol):
    """A model of whatever the substation supplies (a building, a district network), built by
    :func:`make_physics_model` from the ``building`` node's ``_target_``. B = rows, T or H = hours;
    C, kg/s, W; the state float64 [B, n_states]; inputs held over the hour; indoor temperatures at the
    hour's end, ``return_temp`` and ``heat_delivered`` hour means.
    """

    name: str
    #: The weather keys it reads, each [B, T, ...] (``torchdh.weather``'s names).
    weather_keys: tuple[str, ...]

    @property
    def n_rooms(self) -> int:
        """Number of indoor temperatures it reports (the controlled rooms)."""

    @property
    def n_states(self) -> int:
        """Width of its state vector."""

    @property
    def room_names(self) -> tuple[str, ...]:
        """One name per indoor temperature, in order."""

    def initial_state(self, weather: TensorDict, supply_temp: torch.Tensor, mass_flow: torch.Tensor) -> torch.Tensor:
        """The steady state [B, n_states] under the mean of these hours' inputs (weather [B, T0])."""

    def step(
        self, state: torch.Tensor, weather: TensorDict, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> tuple[torch.Tensor, TensorDict]:
        """One hour: the new state and a TensorDict [B] with ``indoor_temp`` [B, n_rooms], ``return_temp``,
        ``heat_delivered``."""

    def predict(
        self, state: torch.Tensor, weather: TensorDict, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """H hours from ``state`` (weather and supply [N, H]), differentiable in ``supply_temp``: the final
        state, ``indoor_temp`` [N, H, n_rooms] and ``return_temp`` [N, H]."""

    def simulate(self, weather: TensorDict, supply_temp: torch.Tensor, mass_flow: torch.Tensor, **kwargs: Any) -> Any:
        """A whole season (weather and supply [B, T]): a TensorDict [B, T] of ``step``'s outputs
        (``return_balance=True``: and the energy balance's relative error [B])."""


def make_physics_model(node: Mapping[str, Any]) -> PhysicsModel:
    """The physics model of config node ``node`` (``conf/building/*.yaml``): ``node._target_``'s class, built by
    its ``from_config(node)`` (default :class:`BuildingModel`)."""
    from hydra.utils import get_class

    target = str(node.get("_target_", "torchdh.building.BuildingModel"))
    try:
        cls = get_class(target)
    except Exception as err:  # hydra wraps the import error
        raise ValueError(f"building._target_={target}: cannot import it ({err})") from err
    model = cls.from_config(node)
    if not isinstance(model, PhysicsModel):
        raise TypeError(f"building._target_={target} does not implement torchdh.building.PhysicsModel")
    return model


@dataclass(frozen=True)
class Operators:
    """Discrete-time operators for one batch of mass flows (float64): x_{t+1} = phi x_t + gamma u_t; the r
    occupied apartments' hour-mean screed temperature ``mean_floor @ (x_{t+1} - x_t) + mean_floor_u @ u_t``;
    ``bypass`` [B, r] = exp(-NTU_i); ``a_inv`` and ``b`` the continuous A^-1 and B.
    """

    mass_flow: torch.Tensor
    phi: torch.Tensor
    gamma: torch.Tensor
    mean_floor: torch.Tensor
    mean_floor_u: torch.Tensor
    bypass: torch.Tensor
    a_inv: torch.Tensor
    b: torch.Tensor


class BuildingModel:
    """Batched detailed building model (a :class:`PhysicsModel`) over the RC ``network``; ``name``: the config's."""

    weather_keys = WEATHER_KEYS

    def __init__(self, network: BuildingNetwork, name: str = "building") -> None:
        self.network = network
        self.name = name
        self._occupied_idx = torch.nonzero(network.occupied).squeeze(-1)
        self._floor_idx = self._occupied_idx + 2 * network.n_apartments
        self._air_idx = self._occupied_idx
        self._empty_air_idx = torch.nonzero(~network.occupied).squeeze(-1)
        self._ops_cache: Operators | None = None

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> BuildingModel:
        """Build from a ``conf/building/*.yaml`` node."""
        return cls(build_network(cfg), name=str(cfg.get("name", "building")))

    @property
    def n_rooms(self) -> int:
        """Number of occupied apartments (the indoor temperatures to control)."""
        return int(self._occupied_idx.numel())

    @property
    def n_states(self) -> int:
        return self.network.n_states

    @property
    def room_names(self) -> tuple[str, ...]:
        return self.network.room_names

    def check_mass_flow(self, mass_flow: torch.Tensor) -> torch.Tensor:
        """Validate a substation flow [B] (kg/s) against the config's accepted range."""
        mass_flow = torch.as_tensor(mass_flow, dtype=torch.float64)
        lo, hi = self.network.mass_flow_range
        if not torch.isfinite(mass_flow).all():
            raise ValueError("mass_flow contains NaN or inf")
        if (mass_flow < lo).any() or (mass_flow > hi).any():
            raise ValueError(
                f"mass_flow must lie in the building's mass_flow_range [{lo}, {hi}] kg/s; got "
                f"min {mass_flow.min().item():.3f}, max {mass_flow.max().item():.3f} "
                "(change building.mass_flow_range or the command)"
            )
        return mass_flow

    def continuous(self, mass_flow: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Continuous-time A [B, n, n], B [B, n, nu] (1/s) and exp(-NTU) [B, r] for flows [B]."""
        net = self.network
        mass_flow = self.check_mass_flow(mass_flow)
        batch = mass_flow.shape[0]
        loop_flow = mass_flow[:, None] * net.flow_weights[self._occupied_idx][None, :]  # [B, r]
        ua = net.emitter_ua[self._occupied_idx][None, :]
        capacity_rate = loop_flow * WATER_CP
        bypass = torch.exp(-ua / capacity_rate)
        g_water = capacity_rate * (1.0 - bypass)  # [B, r] W/K

        n = net.n_states
        lap = net.laplacian.expand(batch, n, n).clone()
        lap[:, self._floor_idx, self._floor_idx] += g_water
        b = torch.zeros(batch, n, len(INPUTS), dtype=torch.float64)
        b[:, :, : len(BOUNDARIES)] = net.boundary
        b[:, self._floor_idx, _SUPPLY] = g_water
        b[:, :, _SUPPLY + 1 :] = net.flux_gain
        inv_c = (1.0 / net.capacity)[None, :, None]
        return -lap * inv_c, b * inv_c, bypass

    def operators(self, mass_flow: torch.Tensor) -> Operators:
        """Exact hourly operators for flows [B] (cached for the last flows seen)."""
        mass_flow = torch.as_tensor(mass_flow, dtype=torch.float64)
        if self._ops_cache is not None and torch.equal(self._ops_cache.mass_flow, mass_flow):
            return self._ops_cache  # already validated
        mass_flow = self.check_mass_flow(mass_flow)
        # environments usually share one flow: build each distinct flow's operators once
        unique, inverse = torch.unique(mass_flow, return_inverse=True)
        if unique.numel() < mass_flow.numel():
            ops = self._build_operators(unique)
            fields = {f: getattr(ops, f)[inverse] for f in Operators.__dataclass_fields__}
            ops = Operators(**fields)
        else:
            ops = self._build_operators(mass_flow)
        self._ops_cache = ops
        return ops

    def _build_operators(self, mass_flow: torch.Tensor) -> Operators:
        a, b, bypass = self.continuous(mass_flow)
        batch, n, nu = b.shape
        h = STEP_SECONDS
        aug = torch.zeros(batch, n + nu, n + nu, dtype=torch.float64)
        aug[:, :n, :n] = a * h
        aug[:, :n, n:] = b * h
        expm = torch.linalg.matrix_exp(aug)
        phi, gamma = expm[:, :n, :n], expm[:, :n, n:]
        a_inv = torch.linalg.inv(a)
        rows = a_inv[:, self._floor_idx, :] / h  # [B, r, n]
        return Operators(
            mass_flow.clone(), phi.contiguous(), gamma.contiguous(), rows, -(rows @ b) * h, bypass, a_inv, b
        )

    def inputs(self, weather: TensorDict, supply_temp: torch.Tensor) -> torch.Tensor:
        """Input vectors u [..., nu] (float64) from weather [...] and supply temperature [...] C."""
        missing = [k for k in WEATHER_KEYS if k not in weather.keys()]
        if missing:
            raise KeyError(f"weather is missing {missing}; the building needs {list(WEATHER_KEYS)}")
        supply_temp = torch.as_tensor(supply_temp, dtype=torch.float64)
        if not torch.isfinite(supply_temp).all():
            raise ValueError("supply_temp contains NaN or inf")
        outdoor = weather["outdoor_temp"].to(torch.float64)
        if supply_temp.shape != outdoor.shape:
            raise ValueError(f"supply_temp shape {tuple(supply_temp.shape)} != weather shape {tuple(outdoor.shape)}")
        irradiance = weather["facade_irradiance"].to(torch.float64)
        hour = weather["hour_of_day"].to(torch.long) % 24
        profile = self.network.internal_profile[hour]
        fixed = [
            torch.full_like(outdoor, t)[..., None] for t in (self.network.ground_temp, self.network.neighbour_temp)
        ]
        return torch.cat([outdoor[..., None], *fixed, supply_temp[..., None], irradiance, profile[..., None]], dim=-1)

    def steady_state(self, u: torch.Tensor, mass_flow: torch.Tensor) -> torch.Tensor:
        """Steady state x = -A^-1 B u [B, n] for constant inputs u [B, nu]."""
        ops = self.operators(mass_flow)
        return -(ops.a_inv @ (ops.b @ u.to(torch.float64)[..., None])).squeeze(-1)

    def initial_state(self, weather: TensorDict, supply_temp: torch.Tensor, mass_flow: torch.Tensor) -> torch.Tensor:
        """The steady state [B, n_states] under the mean inputs of weather [B, T0] (or [B]) and supply_temp C."""
        u = self.inputs(weather, supply_temp)
        if u.dim() == 3:
            u = u.mean(1)
        return self.steady_state(u, mass_flow)

    def _outputs(self, ops: Operators, x0: torch.Tensor, x1: torch.Tensor, u: torch.Tensor) -> dict[str, torch.Tensor]:
        """Hour outputs from start/end states [B, (T,) n] and inputs [B, (T,) nu]."""
        dx = x1 - x0
        if dx.dim() == 2:
            floor_mean = (ops.mean_floor @ dx[..., None]).squeeze(-1) + (ops.mean_floor_u @ u[..., None]).squeeze(-1)
            bypass = ops.bypass
        else:
            floor_mean = torch.einsum("brn,btn->btr", ops.mean_floor, dx) + torch.einsum(
                "brn,btn->btr", ops.mean_floor_u, u
            )
            bypass = ops.bypass[:, None, :]
        supply = u[..., _SUPPLY]
        loop_out = floor_mean + (supply[..., None] - floor_mean) * bypass
        weights = self.network.flow_weights[self._occupied_idx]
        return_temp = (loop_out * weights).sum(-1)
        flow = ops.mass_flow if dx.dim() == 2 else ops.mass_flow[:, None]
        return {
            "indoor_temp": x1[..., self._air_idx],
            "return_temp": return_temp,
            "heat_delivered": flow * WATER_CP * (supply - return_temp),
            "empty_temp": x1[..., self._empty_air_idx],
        }

    def step(
        self, state: torch.Tensor, weather: TensorDict, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> tuple[torch.Tensor, TensorDict]:
        """One hour from ``state`` [B, n_states] under weather [B], supply_temp and mass_flow [B]: the new state
        and a TensorDict [B] of ``indoor_temp`` [B, n_rooms], ``return_temp``, ``heat_delivered`` W, ``empty_temp``."""
        ops = self.operators(mass_flow)
        u = self.inputs(weather, supply_temp)
        new = (ops.phi @ state[..., None] + ops.gamma @ u[..., None]).squeeze(-1)
        out = self._outputs(ops, state, new, u)
        return new, TensorDict({k: v.to(torch.float32) for k, v in out.items()}, batch_size=state.shape[:1])

    def predict(
        self, state: torch.Tensor, weather: TensorDict, supply_temp: torch.Tensor, mass_flow: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """H hours from ``state`` [N, n_states] under ``weather`` and ``supply_temp`` [N, H] C; ``mass_flow`` [N]
        kg/s, or [1] shared by every row. The final state and float64 ``indoor_temp`` [N, H, n_rooms],
        ``return_temp`` [N, H]: H :meth:`step` s' arithmetic, differentiable in ``supply_temp``.
        """
        ops = self.operators(mass_flow)
        u = self.inputs(weather, supply_temp)  # [N, H, nu]
        shared = ops.phi.shape[0] == 1
        if shared:  # one flow: plain matrix products over all rows (and the inputs' drive in one product)
            phi_t = ops.phi[0].T
            drive = u @ ops.gamma[0].T  # [N, H, n]
        states = []
        x = state
        for k in range(u.shape[1]):
            if shared:
                x = x @ phi_t + drive[:, k]
            else:
                x = (ops.phi @ x[..., None] + ops.gamma @ u[:, k, :, None]).squeeze(-1)
            states.append(x)
        after = torch.stack(states, 1)  # [N, H, n]: the states at the hours' ends
        before = torch.cat([state.unsqueeze(1), after[:, :-1]], 1)
        out = self._outputs(ops, before, after, u)
        return x, {"indoor_temp": out["indoor_temp"], "return_temp": out["return_temp"]}

    def simulate(
        self,
        weather: TensorDict,
        supply_temp: torch.Tensor,
        mass_flow: torch.Tensor,
        *,
        initial_state: torch.Tensor | None = None,
        chunk_size: int = 128,
        return_balance: bool = False,
    ) -> TensorDict | tuple[TensorDict, TensorDict]:
        """Whole seasons (weather, supply_temp [B, T]; mass_flow [B] kg/s): a TensorDict [B, T] of ``step``'s
        outputs (float32). ``initial_state`` default: the steady state under the first day's inputs;
        ``chunk_size`` seasons per operator batch; ``return_balance``: also the energy balance (J) per season,
        ``water_heat``, ``gains``, ``stored``, ``lost``, ``rel_error`` = |water + gains - stored - lost| / water.
        """
        if weather.batch_dims != 2:
            raise ValueError(f"simulate needs weather with batch_size [B, T]; got {list(weather.batch_size)}")
        batch, hours = weather.batch_size
        mass_flow = self.check_mass_flow(torch.as_tensor(mass_flow).reshape(-1).expand(batch))
        u_all = self.inputs(weather, supply_temp)
        outs: list[dict[str, torch.Tensor]] = []
        balances: list[dict[str, torch.Tensor]] = []
        for start in range(0, batch, chunk_size):
            sl = slice(start, min(start + chunk_size, batch))
            ops = self.operators(mass_flow[sl])
            u = u_all[sl]
            if initial_state is None:
                x = self.steady_state(u[:, :24].mean(1), mass_flow[sl])
            else:
                x = initial_state[sl].to(torch.float64)
            forced = torch.einsum("bij,btj->bti", ops.gamma, u)
            states = torch.empty(u.shape[0], hours + 1, self.n_states, dtype=torch.float64)
            states[:, 0] = x
            xc = x[..., None]
            for t in range(hours):
                xc = torch.baddbmm(forced[:, t, :, None], ops.phi, xc)
                states[:, t + 1] = xc[..., 0]
            out = self._outputs(ops, states[:, :-1], states[:, 1:], u)
            outs.append({k: v.to(torch.float32) for k, v in out.items()})
            if return_balance:
                balances.append(self._balance(ops, states, u, out["heat_delivered"]))
        result = TensorDict({k: torch.cat([o[k] for o in outs]) for k in outs[0]}, batch_size=[batch, hours])
        if not return_balance:
            return result
        balance = TensorDict({k: torch.cat([b[k] for b in balances]) for k in balances[0]}, batch_size=[batch])
        return result, balance

    def _balance(
        self, ops: Operators, states: torch.Tensor, u: torch.Tensor, heat: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Season energy balance (J) of every node of the network, float64."""
        h = STEP_SECONDS
        net = self.network
        u_sum = u.sum(1)  # [B, nu] (times h: the time integral of the held inputs)
        x_first, x_last = states[:, 0], states[:, -1]
        # int x dt over the season = A^-1 (x_T - x_0 - h B sum_t u_t)
        x_int = (ops.a_inv @ (x_last - x_first - h * (ops.b @ u_sum[..., None]).squeeze(-1))[..., None]).squeeze(-1)
        nb = len(BOUNDARIES)
        bnd_int = u_sum[:, :nb] * h  # [B, 3] K s
        lost = (net.boundary.sum(1) * x_int).sum(1) - (net.boundary @ bnd_int.T).sum(0)
        gains = h * (u_sum[:, _SUPPLY + 1 :] @ net.flux_gain.T).sum(1)
        stored = ((x_last - x_first) * net.capacity).sum(1)
        water = heat.sum(1) * h
        rel = (water + gains - stored - lost).abs() / water.abs().clamp_min(1e-9)
        return {"water_heat": water, "gains": gains, "stored": stored, "lost": lost, "rel_error": rel}
