"""Hourly sequences (simulated seasons or measured segments) as the surrogate trains on them.

All sequences are concatenated along time into one feature tensor ``x`` [R, F] and one target tensor ``y`` [R,
n_rooms+1] (physical units), with ``starts``/``lengths`` per sequence and a ``split`` label (0 train, 1 val, 2 test).
Training windows and evaluation windows are row indices into the concatenation that never cross a sequence boundary.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from torchdh.constants import SPLITS
from torchdh.surrogate.features import EXTRA_OUTPUT_KEYS, build_features, build_targets, feature_names_for

#: Split name -> the ``split`` label of its sequences (torchdh.constants.SPLITS).
SPLIT_LABELS = {name: label for label, name in enumerate(SPLITS)}


@dataclass
class SequenceData:
    """Concatenated hourly sequences with split labels."""

    x: torch.Tensor  # features [R, F], float32, physical units (see torchdh.surrogate.features)
    # targets [R, n_rooms + 1 + len(extra)], float32: indoor and return temperatures (C), then the extra outputs
    y: torch.Tensor
    starts: torch.Tensor  # [S] int64, the row of each sequence's first hour
    lengths: torch.Tensor  # [S] int64, its number of hours
    split: torch.Tensor  # [S] int64, 0 train / 1 val / 2 test
    extra: tuple[str, ...] = ()  # the extra outputs' names (a network's plant_flow, kg/s)

    @classmethod
    def from_tensordict(
        cls, td: TensorDictBase, input_keys: Sequence[str], split: torch.Tensor | None = None, chunk: int = 128
    ) -> SequenceData:
        """From a dataset TensorDict ``[N]`` whose entries are ``[N, T, ...]`` (docs/ARCHITECTURE.md); ``split``
        defaults to ``td["split"]``; features are built ``chunk`` seasons at a time (the dataset may be mmapped)."""
        n = td.batch_size[0]
        split = td["split"] if split is None else split
        extra = [k for k in EXTRA_OUTPUT_KEYS if k in td.keys()]
        xs, ys = [], []
        for i in range(0, n, chunk):
            part = td[i : i + chunk]
            tdt = hourly_view(part, [*input_keys, "indoor_temp", "return_temp", *extra])
            xs.append(build_features(tdt, input_keys).reshape(-1, len(feature_names_for(input_keys))))
            ys.append(build_targets(tdt, extra).reshape(-1, tdt["indoor_temp"].shape[-1] + 1 + len(extra)))
        t = int(td["return_temp"].shape[1])
        return cls(
            x=torch.cat(xs),
            y=torch.cat(ys),
            starts=torch.arange(n, dtype=torch.int64) * t,
            lengths=torch.full((n,), t, dtype=torch.int64),
            split=torch.as_tensor(split, dtype=torch.int64).reshape(n).clone(),
            extra=tuple(extra),
        )

    @classmethod
    def from_segments(
        cls, segments: Sequence[TensorDictBase], splits: Sequence[int], input_keys: Sequence[str]
    ) -> SequenceData:
        """From a list of TensorDicts of batch size [T_i] (e.g. measured segments)."""
        xs = [build_features(s, input_keys) for s in segments]
        ys = [build_targets(s) for s in segments]
        lengths = torch.tensor([len(x) for x in xs], dtype=torch.int64)
        starts = torch.cumsum(lengths, 0) - lengths
        return cls(torch.cat(xs), torch.cat(ys), starts, lengths, torch.as_tensor(list(splits), dtype=torch.int64))

    @property
    def n_outputs(self) -> int:
        return self.y.shape[-1]

    def sequence_ids(self, split: int | str) -> torch.Tensor:
        split = SPLIT_LABELS[split] if isinstance(split, str) else split
        return torch.nonzero(self.split == split).flatten()

    def rows(self, split: int | str) -> torch.Tensor:
        """All row indices of the sequences in ``split``."""
        ids = self.sequence_ids(split)
        if len(ids) == 0:
            return torch.zeros(0, dtype=torch.int64)
        return torch.cat([torch.arange(int(self.starts[i]), int(self.starts[i] + self.lengths[i])) for i in ids])

    def window_starts(self, split: int | str, length: int) -> torch.Tensor:
        """Rows where a window of ``length`` hours may start inside one sequence of ``split``."""
        ids = self.sequence_ids(split)
        parts = [
            torch.arange(int(self.starts[i]), int(self.starts[i] + self.lengths[i]) - length + 1)
            for i in ids
            if int(self.lengths[i]) >= length
        ]
        return torch.cat(parts) if parts else torch.zeros(0, dtype=torch.int64)

    def window_ends(self, split: int | str, window: int, stride: int = 1) -> torch.Tensor:
        """Rows of the last hour of every ``window``-hour window in ``split`` (every ``stride`` h)."""
        return self.window_starts(split, window)[::stride] + (window - 1)


def hourly_view(td: TensorDictBase, keys: Sequence[str] | None = None) -> TensorDictBase:
    """The hourly entries of a dataset TensorDict ``[N]`` as a TensorDict of batch size ``[N, T]``: ``keys``, default
    every entry whose second dim is the season's hours (per-season entries such as ``split``, ``seed`` are dropped)."""
    hours = int(td["supply_temp"].shape[1]) if "supply_temp" in td.keys() else int(td["outdoor_temp"].shape[1])
    if keys is None:
        keys = [k for k, v in td.items() if v.dim() >= 2 and v.shape[1] == hours]
    out = td.select(*keys)
    out.batch_size = [td.batch_size[0], hours]
    return out
