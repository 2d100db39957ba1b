# The heat station of a secondary network (env=network): the supply temperature it can deliver into the network.
# Radiator networks are designed at 75/50 C and run at most 85 C (GB 50736-2012); the lower bound keeps the
# circulation warm enough for domestic needs at the end of the season.
supply_temp_min: 35.0       # C
supply_temp_max: 85.0       # C
max_ramp: 6.0               # K/h, supply-temperature ramp limit of the station (an assumption: pipe stress)
limit_ramp: true            # the env holds every policy to max_ramp, as the deployed shield does; false: no ramp (the paper)
curve_box:                  # the water curves this station's range suits (the PSO's search box): steeper and
  alpha: [30.0, 90.0]       # hotter than a radiant floor's; C, Ts at To = 0 C
  beta: [-4.0, 0.0]         # K of Ts per K of To
