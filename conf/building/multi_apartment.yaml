# Six-storey building, three apartments per storey (E, S, W), 7 empty: the paper's building.
# Calibration: with these values the best linear water curve (grid search, Yuncheng, synthetic
# weather) holds the 11 apartments at 18 C with MAE ~0.79 C, std ~0.97 C (paper's curve: 0.60 /
# 0.755); season-mean apartment temperatures spread over ~2 K: the variety the paper asks for.
# Units: areas m2, U values W/(m2 K), conductances W/K, capacities J/K, flows kg/s, temps C.
_target_: torchdh.building.BuildingModel   # the physics model (torchdh.building.PhysicsModel)
name: multi_apartment
storeys: 6
facades: [E, S, W]          # apartments of one storey along the corridor; neighbours share a party wall
# (storey, facade) of the unheated apartments, storey 0 = ground floor. They keep their
# envelope and exchange heat with their neighbours; their radiator valves are closed.
empty: [[0, E], [1, W], [1, S], [2, S], [3, E], [3, S], [4, W]]
below_lowest: ground        # ground | neighbour : what lies under the lowest storey's floor
above_highest: roof         # roof | neighbour : what lies over the highest storey's ceiling
gable_ends: true            # true: end apartments have an outside gable wall; false: a party wall to neighbour_temp
ground_temp: 8.0            # unheated basement / soil under the ground floor
neighbour_temp: 18.0        # heated neighbour building parts (only where *_highest/lowest = neighbour)

floor_area: 90.0
# mass 25 MJ/K = 280 kJ/(m2 K), ISO 13790's "heavy" class; the slowest time constant is then
# ~48 h, so the paper's 120-h surrogate window sees the building's memory (38 MJ/K: ~70 h).
capacity: {air: 1.5e6, mass: 25.0e6, floor: 8.0e6}
conductance:
  air_mass: 2000.0          # air <-> envelope and internal mass
  floor_air: 800.0          # floor surface <-> room (convective + radiative)
  party_wall: 48.0          # air <-> air of the next apartment on the same storey
  slab: 110.0               # floor screed <-> ceiling mass of the apartment below (through insulation)
  ground: 36.0              # ground-floor screed <-> basement
  ventilation: 42.0         # infiltration and ventilation, 0.5 ach
u_value: {wall: 0.6, roof: 0.45, window: 2.5}
opaque_wall_area: 28.0      # facade walls of every apartment (net of windows)
gable_wall_area: 40.0       # extra outside wall of an end apartment
# Windows of an apartment facing the key, per facade (E, S, W, N), m2.
windows:
  E: {E: 10.0, S: 4.0, W: 0.0, N: 3.0}
  S: {E: 0.0, S: 14.0, W: 0.0, N: 4.0}
  W: {E: 0.0, S: 4.0, W: 10.0, N: 3.0}
solar_transmittance: 0.25   # effective g value (glass x frame x curtains and shading)
solar_split: {air: 0.1, mass: 0.5, floor: 0.4}  # sun lands on floor and walls, little on air
internal_gains: 3.8         # W per m2 of floor, times the daily profile below (occupied only)
internal_profile: [0.6, 0.6, 0.6, 0.6, 0.6, 0.6, 0.8, 1.2, 1.0, 0.8, 0.8, 0.8,
                   1.0, 0.9, 0.8, 0.8, 0.9, 1.2, 1.6, 1.6, 1.5, 1.3, 1.0, 0.7]
internal_split: {air: 0.6, mass: 0.4}

# Radiant floor loop: effectiveness emitter, UA of water-to-screed (the main calibration knob).
emitter_ua: 300.0
# Loops and valve settings sized for each apartment's design heat loss (exposed ones get more).
design_sizing: true
# Hydraulics: the substation's flow splits over the occupied loops by weights from
# lognormal valve/balancing errors, and the far (upper) storeys get less (riser losses).
hydraulic_sigma: 0.25
riser_loss: 0.2             # fractional flow deficit of the top storey vs the ground storey
nominal_mass_flow: 1.32     # substation flow, kg/s (0.12 kg/s per occupied apartment)
mass_flow_range: [0.5, 2.5] # accepted substation flows, kg/s (outside: an error)

# Seeded spread so the apartments differ like a real district: every envelope, capacity
# and emitter parameter of every apartment is multiplied by U(1 - spread, 1 + spread);
# the emitter (floor covering) and ventilation (window-opening habits) by their own spreads.
seed: 2020
spread: 0.15
emitter_spread: 0.3
ventilation_spread: 0.4
# Multiply whole parameter groups (e.g. 1.2 for a building 20 % leakier than the default):
# used to make "another building" for transfer learning.
scale: {envelope: 1.0, emitter: 1.0, capacity: 1.0}
