"""The environment's transforms, in the order :func:`torchdh.envs.make_env` composes them.

1. :class:`TargetReward`: ``reward = -sum_k weight_k x penalty_k`` over the :class:`RewardTerm` s; ``target_temp``.
2. :class:`HourEncoding` (``hour_sin``, ``hour_cos``); :class:`PriceSignal` (``price`` of the next hours).
3. :class:`FixedScaling`: ``<key>_scaled = (x - loc) / scale``.
4. :class:`History`: ``observation`` = the present and the past ``hours`` frames, flattened.
5. :class:`OffsetAction`: the agent's action -> ``supply_temp_setpoint``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, OneHot, Unbounded
from torchrl.envs import Compose, ObservationNorm, Transform

from torchdh import constants
from torchdh.envs.district_heating import WARMUP_KEY
from torchdh.supply import SETPOINT_KEY

if TYPE_CHECKING:
    from torchdh.plant import Plant

__all__ = [
    "Hour", "RewardTerm", "ComfortTerm", "CostTerm", "TargetReward", "HourEncoding", "FixedScaling", "History",
    "OffsetAction", "PriceSignal", "COMFORT_KINDS", "target_schedule",
]  # fmt: skip


def target_schedule(day_target: float, night_target: float, day_start_hour: int, day_end_hour: int) -> torch.Tensor:
    """Target indoor temperature by clock hour, [24] C: ``day_target`` for hours in
    ``[day_start_hour, day_end_hour)``, ``night_target`` otherwise."""
    if not (0 <= day_start_hour <= 24 and 0 <= day_end_hour <= 24):
        raise ValueError(f"day hours must lie in 0..24, got start={day_start_hour}, end={day_end_hour}")
    hours = torch.arange(24)
    if day_start_hour <= day_end_hour:
        day = (hours >= day_start_hour) & (hours < day_end_hour)
    else:  # a day window across midnight
        day = (hours >= day_start_hour) | (hours < day_end_hour)
    return torch.where(day, torch.tensor(float(day_target)), torch.tensor(float(night_target)))


class CallOnReset(Transform):
    """A transform of the observation that also writes the reset's (``_reset`` runs ``_call``)."""

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)


@dataclass(frozen=True)
class Hour:
    """One controlled hour as the env and an MPC's plan both know it; the tensors broadcast together."""

    indoor_temp: torch.Tensor  # [..., n_rooms] C, at the hour's end
    target_temp: torch.Tensor  # [..., 1] C, the target at the hour's end
    supply_temp: torch.Tensor  # [..., 1] C, the hour's supply
    return_temp: torch.Tensor  # [..., 1] C, the hour's mean return
    outdoor_temp: torch.Tensor  # [..., 1] C, at the hour's start
    hour_of_day: torch.Tensor  # [..., 1] clock hour at the hour's start, 0..23
    mass_flow: float | torch.Tensor  # kg/s: ``env.mass_flow``, or [..., 1] the hour's (a network's ``plant_flow``)


class RewardTerm(torch.nn.Module):
    """One term of the reward: an hour pays ``-weight * penalty(hour)``. Subclass it, implement :meth:`penalty`
    and name it in ``reward.terms`` by ``_target_`` (the env and an MPC sum the same terms). ``key``: the env
    also writes the hour's penalty [*B, 1] there."""

    key: str | None = None

    def __init__(self, weight: float = 1.0):
        super().__init__()
        self.weight = float(weight)

    def penalty(self, hour: Hour) -> torch.Tensor:
        """The hour's penalty [..., 1] in the term's own unit, differentiable in the temperatures."""
        raise NotImplementedError(f"{type(self).__name__} must implement penalty(hour)")


#: The comfort penalties of :class:`ComfortTerm` (``reward.comfort``).
COMFORT_KINDS = ("absolute", "squared")


