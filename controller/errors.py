"""The controller package's errors, rooted in :class:`cairn.errors.CairnError`.

Errors of the physics backend (MuJoCo) and of the video backend (imageio, OSMesa) are re-raised as one of
these ``from`` the original error, so a caller catches :class:`ControllerError`, never a backend's exception.
"""

from __future__ import annotations

from cairn.errors import CairnError, InputError


class ControllerError(CairnError):
    """Base class of the controller package's errors (exit code 1)."""


class ControllerInputError(InputError, ControllerError):
    """A bad argument from a user or a file: an option out of range, a box that does not exist (exit 2)."""


class WorldError(ControllerError):
    """The simulated world cannot be built: the robot description does not load or compile in MuJoCo."""


class SimulationError(ControllerError):
    """The physics failed: the state became non-finite, or MuJoCo reported an unstable step."""


class RenderError(ControllerError):
    """A video cannot be rendered or written: no offscreen OpenGL (OSMesa), or the encoder failed."""
