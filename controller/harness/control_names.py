"""The keys ``cairn control`` answers under and its queue's size (light: the command line shows them)."""

from __future__ import annotations

import re

from controller.errors import ControllerInputError

__all__ = ["KEY_CONTROLLER_PREFIX", "MAX_QUEUED", "check_controller_id"]

KEY_CONTROLLER_PREFIX = "cairn/controller"
"""The key expressions of a controller ``ID``: ``cairn/controller/ID/{execute,status,state}``."""
MAX_QUEUED = 8
"""Compositions that may wait behind the executing one; more are answered ``busy``."""
_ID = re.compile(r"[A-Za-z0-9_-]{1,64}")


def check_controller_id(text: str) -> str:
    """A controller id: 1 to 64 of ``A-Z a-z 0-9 _ -`` (a key expression's chunk).

    Raises:
        ControllerInputError: For anything else.
    """
    if not isinstance(text, str) or not _ID.fullmatch(text):
        raise ControllerInputError(f"bad controller id {text!r}: expected 1 to 64 of A-Z a-z 0-9 _ -")
    return text
