# The substation's operating envelope: the ONE place these limits are stated. The env's
# action range, the dataset's random commands and the PID's output range interpolate them.
supply_temp_min: 20.0       # C, lowest supply temperature the substation delivers
supply_temp_max: 50.0       # C, highest (radiant floor: paper, section 2.1)
max_ramp: 4.0               # K/h, supply-temperature ramp limit of the substation (dataset commands)
limit_ramp: true            # the env holds every policy to max_ramp, as the deployed shield does; false: no ramp (the paper)
curve_box:                  # the water curves this substation's range suits (the PSO's search box)
  alpha: [20.0, 60.0]       # C, Ts at To = 0 C
  beta: [-2.0, 0.5]         # K of Ts per K of To
