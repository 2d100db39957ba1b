"""Simulated datasets of the detailed building (the surrogate's training data)."""

from torchdh.data.commands import CommandDraws, draw_commands, supply_commands
from torchdh.data.dataset import (
    build_dataset,
    dataset_dir,
    dataset_key,
    load_dataset,
    load_or_build,
    nominal_mass_flow,
    read_summary,
    summarize,
)

__all__ = [
    "CommandDraws", "build_dataset", "dataset_dir", "dataset_key", "draw_commands", "load_dataset", "load_or_build",
    "nominal_mass_flow", "read_summary", "summarize", "supply_commands",
]  # fmt: skip
