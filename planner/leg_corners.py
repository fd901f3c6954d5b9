"""The corners of the upper legs' collision shapes as CasADi expressions of a configuration.

The refinement NLP (``planner.refinement``) sees the torso and the feet; an overhead box the torso ducks
under can still meet a thigh that rises above the torso (Go2's hind thighs, crouched). This module gives the
bounding-box corners of every leg shape in the ``hip``, ``thigh`` and ``knee`` groups
(:data:`robots.shapes.LINK_GROUPS`), in the world frame, so the NLP can keep them under such a box. A shape's
box contains it, so a corner held clear holds the shape clear (conservatively).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.kinematics import kinematics_expressions, rotation_rpy
from robots.model import RobotModel
from robots.shapes import box_corners_local

UPPER_LEG_GROUPS = ("hip", "thigh", "knee")
"""The link groups whose corners :func:`upper_leg_corners_function` gives."""


def upper_leg_corners_joint(robot: RobotModel) -> list[tuple[int, np.ndarray]]:
    """Per upper-leg shape, its parent joint and its bounding box's corners in that frame [m], (8, 3)."""
    return [(joint, corners) for _, joint, corners in _upper_leg_shapes(robot)]


def upper_leg_shape_legs(robot: RobotModel) -> list[int]:
    """Per upper-leg shape (the order of :func:`upper_leg_corners_joint`), its leg's canonical index."""
    return [leg for leg, _, _ in _upper_leg_shapes(robot)]


def _upper_leg_shapes(robot: RobotModel) -> list[tuple[int, int, np.ndarray]]:
    shapes = []
    for shape in robot.leg_shapes:
        if shape.group not in UPPER_LEG_GROUPS:
            continue
        corners = np.array([shape.placement_joint.act(c) for c in box_corners_local(shape.geometry)])
        shapes.append((robot.leg_names.index(shape.leg), shape.parent_joint, corners))
    return shapes


def upper_leg_corners_function(robot: RobotModel) -> ca.Function:
    """``corners(p (3), rpy (3), q (12)) -> (3, 8 S)``: every upper-leg corner in the world frame [m].

    Args:
        robot: The robot model.

    Returns:
        The function; columns ``8 s .. 8 s + 7`` are shape ``s`` of :func:`upper_leg_corners_joint`.
    """
    p = ca.SX.sym("base_position", 3)
    rpy = ca.SX.sym("base_rpy", 3)
    q = ca.SX.sym("joint_positions", 12)
    expr = kinematics_expressions(robot, p, rotation_rpy(rpy), q)
    columns = []
    for joint, corners in upper_leg_corners_joint(robot):
        rotation, position = expr.joint_rotations_world[joint - 1], expr.joint_positions_world[joint - 1]
        columns.append(ca.repmat(position, 1, 8) + rotation @ ca.DM(corners.T))
    outputs = [ca.horzcat(*columns)]
    return ca.Function("upper_leg_corners", [p, rpy, q], outputs, ["p", "rpy", "q"], ["corners"])
