# The MPC oracle: plans on the detailed building itself with the true weather (an upper bound: no plant-model
# mismatch, no forecast error). The gap between mpc and mpc_oracle is what the surrogate and the forecast cost.
# Compose as
#   - baseline@baselines.mpc_oracle: mpc_oracle
defaults:
  - mpc
  - _self_
name: mpc_oracle
model: physics
weather: truth
bias_correction: false      # its state is the building's own
