"""The planner's joint ranges."""

import numpy as np

from robots.joint_ranges import planning_joint_limits


def test_planning_limits_lie_inside_the_urdf_limits(robot):
    lower, upper = planning_joint_limits(robot)
    assert np.all(lower >= robot.joint_lower) and np.all(upper <= robot.joint_upper)
    assert np.all(lower < upper)


def test_standing_posture_is_inside_the_planning_limits(robot):
    lower, upper = planning_joint_limits(robot)
    assert np.all(robot.standing_joint_positions > lower) and np.all(robot.standing_joint_positions < upper)


def test_knee_ranges_keep_the_standing_bend(robot):
    lower, upper = planning_joint_limits(robot)
    for leg, indices in zip(("LF", "RF", "LH", "RH"), robot.leg_joint_indices, strict=True):
        kfe = indices[2]
        sign = np.sign(robot.standing_joint_positions[kfe])
        assert np.sign(lower[kfe]) == sign and np.sign(upper[kfe]) == sign, leg
