"""The LSTM surrogate of the building (paper, section 2.2): two LSTM layers of 32 units.

Inputs are the detailed model's inputs (see :mod:`torchdh.surrogate.features`); outputs are the ``n_rooms`` indoor
temperatures (C, end of hour t) and the mixed return temperature (C, mean over hour t). Two ways to run it:

- windowed (the paper's): :meth:`Surrogate.predict_window` reads hours t-119..t from a fresh (zero) LSTM state and
  predicts hour t;
- streaming (what an environment wants): :meth:`Surrogate.initial_state` then :meth:`Surrogate.step` once per hour,
  carrying the LSTM state. Started from a fresh state at hour t-119, the streaming prediction at hour t equals the
  windowed one (tested); carried further it keeps all past hours, not only the last 120.

The normalisation of inputs and outputs (fitted on the training split) lives inside the module as buffers, so one
checkpoint file (:meth:`Surrogate.save`, :func:`load_surrogate`) holds everything needed to use the model: weights,
normalisation, input/output names and the config that trained it.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn

from torchdh import fastpaths
from torchdh.constants import SURROGATE_WINDOW
from torchdh.surrogate.features import (
    EXTRA_OUTPUT_KEYS,
    OUTPUT_KEYS,
    Normalizer,
    build_features,
    feature_names_for,
    input_keys_for,
    output_names_for,
)
from torchdh.utils.io import atomic_torch_save, nonfinite_tensors

CHECKPOINT_FORMAT = "torchdh.surrogate"
CHECKPOINT_VERSION = 1

State = tuple[torch.Tensor, torch.Tensor]


class Surrogate(nn.Module):
    """LSTM surrogate: ``num_layers`` LSTM layers of ``hidden_size`` units and a linear head.

    Args:
        n_rooms: number of indoor temperatures predicted (11 for the default building).
        input_keys: dataset keys read, in order (default: all weather keys incl. facade irradiance, then
            ``supply_temp``, ``mass_flow``).
        hidden_size, num_layers: LSTM size (paper: 32 units, 2 layers).
        window: input window of the windowed mode, hours (paper: 120, t-119..t).
        room_names: optional names of the rooms (for per-output metrics).
        extra_outputs: outputs predicted after the return (``EXTRA_OUTPUT_KEYS``: a network's ``plant_flow``).
        config: the resolved config that built it (stored in the checkpoint).
    """

    def __init__(
        self,
        n_rooms: int,
        input_keys: Sequence[str] | None = None,
        hidden_size: int = 32,
        num_layers: int = 2,
        window: int = SURROGATE_WINDOW,
        room_names: Sequence[str] | None = None,
        extra_outputs: Sequence[str] = (),
        config: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__()
        self.n_rooms = int(n_rooms)
        self.input_keys = tuple(input_keys) if input_keys is not None else input_keys_for(True)
        self.feature_names = feature_names_for(self.input_keys)
        self.room_names = tuple(room_names) if room_names is not None else None
        unknown = [k for k in extra_outputs if k not in EXTRA_OUTPUT_KEYS]
        if unknown:
            raise ValueError(f"unknown surrogate outputs {unknown}; known: {list(EXTRA_OUTPUT_KEYS)}")
        self.extra_outputs = tuple(extra_outputs)
        self.output_keys = (*OUTPUT_KEYS, *self.extra_outputs)
        self.output_names = output_names_for(self.n_rooms, self.room_names, self.extra_outputs)
        self.hidden_size = int(hidden_size)
        self.num_layers = int(num_layers)
        self.window = int(window)
        self.config: dict[str, Any] = dict(config or {})
        self.metrics: dict[str, Any] = {}
        n_features, n_outputs = len(self.feature_names), self.n_rooms + 1 + len(self.extra_outputs)
        self.input_norm = Normalizer(n_features)
        self.output_norm = Normalizer(n_outputs)
        self.lstm = nn.LSTM(n_features, self.hidden_size, self.num_layers, batch_first=True)
        self.head = nn.Linear(self.hidden_size, n_outputs)

    # ----------------------------------------------------------------- core tensors
    @property
    def n_features(self) -> int:
        return len(self.feature_names)

    def features(self, inputs: TensorDictBase | Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Raw (physical-unit) feature tensor ``[*batch, F]`` from the input keys."""
        return build_features(inputs, self.input_keys)

    def forward_normalized(self, z: torch.Tensor, state: State | None = None) -> tuple[torch.Tensor, State]:
        """Normalised features ``[B, T, F]`` -> normalised outputs ``[B, T, n_rooms+1]``."""
        hidden, state = self.lstm(z, state)
        return self.head(hidden), state

    def forward(self, features: torch.Tensor, state: State | None = None) -> tuple[torch.Tensor, State]:
        """Raw features ``[B, T, F]`` -> (outputs ``[B, T, n_rooms+1]`` in C, final state); ``state=None``: a fresh
        (zero) state."""
        y, state = self.forward_normalized(self.input_norm.normalize(features), state)
        return self.output_norm.denormalize(y), state

    def split_outputs(self, y: torch.Tensor) -> dict[str, torch.Tensor]:
        """Output columns ``[..., n_rooms + 1 + extras]`` -> ``indoor_temp`` [..., n_rooms], ``return_temp`` and
        each extra output [...]."""
        n = self.n_rooms
        return {"indoor_temp": y[..., :n], **{k: y[..., n + i] for i, k in enumerate(self.output_keys[1:])}}

    def _split_outputs(self, y: torch.Tensor, batch_size: Sequence[int]) -> TensorDict:
        return TensorDict(self.split_outputs(y), batch_size=list(batch_size))

    # ----------------------------------------------------------------- windowed mode
    def predict_window(self, inputs: TensorDictBase) -> TensorDict:
        """Paper's windowed prediction from a fresh state: ``inputs`` [B, window] (hours t-119..t) -> TensorDict [B]
        of ``indoor_temp`` [B, n_rooms] and ``return_temp`` [B] (C) at the window's last hour."""
        if inputs.batch_dims != 2 or inputs.batch_size[1] != self.window:
            raise ValueError(
                f"predict_window needs a TensorDict of batch_size [B, {self.window}] "
                f"(hours t-{self.window - 1}..t), got {list(inputs.batch_size)}; "
                "use predict_sequence for other lengths"
            )
        y, _ = self(self.features(inputs))
        return self._split_outputs(y[:, -1], inputs.batch_size[:1])

    def predict_sequence(self, inputs: TensorDictBase, state: State | None = None) -> tuple[TensorDict, State]:
        """Streaming over a known input sequence ``[B, T]`` in one call (same as T :meth:`step` s): outputs [B, T]
        and the state after the last hour."""
        if inputs.batch_dims != 2:
            raise ValueError(f"predict_sequence needs batch_size [B, T], got {list(inputs.batch_size)}")
        y, state = self(self.features(inputs), state)
        return self._split_outputs(y, inputs.batch_size), state

    # ----------------------------------------------------------------- streaming mode
    def initial_state(self, batch: int) -> State:
        """Fresh LSTM state ``(h, c)``, each ``[num_layers, batch, hidden_size]`` (zeros)."""
        p = self.head.weight
        zeros = torch.zeros(self.num_layers, batch, self.hidden_size, dtype=p.dtype, device=p.device)
        return zeros, zeros.clone()

    def step(self, inputs_t: TensorDictBase | Mapping[str, torch.Tensor], state: State) -> tuple[TensorDict, State]:
        """One hour from ``inputs_t`` [B] (the input keys at hour t) and the state after hour t-1: (TensorDict [B] of
        ``indoor_temp`` [B, n_rooms] and ``return_temp`` [B] in C, the state after hour t)."""
        x = self.features(inputs_t)
        if x.dim() != 2:
            raise ValueError(f"step needs inputs of batch shape [B], got features of shape {list(x.shape)}")
        h, c = state
        y, (h, c) = self.step_normalized(self.input_norm.normalize(x), (h.transpose(0, 1), c.transpose(0, 1)))
        return self._split_outputs(y, x.shape[:1]), (h.transpose(0, 1).contiguous(), c.transpose(0, 1).contiguous())

    @property
    def command_columns(self) -> slice:
        """The feature columns of ``supply_temp`` and ``mass_flow`` (adjacent, in that order)."""
        names = self.feature_names
        first = names.index("supply_temp")
        if names[first + 1] != "mass_flow":
            raise ValueError(f"supply_temp and mass_flow must be adjacent feature columns, got {names}")
        return slice(first, first + 2)

    def normalized_weather(self, weather: TensorDictBase) -> torch.Tensor:
        """The normalised feature columns that do not depend on the commands, ``[*batch, F - 2]``, from ``weather``
        (the input keys but ``supply_temp`` and ``mass_flow``): what an env computes once per season and
        :meth:`step_commands` completes every hour."""
        zeros = torch.zeros(weather.batch_size, dtype=torch.float32, device=weather.device)
        inputs = {k: weather[k] for k in self.input_keys if k not in ("supply_temp", "mass_flow")}
        z = self.input_norm.normalize(self.features({**inputs, "supply_temp": zeros, "mass_flow": zeros}))
        cols = self.command_columns
        return torch.cat([z[..., : cols.start], z[..., cols.stop :]], -1)

    def step_commands(
        self, weather_z: torch.Tensor, supply_temp: torch.Tensor, mass_flow: torch.Tensor, state: State
    ) -> tuple[torch.Tensor, State]:
        """One hour from precomputed weather columns: ``weather_z`` [B, F - 2] (:meth:`normalized_weather` of hour
        t), ``supply_temp`` [B] C, ``mass_flow`` [B] kg/s and the state batch-first ``(h, c)`` [B, layers, hidden].
        Returns the outputs [B, n_rooms + 1] (C: rooms, then the return) and the new batch-first state. The same
        arithmetic as :meth:`step` (tested bit for bit)."""
        cols = self.command_columns
        commands = torch.stack([supply_temp.to(torch.float32), mass_flow.to(torch.float32)], -1)
        commands = (commands - self.input_norm.mean[cols]) / self.input_norm.std[cols]
        z = torch.cat([weather_z[:, : cols.start], commands, weather_z[:, cols.start :]], -1)
        return self.step_normalized(z, state)

    def step_normalized(self, z: torch.Tensor, state: State) -> tuple[torch.Tensor, State]:
        """One hour on normalised features ``z`` [B, F] from the batch-first state ``(h, c)`` [B, layers, hidden]:
        outputs [B, n_rooms + 1] in C and the new batch-first state."""
        # One fused LSTM cell call per layer: the same arithmetic as nn.LSTM over one hour
        # (tested equal), without nn.LSTM's per-call overhead (torchdh.fastpaths: guarded private call).
        h, c = state
        layer_in = z
        hs, cs = [], []
        for k in range(self.num_layers):
            weights = [getattr(self.lstm, f"{name}_l{k}") for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")]
            hk, ck = fastpaths.lstm_cell(layer_in, (h[:, k], c[:, k]), *weights)
            hs.append(hk)
            cs.append(ck)
            layer_in = hk
        return self.output_norm.denormalize(self.head(layer_in)), (torch.stack(hs, 1), torch.stack(cs, 1))

    # ----------------------------------------------------------------- TensorDict modules
    def as_module(self, mode: str = "step") -> TensorDictModule:
        """A :class:`tensordict.nn.TensorDictModule` around this surrogate. ``mode="step"``: reads the input keys [B]
        and ``surrogate_h``/``surrogate_c`` [B, num_layers, hidden] (zeros: a fresh state), writes the outputs and the
        updated state; ``"window"``: reads the input keys as windows [B, window, ...] of a TensorDict [B], writes
        ``indoor_temp`` [B, n_rooms], ``return_temp`` [B]."""
        if mode not in ("step", "window"):
            raise ValueError(f"mode must be 'step' or 'window', got {mode!r}")
        state = ["surrogate_h", "surrogate_c"] if mode == "step" else []
        return TensorDictModule(
            _Adapter(self, mode), in_keys=[*self.input_keys, *state], out_keys=[*self.output_keys, *state]
        )

    # ----------------------------------------------------------------- checkpoint
    def checkpoint(self) -> dict[str, Any]:
        """Everything needed to rebuild the model, as plain containers and tensors."""
        return {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "kwargs": {
                "n_rooms": self.n_rooms,
                "input_keys": list(self.input_keys),
                "hidden_size": self.hidden_size,
                "num_layers": self.num_layers,
                "window": self.window,
                "room_names": list(self.room_names) if self.room_names is not None else None,
                "extra_outputs": list(self.extra_outputs),
            },
            "feature_names": list(self.feature_names),
            "output_names": list(self.output_names),
            "state_dict": {k: v.detach().cpu().clone() for k, v in self.state_dict().items()},
            "config": self.config,
            "metrics": self.metrics,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the checkpoint to ``path`` atomically (temporary file, then rename); a surrogate with a non-finite
        weight or normalisation is refused (nothing is written)."""
        checkpoint = self.checkpoint()
        bad = nonfinite_tensors(checkpoint)
        if bad:
            raise FloatingPointError(
                f"the surrogate's {bad[:4]} are not finite (the fit diverged, or its data holds NaN): {path} is not "
                "written; check the dataset (python simulate.py) or the measured file, and surrogate.fit.lr"
            )
        return atomic_torch_save(checkpoint, path)

    @classmethod
    def from_checkpoint(cls, ckpt: Mapping[str, Any]) -> Surrogate:
        if ckpt.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"not a torchdh surrogate checkpoint (format={ckpt.get('format')!r})")
        if ckpt.get("version") != CHECKPOINT_VERSION:
            raise ValueError(f"surrogate checkpoint version {ckpt.get('version')} != {CHECKPOINT_VERSION}; refit it")
        model = cls(**ckpt["kwargs"], config=ckpt.get("config"))
        model.load_state_dict(ckpt["state_dict"])
        model.metrics = dict(ckpt.get("metrics") or {})
        return model.eval()


class _Adapter(nn.Module):
    """Tensor-in/tensor-out view of :meth:`Surrogate.step` (``mode="step"``) or :meth:`Surrogate.predict_window`
    (``"window"``) for a TensorDictModule."""

    def __init__(self, surrogate: Surrogate, mode: str) -> None:
        super().__init__()
        self.surrogate, self.mode = surrogate, mode

    def forward(self, *tensors: torch.Tensor) -> tuple[torch.Tensor, ...]:
        s = self.surrogate
        if self.mode == "window":
            y, _ = s(s.features(dict(zip(s.input_keys, tensors))))
            return tuple(s.split_outputs(y[:, -1]).values())
        *inputs, h, c = tensors
        state = (h.transpose(0, 1).contiguous(), c.transpose(0, 1).contiguous())
        out, (h, c) = s.step(dict(zip(s.input_keys, inputs)), state)
        return *(out[k] for k in s.output_keys), h.transpose(0, 1), c.transpose(0, 1)


def load_surrogate(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> Surrogate:
    """Load a surrogate saved by :meth:`Surrogate.save` (one file), in eval mode."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no surrogate checkpoint at {path}; fit one with `python fit_surrogate.py`")
    try:
        return Surrogate.from_checkpoint(torch.load(path, map_location=map_location, weights_only=True))
    except Exception as err:
        raise ValueError(
            f"cannot load the surrogate checkpoint {path} ({type(err).__name__}: {str(err)[:300]}): it is damaged or "
            "not a torchdh surrogate; use another, or delete it and fit it again (`python fit_surrogate.py` with the "
            "config that made it; a cached one is refitted by any run that needs it)"
        ) from err
