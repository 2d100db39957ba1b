# @package _global_
# The README's headline table, district-heat half: Table 1's sweep with the MPC (on the surrogate, perfect 24 h
# forecast) evaluated beside the water curve and the PID, on the detailed building. The heat-pump half
# (table1_extended_heat_pump) writes into the same sweep folder; then one summary fills the README:
#   python train.py -m experiment=table1_extended
#   python train.py -m experiment=table1_extended_heat_pump
#   python summarize.py outputs/sweeps/table1-extended --readme README.md
defaults:
  - table1
  - override /forecast: perfect

policies: [water_curve, pid, mpc]
evaluation:
  models: physics
hydra:
  sweep:
    dir: outputs/sweeps/table1-extended
