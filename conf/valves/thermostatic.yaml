# Each substation throttles its flow within [0, design] to hold its building's mean indoor temperature: a
# proportional valve, fully open at setpoint - band / 2 and shut at setpoint + band / 2, set once an hour.
# The plant's supply temperature then sets the losses, the return temperature and the source's efficiency.
mode: thermostatic
setpoint: 18.5              # C, where the valve is half open (a P valve holds a little off it)
band: 2.0                   # K, proportional band (thermostatic radiator valves: about 2 K)
