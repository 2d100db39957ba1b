"""The physics models the substation supplies: the detailed building (the paper's Dymola building, section 2.2).

Each implements :class:`PhysicsModel` and is built from its config node by :func:`make_physics_model`.
"""

from torchdh.building.model import INPUTS, WEATHER_KEYS, BuildingModel, Operators, PhysicsModel, make_physics_model
from torchdh.building.network import BuildingNetwork, build_network

__all__ = [
    "BuildingModel", "BuildingNetwork", "INPUTS", "Operators", "PhysicsModel", "WEATHER_KEYS", "build_network",
    "make_physics_model",
]  # fmt: skip
