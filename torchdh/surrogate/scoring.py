"""The surrogate's absolute error on a split of :class:`~torchdh.surrogate.sequences.SequenceData`, windowed and
streaming (C)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from torchdh.surrogate.model import Surrogate
from torchdh.surrogate.sequences import SequenceData


@dataclass
class ErrorStats:
    """Absolute-error statistics over (hour, output) pairs, in C."""

    mae: float
    std: float
    per_output: dict[str, float]
    n_predictions: int


class _ErrorAccumulator:
    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.sum = torch.zeros(len(names), dtype=torch.float64)
        self.sq = torch.zeros((), dtype=torch.float64)
        self.n = 0

    def add(self, abs_err: torch.Tensor) -> None:
        flat = abs_err.reshape(-1, len(self.names)).to(torch.float64)
        self.sum += flat.sum(0)
        self.sq += (flat**2).sum()
        self.n += flat.shape[0]

    def result(self) -> ErrorStats:
        if self.n == 0:
            raise ValueError("no predictions to score (split empty or sequences shorter than the window)")
        count = self.n * len(self.names)
        mae = float(self.sum.sum() / count)
        var = max(float(self.sq / count) - mae**2, 0.0) * count / max(count - 1, 1)
        per = {name: float(s / self.n) for name, s in zip(self.names, self.sum)}
        return ErrorStats(mae=mae, std=math.sqrt(var), per_output=per, n_predictions=self.n)


@torch.no_grad()
def evaluate_windowed(
    model: Surrogate,
    data: SequenceData,
    split: int | str,
    stride: int = 1,
    chunk: int = 4096,
    ends: torch.Tensor | None = None,
) -> ErrorStats:
    """Paper's windowed error: every ``window``-hour window of ``split`` (or the rows ``ends``)."""
    model.eval()
    w = model.window
    ends = data.window_ends(split, w, stride) if ends is None else ends
    offsets = torch.arange(-w + 1, 1)
    acc = _ErrorAccumulator(model.output_names)
    for i in range(0, len(ends), chunk):
        e = ends[i : i + chunk]
        y, _ = model(data.x[e[:, None] + offsets])
        acc.add((y[:, -1] - data.y[e]).abs())
    return acc.result()


@torch.no_grad()
def evaluate_streaming(
    model: Surrogate, data: SequenceData, split: int | str, burn_in: int | None = None, chunk: int = 256
) -> ErrorStats:
    """Streaming error: each sequence of ``split`` run from a fresh state at its first hour, scored on hours
    ``>= burn_in`` (default ``window - 1`` = 119, the same hours as windowed)."""
    model.eval()
    burn_in = model.window - 1 if burn_in is None else burn_in
    acc = _ErrorAccumulator(model.output_names)
    ids = data.sequence_ids(split)
    ids = ids[data.lengths[ids] > burn_in]
    for length in torch.unique(data.lengths[ids]).tolist():
        same = ids[data.lengths[ids] == length]
        for j in range(0, len(same), chunk):
            rows = data.starts[same[j : j + chunk], None] + torch.arange(length)
            y, _ = model(data.x[rows])
            acc.add((y[:, burn_in:] - data.y[rows[:, burn_in:]]).abs())
    return acc.result()
