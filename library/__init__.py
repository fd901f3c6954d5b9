"""The motion library: the robot model, motions, the validator, the store and the zenoh service."""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["Library", "Motion"]

_HOMES = {"Library": "library.store", "Motion": "library.motion"}


def __getattr__(name: str) -> Any:
    """``library.Library`` and ``library.Motion``, imported when first asked for.

    The command line imports ``library`` submodules while it registers, without NumPy.
    """
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f"module 'library' has no attribute {name!r}")
