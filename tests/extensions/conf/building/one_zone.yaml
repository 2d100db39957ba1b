# One heated zone behind one radiator (tests/extensions/one_zone.py). Units: J/K, W/K, m2, kg/s.
_target_: one_zone.OneZone
name: one_zone
capacity: 3.0e7             # J/K, air and internal mass of a ~100 m2 flat's building share
loss: 150.0                 # W/K, transmission and ventilation
emitter_ua: 400.0           # W/K, the radiator's UA
aperture: 2.0               # m2, effective south glazing (W of gain per W/m2 on the south facade)
substeps: 12                # explicit steps per hour (5 min; stable: dt / C x (m cp + H) << 1)
nominal_mass_flow: 0.05     # kg/s (env.mass_flow reads it)
