"""``robots.rotations``: headings against Pinocchio's roll-pitch-yaw, wrapping, and the rotation matrices."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from robots.rotations import (
    angle_distance,
    planar_rotation,
    quaternion_xyzw_to_rpy,
    rotation_x,
    rotation_y,
    rotation_z,
    rpy_to_quaternion_xyzw,
    wrap_angle,
    yaw_of,
    yaw_quaternion_xyzw,
    yaws_of,
)

RNG = np.random.default_rng(7)
QUATERNIONS = RNG.normal(size=(50, 4)) * RNG.uniform(0.5, 2.0, size=(50, 1))  # not unit


def test_the_heading_is_pinocchios_yaw_of_the_normalised_quaternion():
    for q in QUATERNIONS:
        assert yaw_of(q) == pytest.approx(quaternion_xyzw_to_rpy(q)[2], abs=1e-12)
    assert yaws_of(QUATERNIONS) == pytest.approx([yaw_of(q) for q in QUATERNIONS], abs=1e-15)


@pytest.mark.parametrize("yaw", [-3.0, -0.4, 0.0, 1.2, 3.1])
def test_a_yaw_quaternion_has_its_yaw_and_round_trips_through_rpy(yaw):
    q = yaw_quaternion_xyzw(yaw)
    assert yaw_of(q) == pytest.approx(yaw, abs=1e-12)
    rpy = np.array([0.1, -0.2, yaw])
    assert quaternion_xyzw_to_rpy(rpy_to_quaternion_xyzw(rpy)) == pytest.approx(rpy, abs=1e-12)


@pytest.mark.parametrize(
    ("angle", "wrapped"),
    [(math.pi, -math.pi), (-math.pi, -math.pi), (1.5 * math.pi, -0.5 * math.pi), (0.3, 0.3)],
)
def test_angles_wrap_into_minus_pi_to_pi(angle, wrapped):
    assert wrap_angle(angle) == pytest.approx(wrapped)
    assert -math.pi <= wrap_angle(angle + 40 * math.pi) < math.pi


def test_the_distance_of_two_angles_is_the_short_way_round():
    assert angle_distance(3.1, -3.1) == pytest.approx(2 * math.pi - 6.2)
    assert angle_distance(0.2, 0.5) == pytest.approx(0.3) and angle_distance(0.5, 0.2) == pytest.approx(0.3)


@pytest.mark.parametrize("angle", [-2.0, 0.0, 0.7])
def test_the_rotation_matrices_are_pinocchios_about_each_axis(angle):
    for rotation, axis in ((rotation_x, [1.0, 0, 0]), (rotation_y, [0, 1.0, 0]), (rotation_z, [0, 0, 1.0])):
        assert rotation(angle) == pytest.approx(pin.AngleAxis(angle, np.array(axis)).matrix(), abs=1e-15)
    assert planar_rotation(angle) == pytest.approx(rotation_z(angle)[:2, :2], abs=1e-15)
