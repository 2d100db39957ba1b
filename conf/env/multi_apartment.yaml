# The district-heating environment over the 18-apartment building (torchdh.envs.make_env). Units: C, K, kg/s, hours.
name: multi_apartment
model: surrogate            # the model the env steps: surrogate (fast, for training) | physics (the detailed building)
batch_size: 1               # B seasons stepping together
seed: 0                     # seed of the per-episode season draws
warmup_hours: 119           # reset runs these under the water curve (the surrogate's window fills)
control_hours: 1883         # controlled steps per episode (paper: 2002 - 119); the last is `truncated`
# The supply-temperature range (from conf/substation) and the agent's action grid (the ONE place it is defined).
supply_temp_min: ${substation.supply_temp_min}
supply_temp_max: ${substation.supply_temp_max}
action_offsets: [-3.0, -2.5, -2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
mass_flow: ${oc.select:building.nominal_mass_flow,null}  # kg/s, constant (paper); null: the model's nominal flow
# Water curve of the warm-up hours and of the residual agent's Tb(To): "fitted" (the PSO curve
# the artifact stage fits and caches, torchdh.artifacts.prepare) or [alpha, beta].
water_curve: fitted
seasons:
  cities: train             # train (the 7 training cities) | test (Yuncheng) | a city | a list
  # Seed ranges (one season = city + seed; torchdh.constants): the dataset uses seeds < 1e9;
  # the training pool starts here (TRAINING_POOL_SEED_BASE) and the baseline fits reuse its
  # first seed (${env.seasons.seed_start}); evaluation starts at 2e9 (conf/evaluate.yaml).
  seed_start: 1000000000
  seeds_per_city: 8
  sampling: random          # random: a pool season drawn per reset | cycle: row b runs season b % N
  randomize: null           # domain randomisation of this pool's synthetic weather: randomize=weather (conf/randomize/)
history:
  hours: 24                 # the state holds the present and the past 24 hours (paper)
  keys: [outdoor_temp_scaled, supply_temp_scaled, hour_sin, hour_cos, indoor_temp_scaled]
# The end of the heating season (what a substation has when no heat is needed: circulation off).
# rule none: every hour of the season is heated. rule outdoor: heating ends at the midnight after the
# first `days` consecutive days whose mean outdoor temperature exceeds `threshold` C (the heating period
# of GB 50736-2012 is the days whose mean is stably <= +5 C; "stably" as the usual 5-day run; the code's
# clause is cited from memory, check it for your city, which may also end heating on a fixed date).
# The hours after the end earn no reward and leave every metric and bill (torchdh.metrics.heated_hours).
heating_end:
  rule: none
  threshold: 5.0
  days: 5
# 0: no price in the observation. N > 0: the composed tariff's price (per kWh of what the plant
# buys; its carbon factor with reward.cost=co2) of this and the next N - 1 clock hours joins each
# History frame as "price" (PriceSignal).
price_hours: 0
# agent.observe_forecast=true: every History frame also holds the forecast (conf/forecast) in a few numbers
# (envs.ForecastSummary): its outdoor temperature averaged over the leads (0, 6] and (6, 24] h, and its mean GHI.
forecast_observation:
  windows: [6, 24]          # h, ends of the lead windows (<= forecast.horizon)
  scaling:
    forecast_outdoor_temp_mean: ${env.scaling.outdoor_temp}
    forecast_ghi_mean: {loc: 0.0, scale: 300.0}   # W/m2
# Fixed physical scaling for the network, (x - loc) / scale.
scaling:
  outdoor_temp: {loc: 0.0, scale: 10.0}
  supply_temp: {loc: 35.0, scale: 10.0}
  indoor_temp: {loc: 18.0, scale: 2.0}
  return_temp: {loc: 28.0, scale: 5.0}