class ComfortTerm(RewardTerm):
    """``sum_j |Tin_j - target|`` K (paper, eq. 1), or with ``kind="squared"`` ``sum_j (Tin_j - target)^2`` K^2."""

    def __init__(self, kind: str = "absolute", weight: float = 1.0):
        if kind not in COMFORT_KINDS:
            raise ValueError(f"reward.comfort must be one of {COMFORT_KINDS}, got {kind!r}")
        super().__init__(weight)
        self.kind = kind

    def penalty(self, hour: Hour) -> torch.Tensor:
        err = hour.indoor_temp - hour.target_temp
        return (err.abs() if self.kind == "absolute" else err.square()).sum(-1, keepdim=True)


class CostTerm(RewardTerm):
    """The hour's bill, written as ``cost``: ``price(clock hour) * final_power(m cp (Ts - Tr), Ts, Tr, To) * 1 h``
    (currency, or kg CO2 with carbon prices), float64. ``price_by_hour`` [24] per kWh of final energy."""

    key = "cost"

    def __init__(self, plant: Plant, price_by_hour: torch.Tensor | Sequence[float], weight: float):
        price = torch.as_tensor(price_by_hour, dtype=torch.float64)
        if price.shape != (24,) or bool((price < 0).any()):
            raise ValueError(f"price_by_hour must be 24 values >= 0, got {price.tolist()}")
        if weight < 0:
            raise ValueError(f"need reward.cost_weight >= 0, got {weight}")
        super().__init__(weight)
        self.plant = plant
        self.register_buffer("price_by_hour", price)

    def penalty(self, hour: Hour) -> torch.Tensor:
        supply, back = hour.supply_temp.double(), hour.return_temp.double()
        delivered = hour.mass_flow * constants.WATER_CP * (supply - back)
        final = self.plant.hourly(delivered, supply, back, hour.outdoor_temp.double())["final"]
        price = self.price_by_hour[hour.hour_of_day.long().clamp(0, 23)]
        return final * price * (constants.STEP_SECONDS / 3600.0 / 1000.0)


class TargetReward(Transform):
    """The reward ``r = -sum_k weight_k * penalty_k`` of the hour just run, 0 for an hour flagged ``heated =
    False``; ``target_temp`` [*B, 1], the target at the next observation's clock hour (the hour's end). An MPC's
    objective calls :meth:`hour` and :meth:`reward` on its plan."""

    def __init__(self, targets_by_hour: torch.Tensor | Sequence[float], terms: Sequence[RewardTerm], mass_flow: float):
        keys = [term.key for term in terms if term.key is not None]
        inputs = ["indoor_temp", "hour_of_day", "supply_temp", "return_temp", "outdoor_temp"]
        super().__init__(in_keys=inputs, out_keys=["reward", "target_temp", *keys])
        targets = torch.as_tensor(targets_by_hour, dtype=torch.float32)
        if targets.shape != (24,):
            raise ValueError(f"targets_by_hour must have 24 values, got shape {tuple(targets.shape)}")
        if not terms:
            raise ValueError("the reward has no terms: give reward.terms at least one (see conf/reward/constant.yaml)")
        if len(set(keys)) != len(keys):
            raise ValueError(f"two reward terms write the same key: {keys}")
        if mass_flow <= 0:
            raise ValueError(f"need a mass flow > 0 kg/s (env.mass_flow), got {mass_flow}")
        self.terms = torch.nn.ModuleList(terms)
        self.term_keys, self.mass_flow = keys, float(mass_flow)
        self.register_buffer("targets_by_hour", targets)

    def _target(self, hour_of_day: torch.Tensor) -> torch.Tensor:
        return self.targets_by_hour[hour_of_day.long().clamp(0, 23)]

    def hour(
        self, indoor_temp: torch.Tensor, supply_temp: torch.Tensor, return_temp: torch.Tensor,
        outdoor_temp: torch.Tensor, hour_of_day: torch.Tensor, end_hour_of_day: torch.Tensor,
        mass_flow: torch.Tensor | None = None,
    ) -> Hour:  # fmt: skip
        """The :class:`Hour` of these quantities (C; clock hours at the hour's start and end; the hour's flow
        [..., 1] kg/s where it varies, else ``mass_flow``)."""
        target = self._target(end_hour_of_day)
        flow = self.mass_flow if mass_flow is None else mass_flow
        return Hour(indoor_temp, target, supply_temp, return_temp, outdoor_temp, hour_of_day, flow)

    def reward(self, hour: Hour, dtype: torch.dtype = torch.float32) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The hour's reward [..., 1] (each penalty cast to ``dtype``) and the penalties of terms with a ``key``."""
        reward, recorded = None, {}
        for term in self.terms:
            penalty = term.penalty(hour).to(dtype)
            if term.key is not None:
                recorded[term.key] = penalty
            value = -term.weight * penalty
            reward = value if reward is None else reward + value
        return reward, recorded

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict.set("target_temp", self._target(next_tensordict["hour_of_day"]))
        return next_tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        temps = [next_tensordict[k] for k in ("indoor_temp", "supply_temp", "return_temp")]
        clock = (tensordict["outdoor_temp"], tensordict["hour_of_day"], next_tensordict["hour_of_day"])
        hour = self.hour(*temps, *clock, next_tensordict.get("plant_flow", None))  # a network's valves vary its flow
        next_tensordict.set("target_temp", hour.target_temp)
        reward, recorded = self.reward(hour)
        heated = next_tensordict.get("heated", None)
        for key, value in {"reward": reward, **recorded}.items():
            if heated is not None:  # after the heating season's end: no comfort to keep, nothing bought
                value = torch.where(heated, value, torch.zeros_like(value))
            next_tensordict.set(key, value)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        tensordict_reset = self._call(tensordict_reset)
        for key in self.term_keys:
            tensordict_reset.set(key, torch.zeros(*tensordict_reset.batch_size, 1, device=tensordict_reset.device))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        ref = observation_spec["hour_of_day"]
        for key in ["target_temp", *self.term_keys]:
            observation_spec[key] = Unbounded(shape=ref.shape, dtype=torch.float32, device=ref.device)
        return observation_spec


