"""Moving a motion onto where the robot stands: a planar transform (x, y, yaw) and a height offset.

A ``relative`` motion (planned from its own start on a local frame) is placed by the transform that maps
its first torso pose onto a target pose (the robot's measured torso, or the previous motion's last one):
its heading onto the target's heading, its position onto the target's position. Only the yaw and the
translation change: the motion's roll and pitch, its joints and the feet relative to the torso stay as
planned (gravity is along -z in both frames).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from controller.errors import ControllerInputError
from library.motion import Motion
from robots.rotations import rotation_z, wrap_angle, yaw_of

__all__ = ["PlanarTransform", "TorsoPose", "align_motion", "torso_pose"]


@dataclass(frozen=True)
class TorsoPose:
    """A torso's position and heading, world frame.

    Attributes:
        position: (x, y, z) [m].
        yaw: Heading [rad].
    """

    position: tuple[float, float, float]
    yaw: float

    def __post_init__(self) -> None:
        position = tuple(float(v) for v in np.asarray(self.position, dtype=float).reshape(-1))
        if len(position) != 3 or not all(math.isfinite(v) for v in position):
            raise ControllerInputError(
                f"TorsoPose.position: expected 3 finite numbers, got {self.position!r}"
            )
        if not math.isfinite(float(self.yaw)):
            raise ControllerInputError(f"TorsoPose.yaw: expected a finite number, got {self.yaw!r}")
        object.__setattr__(self, "position", position)
        object.__setattr__(self, "yaw", float(self.yaw))

    def distance_to(self, other: TorsoPose) -> tuple[float, float]:
        """The horizontal distance [m] and the absolute heading difference [rad] to another pose."""
        dx = np.subtract(other.position[:2], self.position[:2])
        return float(np.hypot(*dx)), abs(wrap_angle(other.yaw - self.yaw))


def torso_pose(motion: Motion, index: int) -> TorsoPose:
    """The torso pose of a motion's sample (negative indices count from the end)."""
    return TorsoPose(tuple(motion.base_position[index]), yaw_of(motion.base_orientation[index]))


@dataclass(frozen=True)
class PlanarTransform:
    """``p -> Rz(yaw) p + (x, y, z)``: a rotation about the vertical through the origin, then a shift.

    Attributes:
        x: [m].
        y: [m].
        z: The height offset [m].
        yaw: [rad].
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "z", "yaw"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ControllerInputError(f"PlanarTransform.{name}: expected a finite number, got {value!r}")
            object.__setattr__(self, name, value)

    @classmethod
    def between(cls, source: TorsoPose, target: TorsoPose) -> PlanarTransform:
        """The transform that maps ``source`` onto ``target`` (position and heading)."""
        yaw = wrap_angle(target.yaw - source.yaw)
        rotated = rotation_z(yaw) @ np.asarray(source.position)
        shift = np.asarray(target.position) - rotated
        return cls(float(shift[0]), float(shift[1]), float(shift[2]), yaw)

    @property
    def rotation(self) -> np.ndarray:
        """``Rz(yaw)``, (3, 3)."""
        return rotation_z(self.yaw)

    @property
    def translation(self) -> np.ndarray:
        """``(x, y, z)`` [m], (3,)."""
        return np.array([self.x, self.y, self.z])

    def is_identity(self, tolerance: float = 1e-12) -> bool:
        """Whether the transform moves nothing (within ``tolerance`` [m, rad])."""
        return max(abs(self.x), abs(self.y), abs(self.z), abs(wrap_angle(self.yaw))) <= tolerance

    def then(self, other: PlanarTransform) -> PlanarTransform:
        """This transform followed by ``other``: ``p -> other(self(p))``."""
        rotation = other.rotation
        shift = rotation @ self.translation + other.translation
        return PlanarTransform(
            float(shift[0]), float(shift[1]), float(shift[2]), wrap_angle(self.yaw + other.yaw)
        )

    def inverse(self) -> PlanarTransform:
        """The transform undoing this one."""
        shift = -(self.rotation.T @ self.translation)
        return PlanarTransform(float(shift[0]), float(shift[1]), float(shift[2]), wrap_angle(-self.yaw))

    def points(self, points: np.ndarray) -> np.ndarray:
        """Points ``(..., 3)`` [m], transformed."""
        points = np.asarray(points, dtype=float)
        return points @ self.rotation.T + self.translation

    def vectors(self, vectors: np.ndarray) -> np.ndarray:
        """Free vectors ``(..., 3)`` (velocities, forces), rotated."""
        return np.asarray(vectors, dtype=float) @ self.rotation.T

    def pose(self, pose: TorsoPose) -> TorsoPose:
        """A torso pose, transformed."""
        return TorsoPose(tuple(self.points(np.asarray(pose.position))), wrap_angle(pose.yaw + self.yaw))

    def quaternions(self, quaternions_xyzw: np.ndarray) -> np.ndarray:
        """Orientations ``(..., 4)`` (x, y, z, w), rotated about the vertical: ``q_z(yaw) * q``."""
        q = np.asarray(quaternions_xyzw, dtype=float)
        half = 0.5 * self.yaw
        sz, cz = math.sin(half), math.cos(half)
        x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
        out = np.stack([cz * x - sz * y, cz * y + sz * x, cz * z + sz * w, cz * w - sz * z], axis=-1)
        return out / np.linalg.norm(out, axis=-1, keepdims=True)


def align_motion(motion: Motion, transform: PlanarTransform, name: str | None = None) -> Motion:
    """A motion moved by a planar transform: the torso, the feet, the velocities and the forces.

    The joints, the contacts and the time axis are unchanged; the identity transform returns an equal
    motion.

    Args:
        motion: The motion.
        transform: The transform.
        name: The moved motion's name; the motion's own when ``None``.

    Returns:
        The moved motion.
    """
    if transform.is_identity(0.0):
        return motion if name is None else dataclasses.replace(motion, name=name)
    optional = {
        key: None if getattr(motion, key) is None else transform.vectors(getattr(motion, key))
        for key in ("base_linear_velocity", "base_angular_velocity", "contact_forces")
    }
    return dataclasses.replace(
        motion,
        name=name or motion.name,
        base_position=transform.points(motion.base_position),
        base_orientation=transform.quaternions(motion.base_orientation),
        foot_positions=transform.points(motion.foot_positions),
        **optional,
    )
