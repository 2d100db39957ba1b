"""The district-heating substation as a batched TorchRL environment.

``DistrictHeatingEnv`` steps B heating seasons together, one hour per step. The raw
observation at decision time t (start of hour t) is

| key | shape | unit | meaning |
|---|---|---|---|
| ``outdoor_temp`` | [B, 1] | C | To of hour t (the hour about to be controlled) |
| ``hour_of_day`` | [B, 1] | h | clock hour of t, 0..23 |
| ``supply_temp`` | [B, 1] | C | Ts applied during hour t-1 |
| ``indoor_temp`` | [B, n_rooms] | C | Tin at the end of hour t-1 (= now) |
| ``return_temp`` | [B, 1] | C | Tr, mean of hour t-1 |
| ``season_hour`` | [B, 1] | h | t, hour of the season (int64) |
| ``heated`` | [B, 1] | bool | hour t-1 lay in the heating season (only with ``heating_end_hours``) |
| ``outdoor_temp_ahead`` | [B, H] | C | true To of hours t+1 .. t+H (only with ``lookahead_hours`` = H > 0) |
| ``ghi_ahead`` | [B, H] | W/m2 | true GHI of hours t+1 .. t+H (the same; ``Forecast`` turns both into forecasts) |
| ``season_id`` | [B, 1] | int64 | the season's key (city, weather seed) that seeds forecast errors (the same) |
| ``sentinel_temp`` | [B, k] | C | ``indoor_temp`` of the k measured rooms (only with ``sentinels``) |
| ``extra_keys`` | [B, 1] each | | what else the backend reports of hour t-1 (a network: ``plant_flow``, ...) |

The action ``supply_temp_setpoint`` [B, 1] C, limited to ``max_ramp`` K from the last hour's supply
temperature and clipped to ``[supply_temp_min, supply_temp_max]``, is held over hour t. An episode is one
season: ``reset`` runs the first ``warmup_hours`` under the water curve, then ``control_hours`` steps follow,
the last one ``truncated`` (never ``terminated``). With ``heating_end_hours`` the hours from a season's heating
end on are flagged ``heated = False`` (no reward, left out of metrics and bills) and the episode keeps its length.
The reward is left at 0: :class:`~torchdh.envs.transforms.TargetReward` supplies it (:func:`torchdh.envs.make_env`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from torchdh import fastpaths
from torchdh.envs.backends import Backend
from torchdh.supply import SETPOINT_KEY, limit_setpoint, water_curve

__all__ = ["DistrictHeatingEnv", "INITIAL_STATE_HOURS", "SAMPLING", "WARMUP_KEY", "set_raw_specs"]

SAMPLING = ("random", "cycle")
#: Key of the warm-up observations in the reset TensorDict (see ``warmup_history``).
WARMUP_KEY = "warmup"
#: Hours of weather and planned supply temperature the backend's initial state averages.
INITIAL_STATE_HOURS = 24
#: The env's tensors that :meth:`DistrictHeatingEnv.to` moves: its pool tables and episode state.
_DEVICE_STATE = (
    "weather_pool", "_pool_to", "_pool_inputs", "_pool_clock", "_pool_ghi", "_ahead", "heating_end_hours",
    "season_ids", "sentinels", "mass_flow", "_water_curve", "_season", "_t", "_state", "_obs", "warmup_observations",
)  # fmt: skip


def set_raw_specs(
    env: EnvBase,
    n_rooms: int,
    supply_temp_min: float,
    supply_temp_max: float,
    n_hours: int,
    heated: bool = False,
    lookahead_hours: int = 0,
    extra_keys: Sequence[str] = (),
    sentinels: int = 0,
) -> None:
    """Give ``env`` the raw observation, setpoint, reward and done specs of the module docstring (shared with the
    deployed site env, so one transform chain fits both). ``heated``, ``lookahead_hours`` > 0, ``extra_keys``
    and ``sentinels`` > 0 add the optional keys."""
    B, f32 = env.batch_size, torch.float32
    supply = Bounded(low=supply_temp_min, high=supply_temp_max, shape=(*B, 1), dtype=f32)
    keys = dict(
        outdoor_temp=Unbounded(shape=(*B, 1), dtype=f32),
        hour_of_day=Bounded(low=0.0, high=23.0, shape=(*B, 1), dtype=f32),
        supply_temp=supply,
        indoor_temp=Unbounded(shape=(*B, n_rooms), dtype=f32),
        return_temp=Unbounded(shape=(*B, 1), dtype=f32),
        season_hour=Bounded(low=0, high=n_hours, shape=(*B, 1), dtype=torch.int64),
    )
    if heated:
        keys["heated"] = Bounded(low=0, high=1, shape=(*B, 1), dtype=torch.bool)
    if lookahead_hours:
        keys["outdoor_temp_ahead"] = Unbounded(shape=(*B, lookahead_hours), dtype=f32)
        keys["ghi_ahead"] = Unbounded(shape=(*B, lookahead_hours), dtype=f32)
        keys["season_id"] = Unbounded(shape=(*B, 1), dtype=torch.int64)
    for key in extra_keys:
        keys[key] = Unbounded(shape=(*B, 1), dtype=f32)
    if sentinels:
        keys["sentinel_temp"] = Unbounded(shape=(*B, sentinels), dtype=f32)
    env.observation_spec = Composite(keys, shape=B)
    env.action_spec = Composite({SETPOINT_KEY: supply.clone()}, shape=B)
    env.reward_spec = Unbounded(shape=(*B, 1), dtype=f32)
    flag = Bounded(low=0, high=1, shape=(*B, 1), dtype=torch.bool)
    env.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=B)


def _check_arguments(pool: TensorDictBase, warmup: int, control: int, sampling: str, low: float, high: float) -> None:
    """Refuse a pool, a season length, a sampling or a supply range (C) the env cannot run."""
    if pool.batch_dims != 2:
        raise ValueError(f"weather_pool must have batch_size [N, T], got {list(pool.batch_size)}")
    if warmup < 1:
        raise ValueError(f"warmup_hours must be >= 1 (the first observation needs an hour), got {warmup}")
    if control < 1:
        raise ValueError(f"control_hours must be >= 1, got {control}")
    if pool.batch_size[1] < warmup + control:
        raise ValueError(
            f"the weather seasons have {pool.batch_size[1]} hours, fewer than "
            f"warmup_hours + control_hours = {warmup + control}; lengthen the season or shorten env.control_hours"
        )
    if sampling not in SAMPLING:
        raise ValueError(f"sampling must be one of {SAMPLING}, got {sampling!r}")
    if not low < high:
        raise ValueError(f"need supply_temp_min < supply_temp_max, got {low}, {high}")


class DistrictHeatingEnv(EnvBase):
    """Batched hourly district-heating environment (see the module docstring for keys).

    Args:
        backend: a :class:`~torchdh.envs.backends.Backend` (``physics`` or ``surrogate``).
        weather_pool: TensorDict [N, T] of N seasons (``torchdh.weather`` keys), T >= ``warmup_hours +
            control_hours``; each reset draws one per reset row.
        batch_size: B, the seasons stepping together. mass_flow: kg/s, constant (scalar or [B]).
        supply_temp_min, supply_temp_max: bounds of the supply temperature, C.
        warmup_hours: hours under the water curve inside ``reset`` (>= 1). control_hours: steps per episode.
        water_curve: (alpha C, beta K/K) of the warm-up, or [B, 2] (one curve per row).
        sampling: ``"random"`` (a uniform draw from the pool at every reset) or ``"cycle"`` (row b always runs
            season ``b % N``).
        seed: seed of the season draws, or one seed per equal block of rows (block k draws as a ``B / K``-row
            env seeded with ``seed[k]``).
        warmup_history: the last ``warmup_history`` warm-up observations before the reset one travel in the
            reset TensorDict under :data:`WARMUP_KEY` ([B, n] raw, oldest first) for ``History``; 0: none.
        heating_end_hours: [N] season hour at which each pool season's heating ends (after the warm-up;
            :func:`torchdh.envs.heating_end_hours`); None: all heated, no ``heated`` key.
        lookahead_hours: H > 0 writes the true To and GHI of the next H hours (the last hour repeated past the
            season's end) and ``season_id``, for a ``Forecast`` transform.
        season_ids: [N] int64 key of each pool season (``season_id``; default the pool index).
        sentinels: indices of the measured rooms (``sentinel_temp``); empty: no such key.
        max_ramp: K/h, the largest change of the applied supply temperature from one hour to the next
            (:func:`~torchdh.supply.limit_setpoint`, as the deployed shield applies it); None: no limit.
    """

    batch_locked = True

    def __init__(
        self,
        backend: Backend,
        weather_pool: TensorDictBase,
        *,
        batch_size: int,
        mass_flow: float | torch.Tensor,
        supply_temp_min: float,
        supply_temp_max: float,
        warmup_hours: int,
        control_hours: int,
        water_curve: tuple[float, float] | torch.Tensor,
        sampling: str = "random",
        seed: int | Sequence[int] | None = None,
        warmup_history: int = 0,
        heating_end_hours: torch.Tensor | None = None,
        lookahead_hours: int = 0,
        season_ids: torch.Tensor | None = None,
        sentinels: Sequence[int] = (),
        max_ramp: float | None = None,
    ):
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be >= 1 seasons (env.batch_size, train.num_envs), got {batch_size}")
        super().__init__(batch_size=torch.Size([int(batch_size)]), device=torch.device("cpu"))
        _check_arguments(weather_pool, warmup_hours, control_hours, sampling, supply_temp_min, supply_temp_max)
        if max_ramp is not None and not max_ramp > 0:
            raise ValueError(f"max_ramp must be > 0 K/h or None (no ramp limit), got {max_ramp}")
        self.backend = backend
        self.n_rooms = backend.n_rooms
        self.warmup_hours, self.control_hours = int(warmup_hours), int(control_hours)
        self.n_hours = self.warmup_hours + self.control_hours
        self.supply_temp_min, self.supply_temp_max = float(supply_temp_min), float(supply_temp_max)
        self.max_ramp = None if max_ramp is None else float(max_ramp)
        self.sampling = sampling
        self.sentinels = torch.as_tensor(list(sentinels), dtype=torch.long)
        if self.sentinels.numel() and not bool(((self.sentinels >= 0) & (self.sentinels < self.n_rooms)).all()):
            raise ValueError(f"sentinels must index the backend's {self.n_rooms} rooms, got {self.sentinels.tolist()}")
        self._set_weather(weather_pool, lookahead_hours)
        self._set_seasons(seed, heating_end_hours, season_ids)
        B = self.batch_size[0]
        self.mass_flow = torch.as_tensor(mass_flow, dtype=torch.float64).reshape(-1).expand(B).clone()
        self.water_curve = water_curve
        self._season = torch.zeros(B, dtype=torch.long)
        self._t = torch.full((B,), self.n_hours, dtype=torch.long)  # "ended": step before reset fails
        self._state: TensorDictBase | None = None
        if not 0 <= int(warmup_history) < self.warmup_hours:
            raise ValueError(f"warmup_history must lie in [0, warmup_hours={self.warmup_hours}), got {warmup_history}")
        self.warmup_history = int(warmup_history)
        args = (self.n_rooms, self.supply_temp_min, self.supply_temp_max, self.n_hours, heating_end_hours is not None)
        set_raw_specs(self, *args, self.lookahead_hours, backend.extra_keys, self.sentinels.numel())
        self._obs = self.observation_spec.zero()  # placeholders: the first reset resets every row
        #: Raw observations of the warm-up hours 1..warmup_hours (the last: the reset observation), [B, warmup_hours].
        self.warmup_observations = self.observation_spec.zero().unsqueeze(1).expand(B, self.warmup_hours).clone()

    def _set_weather(self, weather_pool: TensorDictBase, lookahead_hours: int) -> None:
        """The pool's first ``n_hours``, the backend's inputs of them, and the look-ahead's tables."""
        self.weather_pool = weather_pool[:, : self.n_hours].clone()
        self._pool_to = self.weather_pool["outdoor_temp"].float()
        keys = getattr(self.backend, "weather_keys", None) or tuple(self.weather_pool.keys())
        missing = [k for k in keys if k not in self.weather_pool.keys()]
        if missing:
            raise KeyError(f"the {self.backend.name} backend reads weather keys {missing} that the weather lacks")
        #: the backend's inputs of every pool hour ([N, T, ...], its own form), indexed [season, hour]
        self._pool_inputs = self.backend.pool_inputs(self.weather_pool)
        #: outdoor temperature and clock hour of every pool hour, [N, T, 2] (what an observation reads)
        self._pool_clock = torch.stack([self._pool_to, self.weather_pool["hour_of_day"].float()], -1)
        if lookahead_hours < 0:
            raise ValueError(f"lookahead_hours must be >= 0, got {lookahead_hours}")
        self.lookahead_hours = int(lookahead_hours)
        if self.lookahead_hours:
            if "ghi" not in self.weather_pool.keys():
                raise KeyError("lookahead_hours needs the weather's 'ghi'")
            self._pool_ghi = self.weather_pool["ghi"].float()
            self._ahead = torch.arange(1, self.lookahead_hours + 1)

    def _set_seasons(
        self, seed: int | Sequence[int] | None, heating_end_hours: torch.Tensor | None, season_ids: torch.Tensor | None
    ) -> None:
        """The season draws' generators, each pool season's heating end and id."""
        B, n_pool = self.batch_size[0], self.weather_pool.batch_size[0]
        seeds = [int(s) for s in seed] if isinstance(seed, Sequence) else [0 if seed is None else int(seed)]
        if not seeds or B % len(seeds):
            raise ValueError(f"{len(seeds)} season seeds cannot split the env's {B} rows into equal blocks")
        self._rngs = [torch.Generator().manual_seed(s) for s in seeds]
        if heating_end_hours is not None:
            heating_end_hours = torch.as_tensor(heating_end_hours, dtype=torch.long).reshape(-1)
            if heating_end_hours.shape != (n_pool,):
                raise ValueError(
                    f"heating_end_hours needs one hour per pool season ({n_pool}), "
                    f"got shape {tuple(heating_end_hours.shape)}"
                )
            if bool((heating_end_hours <= self.warmup_hours).any()):
                raise ValueError("heating_end_hours must lie after the warm-up (the first controlled hour is heated)")
        #: Season hour [N] at which each pool season's heating ends (``heated`` = False from it on); None: never.
        self.heating_end_hours = heating_end_hours
        ids = torch.arange(n_pool) if season_ids is None else torch.as_tensor(season_ids, dtype=torch.long).reshape(-1)
        if ids.shape != (n_pool,):
            raise ValueError(f"season_ids needs one id per pool season ({n_pool}), got shape {tuple(ids.shape)}")
        self.season_ids = ids

    @property
    def water_curve(self) -> torch.Tensor:
        """The warm-up water curves, [B, 2] (alpha C, beta K/K)."""
        return self._water_curve

    @water_curve.setter
    def water_curve(self, curve: tuple[float, float] | torch.Tensor) -> None:
        curve = torch.as_tensor(curve, dtype=torch.float32, device=self.device)
        B = self.batch_size[0]
        if curve.shape == (2,):
            curve = curve.expand(B, 2)
        if curve.shape != (B, 2):
            raise ValueError(f"water_curve must be (alpha, beta) or [B={B}, 2], got shape {tuple(curve.shape)}")
        self._water_curve = curve.clone()

    def to(self, device: torch.device | str) -> DistrictHeatingEnv:
        """The env, its weather pool, episode state and backend on ``device`` (``TransformedEnv.to`` calls this);
        the season generators stay on the CPU (their states are checkpointed), their draws are moved."""
        device = torch.device(device)
        self.backend = self.backend.to(device)
        super().to(device)
        for name in _DEVICE_STATE:
            if getattr(self, name, None) is not None:  # _pool_ghi, _ahead: with a look-ahead
                setattr(self, name, getattr(self, name).to(device))
        return self

    def _observe(
        self, season: torch.Tensor, hour: torch.Tensor, supply: torch.Tensor, outputs: dict[str, torch.Tensor]
    ) -> dict[str, torch.Tensor]:
        """Raw observation entries at decision time ``hour`` [n] after an hour with ``supply`` [n] and the backend's
        ``outputs`` of it."""
        h = hour.clamp(max=self.n_hours - 1)  # after the last hour: repeat its weather ...
        weather = self._pool_clock[season, h]  # [n, 2]: outdoor temperature, clock hour
        obs = dict(
            outdoor_temp=weather[:, :1],
            hour_of_day=(weather[:, 1:] + (hour - h).unsqueeze(-1)) % 24,  # ... but let the clock run on
            supply_temp=supply.to(torch.float32).unsqueeze(-1),
            indoor_temp=outputs["indoor_temp"],
            return_temp=outputs["return_temp"].unsqueeze(-1),
            season_hour=hour.unsqueeze(-1),
        )
        for key in self.backend.extra_keys:
            obs[key] = outputs[key].unsqueeze(-1)
        if self.sentinels.numel():
            obs["sentinel_temp"] = outputs["indoor_temp"][:, self.sentinels]
        if self.heating_end_hours is not None:  # the hour just run (hour - 1) was heated
            obs["heated"] = (hour <= self.heating_end_hours[season]).unsqueeze(-1)
        if self.lookahead_hours:  # the truth of hours hour + 1 .. hour + H
            ahead = (hour.unsqueeze(-1) + self._ahead).clamp(max=self.n_hours - 1)
            rows = season.unsqueeze(-1)
            obs["outdoor_temp_ahead"] = self._pool_to[rows, ahead]
            obs["ghi_ahead"] = self._pool_ghi[rows, ahead]
            obs["season_id"] = self.season_ids[season].unsqueeze(-1)
        return obs

    def _curve(self, rows: torch.Tensor, outdoor_temp: torch.Tensor) -> torch.Tensor:
        curve = self._water_curve[rows]
        return water_curve(outdoor_temp, curve[:, :1], curve[:, 1:], self.supply_temp_min, self.supply_temp_max)

    @property
    def season_generators(self) -> list[torch.Generator]:
        """One season generator per block of rows (their states are part of a training checkpoint)."""
        return list(self._rngs)

    def episode_state(self) -> dict[str, Any]:
        """What a rollout paused between hours needs to go on (:meth:`load_episode_state`): each row's season,
        hour, backend state and last observation, the warm-up frames and the season generators' states."""
        return {
            "season": self._season.clone(),
            "hour": self._t.clone(),
            "state": None if self._state is None else self._state.clone(),
            "observation": self._obs.clone(),
            "warmup_observations": self.warmup_observations.clone(),
            "generators": [g.get_state() for g in self._rngs],
        }

    def load_episode_state(self, saved: Mapping[str, Any]) -> None:
        """Go on from :meth:`episode_state` (an env built with the same settings)."""
        if saved["season"].shape != self._season.shape or len(saved["generators"]) != len(self._rngs):
            raise ValueError(
                f"the saved episode has {saved['season'].shape[0]} rows and {len(saved['generators'])} season "
                f"generators, this env {self.batch_size[0]} and {len(self._rngs)}: build the env as it was saved"
            )
        self._season, self._t = saved["season"].to(self.device), saved["hour"].to(self.device)
        self._state = None if saved["state"] is None else saved["state"].to(self.device)
        self._obs = saved["observation"].to(self.device)
        self.warmup_observations = saved["warmup_observations"].to(self.device)
        for generator, state in zip(self._rngs, saved["generators"]):
            generator.set_state(state)

    def _set_seed(self, seed: int | None) -> None:
        for k, rng in enumerate(self._rngs):  # block k: seed + k
            rng.manual_seed((0 if seed is None else int(seed)) + k)

    def _draw_seasons(self, rows: torch.Tensor) -> torch.Tensor:
        n_pool = self.weather_pool.batch_size[0]
        if self.sampling == "cycle":
            return rows % n_pool
        # the generators live on the CPU (their states are checkpointed); the draws move to the env's device
        if len(self._rngs) == 1:
            return torch.randint(n_pool, (rows.numel(),), generator=self._rngs[0]).to(self.device)
        block = rows // (self.batch_size[0] // len(self._rngs))  # rows ascend: blocks are contiguous
        counts = torch.bincount(block, minlength=len(self._rngs)).tolist()
        # one draw per block of rows (K per reset, not per row)
        return torch.cat([torch.randint(n_pool, (c,), generator=g) for g, c in zip(self._rngs, counts)]).to(self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        B = self.batch_size[0]
        reset = None if tensordict is None else tensordict.get("_reset", None)
        rows = torch.arange(B, device=self.device) if reset is None else reset.reshape(B).nonzero().squeeze(-1)
        if rows.numel():
            self._warm_up(rows)
        out = self._obs.clone()
        zeros = torch.zeros(B, 1, dtype=torch.bool, device=self.device)
        out.update({"done": zeros, "terminated": zeros.clone(), "truncated": zeros.clone()})
        if n := self.warmup_history:
            out.set(WARMUP_KEY, self.warmup_observations[:, -(n + 1) : -1].clone())
        return out

    def _warm_up(self, rows: torch.Tensor) -> None:
        """Start new seasons in ``rows`` and run their warm-up hours under the water curve."""
        season = self._draw_seasons(rows)
        n, flow = rows.numel(), self.mass_flow[rows]
        first = self.weather_pool[season, :INITIAL_STATE_HOURS]
        planned = self._curve(rows, self._pool_to[season, :INITIAL_STATE_HOURS])
        state = self.backend.initial_state(first, planned, flow)
        frames = []
        for t in range(self.warmup_hours):
            supply = self._curve(rows, self._pool_to[season, t : t + 1]).squeeze(-1)
            hour = torch.full((n,), t, dtype=torch.long, device=self.device)
            state, outputs = self.backend.step(state, self._pool_inputs[season, hour], supply, flow)
            obs = self._observe(season, hour + 1, supply, outputs)
            frames.append(fastpaths.tensordict(obs, [n], self.device))
        self._season[rows] = season
        hours = self._t.clone()  # out of place: the last step's season_hour is a view of it
        hours[rows] = self.warmup_hours
        self._t = hours
        if self._state is None:
            if n != self.batch_size[0]:
                raise RuntimeError("the first reset must reset every row")
            self._state = state.clone()
        else:
            self._state[rows] = state
        self.warmup_observations[rows] = torch.stack(frames, dim=1)
        obs = self._obs.clone()  # out of place: the last step's returned observation shares its tensors
        obs[rows] = frames[-1]
        self._obs = obs

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        B = self.batch_size[0]
        if (self._t >= self.n_hours).any():
            ended = (self._t >= self.n_hours).nonzero().squeeze(-1).tolist()
            raise RuntimeError(f"rows {ended} have finished their season (or were never reset): reset them first")
        previous = self._obs["supply_temp"].reshape(B)
        supply = limit_setpoint(
            tensordict[SETPOINT_KEY].reshape(B), previous, self.supply_temp_min, self.supply_temp_max, self.max_ramp
        )
        inputs_t = self._pool_inputs[self._season, self._t]
        self._state, outputs = self.backend.step(self._state, inputs_t, supply, self.mass_flow)
        self._t = self._t + 1
        obs = self._observe(self._season, self._t, supply, outputs)
        self._obs = fastpaths.tensordict(obs, self.batch_size, self.device)
        truncated = (self._t >= self.n_hours).unsqueeze(-1)
        out = {**obs, "reward": torch.zeros(B, 1, device=self.device), "done": truncated.clone()}
        out.update(terminated=torch.zeros(B, 1, dtype=torch.bool, device=self.device), truncated=truncated)
        return fastpaths.tensordict(out, self.batch_size, self.device)

    @property
    def season_index(self) -> torch.Tensor:
        """Pool index of the season each row runs, [B]."""
        return self._season.clone()
