"""The detailed building model (the paper's Dymola building, section 2.2)."""

from torchdh.building.model import INPUTS, WEATHER_KEYS, BuildingModel, Operators
from torchdh.building.network import BuildingNetwork, build_network

__all__ = ["BuildingModel", "BuildingNetwork", "INPUTS", "Operators", "WEATHER_KEYS", "build_network"]
