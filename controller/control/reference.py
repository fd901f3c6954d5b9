"""A motion as a reference signal: positions interpolated at any time, velocities by differences.

Kinematic plans carry no velocities; this module differentiates them once (central differences on
the sample times) so a controller can ask for the reference state at any time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from library.motion import Motion
from library.robot import RobotModel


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


class MotionReference:
    """Positions and velocities of a motion at any time, in the robot model's joint order."""

    def __init__(self, motion: Motion, robot: RobotModel) -> None:
        order = motion.joint_order(robot)
        self.motion = motion
        self.t = motion.t
        self.base_position = motion.base_position
        self.base_quaternion = motion.base_orientation
        self.joint_positions = motion.joint_positions[:, order]
        self.foot_positions = motion.foot_positions[:, [motion.feet.index(name) for name in robot.foot_names]]
        self.contact = motion.contact[:, [motion.feet.index(name) for name in robot.foot_names]]
        self.base_linear_velocity = _differentiate(self.t, self.base_position)
        self.joint_velocities = _differentiate(self.t, self.joint_positions)
        self.foot_velocities = _differentiate(self.t, self.foot_positions)
        rotations = [pin.Quaternion(q).normalized().toRotationMatrix() for q in self.base_quaternion]
        omega = np.zeros((len(self.t), 3))
        for i in range(len(self.t) - 1):
            omega[i] = pin.log3(rotations[i + 1] @ rotations[i].T) / (self.t[i + 1] - self.t[i])
        omega[-1] = omega[-2]
        self.base_angular_velocity = omega

    @property
    def duration(self) -> float:
        """The motion's duration [s]."""
        return float(self.t[-1])

    def contact_at(self, time_s: float) -> np.ndarray:
        """The contact of the sample at or before ``time_s`` [s] (held at the ends), (4,) bool."""
        index = int(np.clip(np.searchsorted(self.t, time_s, side="right") - 1, 0, len(self.t) - 1))
        return self.contact[index].copy()

    def at(self, time_s: float) -> ReferenceState:
        """The reference at ``time_s`` [s] (held at the ends); contact of the sample at or before it."""
        t = self.t
        time_s = float(np.clip(time_s, t[0], t[-1]))
        i = int(np.clip(np.searchsorted(t, time_s, side="right") - 1, 0, len(t) - 2))
        alpha = (time_s - t[i]) / (t[i + 1] - t[i])

        def lerp(values: np.ndarray) -> np.ndarray:
            return (1 - alpha) * values[i] + alpha * values[i + 1]

        q0, q1 = pin.Quaternion(self.base_quaternion[i]), pin.Quaternion(self.base_quaternion[i + 1])
        quaternion = q0.slerp(alpha, q1).normalized()
        index = i + 1 if alpha >= 1.0 else i
        return ReferenceState(
            time_s=time_s,
            base_position=lerp(self.base_position),
            base_quaternion_xyzw=np.array(quaternion.coeffs()),
            base_linear_velocity=lerp(self.base_linear_velocity),
            base_angular_velocity=lerp(self.base_angular_velocity),
            joint_positions=lerp(self.joint_positions),
            joint_velocities=lerp(self.joint_velocities),
            foot_positions=lerp(self.foot_positions),
            foot_velocities=lerp(self.foot_velocities),
            contact=self.contact[index].copy(),
        )
