"""The district network test case: many buildings on one plant, pipes with transport delay and heat loss."""

from torchdh.district.layout import NetworkLayout, Substation, layout_from_config
from torchdh.district.model import DistrictNetwork, building_config
from torchdh.district.pipes import PipeNetwork

__all__ = ["DistrictNetwork", "NetworkLayout", "PipeNetwork", "Substation", "building_config", "layout_from_config"]
