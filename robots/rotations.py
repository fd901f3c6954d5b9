"""Rotation maths, one home: headings, angle wrapping, rotation matrices, roll-pitch-yaw (Pinocchio's).

Quaternions are x, y, z, w.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin


def wrap_angle(angle: float) -> float:
    """``angle`` [rad] wrapped to [-pi, pi): the same direction."""
    return (float(angle) + math.pi) % (2.0 * math.pi) - math.pi


def angle_distance(a: float, b: float) -> float:
    """The absolute difference of two angles [rad], in [0, pi]."""
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def yaw_of(quaternion_xyzw: np.ndarray) -> float:
    """The heading [rad] of an orientation: the angle of its x axis in the world's x-y plane."""
    x, y, z, w = np.asarray(quaternion_xyzw, dtype=float) / np.linalg.norm(quaternion_xyzw)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaws_of(quaternions_xyzw: np.ndarray) -> np.ndarray:
    """:func:`yaw_of` of each row of ``quaternions_xyzw`` (N, 4) [rad]."""
    q = np.asarray(quaternions_xyzw, dtype=float)
    x, y, z, w = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def rotation_z(yaw: float) -> np.ndarray:
    """The rotation by ``yaw`` [rad] about z, shape (3, 3)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_y(pitch: float) -> np.ndarray:
    """The rotation by ``pitch`` [rad] about y, shape (3, 3)."""
    c, s = math.cos(pitch), math.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotation_x(roll: float) -> np.ndarray:
    """The rotation by ``roll`` [rad] about x, shape (3, 3)."""
    c, s = math.cos(roll), math.sin(roll)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def planar_rotation(yaw: float) -> np.ndarray:
    """The 2-D rotation by ``yaw`` [rad], shape (2, 2)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def yaw_quaternion_xyzw(yaw: float) -> np.ndarray:
    """A rotation about the world z axis by ``yaw`` [rad] as a quaternion x, y, z, w."""
    return np.array([0.0, 0.0, np.sin(yaw / 2.0), np.cos(yaw / 2.0)])


def quaternion_xyzw_to_rpy(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (ZYX Euler angles) [rad] of a quaternion x, y, z, w."""
    rotation = pin.Quaternion(np.asarray(quaternion_xyzw, dtype=float)).normalized().toRotationMatrix()
    return np.array(pin.rpy.matrixToRpy(rotation))


def rpy_to_quaternion_xyzw(rpy: np.ndarray) -> np.ndarray:
    """A quaternion x, y, z, w of roll, pitch, yaw (ZYX Euler angles) [rad]."""
    rotation = pin.rpy.rpyToMatrix(np.asarray(rpy, dtype=float))
    return np.array(pin.Quaternion(rotation).coeffs())
