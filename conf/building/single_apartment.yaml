# One south-facing apartment in the middle of a heated building (the paper's first
# experiment): its side, upper and lower neighbours are held at neighbour_temp.
defaults:
  - multi_apartment
  - _self_

name: single_apartment
storeys: 1
facades: [S]
empty: []
below_lowest: neighbour
above_highest: neighbour
gable_ends: false           # false: the end apartments share a party wall with a heated neighbour
nominal_mass_flow: 0.12
mass_flow_range: [0.04, 0.25]
