"""Physical constants and the paper's fixed definitions, in one place.

Everything here is a fact of physics or of the paper's problem statement; tunable
hyperparameters live in ``conf/``.
"""

from __future__ import annotations

#: Specific heat of water, J/(kg K) (paper, appendix "Metrics computation").
WATER_CP = 4180.0
#: kg/m3, water at about 60 C (a district network's pipes: their water mass and velocity).
WATER_DENSITY = 983.0

#: Seconds in the control step (the paper's hourly step), s.
STEP_SECONDS = 3600.0

#: Hours in one simulated heating season (paper: 83 days, 2002 hours).
SEASON_HOURS = 2002
#: Surrogate input window, hours (paper: t-119 .. t). The episode's warm-up and controlled
#: hours (119 + 1883) are environment settings: conf/env (warmup_hours, control_hours).
SURROGATE_WINDOW = 120

#: Data split names; a season's or a measured segment's ``split`` label is the index here.
SPLITS = ("train", "val", "test")

#: Facade order used for every facade-resolved tensor (irradiance, windows).
FACADES = ("E", "S", "W", "N")

#: CO2 estimate (paper, appendix): g CO2 per kWh of extra electricity, primary heat per m2
#: and season (kWh/m2), and the CHP heat-to-power slope |(350-234)/(0-382)|.
CO2_G_PER_KWH_ELECTRICITY = 930.0
PRIMARY_HEAT_KWH_PER_M2 = 80.0
CHP_POWER_PER_HEAT = abs((350.0 - 234.0) / (0.0 - 382.0))

#: Weather-seed ranges (one season = city + seed), disjoint by construction: the surrogate's
#: dataset uses seeds in [0, n_series) (below TRAINING_POOL_SEED_BASE, checked), its holdout
#: seasons 8e8 + i (conf/surrogate surrogate.eval.holdout) and experiments/transfer.py 9e8 + i;
#: the environment's training pool and the baseline fits start at TRAINING_POOL_SEED_BASE
#: (conf/env seasons.seed_start); evaluation seasons start at EVALUATION_SEED_BASE
#: (conf/evaluate.yaml evaluation.seed). tests/test_config.py ties the YAML to these values.
TRAINING_POOL_SEED_BASE = 1_000_000_000
EVALUATION_SEED_BASE = 2_000_000_000


def fixed_offset_zone(utc_offset_hours: float) -> str:
    """IANA fixed-offset zone name for pandas/pvlib: ``8`` -> ``"Etc/GMT-8"`` (UTC+8), ``0`` -> ``"UTC"``.

    POSIX ``Etc/GMT`` names carry the inverted sign; only whole hours exist.
    """
    hours = int(round(float(utc_offset_hours)))
    if abs(float(utc_offset_hours) - hours) > 1e-9:
        raise ValueError(f"only whole-hour UTC offsets are supported, got {utc_offset_hours}")
    return f"Etc/GMT{-hours:+d}" if hours else "UTC"