class HourEncoding(CallOnReset):
    """``hour_sin``, ``hour_cos`` = sin/cos(2 pi h / 24) of ``hour_of_day`` (no jump at midnight)."""

    def __init__(self):
        super().__init__(in_keys=["hour_of_day"], out_keys=["hour_sin", "hour_cos"])

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        angle = next_tensordict[self.in_keys[0]] * (2.0 * math.pi / 24.0)
        next_tensordict.set(self.out_keys[0], torch.sin(angle))
        next_tensordict.set(self.out_keys[1], torch.cos(angle))
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        ref = observation_spec[self.in_keys[0]]
        for key in self.out_keys:
            observation_spec[key] = Bounded(low=-1.0, high=1.0, shape=ref.shape, dtype=torch.float32, device=ref.device)
        return observation_spec


class PriceSignal(CallOnReset):
    """``price`` [*B, hours]: ``price_by_hour`` [24] (per kWh bought) of the clock hour of ``hour_of_day``, the
    hour about to be controlled, and the next ``hours - 1``."""

    def __init__(self, price_by_hour: torch.Tensor | Sequence[float], hours: int):
        super().__init__(in_keys=["hour_of_day"], out_keys=["price"])
        price = torch.as_tensor(price_by_hour, dtype=torch.float32)
        if price.shape != (24,) or not bool(torch.isfinite(price).all()):
            raise ValueError(f"price_by_hour must be 24 finite values, got {price.tolist()}")
        if not 1 <= hours <= 24:
            raise ValueError(f"env.price_hours must lie in 1..24 (0 turns the price off), got {hours}")
        self.hours = int(hours)
        self.register_buffer("price_by_hour", price)
        self.register_buffer("ahead", torch.arange(self.hours))

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        hour = next_tensordict[self.in_keys[0]].long()  # [*B, 1]
        next_tensordict.set(self.out_keys[0], self.price_by_hour[(hour + self.ahead) % 24])
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        ref, low, high = observation_spec[self.in_keys[0]], self.price_by_hour.min(), self.price_by_hour.max()
        shape = (*ref.shape[:-1], self.hours)
        spec = Bounded(float(low), float(high), shape=shape, dtype=torch.float32, device=ref.device)
        observation_spec[self.out_keys[0]] = spec
        return observation_spec


