# @package _global_
# The district network (env=network): one heat station sets the supply temperature of a network of many
# buildings (network=default | large | small, conf/network) whose substations hold their design flows or
# throttle them (valves=constant | thermostatic, conf/valves). The reward's terms run over every building;
# the observation holds the weather, the plant's return temperature and flow, and a few measured buildings.
defaults:
  - multi_apartment@env
  - override /building: network
  - override /substation: heat_station
  - override /dataset: network

env:
  name: network
  model: physics            # the env steps the physics network (env.model=surrogate: the network surrogate)
  evaluation_models: physics  # train.py evaluates on the physics network (the losses and pumping are its own)
  mass_flow: null           # the plant's flow with every valve open: the network's design flow (kg/s)
  sentinels: 3              # buildings whose indoor temperature is measured and observed: the 3 farthest from
                            # the plant (the critical ones an operator watches)
  history:
    keys: [outdoor_temp_scaled, supply_temp_scaled, hour_sin, hour_cos, return_temp_scaled, plant_flow_scaled,
           sentinel_temp_scaled]
  scaling:
    supply_temp: {loc: 60.0, scale: 10.0}
    return_temp: {loc: 40.0, scale: 5.0}
    plant_flow: {loc: 0.0, scale: 100.0}   # kg/s, about the default network's design flow
    sentinel_temp: ${env.scaling.indoor_temp}

# The fits cost a season of the network each (0.3-0.4 seasons/s on one core): smaller swarms than the single
# building's 16 particles x 20 iterations x 7 cities, and the PID measures the sentinels, the buildings a plant sees.
baselines:
  water_curve:
    seasons: {cities: [Beijing, Shenyang, Xian]}
    pso: {n_particles: 8, n_iterations: 8}
  pid:
    signal: sentinel_temp   # the measured buildings (env.sentinels), not the true temperatures of all
    seasons: {cities: [Beijing, Shenyang, Xian]}
    pso: {n_particles: 8, n_iterations: 8}
