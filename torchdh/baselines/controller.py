"""The controller extension point: a baseline controller is a class named by its config node's ``_target_``.

A controller is composed as ``baselines.<name>`` (``- baseline@baselines.<name>: <name>`` in a primary config's
defaults, or ``+baseline@baselines.<name>=<name>`` on the command line) from a YAML whose ``_target_`` names a
:class:`Controller` subclass. ``policies=[...]``, the artifact stage's fit and cache, the evaluation and ``control.py``
all find it through that node: adding one takes its Python file and its YAML (``docs/extending.md``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from hydra.utils import get_class
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import TransformedEnv

from torchdh.envs import EnvArtifacts, EnvSettings, supply_temp_bounds
from torchdh.utils.io import to_plain, weather_identity

__all__ = ["Controller", "SEASONS_TYPE", "controller_names", "make_controller"]

#: ``(cities, seeds)`` of the seasons an env runs, one entry per batch row.
SEASONS_TYPE = tuple[list[str], list[int]]

#: Bump when a fit's code, the baseline policies or the environment they run in (the detailed
#: building, the env's warm-up and stepping) change what a fit computes.
FIT_CODE_VERSION = 3


class Controller:
    """A baseline controller: an optional fit, cached by the artifact stage, and a policy.

    Subclasses set :attr:`fitted` when :meth:`fit` computes something worth caching, extend :meth:`fit_key` with
    anything else the fit reads, and implement :meth:`policy`.

    Args:
        name: its key under ``baselines`` (the name in ``policies=[...]`` and the tables).
        node: its config node ``baselines.<name>`` (``conf/baseline/<name>.yaml``).
    """

    #: True: :meth:`fit` computes parameters (cached under :meth:`fit_key`); False: it fits nothing.
    fitted: ClassVar[bool] = False

    def __init__(self, name: str, node: Any) -> None:
        self.name = name
        self.node = node

    @property
    def model(self) -> str:
        """The model it is fitted on or plans with: ``physics`` (the detailed building) or ``surrogate``."""
        return str(self.node.get("model", "physics"))

    def fit_key(self, cfg: Any, artifacts: EnvArtifacts) -> dict[str, Any]:
        """Everything the fit is computed from: its own node, the env it runs under, the reward, the weather, the
        building (and plant and tariff when the reward prices the bill, the surrogate when fitted on it)."""
        env = cfg.env
        key: dict[str, Any] = {
            "baseline": to_plain(self.node),
            "env": {
                "warmup_hours": int(env.warmup_hours),
                "control_hours": int(env.control_hours),
                "supply_temp_bounds": supply_temp_bounds(env),
                "mass_flow": None if env.mass_flow is None else float(env.mass_flow),
                "max_ramp": EnvSettings.from_config(cfg).max_ramp,  # K/h the env holds every policy to (or None)
            },
            "reward": to_plain(cfg.reward),
            "weather": weather_identity(cfg.weather),
            "building": to_plain(cfg.building),
            "code_version": FIT_CODE_VERSION,
        }
        heating_end = env.get("heating_end", None)
        if heating_end is not None and str(heating_end.get("rule", "none")) != "none":  # fits cost the heated hours
            key["env"]["heating_end"] = to_plain(heating_end)
        if cfg.reward.get("cost_weight") is not None:  # the reward prices the bill: a fit is per plant and tariff
            key["plant"] = to_plain(cfg.plant)
            key["tariff"] = to_plain(cfg.tariff)
        if self.model == "surrogate":
            from torchdh.surrogate.api import surrogate_key

            key["surrogate"] = surrogate_key(cfg)
        return key

    def fit(self, cfg: Any, artifacts: EnvArtifacts, progress: bool = True) -> dict[str, Any]:
        """The fit record (parameters and how they were found); one that fits nothing holds its settings."""
        return {"name": self.name, "model": self.model, "settings": to_plain(self.node), "fit_seconds": 0.0}

    def policy(
        self,
        env: TransformedEnv,
        record: Mapping[str, Any],
        *,
        cfg: Any,
        artifacts: EnvArtifacts | None = None,
        seasons: SEASONS_TYPE | None = None,
    ) -> TensorDictModuleBase:
        """The controller as a TorchRL policy writing ``supply_temp_setpoint`` (C) on ``env``, an env built with
        ``action_mode="absolute"``; it appends to ``env`` the transforms it needs (its state primers).

        ``record`` is its fit record; ``seasons`` the ``(cities, seeds)`` the env runs, for a controller that reads the
        seasons' weather ahead (None on a site, which has no season to read ahead).
        """
        raise NotImplementedError(f"{type(self).__name__} must implement policy(env, record, cfg=...)")


def controller_names(cfg: Any) -> list[str]:
    """The controllers the config composes (the keys of ``baselines``)."""
    return [str(n) for n in (cfg.get("baselines") or {})]


def make_controller(cfg: Any, name: str) -> Controller:
    """The controller ``baselines.<name>``, built from its node's ``_target_``."""
    node = (cfg.get("baselines") or {}).get(name)
    if node is None:
        raise KeyError(
            f"no controller baselines.{name} in the config (composed: {controller_names(cfg)}); compose it with "
            f"+baseline@baselines.{name}={name} (a YAML conf/baseline/{name}.yaml, or one on hydra.searchpath)"
        )
    target = node.get("_target_")
    if target is None:
        raise KeyError(f"baselines.{name} has no _target_: name its Controller class, e.g. _target_: pkg.module.Class")
    try:
        cls = get_class(str(target))
    except Exception as err:  # hydra wraps the import error
        raise ValueError(f"baselines.{name}._target_={target}: cannot import it ({err})") from err
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise TypeError(f"baselines.{name}._target_={target} is not a torchdh.baselines.Controller subclass")
    return cls(name, node)
