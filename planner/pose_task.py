"""Pose motions: all four feet fixed, the torso through keyframes (a scenario's ``kind = "pose"`` task).

A pose task (``scenarios.task``) asks for a whole-body motion on the spot: the four feet stand at the
footholds the crawl would take at the start pose (``StanceSequencer.start_footholds``: the steppable point
nearest each leg's standing position) and never move, while the torso passes through each keyframe at its
time, returns to the start pose and holds it for ``final_duration``.

Keyframes to world poses: a keyframe's ``offset = (dx, dy, dz, roll, pitch, yaw)`` is relative to the start
pose ``(x0, y0, z0, yaw0)``: the torso position is ``(x0, y0, z0) + Rz(yaw0) (dx, dy, dz)`` and its roll,
pitch and yaw are ``(roll, pitch, yaw0 + yaw)`` (``R = Rz(yaw0 + yaw) Ry(pitch) Rx(roll)``, the NLP's
convention). After the last keyframe the torso returns to the start pose in as long as the last keyframe
took from the one before it (from the start, for a single keyframe); a last keyframe that is the start pose
(offset zero) needs no return.

The stages are the pipeline's, with the same names, so a pose plan's provenance and summary read like a
travel plan's:

* ``pose_path``: the start pose checked as a travel plan's is (``planner.sampler.valid_endpoints``), each
  keyframe converted to a world pose and checked: roll and pitch within the NLP's limit
  (:data:`~planner.refinement.ROLL_PITCH_LIMIT`), the torso clear of the terrain by ``torso_clearance``,
  every foot reaching its foothold (leg inverse kinematics within the joint ranges) and the centre of mass
  at least ``com_margin`` inside the four feet;
* ``stances``: the four footholds (no crawl; ``steps`` is 0);
* ``refinement``: a :class:`~planner.schedule.KnotSchedule` with every foot in contact, knots at the start,
  at each keyframe, at the return and at the end of the hold, and between them at most
  :data:`KNOT_SPACING_S` apart (so the NLP keeps the centre of mass inside and the joints within their limits
  between keyframes); the NLP (``planner.refinement``) pins the torso at the start, keyframe, return and
  goal knots and through every hold (``base_targets``) and leaves it free, smooth, at the other knots; then
  ``planner.trajectory.densify`` (PCHIP of the torso between knots, inverse kinematics at every sample);
* ``validation``: ``library.validator.validate_motion``.

A pose plan is deterministic and has no random choice, so it makes one attempt whatever ``attempts`` says.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from library.motion import Motion
from library.provenance import (
    Attempt,
    PosePathStats,
    StanceStats,
)
from library.validator import validate_motion
from planner.budget import WallClock
from planner.errors import PlanningError
from planner.plan_result import PlanResult, StageTimer, common_facts, finished, nlp_stats
from planner.polygons import convex_hull_ccw, half_planes
from planner.refinement import ROLL_PITCH_LIMIT, build_refinement, solve_refinement
from planner.sampler import PoseValidity, valid_endpoints
from planner.schedule import KnotSchedule
from planner.settings import PlannerSettings
from planner.stances import StanceSequence, StanceSequencer
from planner.trajectory import densify
from robots.description import LEG_NAMES
from robots.inverse_kinematics import LegIK
from robots.joint_ranges import planning_joint_limits
from robots.model import RobotModel, load_robot
from robots.rotations import rpy_to_quaternion_xyzw
from scenarios.model import BasePose, Scenario
from scenarios.task import PoseKeyframe

__all__ = [
    "KNOT_SPACING_S",
    "PLANNER_NAME",
    "build_pose_schedule",
    "keyframe_world_poses",
    "plan_pose_task",
]

KNOT_SPACING_S = 0.25
"""The longest time between two knots of a pose motion [s]."""

PLANNER_NAME = "cairn pose task (fixed nominal stance + ipopt refinement)"
"""The ``planner`` of a pose plan's provenance."""


_ZERO_OFFSET_TOLERANCE = 1e-12  # a last keyframe this close to the start pose is the start pose