class FixedScaling(Compose):
    """``<key>_scaled = (x - loc) / scale``, one ``ObservationNorm`` per key of ``scaling`` (key ->
    ``{"loc": C, "scale": K}``): fixed constants, no statistics gathered."""

    def __init__(self, scaling: Mapping[str, Mapping[str, float]]):
        norms = []
        for key, values in scaling.items():
            loc, scale = float(values["loc"]), float(values["scale"])
            if scale <= 0:
                raise ValueError(f"scaling.{key}.scale must be > 0, got {scale}")
            loc, scale = torch.tensor(loc), torch.tensor(scale)
            norms.append(ObservationNorm(loc, scale, in_keys=[key], out_keys=[f"{key}_scaled"], standard_normal=True))
        super().__init__(*norms)


class History(Transform):
    """``observation`` [*B, (hours + 1) * F]: the present and the past ``hours`` frames (each the ``in_keys``
    concatenated), oldest first. At reset the past frames are the reset TensorDict's warm-up hours (``WARMUP_KEY``
    [*B, n], raw: consumed here and made frames by ``frame_transform``) if it has them, else the reset frame
    repeated. A step shifts the history of the input's ``observation`` (stateless)."""

    def __init__(self, in_keys: Sequence[str], hours: int = 24, frame_transform: Transform | None = None):
        if hours < 0:
            raise ValueError(f"history hours must be >= 0, got {hours}")
        super().__init__(in_keys=list(in_keys), out_keys=["observation"])
        self.hours, self.n_frames = int(hours), int(hours) + 1
        self.frame_transform = frame_transform

    def _frame(self, td: TensorDictBase) -> torch.Tensor:
        return torch.cat([td[k] for k in self.in_keys], dim=-1)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        prev = tensordict.get(self.out_keys[0], None)
        if prev is None:
            raise KeyError(
                f"History needs the current '{self.out_keys[0]}' in the TensorDict passed to step(); pass the "
                "TensorDict returned by reset()/step_mdp (env.rollout and collectors do)."
            )
        frame = self._frame(next_tensordict)
        next_tensordict.set(self.out_keys[0], torch.cat([prev[..., frame.shape[-1] :], frame], -1))
        return next_tensordict

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        # Outside a step (e.g. a replay-buffer forward): repeat the frame.
        frame = self._frame(next_tensordict)
        next_tensordict.set(self.out_keys[0], frame.repeat(*([1] * (frame.ndim - 1)), self.n_frames))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        warmup = tensordict_reset.pop(WARMUP_KEY, None)
        frame = self._frame(tensordict_reset)  # [*B, F]
        obs = frame.repeat(*([1] * (frame.ndim - 1)), self.n_frames)
        has_past = warmup is not None and self.hours > 0 and warmup.batch_dims >= 2 and warmup.shape[-1] > 0
        if frame.ndim == 2 and has_past:
            reset = tensordict.get("_reset", None) if tensordict is not None else None
            if reset is None:
                rows = torch.arange(len(frame), device=frame.device)
            else:
                rows = reset.reshape(len(frame)).nonzero().squeeze(-1)
            past = warmup[rows][:, -self.hours :].clone()
            if self.frame_transform is not None:  # its own child: _call is TorchRL's out-of-env entry
                past = self.frame_transform._call(past)
            past = self._frame(past)  # [n_rows, n, F]
            if past.shape[1] < self.hours:  # pad with the oldest available frame
                past = torch.cat([past[:, :1].expand(-1, self.hours - past.shape[1], -1), past], 1)
            obs = obs.clone()
            obs[rows] = torch.cat([past, frame[rows].unsqueeze(1)], 1).flatten(1).to(obs.dtype)
        tensordict_reset.set(self.out_keys[0], obs)
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        width = sum(observation_spec[key].shape[-1] for key in self.in_keys)
        ref = observation_spec[self.in_keys[0]]
        shape = (*ref.shape[:-1], width * self.n_frames)
        observation_spec[self.out_keys[0]] = Unbounded(shape=shape, dtype=torch.float32, device=ref.device)
        return observation_spec


