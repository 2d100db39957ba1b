"""Load a callable named in a config, ``"package.module:function"``."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

__all__ = ["load_callable"]


def load_callable(path: str) -> Callable[..., Any]:
    """The object ``path`` names (``pkg.module:function`` or ``pkg.module.function``); a clear error otherwise."""
    module, _, name = path.replace(":", ".").rpartition(".")
    if not module:
        raise ValueError(f"a loader must be 'package.module:function', got {path!r}")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"cannot load {path!r}: {err}") from err