def keyframe_world_poses(start: BasePose, keyframes: Sequence[PoseKeyframe]) -> np.ndarray:
    """The keyframes' torso poses in the world frame (see the module docstring).

    Args:
        start: The start pose.
        keyframes: The keyframes.

    Returns:
        ``(x, y, z, roll, pitch, yaw)`` per keyframe [m, rad], shape (K, 6); the yaw is the start's plus the
        keyframe's, not wrapped.
    """
    c, s = math.cos(start.yaw), math.sin(start.yaw)
    heading = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    poses = np.zeros((len(keyframes), 6))
    for i, keyframe in enumerate(keyframes):
        offset = np.array(keyframe.offset, dtype=float)
        poses[i, :3] = start.position + heading @ offset[:3]
        poses[i, 3:] = [offset[3], offset[4], start.yaw + offset[5]]
    return poses


def _waypoints(
    start6: np.ndarray, keyframe_times: np.ndarray, keyframe_poses: np.ndarray, final_duration: float
) -> tuple[np.ndarray, np.ndarray]:
    """The pinned knots: the start, each keyframe, the return to the start (if needed) and the goal."""
    times = [0.0, *keyframe_times.tolist()]
    poses = [start6, *keyframe_poses]
    if np.max(np.abs(keyframe_poses[-1] - start6)) > _ZERO_OFFSET_TOLERANCE:
        last_interval = keyframe_times[-1] - (keyframe_times[-2] if len(keyframe_times) > 1 else 0.0)
        times.append(times[-1] + float(last_interval))
        poses.append(start6)
    times.append(times[-1] + final_duration)
    poses.append(start6)
    return np.array(times), np.array(poses)


def build_pose_schedule(
    start6: np.ndarray,
    footholds: np.ndarray,
    keyframe_times: np.ndarray,
    keyframe_poses: np.ndarray,
    settings: PlannerSettings,
) -> tuple[KnotSchedule, np.ndarray]:
    """The knots of a pose motion and the torso poses pinned at them.

    Args:
        start6: The start torso pose ``(x, y, z, 0, 0, yaw)`` [m, rad], shape (6,).
        footholds: The four footholds, world frame [m], shape (4, 3), feet order.
        keyframe_times: The keyframe times [s], strictly increasing, > 0, shape (K,).
        keyframe_poses: The keyframes' world poses (:func:`keyframe_world_poses`), shape (K, 6).
        settings: ``final_duration`` (the hold at the end) and ``com_margin``.

    Returns:
        ``(schedule, base_targets)``: the schedule (phases ``start``, ``pose`` and ``goal``; every foot in
        contact at its foothold; the support polygon the four feet's hull shrunk by ``com_margin``; the
        torso's guess linear between the pinned knots) and the ``base_targets`` of
        :func:`~planner.refinement.build_refinement`: the pinned knots' poses, the held pose at every knot
        between two equal pinned poses (a hold, such as the final one, stays exactly still), NaN at the
        other knots between (free, for the NLP to keep smooth).
    """
    pinned_times, pinned_poses = _waypoints(
        np.asarray(start6, dtype=float),
        np.asarray(keyframe_times, dtype=float),
        np.asarray(keyframe_poses, dtype=float),
        settings.final_duration,
    )
    times, guesses, targets = [0.0], [pinned_poses[0]], [pinned_poses[0]]
    for k in range(1, len(pinned_times)):
        t0, t1 = pinned_times[k - 1], pinned_times[k]
        pieces = max(1, math.ceil((t1 - t0) / KNOT_SPACING_S - 1e-9))
        hold = np.max(np.abs(pinned_poses[k] - pinned_poses[k - 1])) <= _ZERO_OFFSET_TOLERANCE
        for j in range(1, pieces + 1):
            fraction = j / pieces
            times.append(t0 + fraction * (t1 - t0) if j < pieces else t1)
            guesses.append(pinned_poses[k - 1] + fraction * (pinned_poses[k] - pinned_poses[k - 1]))
            targets.append(pinned_poses[k] if j == pieces or hold else np.full(6, np.nan))
    n = len(times)
    hull = convex_hull_ccw(footholds[:, :2])
    a, b = half_planes(hull, settings.com_margin)
    support_a, support_b = np.zeros((n, 4, 2)), np.zeros((n, 4))
    support_a[:, : len(a)], support_b[:, : len(b)] = a, b
    schedule = KnotSchedule(
        times=np.array(times),
        contact=np.ones((n, 4), dtype=bool),
        foot_targets=np.repeat(np.asarray(footholds, dtype=float)[None], n, axis=0),
        swing_min_height=np.full((n, 4), -np.inf),
        swing_box_half=np.zeros((n, 4)),
        base_guess=np.array(guesses),
        support_a=support_a,
        support_b=support_b,
        phase=("start", *(["pose"] * (n - 2)), "goal"),
        step_of_knot=np.full(n, -1, dtype=int),
    )
    return schedule, np.array(targets)


