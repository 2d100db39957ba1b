# A large district-heating network: one heat station, 120 residential blocks on four mains
# (east and west along one street, east and west along a parallel street 600 m north), generated
# from a fixed seed (torchdh.district.layout.generate_radial). Units: m, kg/s, h, degrees.
_target_: torchdh.district.DistrictNetwork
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
  design_flow_per_scale: 0.5  # kg/s per building copy, only when the caller passes no design_flow
# (model settings: the lead adds below)
