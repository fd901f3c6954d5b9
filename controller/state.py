"""The robot's state as the controllers see it, in Pinocchio's conventions.

This module is the bottom of the controller package: it imports neither MuJoCo nor any controller (only
:mod:`controller.trusted`). The simulator (``controller.sim``) produces these states, the sensor delays
and perturbs them, and the controllers (``controller.control``) read them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.trusted import trusted


def rotation_from_xyzw(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """The rotation matrix of a quaternion in cairn's order (normalised first).

    Args:
        quaternion_xyzw: Quaternion ``x, y, z, w``, shape (4,), finite and nonzero.

    Returns:
        The rotation matrix world-from-body, shape (3, 3).

    Raises:
        ValueError: The quaternion has the wrong shape, is not finite or is zero.
    """
    q = np.asarray(quaternion_xyzw, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(f"quaternion: expected 4 finite numbers (x, y, z, w), got {q!r}")
    norm = float(np.linalg.norm(q))
    if norm < 1e-9:
        raise ValueError("quaternion: expected a nonzero quaternion, got zero")
    x, y, z, w = q / norm
    return np.array(
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
            [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
            [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
        ]
    )


def frozen_array(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    """A read-only float copy of ``value``; raises ``ValueError`` naming ``name`` unless it has ``shape``."""
    array = np.array(value, dtype=float)
    if array.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {array.shape}")
    array.setflags(write=False)
    return array


def _owned(value: object, shape: tuple[int, ...], dtype: type) -> bool:
    """Whether ``value`` is an ndarray of ``shape`` and ``dtype`` that owns its (writeable) memory."""
    return (
        type(value) is np.ndarray
        and value.shape == shape
        and value.dtype == dtype
        and value.base is None
        and value.flags.writeable
    )


@dataclass(frozen=True)
class RobotState:
    """The robot's state (simulated, or measured by the sensor), in Pinocchio's conventions.

    Attributes:
        time: Simulated time since the last reset [s].
        q: Configuration ``[base position (3, world) [m], base quaternion x, y, z, w (4), joint positions (12,
            joint_names order) [rad]]``, shape (19,).
        v: Velocity ``[base linear velocity (3, base frame) [m/s], base angular velocity (3, base frame)
            [rad/s], joint velocities (12) [rad/s]]``, shape (18,).
        foot_contact: Per foot (``robot.foot_names`` order), whether it presses on the terrain with at least
            :data:`controller.sim.simulator.CONTACT_MIN_NORMAL_FORCE` (a contact estimator's output),
            shape (4,); ``None`` when not sensed.
    """

    time: float
    q: np.ndarray
    v: np.ndarray
    foot_contact: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not math.isfinite(self.time):
            raise ValueError(f"time: expected a finite number, got {self.time}")
        object.__setattr__(self, "q", frozen_array(self.q, (19,), "q"))
        object.__setattr__(self, "v", frozen_array(self.v, (18,), "v"))
        if self.foot_contact is not None:
            contact = np.array(self.foot_contact, dtype=bool)
            if contact.shape != (4,):
                raise ValueError(f"foot_contact: expected shape (4,), got {contact.shape}")
            contact.setflags(write=False)
            object.__setattr__(self, "foot_contact", contact)

    @classmethod
    def owning(
        cls, time: float, q: np.ndarray, v: np.ndarray, foot_contact: np.ndarray | None = None
    ) -> RobotState:
        """The state of arrays its producer made for it alone: they are frozen in place, not copied.

        For the simulator and the sensor, which build new ``q`` and ``v`` every control tick; the same
        checks as the constructor, without its copies. Arrays that are not float (bool for
        ``foot_contact``) ndarrays of the right shapes take the constructor's (copying) path.

        Args:
            time: Simulated time [s], finite.
            q: Configuration (19,), float64; made read-only.
            v: Velocity (18,), float64; made read-only.
            foot_contact: Per foot whether it presses (4,), bool, or ``None``; made read-only.

        Raises:
            ValueError: As the constructor.
        """
        if not (
            _owned(q, (19,), np.float64)
            and _owned(v, (18,), np.float64)
            and (foot_contact is None or _owned(foot_contact, (4,), np.bool_))
            and math.isfinite(time)
        ):
            return cls(time=time, q=q, v=v, foot_contact=foot_contact)
        for array in (q, v, foot_contact):
            if array is not None:
                array.flags.writeable = False
        return trusted(cls, time=time, q=q, v=v, foot_contact=foot_contact)

    @property
    def base_position(self) -> np.ndarray:
        """Torso position, world frame [m], shape (3,)."""
        return self.q[0:3]

    @property
    def base_quaternion_xyzw(self) -> np.ndarray:
        """Torso orientation, unit quaternion ``x, y, z, w`` (world from base), shape (4,)."""
        return self.q[3:7]

    @property
    def base_rotation(self) -> np.ndarray:
        """Torso orientation as the rotation matrix world-from-base, shape (3, 3)."""
        return rotation_from_xyzw(self.q[3:7])

    @property
    def joint_positions(self) -> np.ndarray:
        """Joint positions in ``joint_names`` order [rad], shape (12,)."""
        return self.q[7:]

    @property
    def joint_velocities(self) -> np.ndarray:
        """Joint velocities in ``joint_names`` order [rad/s], shape (12,)."""
        return self.v[6:]

    @property
    def base_linear_velocity_world(self) -> np.ndarray:
        """Velocity of the torso origin, world frame [m/s], shape (3,)."""
        return self.base_rotation @ self.v[0:3]

    @property
    def base_angular_velocity_world(self) -> np.ndarray:
        """Torso angular velocity, world frame [rad/s], shape (3,)."""
        return self.base_rotation @ self.v[3:6]
