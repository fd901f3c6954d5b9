"""Leg inverse kinematics: reaches targets made by forward kinematics, within the planning limits."""

import numpy as np
import pytest

from robots.inverse_kinematics import IKResult, LegIK
from robots.joint_ranges import planning_joint_limits
from robots.rotations import rpy_to_quaternion_xyzw


def test_reaches_forward_kinematics_targets_at_random_configurations(robot):
    rng = np.random.default_rng(0)
    ik = LegIK(robot, planning_joint_limits(robot))
    for _ in range(30):
        joints = rng.uniform(ik.lower, ik.upper)
        # keep targets away from singular, fully stretched legs
        joints = 0.5 * joints + 0.5 * robot.standing_joint_positions
        base = rng.uniform(-1, 1, 3)
        quat = rpy_to_quaternion_xyzw(rng.uniform(-0.3, 0.3, 3))
        targets = robot.foot_positions(robot.configuration(base, quat, joints))
        result = ik.solve(base, quat, targets, robot.standing_joint_positions)
        assert result.converged(1e-6), result.foot_errors
        assert np.all(result.joint_positions >= ik.lower - 1e-12)
        assert np.all(result.joint_positions <= ik.upper + 1e-12)


def test_unreachable_target_reports_its_error(robot):
    ik = LegIK(robot, planning_joint_limits(robot))
    targets = robot.standing_foot_positions_base.copy()
    targets[0, 2] = -2.0  # two metres below the base
    result = ik.solve(np.zeros(3), np.array([0, 0, 0, 1.0]), targets, robot.standing_joint_positions)
    assert not result.converged()
    assert result.foot_errors[0] > 1.0 and np.all(result.foot_errors[1:] < 1e-6)


def test_only_the_chosen_legs_move(robot):
    ik = LegIK(robot, planning_joint_limits(robot))
    targets = robot.standing_foot_positions_base + np.array([0.05, 0.0, 0.03])
    start = robot.standing_joint_positions
    result = ik.solve(np.zeros(3), np.array([0, 0, 0, 1.0]), targets, start, legs=(1,))
    moved = np.flatnonzero(np.abs(result.joint_positions - start) > 1e-12)
    assert set(moved) <= set(robot.leg_joint_indices[1])


def test_result_checks_shapes():
    with pytest.raises(ValueError):
        IKResult(np.zeros(11), np.zeros(4))
