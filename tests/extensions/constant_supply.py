"""A new baseline controller from one file: the best constant supply temperature, fitted by a grid.

Used by docs/extending.md and tests/test_extending.py, with ``conf/baseline/constant_supply.yaml``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from tensordict.nn import TensorDictModule

from torchdh.baselines import Controller, episode_cost
from torchdh.baselines.fit import swarm_env
from torchdh.envs import SETPOINT_KEY, resolve_water_curve


class ConstantSupply(Controller):
    """``Ts = c`` every hour; ``c`` is the grid value with the least comfort cost on the fit seasons."""

    fitted = True  # the artifact stage caches the fit under fit_key() (this node + the env it runs in)

    def fit(self, cfg: Any, artifacts: Any, progress: bool = True) -> dict[str, Any]:
        grid = torch.arange(float(self.node.low), float(self.node.high) + 1e-6, float(self.node.step))
        env = swarm_env(
            cfg, artifacts, self.node, rows=len(grid), curve=resolve_water_curve(cfg.env.water_curve, artifacts)
        )
        seasons = env.batch_size[0] // len(grid)
        rows = grid.repeat_interleave(seasons)  # row k * S + s: candidate k on fit season s
        cost = episode_cost(env, _constant(rows)).reshape(len(grid), seasons).mean(1)
        best = int(cost.argmin())
        return {"name": self.name, "supply_temp": float(grid[best]), "cost": float(cost[best]), "model": self.model}

    def policy(self, env: Any, record: Mapping[str, Any], *, cfg: Any, artifacts=None, seasons=None):
        return _constant(torch.tensor(float(record["supply_temp"])))


def _constant(value: torch.Tensor) -> TensorDictModule:
    """A policy writing ``value`` (C; a scalar or one per env row) as the supply temperature setpoint."""
    column = value.reshape(-1, 1) if value.ndim else value

    def setpoint(outdoor_temp: torch.Tensor) -> torch.Tensor:
        return torch.broadcast_to(column, outdoor_temp.shape).clone()

    return TensorDictModule(setpoint, in_keys=["outdoor_temp"], out_keys=[SETPOINT_KEY])
