"""A motion as a reference signal: positions interpolated at any time, velocities by differences.

Kinematic plans carry no velocities; this module differentiates them once (central differences on
the sample times) so a controller can ask for the reference state at any time.

:meth:`MotionReference.resampled` builds the reference of a motion resampled coarsely (the ``resample``
disturbance): its samples at 0, ``interval``, 2 ``interval``, ... and the motion's last one, each the motion
interpolated there (:meth:`Motion.sample`, contact flags of the sample at or before). The ``cairn.motion/1``
format allows at most 0.05 s between samples; such a reference is built from arrays in memory, as a
controller's input only, and never becomes a :class:`Motion` (the format and its reader are unchanged).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from library.motion import Motion
from robots.model import RobotModel


@dataclass(frozen=True)
class ReferenceState:
    """The reference at one time (world frame; joints in the robot model's order).

    Attributes:
        time_s: [s].
        base_position: [m], (3,).
        base_quaternion_xyzw: (4,).
        base_linear_velocity: [m/s], (3,).
        base_angular_velocity: [rad/s], (3,).
        joint_positions: [rad], (12,).
        joint_velocities: [rad/s], (12,).
        foot_positions: [m], (4, 3).
        foot_velocities: [m/s], (4, 3).
        contact: (4,).
    """

    time_s: float
    base_position: np.ndarray
    base_quaternion_xyzw: np.ndarray
    base_linear_velocity: np.ndarray
    base_angular_velocity: np.ndarray
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    foot_positions: np.ndarray
    foot_velocities: np.ndarray
    contact: np.ndarray

    def __post_init__(self) -> None:
        if self.foot_positions.shape != (4, 3) or self.joint_positions.shape != (12,):
            raise ValueError("ReferenceState expects 4 feet and 12 joints")


def _differentiate(t: np.ndarray, values: np.ndarray) -> np.ndarray:
    return np.gradient(values, t, axis=0)


# The columns of MotionReference's interpolated fields in one row per sample (lerped at once by ``at``).
_PACKED = (
    ("base_position", (3,)),
    ("base_linear_velocity", (3,)),
    ("base_angular_velocity", (3,)),
    ("joint_positions", (12,)),
    ("joint_velocities", (12,)),
    ("foot_positions", (4, 3)),
    ("foot_velocities", (4, 3)),
)


class MotionReference:
    """Positions and velocities of a motion at any time, in the robot model's joint order.

    Attributes:
        motion: The motion it was made from.
        sample_interval_s: For a :meth:`resampled` reference, its interval [s]; ``None`` for the motion's
            own samples.
    """

    sample_interval_s: float | None = None

    def __init__(self, motion: Motion, robot: RobotModel) -> None:
        order = motion.joint_order(robot)
        feet = motion.foot_order(robot)
        self._build(
            motion,
            motion.t,
            motion.base_position,
            motion.base_orientation,
            motion.joint_positions[:, order],
            motion.foot_positions[:, feet],
            motion.contact[:, feet],
        )

    @classmethod
    def resampled(cls, motion: Motion, robot: RobotModel, interval_s: float) -> MotionReference:
        """The reference of a motion resampled every ``interval_s`` seconds (see the module docstring).

        Args:
            motion: The motion.
            robot: The robot model.
            interval_s: The time between the kept samples [s], > 0 (may exceed the format's 0.05 s).

        Returns:
            The reference; its ``t`` are ``0, interval_s, 2 interval_s, ...`` below the motion's duration,
            and the duration.

        Raises:
            ValueError: When ``interval_s`` is not a positive finite number.
        """
        interval = float(interval_s)
        if not (np.isfinite(interval) and interval > 0.0):
            raise ValueError(f"resampled: expected a positive interval [s], got {interval_s!r}")
        order = motion.joint_order(robot)
        feet = motion.foot_order(robot)
        duration = motion.duration
        # Exact multiples of the interval below the duration (one within 1 ns of it is the last sample).
        times = [k * interval for k in range(int(duration / interval) + 1) if k * interval < duration - 1e-9]
        times.append(duration)
        samples = [motion.sample(time) for time in times]
        return cls.from_samples(
            motion,
            np.array(times),
            np.array([s.base_position for s in samples]),
            np.array([s.base_orientation for s in samples]),
            np.array([s.joint_positions for s in samples])[:, order],
            np.array([s.foot_positions for s in samples])[:, feet],
            np.array([s.contact for s in samples], dtype=bool)[:, feet],
            interval,
        )

    @classmethod
    def from_samples(
        cls,
        motion: Motion,
        t: np.ndarray,
        base_position: np.ndarray,
        base_quaternion: np.ndarray,
        joint_positions: np.ndarray,
        foot_positions: np.ndarray,
        contact: np.ndarray,
        interval_s: float,
    ) -> MotionReference:
        """A reference of ``motion`` from samples other than its own (robot order, read-only after).

        Args:
            motion: The motion the samples stand for.
            t: Sample times (K,) [s].
            base_position: (K, 3) [m].
            base_quaternion: (K, 4) x, y, z, w.
            joint_positions: (K, 12) [rad], the model's joint order.
            foot_positions: (K, 4, 3) [m], ``robot.foot_names`` order.
            contact: (K, 4) bool.
            interval_s: The samples' interval [s] (``sample_interval_s``).
        """
        reference = cls.__new__(cls)
        reference._build(motion, t, base_position, base_quaternion, joint_positions, foot_positions, contact)
        for name in ("t", "base_position", "base_quaternion", "joint_positions", "foot_positions", "contact"):
            getattr(reference, name).flags.writeable = False
        reference.sample_interval_s = interval_s
        return reference

    def _build(
        self,
        motion: Motion,
        t: np.ndarray,
        base_position: np.ndarray,
        base_quaternion: np.ndarray,
        joint_positions: np.ndarray,
        foot_positions: np.ndarray,
        contact: np.ndarray,
    ) -> None:
        """Stores the samples (robot order) and differentiates them."""
        self.motion = motion
        self.t = t
        self.base_position = base_position
        self.base_quaternion = base_quaternion
        self.joint_positions = joint_positions
        self.foot_positions = foot_positions
        self.contact = contact
        self.base_linear_velocity = _differentiate(self.t, self.base_position)
        self.joint_velocities = _differentiate(self.t, self.joint_positions)
        self.foot_velocities = _differentiate(self.t, self.foot_positions)
        rotations = [pin.Quaternion(q).normalized().toRotationMatrix() for q in self.base_quaternion]
        omega = np.zeros((len(self.t), 3))
        for i in range(len(self.t) - 1):
            omega[i] = pin.log3(rotations[i + 1] @ rotations[i].T) / (self.t[i + 1] - self.t[i])
        omega[-1] = omega[-2]
        self.base_angular_velocity = omega
        # For at() and contact_at(): the sample times as Python floats (a bisection per call) and the
        # interpolated fields side by side, one row per sample (one interpolation per call).
        self._times = [float(x) for x in self.t]
        self._packed = np.concatenate(
            [np.reshape(getattr(self, name), (len(self.t), -1)) for name, _ in _PACKED], axis=1
        )
        self._columns = []
        start = 0
        for name, shape in _PACKED:
            size = int(np.prod(shape))
            self._columns.append((name, slice(start, start + size), shape))
            start += size

    def _sample_index(self, time_s: float) -> int:
        """The index of the sample at or before ``time_s`` [s] (0 before the first one), unclamped above."""
        return max(bisect.bisect_right(self._times, time_s) - 1, 0)

    @property
    def duration(self) -> float:
        """The motion's duration [s]."""
        return float(self.t[-1])

    def contact_at(self, time_s: float) -> np.ndarray:
        """The contact of the sample at or before ``time_s`` [s] (held at the ends), (4,) bool."""
        index = min(self._sample_index(time_s), len(self._times) - 1)
        return self.contact[index].copy()

    def at(self, time_s: float) -> ReferenceState:
        """The reference at ``time_s`` [s] (held at the ends); contact of the sample at or before it."""
        # np.clip, np.searchsorted and the per-field interpolation of before, on Python floats and one
        # packed row per sample: the same operations on the same numbers.
        times = self._times
        time_s = min(max(float(time_s), times[0]), times[-1])
        i = min(self._sample_index(time_s), len(times) - 2)
        alpha = (time_s - times[i]) / (times[i + 1] - times[i])
        packed = self._packed
        row = (1 - alpha) * packed[i] + alpha * packed[i + 1]
        fields = {name: row[columns].reshape(shape) for name, columns, shape in self._columns}
        q0, q1 = pin.Quaternion(self.base_quaternion[i]), pin.Quaternion(self.base_quaternion[i + 1])
        quaternion = q0.slerp(alpha, q1).normalized()
        index = i + 1 if alpha >= 1.0 else i
        return ReferenceState(
            time_s=time_s,
            base_quaternion_xyzw=np.array(quaternion.coeffs()),
            contact=self.contact[index].copy(),
            **fields,
        )
