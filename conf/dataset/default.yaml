# The surrogate's training data (paper, section 2.2): simulated seasons with random commands.
n_series: 1373              # seasons (paper: 1,373)
seed: 0                     # seeds the cities, the commands and the split
weather_seed_base: 0        # season i uses weather seed weather_seed_base + i; must stay below 1e9
                            # (torchdh.constants: the env's training pool starts at 1e9, evaluation at 2e9)
cities: train               # train: the seven training cities (Yuncheng, the test city, is left out, as in
                            # the paper) | all: the eight of torchdh.weather.CITY_NAMES | test | a city | a list
split: {train: 0.8, val: 0.1, test: 0.1}
chunk_size: 128             # seasons simulated (and checkpointed) together
command:
  supply_range: ["${substation.supply_temp_min}", "${substation.supply_temp_max}"]  # C: the agent's whole action range
  curve_level: [24.0, 46.0]         # C: Ts of the random water curve at To = 0
  curve_slope: [-1.6, -0.2]         # K/K: its slope vs the (6-h smoothed) outdoor temperature
  excursion_std: 3.0                # K: slow random excursion (AR(1)) around the curve
  excursion_hours: 36.0             # h: its time constant
  step_every_hours: 72.0            # h: mean time between random set-point steps
  step_std: 4.0                     # K: size of those steps
  max_ramp: ${substation.max_ramp}  # K/h: supply temperature ramp limit of the substation
  mass_flow_factor: [0.75, 1.25]    # x building.nominal_mass_flow: constant per season, drawn uniformly
