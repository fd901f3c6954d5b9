"""From refined knots to a densely sampled motion (``cairn.motion/1``).

Between knots the torso pose (position and roll, pitch, yaw) follows a monotone cubic (PCHIP)
interpolation in time, which never overshoots the knots. A stance foot stays exactly at its foothold;
a swing foot follows a PCHIP curve through its five swing knots (lift-off, raised, apex, lowered,
touchdown). The joint positions at every sample are found by leg inverse kinematics for those foot
positions, started from the knots' joints interpolated linearly, so the stance feet do not slide
between knots. Where the interpolated torso does not reach a foot (the NLP holds the feet within reach
at the knots only), that sample's torso moves toward it, by at most :data:`REACH_REPAIR_M`. Samples are
``sample_dt`` apart, plus the knot times themselves; a motion has at most
:data:`~library.motion.MAX_MOTION_SAMPLES` (200 000) of them, checked before any is computed.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import PchipInterpolator

from library.motion import MAX_MOTION_SAMPLES, Motion
from planner.errors import PlanningError
from planner.refinement import RefinementResult
from planner.schedule import KnotSchedule
from robots.inverse_kinematics import IKResult, LegIK
from robots.joint_ranges import planning_joint_limits
from robots.model import RobotModel
from robots.rotations import rpy_to_quaternion_xyzw

_IK_TOLERANCE = 1e-5  # [m]
REACH_REPAIR_M = 0.005
"""The most [m] a sample's torso moves to reach a foot the knots' interpolation lost."""
REACH_REPAIR_MOVES = 4
"""Moves of the torso, each with its inverse kinematics, before a sample's unreached foot is an error."""


def sample_times(knot_times: np.ndarray, dt: float, max_samples: int = MAX_MOTION_SAMPLES) -> np.ndarray:
    """A time grid ``dt`` apart that contains every knot time [s].

    Grid points closer than ``dt / 5`` to a knot are dropped, so no gap exceeds ``1.2 dt``. The number of
    samples is checked before anything is allocated, and each grid point's nearest knot is found by
    bisection, so the work grows with the samples (times the log of the knots), not with their product.

    Args:
        knot_times: The knot times, sorted, first 0 [s].
        dt: The spacing [s], > 0.
        max_samples: The most samples the grid may have.

    Returns:
        The sorted sample times [s].

    Raises:
        PlanningError: Stage ``refinement`` when the grid would have more than ``max_samples`` samples.
    """
    knots = np.sort(np.asarray(knot_times, dtype=float))
    end = float(knots[-1])
    estimate = math.ceil(end / dt) + len(knots)
    if not math.isfinite(end / dt) or estimate > max_samples:
        raise PlanningError(
            "refinement",
            f"a {end:.1f} s motion sampled every {dt:g} s would have about {estimate} samples, more than "
            f"{max_samples}: raise sample_dt or plan a shorter crossing",
        )
    grid = np.arange(0.0, end, dt)
    after = np.clip(np.searchsorted(knots, grid), 1, len(knots) - 1) if len(knots) > 1 else None
    if after is None:
        nearest = np.abs(grid - knots[0])
    else:
        nearest = np.minimum(np.abs(grid - knots[after - 1]), np.abs(grid - knots[after]))
    keep = nearest > 0.2 * dt
    return np.unique(np.concatenate([grid[keep], knots]))


def _reach_by_moving_the_torso(
    ik: LegIK,
    robot: RobotModel,
    position: np.ndarray,
    quaternion: np.ndarray,
    feet: np.ndarray,
    solved: IKResult,
) -> tuple[IKResult, np.ndarray]:
    """A sample whose feet the interpolated torso does not reach: the torso moved toward the one it misses.

    The NLP holds the feet within reach at the knots only; between two knots the interpolated torso can
    lose a stretched leg's foothold by a millimetre or two. The torso moves by what that foot lacks, at
    most :data:`REACH_REPAIR_M` in all, each move followed by the inverse kinematics again
    (:data:`REACH_REPAIR_MOVES` at most).

    Returns:
        The last inverse kinematics and the torso's move [m], shape (3,) (zero when none was made).
    """
    shift = np.zeros(3)
    for _ in range(REACH_REPAIR_MOVES):
        leg = int(np.argmax(solved.foot_errors))
        q = robot.configuration(position + shift, quaternion, solved.joint_positions)
        missing = feet[leg] - robot.foot_positions(q)[leg]
        if np.linalg.norm(shift + missing) > REACH_REPAIR_M:
            break
        shift = shift + missing
        solved = ik.solve(position + shift, quaternion, feet, solved.joint_positions, tolerance=1e-9)
        if solved.converged(_IK_TOLERANCE):
            return solved, shift
    return solved, np.zeros(3)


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
        PlanningError: Stage ``refinement`` when the motion would have more than
            :data:`~library.motion.MAX_MOTION_SAMPLES` samples or a sample's feet cannot be reached.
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
    ik = LegIK(robot, planning_joint_limits(robot))
    joints = np.zeros((len(t), 12))
    quaternions = np.array([rpy_to_quaternion_xyzw(r) for r in base_t[:, 3:]])
    foot_positions = np.zeros_like(feet)
    data = robot.create_data()
    for i in range(len(t)):
        solved = ik.solve(base_t[i, :3], quaternions[i], feet[i], joints_linear[i], tolerance=1e-9)
        if not solved.converged(_IK_TOLERANCE):
            solved, shift = _reach_by_moving_the_torso(
                ik, robot, base_t[i, :3], quaternions[i], feet[i], solved
            )
            base_t[i, :3] += shift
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
