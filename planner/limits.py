"""The joint ranges the planner plans within: the URDF limits narrowed to keep each knee's bend.

ANYmal C's URDF bounds only the hip abduction joints (HAA); its hip flexion (HFE) and knee (KFE)
joints turn by +/- 3 pi. The planner keeps the standing posture's knee configuration (front knees
bent backwards, hind knees forwards: "X" stance) by planning within the ranges below, always inside
the URDF's limits, which the validator checks.
"""

from __future__ import annotations

import numpy as np

from library.robot import LEG_NAMES, RobotModel

# [rad], per joint kind, for front (LF, RF) and hind (LH, RH) legs.
_FRONT = {"HFE": (-0.6, 2.0), "KFE": (-2.6, -0.25)}
_HIND = {"HFE": (-2.0, 0.6), "KFE": (0.25, 2.6)}
HAA_MARGIN = 0.05  # [rad] kept from the URDF's HAA limits


def planning_joint_limits(robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """The lower and upper joint positions the planner uses, in ``robot.joint_names`` order [rad].

    Args:
        robot: The robot model.

    Returns:
        ``(lower, upper)``, each shape (12,), inside the URDF limits.
    """
    lower = robot.joint_lower.copy()
    upper = robot.joint_upper.copy()
    for leg, indices in zip(LEG_NAMES, robot.leg_joint_indices, strict=True):
        ranges = _FRONT if leg.endswith("F") else _HIND
        haa, hfe, kfe = indices
        lower[haa] += HAA_MARGIN
        upper[haa] -= HAA_MARGIN
        for index, kind in ((hfe, "HFE"), (kfe, "KFE")):
            lower[index] = max(lower[index], ranges[kind][0])
            upper[index] = min(upper[index], ranges[kind][1])
    return lower, upper
