"""Deployment: the supervisory controller next to a substation (README, "A real site").

- :mod:`~torchdh.deploy.signals`: signal names, one :class:`Reading` per signal and period.
- :mod:`~torchdh.deploy.shield`: measurement checks and setpoint rules (bounds, ramp, fallback, comfort floor).
- :mod:`~torchdh.deploy.site`: the site as a TorchRL env, under the training env's transforms.
- :mod:`~torchdh.deploy.controller`: the control loop (read, observe, policy, shield, write, record).
- :mod:`~torchdh.deploy.store`: the SQLite / PostgreSQL decision store and its measured-data export.
- interfaces: :mod:`~torchdh.deploy.opcua` (client and server over asyncua), :mod:`~torchdh.deploy.replay`
  (a measured CSV), :mod:`~torchdh.deploy.substation` (the simulated substation).
- :mod:`~torchdh.deploy.build`: assemble all of it from ``conf/control``.
"""

from torchdh.deploy.build import (
    PolicyChoice,
    SiteConnection,
    make_shield,
    make_site_env,
    open_site,
    resolve_policy,
    run_summary,
)
from torchdh.deploy.clock import SimulatedClock, WallClock
from torchdh.deploy.controller import SupervisoryController, summarize_decisions
from torchdh.deploy.shield import Shield, ShieldConfig
from torchdh.deploy.signals import IOUnavailable, Reading
from torchdh.deploy.site import SiteEnv
from torchdh.deploy.store import Decision, SQLiteStore, make_store

__all__ = [
    "SupervisoryController", "Decision", "IOUnavailable", "PolicyChoice", "Reading", "SQLiteStore", "Shield",
    "ShieldConfig", "SimulatedClock", "SiteConnection", "SiteEnv", "WallClock", "make_shield", "make_site_env",
    "make_store", "open_site", "resolve_policy", "run_summary", "summarize_decisions",
]  # fmt: skip