def _check_keyframe_poses(
    validity: PoseValidity, keyframes: Sequence[PoseKeyframe], poses: np.ndarray
) -> None:
    """Refuses a keyframe whose torso the NLP cannot take: tilted too far, or too close to the terrain.

    Raises:
        PlanningError: Stage ``pose_path``, naming the keyframe, its time and why.
    """
    for i, (keyframe, pose) in enumerate(zip(keyframes, poses, strict=True)):
        where = f"keyframe {i} (t = {keyframe.t:g} s)"
        for axis, label in ((3, "roll"), (4, "pitch")):
            if abs(pose[axis]) > ROLL_PITCH_LIMIT:
                raise PlanningError(
                    "pose_path",
                    f"{where}: its {label} of {pose[axis]:.3f} rad is beyond the refinement's roll and pitch "
                    f"limit of +-{ROLL_PITCH_LIMIT} rad (planner.refinement.ROLL_PITCH_LIMIT)",
                )
        rotation = pin.rpy.rpyToMatrix(pose[3:])
        distance = validity.distance.min_distance(pose[:3], rotation, stop_below=validity.clearance)
        if distance < validity.clearance:
            raise PlanningError(
                "pose_path",
                f"{where}: the torso is {distance:.3f} m from the terrain "
                f"(clearance {validity.clearance:g} m)",
            )


def _check_keyframe_stance(
    robot: RobotModel,
    keyframes: Sequence[PoseKeyframe],
    poses: np.ndarray,
    footholds: np.ndarray,
    settings: PlannerSettings,
) -> None:
    """Refuses a keyframe the fixed stance cannot hold: a foot out of reach, or the COM too near an edge.

    Each keyframe's joints are found by leg inverse kinematics within the planner's joint ranges (with the
    torso pinned and four feet fixed, they are all but determined); the centre of mass of that
    configuration must be ``com_margin`` inside the four feet, as the NLP requires.

    Raises:
        PlanningError: Stage ``stances``, naming the keyframe, its time and why.
    """
    ik = LegIK(robot, planning_joint_limits(robot))
    data = robot.create_data()
    a, b = half_planes(convex_hull_ccw(footholds[:, :2]))
    for i, (keyframe, pose) in enumerate(zip(keyframes, poses, strict=True)):
        where = f"keyframe {i} (t = {keyframe.t:g} s)"
        quaternion = rpy_to_quaternion_xyzw(pose[3:])
        solved = ik.solve(pose[:3], quaternion, footholds, robot.standing_joint_positions)
        if not solved.converged(1e-4):
            leg = int(np.argmax(solved.foot_errors))
            raise PlanningError(
                "stances",
                f"{where}: the {LEG_NAMES[leg]} foot cannot reach its foothold within the joint ranges "
                f"(off by {solved.foot_errors[leg]:.3f} m)",
            )
        com = robot.center_of_mass(robot.configuration(pose[:3], quaternion, solved.joint_positions), data)
        margin = float(np.min(b - a @ com[:2]))
        if margin < settings.com_margin:
            raise PlanningError(
                "stances",
                f"{where}: the centre of mass is {margin * 100:.1f} cm inside the four feet, less than the "
                f"COM margin of {settings.com_margin * 100:.1f} cm",
            )


