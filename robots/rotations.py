"""Quaternions (x, y, z, w) and roll-pitch-yaw angles of base orientations, with Pinocchio's conventions."""

from __future__ import annotations

import numpy as np
import pinocchio as pin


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
