# A large district-heating network: one heat station, 120 residential blocks on four mains
# (east and west along one street, east and west along a parallel street 600 m north), generated
# from a fixed seed (torchdh.district.layout.generate_radial). Units: m, kg/s, h, degrees.
layout:
  source: generated
  name: large
  seed: 2027                  # one seed, one network (topology, lengths, buildings)
  n_substations: 120          # residential blocks, one substation each
  trunks: 4                   # mains leaving the heat station (30 blocks each; mains up to DN 350)
  branch_size: [1, 4]         # blocks per branch line off a main (uniform, inclusive)
  building: multi_apartment   # conf/building/<name>.yaml of every block (~1,000 m2 heated per copy)
  scale: [3.0, 12.0]          # copies of that building per block (3,000-12,000 m2), uniform
  envelope: [0.8, 1.6]        # envelope conductance multiplier, uniform with age (older leakier)
  side_facing: 0.2            # share of blocks with facades turned 90 or 270 degrees (else 0)
  floor_heating: 0.0          # share on floor heating: 0, the network runs radiator temperatures and no
                              # substation mixing loop is modelled (a floor fed 75 C water overheats)
  radiator_exponent: [1.25, 1.35]  # EN 442 exponent n (-), uniform
  oversize: [1.0, 1.6]        # emitter size / design need (-), uniform
  design_delay_h: [0.6, 0.9]  # h, plug-flow delay to the farthest block at design flow, uniform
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
