"""A small motion for the MPC's tests: standing, then swinging one foot in a low arc, without the planner."""

from __future__ import annotations

import numpy as np

from library.motion import Motion
from robots.model import RobotModel


def swing_motion(
    robot: RobotModel,
    duration_s: float = 3.0,
    swing_leg: int = 1,
    swing_s: tuple[float, float] = (1.0, 1.6),
    height_m: float = 0.06,
) -> Motion:
    """The robot standing at the origin: it shifts its torso over the other three feet, swings foot
    ``swing_leg`` (``LEG_NAMES`` order) ``height_m`` up and down during ``swing_s``, and shifts back.

    The torso moves 60 % of the way to the centroid of the three stance feet in the 0.8 s before the swing
    and back in the 0.8 s after it; joints follow from the planner's leg IK (stance feet stay put).
    """
    from robots.inverse_kinematics import LegIK
    from robots.joint_ranges import planning_joint_limits

    ik = LegIK(robot, planning_joint_limits(robot))
    quaternion = np.array([0.0, 0.0, 0.0, 1.0])
    base0 = np.array([0.0, 0.0, robot.standing_base_height])
    q0 = robot.configuration(base0, quaternion, robot.standing_joint_positions)
    base0[2] -= robot.foot_positions(q0)[:, 2].min()  # soles on z = 0
    feet0 = robot.foot_positions(robot.configuration(base0, quaternion, robot.standing_joint_positions))
    others = [i for i in range(4) if i != swing_leg]
    shift = 0.6 * (feet0[others, :2].mean(axis=0) - base0[:2])
    t = np.round(np.arange(0.0, duration_s + 1e-9, 0.02), 6)
    bases, joints, feet = [], [], []
    contact = np.ones((len(t), 4), dtype=bool)
    guess = robot.standing_joint_positions.copy()
    for k, time_s in enumerate(t):
        before, after = swing_s[0] - time_s, time_s - swing_s[1]
        weight = 1.0 if before <= 0 and after <= 0 else max(0.0, 1.0 - max(before, after) / 0.8)
        weight = 0.5 - 0.5 * np.cos(np.pi * weight)  # smooth
        base = base0.copy()
        base[:2] += weight * shift
        targets = feet0.copy()
        if swing_s[0] < time_s < swing_s[1]:
            contact[k, swing_leg] = False
            phase = (time_s - swing_s[0]) / (swing_s[1] - swing_s[0])
            targets[swing_leg, 2] += height_m * np.sin(np.pi * phase)
        result = ik.solve(base, quaternion, targets, guess)
        if not result.converged(1e-6):
            raise ValueError(f"swing_motion: IK did not converge at t = {time_s}")
        guess = result.joint_positions
        bases.append(base)
        joints.append(result.joint_positions)
        feet.append(robot.foot_positions(robot.configuration(base, quaternion, result.joint_positions)))
    return Motion(
        name="swing",
        robot=robot.robot_id,
        scenario="flat",
        joint_names=robot.joint_names,
        feet=robot.foot_names,
        t=t,
        base_position=np.array(bases),
        base_orientation=np.tile(quaternion, (len(t), 1)),
        joint_positions=np.array(joints),
        contact=contact,
        foot_positions=np.array(feet),
    )
