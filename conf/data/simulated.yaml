# Train on the simulated dataset of the building / weather / dataset groups
# (torchdh.data.load_or_build: built and cached on first use, split by season 80/10/10).
kind: simulated