class OffsetAction(Transform):
    """The agent's action: an offset ``a`` (K) from ``Ts_{t-1}`` (``mode="incremental"``) or from the water curve
    ``alpha + beta * To_t`` (``"residual"``); ``action`` is one-hot (int64) over ``offsets``, or with ``continuous``
    (DDPG, TD3) ``a`` [*B, 1] K in ``[min(offsets), max(offsets)]``. ``Ts``, clipped to ``[low, high]``, is written
    to ``supply_temp_setpoint``; the rollout keeps ``action`` unchanged."""

    MODES = ("incremental", "residual")

    def __init__(
        self, mode: str, offsets: Sequence[float], low: float, high: float,
        curve: tuple[float, float] | None = None, continuous: bool = False,
    ):  # fmt: skip
        if mode not in self.MODES:
            raise ValueError(f"action mode must be one of {self.MODES}, got {mode!r}")
        if mode == "residual" and curve is None:
            raise ValueError("mode='residual' needs the baseline water curve (alpha, beta)")
        if len(offsets) < 2:
            raise ValueError(f"need at least two action offsets, got {list(offsets)}")
        super().__init__(in_keys_inv=[SETPOINT_KEY], out_keys_inv=["action"])
        self.mode, self.continuous = mode, bool(continuous)
        self.low, self.high = float(low), float(high)
        self.register_buffer("offsets", torch.as_tensor(list(offsets), dtype=torch.float32))
        self.offset_min, self.offset_max = float(min(offsets)), float(max(offsets))
        self.alpha, self.beta = (float(v) for v in curve) if curve is not None else (math.nan, math.nan)

    @property
    def n_actions(self) -> int:
        """Size of the action: the grid's length (one-hot), 1 for a continuous offset."""
        return 1 if self.continuous else int(self.offsets.numel())

    def offset(self, action: torch.Tensor) -> torch.Tensor:
        """Offsets [*B, 1] K of an action (one-hot [*B, n], or continuous [*B, 1] K)."""
        if self.continuous:
            return action.to(self.offsets.dtype).clamp(self.offset_min, self.offset_max)
        if action.shape[-1] != self.offsets.numel() or action.dtype.is_floating_point:
            raise ValueError(
                f"a discrete action is one-hot over the {self.offsets.numel()} offsets, got {action.dtype} of "
                f"shape {tuple(action.shape)}; a continuous policy (DDPG, TD3) needs the continuous action space "
                "(its agent file says so; a custom loader passes action_space='continuous')"
            )
        return self.offsets[action.argmax(-1)].unsqueeze(-1)

    def setpoint(self, tensordict: TensorDictBase, action: torch.Tensor) -> torch.Tensor:
        """Supply temperature [*B, 1] C that ``action`` asks for in the state ``tensordict``."""
        incremental = self.mode == "incremental"
        base = tensordict["supply_temp"] if incremental else self.alpha + self.beta * tensordict["outdoor_temp"]
        return (base + self.offset(action)).clamp(self.low, self.high)

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get(self.out_keys_inv[0], None)
        if action is None:
            if self.missing_tolerance:
                return tensordict
            raise KeyError(f"OffsetAction: the policy wrote no '{self.out_keys_inv[0]}'")
        tensordict.set(self.in_keys_inv[0], self.setpoint(tensordict, action))
        return tensordict

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        action_spec = input_spec["full_action_spec"]
        ref = action_spec[self.in_keys_inv[0]]
        del action_spec[self.in_keys_inv[0]]
        shape = (*ref.shape[:-1], self.n_actions)
        if self.continuous:
            spec = Bounded(self.offset_min, self.offset_max, shape=shape, dtype=torch.float32, device=ref.device)
        else:
            spec = OneHot(self.n_actions, shape=shape, dtype=torch.int64, device=ref.device)
        action_spec[self.out_keys_inv[0]] = spec
        input_spec["full_action_spec"] = action_spec
        return input_spec
