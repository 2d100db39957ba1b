# python evaluate.py: roll out the baselines (and any agents) on the test city's season,
# on either backend, and write results.json and results.md (Table 1's layout).
defaults:
  - building: multi_apartment  # before env: env=single_apartment overrides it
  - network: default          # the district network building=network runs (env=network selects it)
  - valves: constant          # its substations' valves: constant | thermostatic
  - substation: default       # before env: env=network overrides it (the heat station)
  - dataset: default          # before env: env=network overrides it (the network's dataset)
  - reward: constant
  - weather: synthetic
  - surrogate: lstm
  - paths: default
  - plant: district_heat      # the heat source behind the substation: district_heat | heat_pump | ground_heat_pump | gas_boiler
  - tariff: flat              # price and carbon of the final energy: flat | time_of_use | synthetic | hourly
  - forecast: none            # weather forecasts in the observation: none | perfect | low | medium | high (BOPTEST)
  - baseline@baselines.water_curve: water_curve
  - baseline@baselines.pid: pid
  - baseline@baselines.mpc: mpc             # model-predictive control on the surrogate (needs a forecast)
  - baseline@baselines.mpc_oracle: mpc_oracle  # ... on the detailed building with the true weather (upper bound)
  - env: multi_apartment      # after the baselines: an env may set what their fits cost on it (env=network)
  - optional evaluation.weather: null  # the test seasons' weather when not the fit weather: synthetic | epw
  - optional randomize: null  # domain randomisation of the training pool's weather: weather
  - _self_

policies: [water_curve, pid]  # baselines to evaluate: water_curve, pid, mpc, mpc_oracle (the energy gain is relative to water_curve)
# Agents: NAME -> {loader: "package.module:function", checkpoint: PATH, action_mode: incremental|residual,
# action_space: discrete|continuous (default discrete; a custom loader of a DDPG/TD3 policy states continuous)}.
# The loader is called as loader(checkpoint, env=env, cfg=cfg) and returns a TorchRL policy
# (a TensorDict module that writes "action" for the env it is given). Example:
#   python evaluate.py +agents.agent.loader=torchdh.agents:load_policy +agents.agent.checkpoint=runs/x/agent.pt
# Name an agent NAME_seedK (agent1_seed0, agent1_seed1, ...) and summarize.py reports its seeds as seeds of NAME.
agents: {}
evaluation:
  models: physics           # the models the policies are evaluated on: physics (the detailed building) | surrogate | both
  city: Yuncheng            # the test city (never seen in training)
  seed: 2000000000          # its season's seed; seeds >= 2e9 are reserved for evaluation
  num_seasons: 20           # test seasons seed, seed+1, ... run as one batch; metrics are their means (tables: 20)
                            # (paper: one season, num_seasons=1; per-season values in results.json)
  comfort_band: {below: 1.0, above: 1.0}   # K around the target, for the discomfort metric
  checkpoint_minutes: 10    # a baseline's rollout (the MPC on a network runs for hours) is saved this often in
                            # OUT/rollouts/NAME-BACKEND.partial.pt; rerun in the same folder to resume it. 0: never
  # The water curve's comfort-cost frontier: the fitted curve shifted in level by these K, every shift on every
  # test season in one batch; each policy's saving at equal mean indoor temperature is read off it
  # (saving_equal_comfort_*_pct in results.json). null: no frontier.
  frontier:
    shifts: [-3.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 3.0]
progress: true
figures: true               # PNG figures in the run folder (supply vs outdoor, indoor temperatures, test seasons, frontier)
