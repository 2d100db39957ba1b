# A small network for tests: a plant, one junction, three substations on short pipes, given
# inline. Units: m (lengths, coordinates, inner diameters), W/(m K) (U of one pipe), degrees.
# A pipe's dn: <DN> takes the inner diameter and U-value of that EN 253 series-1 size
# (torchdh.district.layout.PIPE_SERIES); diameter / u_value given beside it win.
layout:
  source: inline
  name: small
  plant: plant
  substation:                 # defaults of every substation (a node's own substation: {...} wins)
    building: multi_apartment # conf/building/<name>.yaml
    scale: 1.0                # copies of that building (-)
    emitter: radiator         # radiator | floor
  nodes:                      # x, y: m, for drawing
    - {name: plant, x: 0.0, y: 0.0}
    - {name: J1, x: 60.0, y: 0.0}
    - {name: S1, x: 60.0, y: 25.0, substation: true}
    - {name: S2, x: 100.0, y: 0.0, substation: {scale: 1.5, envelope: 1.3}}
    - {name: S3, x: 60.0, y: -30.0, substation: {emitter: floor, orientation: 90.0}}
  pipes:                      # length: m trench; diameter: m inner; u_value: W/(m K) per pipe
    - {from: plant, to: J1, length: 60.0, dn: 65}
    - {from: J1, to: S1, length: 25.0, dn: 32}
    - {from: J1, to: S2, length: 40.0, diameter: 0.0419, u_value: 0.20}
    - {from: J1, to: S3, length: 30.0, dn: 32}
# The model around the layout (torchdh.district.DistrictNetwork). Units: C, Pa, h.
design:                       # the design point: sizes the radiators and the design flows
  supply_temp: 75.0           # C, Chinese radiator design 75/50 C (GB 50736-2012)
  return_temp: 50.0
  indoor_temp: 18.0           # C, design indoor temperature (GB 50736-2012 residential)
  outdoor_temp: -7.0          # C, design outdoor temperature (an assumption for the synthetic cities; GB 50736
                              # lists each city's value)
ground:                       # the pipes' ground: mean + damping * (running mean of To over `days` - mean)
  mean: 10.0                  # C, about the annual mean air temperature of northern China's cities
  damping: 0.6                # the annual wave damped to 0.6 at ~1 m burial depth (Kusuda, soil 0.05 m2/day)
  days: 30.0                  # d, memory of the running mean (the wave's lag at that depth)
substeps: 6                   # per hour: pipes and emitters step every 10 min
buffer_hours: 8.0             # h of inlet history each pipe keeps; older water (a shut valve's) is taken as the oldest kept
radiator_convective_share: 0.7  # share of a radiator's heat to the room air (the rest to the walls)
substation_pressure: 50000.0  # Pa, what a building's internal system needs across its connection
pump_efficiency: 0.6          # wire-to-water efficiency of the circulation pump (an assumption)
