"""The robots package's errors, rooted in :class:`cairn.errors.InputError`."""

from __future__ import annotations

from cairn.errors import InputError


class RobotModelError(InputError):
    """An unknown robot id, or a robot description or model that cannot be read, found or used (exit code 2).

    The message names the robot, the file, the link, frame or key that is wrong, and what was expected.
    """
