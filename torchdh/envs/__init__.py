"""The district-heating environment, its backends and transforms (see docs/ARCHITECTURE.md)."""

from torchdh.envs.backends import BACKENDS, PhysicsBackend, SurrogateBackend
from torchdh.envs.district_heating import WARMUP_KEY, DistrictHeatingEnv, set_raw_specs
from torchdh.envs.factory import (
    EnvArtifacts,
    EnvSettings,
    MissingArtifactError,
    action_offsets,
    env_transforms,
    heating_end_hours,
    make_backend,
    make_env,
    make_weather_pool,
    price_by_clock_hour,
    resolve_cities,
    resolve_water_curve,
    reward_transforms,
    scored_hours_end,
    season_ids,
    supply_temp_bounds,
)
from torchdh.envs.forecast import Forecast, ForecastSummary
from torchdh.envs.transforms import (
    FixedScaling,
    History,
    HourEncoding,
    OffsetAction,
    TargetReward,
    target_schedule,
)
from torchdh.supply import SETPOINT_KEY

#: Gymnasium id of the adapter (:class:`torchdh.gym.DistrictHeatingGymEnv`).
GYM_ID = "torchdh/DistrictHeating-v0"


def register_gym() -> None:
    """Register :data:`GYM_ID` with gymnasium (done on import when gymnasium is installed)."""
    import gymnasium

    if GYM_ID not in gymnasium.registry:
        gymnasium.register(id=GYM_ID, entry_point="torchdh.gym:DistrictHeatingGymEnv")


try:  # gymnasium is an optional dependency
    register_gym()
except ImportError:  # pragma: no cover
    pass

__all__ = [
    "heating_end_hours",
    "scored_hours_end",
    "Forecast",
    "ForecastSummary",
    "price_by_clock_hour",
    "BACKENDS",
    "GYM_ID",
    "WARMUP_KEY",
    "env_transforms",
    "set_raw_specs",
    "SETPOINT_KEY",
    "DistrictHeatingEnv",
    "EnvArtifacts",
    "EnvSettings",
    "MissingArtifactError",
    "FixedScaling",
    "History",
    "HourEncoding",
    "OffsetAction",
    "PhysicsBackend",
    "SurrogateBackend",
    "TargetReward",
    "action_offsets",
    "make_backend",
    "make_env",
    "make_weather_pool",
    "register_gym",
    "resolve_water_curve",
    "resolve_cities",
    "reward_transforms",
    "season_ids",
    "supply_temp_bounds",
    "target_schedule",
]
