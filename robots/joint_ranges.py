"""The joint ranges plans stay within: the URDF limits narrowed to keep each leg's standing knee bend.

A URDF may let the hip flexion and knee turn by +/- 3 pi (ANYmal C's does) or bound them loosely; inverse
kinematics then finds knees bent either way. Plans keep the standing posture's configuration (ANYmal's "X":
front knees bent backwards, hind knees forwards; Go2's knees all bent backwards) by a rule on each leg's
standing angles, inside the URDF's limits (which the validator checks):

* hip abduction: within :data:`HAA_SPAN` of standing, and :data:`HAA_MARGIN` inside the URDF's limits;
* hip flexion: within :data:`HFE_SPAN` of standing;
* knee: bent the standing way, by :data:`KFE_BEND` (from straight).

On ANYmal C the rule gives the ranges its planner was built with (front HFE (-0.6, 2.0), KFE (-2.6, -0.25),
hind mirrored).
"""

from __future__ import annotations

import math

import numpy as np

from robots.model import RobotModel

HAA_MARGIN = 0.05
"""Kept from the URDF's hip abduction limits [rad]."""
HAA_SPAN = 0.6
"""The largest hip abduction away from standing [rad]."""
HFE_SPAN = 1.3
"""The largest hip flexion away from standing [rad]."""
KFE_BEND = (0.25, 2.6)
"""The knee's bend from straight, least and most [rad], the sign of the standing bend."""


def planning_joint_limits(robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """The lower and upper joint positions plans stay within, in ``robot.joint_names`` order [rad].

    Args:
        robot: The robot model.

    Returns:
        ``(lower, upper)``, each shape (J,), inside the URDF limits.
    """
    lower = robot.joint_lower.copy()
    upper = robot.joint_upper.copy()
    standing = robot.standing_joint_positions
    for haa, hfe, kfe in robot.leg_joint_indices:
        lower[haa] += HAA_MARGIN
        upper[haa] -= HAA_MARGIN
        bend = math.copysign(1.0, standing[kfe])
        ranges = {
            haa: (standing[haa] - HAA_SPAN, standing[haa] + HAA_SPAN),
            hfe: (standing[hfe] - HFE_SPAN, standing[hfe] + HFE_SPAN),
            kfe: sorted((bend * KFE_BEND[0], bend * KFE_BEND[1])),
        }
        for index, (low, high) in ranges.items():
            lower[index] = max(lower[index], round(low, 6))
            upper[index] = min(upper[index], round(high, 6))
    return lower, upper
