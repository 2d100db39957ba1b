# The supervisory controller (torchdh.deploy.Controller). Units: C, K, seconds, periods (= control periods).
mode: shadow                  # shadow: compute and record, write nothing (a new site starts here) | live: write setpoint + heartbeat
hours: 24                     # control periods to run (a site's service would run it with a large number)
period_seconds: 3600          # one decision per period
site_dir: outputs/control/${control.site.name}   # the site's files across restarts (control.store=sqlite: its store)
progress: ${progress}
policy:
  name: agent                 # agent | a controller under baselines (water_curve, pid; the water curve is always loaded: the fallback)
  checkpoint: latest          # an agent.pt path, or latest: the newest under `search`
  search: outputs/train/${agent.name}-${reward.name}-${env.name}-seed${seed}   # train.py's default run folders
  loader: torchdh.agents:load_policy   # evaluate.py's loader protocol: loader(checkpoint, env=env, cfg=cfg)
  action_mode: null           # a custom loader's action mode (torchdh's agent files record theirs)
site:
  name: substation
  utc_offset_hours: 8         # local standard time of the site (the observation's hour of day)
  season_start: null          # ISO time of the heating season's start, e.g. 2024-11-15T00:00+08:00 (the recorded
                              # season hour; no policy reads it); null: the simulated season's, or the first period
shield:
  supply_temp_min: ${env.supply_temp_min}    # bounds, C (conf/substation)
  supply_temp_max: ${env.supply_temp_max}
  ramp_k_per_period: ${substation.max_ramp}  # K per period from the previous setpoint (null: off); no sourced value
  max_deviation: null         # K: keep the setpoint within the water curve +- this (operator acceptance; null: off)
  max_age_s: 5400             # a reading sampled longer ago (by its source timestamp), or stamped this far ahead of the controller's clock, is stale: 1.5 periods
  require_source_time: true   # a reading without a source timestamp counts as stale
  ranges:                     # physical ranges (docs/measured-data.md); outside: the reading is invalid
    outdoor_temp: [-50.0, 50.0]
    ghi: [0.0, 1400.0]
    supply_temp: [5.0, 100.0]
    return_temp: [5.0, 100.0]
    mass_flow: [0.0, 500.0]
    indoor_temp: [0.0, 40.0]
  required: [outdoor_temp, supply_temp, return_temp, mass_flow]   # an invalid one blocks the policy (water curve)
  min_valid_indoor: null      # fewer valid indoor sensors block the policy (null: 6, or all but one on a site with
                              # fewer, a network's sentinel buildings); with at least this many ...
  impute_indoor: true         # ... the invalid ones read as the valid ones' mean (recorded as indoor_imputed)
  frozen:
    signals: [outdoor_temp, return_temp, indoor_temp]   # the same value this many periods in a row: a stuck sensor
    periods: 4
  return_above_supply_k: 2.0  # return above supply + this: the return sensor is implausible (null: off)
  outdoor_hold_periods: 3     # without a valid outdoor temperature the curve uses the last valid one this long, then
                              # nothing is written and the heartbeat stops (the PLC returns to its own curve)
  comfort_floor:
    temp: 16.0                # C: an apartment below this ...
    hours: 3                  # ... for this many periods forces at least the water curve + margin (null temp: off)
    margin: 2.0               # K
  policy_timeout_ms: 1000     # a policy slower than this (or raising, or non-finite) falls back to the curve
