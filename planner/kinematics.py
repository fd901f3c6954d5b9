"""CasADi forward kinematics and centre of mass, built from the Pinocchio model's joint tree.

``pinocchio.casadi`` is not part of the pip ``pin`` wheel, so the expressions are assembled here from
the model's joint placements, joint axes, frame placements and link inertias. They are symbolic in
the base pose and the 12 joint positions and are tested against Pinocchio (``tests/test_kinematics.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from robots.model import RobotModel


def rotation_rpy(rpy: ca.SX) -> ca.SX:
    """The rotation matrix ``Rz(yaw) Ry(pitch) Rx(roll)`` of roll, pitch, yaw [rad] (world from base)."""
    roll, pitch, yaw = rpy[0], rpy[1], rpy[2]
    cr, sr, cp, sp, cy, sy = (
        ca.cos(roll),
        ca.sin(roll),
        ca.cos(pitch),
        ca.sin(pitch),
        ca.cos(yaw),
        ca.sin(yaw),
    )
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr),
    )


def _axis_rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rodrigues' rotation about a unit ``axis`` by a symbolic ``angle`` [rad]."""
    x, y, z = (float(a) for a in axis)
    c, s = ca.cos(angle), ca.sin(angle)
    t = 1.0 - c
    return ca.vertcat(
        ca.horzcat(t * x * x + c, t * x * y - s * z, t * x * z + s * y),
        ca.horzcat(t * x * y + s * z, t * y * y + c, t * y * z - s * x),
        ca.horzcat(t * x * z - s * y, t * y * z + s * x, t * z * z + c),
    )


def _joint_axis(joint: pin.JointModel) -> np.ndarray:
    """The rotation axis of a revolute joint in its own frame."""
    name = joint.shortname()
    fixed_axes = {
        "JointModelRX": (1.0, 0.0, 0.0),
        "JointModelRY": (0.0, 1.0, 0.0),
        "JointModelRZ": (0.0, 0.0, 1.0),
    }
    if name in fixed_axes:
        return np.array(fixed_axes[name])
    if name == "JointModelRevoluteUnaligned":
        return np.array(joint.extract().axis, dtype=float)
    raise ValueError(f"unsupported joint type {name} (expected a revolute joint)")


@dataclass(frozen=True)
class KinematicsExpressions:
    """Symbolic whole-body kinematics of one configuration.

    Attributes:
        joint_rotations_world: Per model joint (index 1..njoints-1), its world rotation (3x3 SX).
        joint_positions_world: Per model joint, its world position (3x1 SX) [m].
        foot_positions_world: Per foot in canonical ``LEG_NAMES`` order, the foot frame position (3x1 SX) [m].
        foot_rotations_world: Per foot, the foot frame rotation (3x3 SX).
        center_of_mass_world: The whole-body centre of mass (3x1 SX) [m].
    """

    joint_rotations_world: tuple[ca.SX, ...]
    joint_positions_world: tuple[ca.SX, ...]
    foot_positions_world: tuple[ca.SX, ...]
    foot_rotations_world: tuple[ca.SX, ...]
    center_of_mass_world: ca.SX


def kinematics_expressions(
    robot: RobotModel, base_position: ca.SX, base_rotation: ca.SX, joint_positions: ca.SX
) -> KinematicsExpressions:
    """Builds the forward kinematics and centre of mass as CasADi expressions.

    Args:
        robot: The robot model.
        base_position: Base position in the world frame [m], 3x1.
        base_rotation: World-from-base rotation, 3x3.
        joint_positions: Joint positions in ``robot.joint_names`` order [rad], 12x1.

    Returns:
        The expressions.
    """
    model = robot.model
    rotations: list[ca.SX | None] = [None] * model.njoints
    positions: list[ca.SX | None] = [None] * model.njoints
    rotations[1], positions[1] = base_rotation, base_position
    for j in range(2, model.njoints):
        parent = model.parents[j]
        placement = model.jointPlacements[j]
        q_index = model.joints[j].idx_q - 7
        r_parent, p_parent = rotations[parent], positions[parent]
        positions[j] = p_parent + r_parent @ ca.DM(placement.translation)
        local = ca.DM(placement.rotation) @ _axis_rotation(
            _joint_axis(model.joints[j]), joint_positions[q_index]
        )
        rotations[j] = r_parent @ local
    com = ca.SX.zeros(3, 1)
    total_mass = 0.0
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        com += inertia.mass * (positions[j] + rotations[j] @ ca.DM(inertia.lever))
        total_mass += inertia.mass
    feet_p, feet_r = [], []
    for fid in robot.foot_frame_ids:
        frame = model.frames[fid]
        parent = frame.parentJoint
        feet_p.append(positions[parent] + rotations[parent] @ ca.DM(frame.placement.translation))
        feet_r.append(rotations[parent] @ ca.DM(frame.placement.rotation))
    return KinematicsExpressions(
        joint_rotations_world=tuple(rotations[1:]),
        joint_positions_world=tuple(positions[1:]),
        foot_positions_world=tuple(feet_p),
        foot_rotations_world=tuple(feet_r),
        center_of_mass_world=com / total_mass,
    )


def kinematics_function(robot: RobotModel) -> ca.Function:
    """A CasADi function of one configuration given by a rotation matrix.

    The function maps ``(base_position (3), base_rotation (3x3), joint_positions (12))`` to
    ``(foot_positions (3x4, one column per foot in LEG_NAMES order) [m], center_of_mass (3) [m])``.

    Args:
        robot: The robot model.

    Returns:
        The function ``fk``.
    """
    p = ca.SX.sym("base_position", 3)
    r = ca.SX.sym("base_rotation", 3, 3)
    q = ca.SX.sym("joint_positions", 12)
    expr = kinematics_expressions(robot, p, r, q)
    feet = ca.horzcat(*expr.foot_positions_world)
    return ca.Function("fk", [p, r, q], [feet, expr.center_of_mass_world], ["p", "R", "q"], ["feet", "com"])


def kinematics_function_rpy(robot: RobotModel) -> ca.Function:
    """Like :func:`kinematics_function`, with the base orientation as roll, pitch, yaw [rad].

    Args:
        robot: The robot model.

    Returns:
        The function ``fk_rpy(p (3), rpy (3), q (12)) -> (feet 3x4 [m], com 3 [m])``.
    """
    p = ca.SX.sym("base_position", 3)
    rpy = ca.SX.sym("base_rpy", 3)
    q = ca.SX.sym("joint_positions", 12)
    expr = kinematics_expressions(robot, p, rotation_rpy(rpy), q)
    feet = ca.horzcat(*expr.foot_positions_world)
    return ca.Function(
        "fk_rpy", [p, rpy, q], [feet, expr.center_of_mass_world], ["p", "rpy", "q"], ["feet", "com"]
    )
