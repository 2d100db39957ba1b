"""The plant behind the substation: heat source, distribution pipes, tariff (docs/ARCHITECTURE.md).

Heat delivered to the building (W, from the building or the surrogate) -> heat produced (plus the pipes' losses) ->
final energy bought (heat, electricity or gas) -> its cost and CO2 by the hour's tariff. Config groups ``plant`` and
``tariff``.
"""

from torchdh.plant.network import DistributionPipe, Plant
from torchdh.plant.sources import CARRIERS, BoughtHeat, GasBoiler, HeatPump, HeatSource, interp, make_source
from torchdh.plant.tariff import TARIFF_KINDS, Tariff, TariffError, make_tariff

__all__ = [
    "CARRIERS", "TARIFF_KINDS", "BoughtHeat", "DistributionPipe", "GasBoiler", "HeatPump", "HeatSource", "Plant",
    "Tariff", "TariffError", "interp", "make_source", "make_tariff",
]  # fmt: skip
