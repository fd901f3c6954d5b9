"""Planar alignment: invariants of the transform and of a motion moved by it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from controller.compose.alignment import PlanarTransform, TorsoPose, align_motion, torso_pose
from controller.errors import ControllerInputError

from .mpc_helpers import swing_motion


@pytest.fixture(scope="module")
def motion(robot):
    return dataclasses.replace(swing_motion(robot), frame="relative")


def _yaw(quaternion_xyzw):
    return pin.rpy.matrixToRpy(pin.Quaternion(np.asarray(quaternion_xyzw)).toRotationMatrix())[2]


def test_a_motion_aligned_onto_its_own_start_is_unchanged(motion):
    transform = PlanarTransform.between(torso_pose(motion, 0), torso_pose(motion, 0))
    assert transform.is_identity(1e-12)
    aligned = align_motion(motion, transform)
    for key in ("base_position", "base_orientation", "foot_positions", "joint_positions", "contact", "t"):
        np.testing.assert_allclose(getattr(aligned, key), getattr(motion, key), atol=1e-12)


def test_alignment_maps_the_first_pose_onto_the_target(motion):
    target = TorsoPose((1.2, -0.4, 0.62), 2.5)
    aligned = align_motion(motion, PlanarTransform.between(torso_pose(motion, 0), target))
    first = torso_pose(aligned, 0)
    np.testing.assert_allclose(first.position, target.position, atol=1e-12)
    assert abs(first.yaw - target.yaw) < 1e-12
    # The feet keep their place relative to the torso, and the joints are untouched.
    relative = motion.foot_positions - motion.base_position[:, None]
    moved = aligned.foot_positions - aligned.base_position[:, None]
    np.testing.assert_allclose(np.linalg.norm(moved, axis=-1), np.linalg.norm(relative, axis=-1), atol=1e-12)
    np.testing.assert_array_equal(aligned.joint_positions, motion.joint_positions)
    np.testing.assert_allclose(np.linalg.norm(aligned.base_orientation, axis=1), 1.0, atol=1e-12)


def test_aligned_feet_are_the_forward_kinematics_of_the_aligned_configurations(robot, motion):
    aligned = align_motion(motion, PlanarTransform(0.3, -0.2, 0.05, -1.1))
    for index in (0, 40, -1):
        feet = robot.foot_positions(aligned.configuration(index, robot))
        np.testing.assert_allclose(feet, aligned.foot_positions[index], atol=1e-9)


@pytest.mark.parametrize("yaw", [0.4, -2.0, math.pi])
def test_alignment_commutes_with_yaw(motion, yaw):
    """Aligning onto a rotated target equals rotating the motion aligned onto the target."""
    target = TorsoPose((0.5, 0.3, 0.5), 0.7)
    rotation = PlanarTransform(yaw=yaw)
    start = torso_pose(motion, 0)
    rotated_target = rotation.pose(target)
    direct = align_motion(motion, PlanarTransform.between(start, rotated_target))
    then_rotated = align_motion(align_motion(motion, PlanarTransform.between(start, target)), rotation)
    for key in ("base_position", "foot_positions"):
        np.testing.assert_allclose(getattr(direct, key), getattr(then_rotated, key), atol=1e-12)
    dots = np.abs(np.sum(direct.base_orientation * then_rotated.base_orientation, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-12)  # the same rotations (q and -q alike)


def test_composition_and_inverse_of_transforms():
    a, b = PlanarTransform(0.3, -1.0, 0.2, 0.8), PlanarTransform(-0.5, 0.1, -0.1, -2.9)
    points = np.random.default_rng(0).normal(size=(5, 3))
    np.testing.assert_allclose(a.then(b).points(points), b.points(a.points(points)), atol=1e-12)
    assert a.then(a.inverse()).is_identity(1e-12)
    quaternion = np.array([0.1, -0.2, 0.3, 0.9]) / np.linalg.norm([0.1, -0.2, 0.3, 0.9])
    turned = a.quaternions(quaternion)
    expected = a.rotation @ pin.Quaternion(quaternion).toRotationMatrix()
    np.testing.assert_allclose(pin.Quaternion(turned).toRotationMatrix(), expected, atol=1e-12)


def test_bad_values_are_refused():
    with pytest.raises(ControllerInputError, match=r"PlanarTransform\.yaw"):
        PlanarTransform(yaw=float("nan"))
    with pytest.raises(ControllerInputError, match=r"TorsoPose\.position"):
        TorsoPose((0.0, 1.0), 0.0)
