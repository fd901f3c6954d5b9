"""The library package's errors, rooted in :class:`scenarios.errors.CairnError`."""

from __future__ import annotations

from scenarios.errors import CairnError, InputError


class LibraryError(CairnError):
    """Base class of the library package's errors."""


class RobotModelError(InputError, LibraryError):
    """An unknown robot id, or a robot description that cannot be found or loaded (exit code 2)."""


class MotionFormatError(InputError, LibraryError):
    """A motion document is malformed: names the field and what was expected (exit code 2)."""

    def __init__(self, message: str, *, source: str = "<motion>", field: str | None = None) -> None:
        self.source = source
        self.field = field
        where = f"{source}: " + (f"{field}: " if field else "")
        super().__init__(f"{where}{message}")


class MotionMismatchError(InputError, LibraryError):
    """A motion does not fit where it is used: another robot, scenario or start state (exit code 2)."""
