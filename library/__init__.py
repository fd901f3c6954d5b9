"""The motion library: the robot model, motions, the validator, the store and the zenoh service."""

from library.motion import Motion
from library.store import Library

__all__ = ["Library", "Motion"]
