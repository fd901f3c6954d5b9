"""From refined knots to a densely sampled motion (``cairn.motion/1``).

Between knots the torso pose (position and roll, pitch, yaw) follows a monotone cubic (PCHIP)
interpolation in time, which never overshoots the knots. A stance foot stays exactly at its foothold;
a swing foot follows a PCHIP curve through its five swing knots (lift-off, raised, apex, lowered,
touchdown). The joint positions at every sample are found by leg inverse kinematics for those foot
positions, started from the knots' joints interpolated linearly, so the stance feet do not slide
between knots. Samples are ``sample_dt`` apart, plus the knot times themselves.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from library.motion import Motion
from library.robot import RobotModel, rpy_to_quaternion_xyzw
from planner.errors import PlanningError
from planner.inverse_kinematics import LegIK
from planner.refinement import RefinementResult
from planner.schedule import KnotSchedule

_IK_TOLERANCE = 1e-5  # [m]


def sample_times(knot_times: np.ndarray, dt: float) -> np.ndarray:
    """A time grid ``dt`` apart that contains every knot time [s].

    Grid points closer than ``dt / 5`` to a knot are dropped, so no gap exceeds ``1.2 dt``.
    """
    end = float(knot_times[-1])
    grid = np.arange(0.0, end, dt)
    keep = np.min(np.abs(grid[:, None] - knot_times[None, :]), axis=1) > 0.2 * dt
    return np.unique(np.concatenate([grid[keep], knot_times]))


def densify(
    robot: RobotModel,
    schedule: KnotSchedule,
    refined: RefinementResult,
    dt: float,
    name: str,
    scenario_name: str,
    provenance: dict,
) -> Motion:
    """Samples refined knots into a motion.

    Args:
        robot: The robot model.
        schedule: The knot schedule (times, contacts, footholds).
        refined: The NLP's knots.
        dt: The sample spacing [s].
        name: The motion's name.
        scenario_name: The scenario's name.
        provenance: The motion's provenance.

    Returns:
        The motion; its foot positions are Pinocchio's forward kinematics of its configurations.

    Raises:
        PlanningError: Stage ``refinement`` when a sample's feet cannot be reached.
    """
    times = schedule.times
    t = sample_times(times, dt)
    base = refined.base.copy()
    base[:, 5] = np.unwrap(base[:, 5])
    base_t = PchipInterpolator(times, base, axis=0)(t)
    knot_feet = np.array(
        [
            robot.foot_positions(robot.configuration(b[:3], rpy_to_quaternion_xyzw(b[3:]), q))
            for b, q in zip(refined.base, refined.joints, strict=True)
        ]
    )
    contact = np.ones((len(t), 4), dtype=bool)
    feet = np.zeros((len(t), 4, 3))
    # Stance feet: the foothold of the knot at or before each sample (constant while in contact).
    index = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
    feet[:] = schedule.foot_targets[index]
    for k in range(len(times)):
        if schedule.phase[k] != "lift":
            continue
        leg = int(np.flatnonzero(~schedule.contact[k + 1])[0])
        span = slice(k, k + 5)  # lift, three swing knots, touchdown
        curve = PchipInterpolator(times[span], knot_feet[span, leg], axis=0)
        inside = (t > times[k]) & (t < times[k + 4])
        contact[inside, leg] = False
        feet[inside, leg] = curve(t[inside])
    joints_linear = np.column_stack([np.interp(t, times, refined.joints[:, j]) for j in range(12)])
    ik = LegIK(robot)
    joints = np.zeros((len(t), 12))
    quaternions = np.array([rpy_to_quaternion_xyzw(r) for r in base_t[:, 3:]])
    foot_positions = np.zeros_like(feet)
    data = robot.create_data()
    for i in range(len(t)):
        solved = ik.solve(base_t[i, :3], quaternions[i], feet[i], joints_linear[i], tolerance=1e-9)
        if not solved.converged(_IK_TOLERANCE):
            leg = int(np.argmax(solved.foot_errors))
            raise PlanningError(
                "refinement",
                f"the sample at t = {t[i]:.2f} s cannot place foot {robot.foot_names[leg]} "
                f"(off by {solved.foot_errors[leg]:.4f} m)",
            )
        joints[i] = solved.joint_positions
        q = robot.configuration(base_t[i, :3], quaternions[i], joints[i])
        foot_positions[i] = robot.foot_positions(q, data)
    return Motion(
        name=name,
        robot=robot.robot_id,
        scenario=scenario_name,
        joint_names=robot.joint_names,
        feet=robot.foot_names,
        t=t,
        base_position=base_t[:, :3],
        base_orientation=quaternions,
        joint_positions=joints,
        contact=contact,
        foot_positions=foot_positions,
        provenance=provenance,
    )