def plan_pose_task(
    scenario: Scenario,
    settings: PlannerSettings,
    name: str | None = None,
    robot: RobotModel | None = None,
    progress: Callable[[str, str], None] | None = None,
) -> PlanResult:
    """Plans a validated pose motion for a scenario whose task is ``kind = "pose"``.

    Args:
        scenario: The scenario; its task must be a pose task.
        settings: The planner settings (``final_duration``, ``com_margin``, ``torso_clearance``,
            ``sample_dt``, the NLP's, ``time_limit``).
        name: The motion's name; the scenario's when ``None``.
        robot: The robot model; the scenario's robot when ``None``.
        progress: Called with ``(stage, event)`` where event is ``start`` or ``done``.

    Returns:
        The plan.

    Raises:
        PlanningError: With the stage that failed and why: a start pose that is not valid or a keyframe
            that cannot be taken (``pose_path``, e.g. a roll or pitch beyond
            :data:`~planner.refinement.ROLL_PITCH_LIMIT`), an NLP that fails (``refinement``, ``cut_short``
            when the wall-clock cap ended it) or a motion the validator refuses (``validation``); the one
            attempt in ``attempts``.
    """
    task = scenario.task
    if task.kind != "pose":
        raise PlanningError("pose_path", f"expected a pose task, got kind = {task.kind!r}")
    robot = robot or load_robot(scenario.robot)
    stage = StageTimer(progress)
    clock = WallClock.start(settings.time_limit)

    validity = PoseValidity(robot, scenario, settings)
    start = scenario.start
    start4 = np.array([start.x, start.y, start.z, start.yaw])
    start6 = np.array([start.x, start.y, start.z, 0.0, 0.0, start.yaw])
    try:

        def poses() -> np.ndarray:
            valid_endpoints(validity, scenario)
            world = keyframe_world_poses(start, task.keyframes)
            _check_keyframe_poses(validity, task.keyframes, world)
            return world

        keyframe_poses = stage("pose_path", poses)

        def stance() -> np.ndarray:
            found = StanceSequencer(robot, validity, settings).start_footholds(start4)
            _check_keyframe_stance(robot, task.keyframes, keyframe_poses, found, settings)
            return found

        footholds = stage("stances", stance)
        keyframe_times = np.array([keyframe.t for keyframe in task.keyframes])

        def refine() -> tuple[Motion, dict[str, Any]]:
            schedule, targets = build_pose_schedule(
                start6, footholds, keyframe_times, keyframe_poses, settings
            )
            problem = build_refinement(robot, scenario, schedule, settings, base_targets=targets)
            refined = solve_refinement(problem, settings, clock)
            motion = densify(
                robot, schedule, refined, settings.sample_dt, name or scenario.name, scenario.name, {}
            )
            return motion, (nlp_stats(problem, refined), schedule.n_knots, targets)

        motion, (nlp, knots, targets) = stage("refinement", refine)
        report = stage("validation", lambda: validate_motion(motion, scenario, robot))
        if not report.valid:
            raise PlanningError("validation", report.summary())
    except PlanningError as error:
        cut = error.cut_short or clock.expired()
        raise PlanningError(
            error.stage, f"{error.reason} (a pose task, one attempt)", cut_short=cut, attempts=(error.reason,)
        ) from error
    checks = int(validity.checks) + len(task.keyframes)  # the start and goal, then every keyframe
    pinned = targets[np.all(np.isfinite(targets), axis=1)]
    pose_path = pinned[:, [0, 1, 2, 5]].copy()
    facts = {
        **common_facts(PLANNER_NAME, scenario, settings, settings.seed),
        "steps": 0,
        "knots": knots,
        "pose_path": PosePathStats(states=int(pose_path.shape[0]), validity_checks=checks),
        "stances": StanceStats(expansions=0),
        "nlp": nlp,
    }
    sequence = StanceSequence(
        start_pose=start4, start_footholds=footholds, steps=(), goal_pose=start4.copy(), expansions=0
    )
    attempts = (Attempt(settings.seed, "validation", "valid"),)
    return finished(motion, report, sequence, pose_path, facts, attempts, stage.times, task.frame)
