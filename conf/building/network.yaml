# The district network as the physics model (torchdh.district.DistrictNetwork, a torchdh.building.PhysicsModel):
# the network of conf/network (network=default | large | small) with the substations' valves of conf/valves
# (valves=constant | thermostatic). Composed by env=network, which selects this option.
_target_: torchdh.district.DistrictNetwork
name: ${network.layout.name}
network: ${network}
valves: ${valves}
