"""Reposition tasks: move each foot, one at a time, from given footholds to given footholds.

A scenario whose ``[task]`` has ``kind = "reposition"`` (``scenarios.task``) gives four foot-frame positions
at the start (``feet_start``) and at the end (``feet_goal``), world frame [m], in a motion's ``feet`` order
(LF, RF, LH, RH); the torso goes from ``start.base`` to ``goal.base``. It is the repositioning gait a
trajectory composer puts between two library motions whose footholds do not meet. There is no pose-path
search and no crawl search: the stances are given, and only the order of the steps and the torso's poses
between them are chosen.

Stages (the travel pipeline's names, so that the provenance reads the same):

1. ``pose_path``: the torso clears the terrain at the start and the goal pose (coal, ``torso_clearance``).
2. ``stances``: every foothold stands on a steppable top ``edge_margin`` inside its edges (or on the
   steppable ground); a foothold given up to ``SNAP_HEIGHT`` above or below the top under it is moved onto
   it (the foot frame its height over the sole above the top), one further off is refused. A moving foot's
   goal foothold keeps the robot's ``riser_margin`` from higher terrain, as the crawl's candidates do. The
   start pose reaches the start footholds and the goal pose the goal footholds (``planner.workspace``),
   each with the centre of mass ``com_margin`` inside the support polygon. Then each foot further than
   ``STANCE_TOLERANCE`` (1 cm) from its goal steps there, one at a time
   (``StanceSequencer.step_to_stance``: the crawl order where every step passes the crawl's transition
   test, another order where one fails); the torso's preferred pose during the ``k``-th of ``n`` steps is
   the start pose moved ``(k + 1) / (n + 1)`` of the way to the goal pose, shifted before each lift-off so
   that the centre of mass stands over the triangle of the other three feet. A foot within the tolerance
   is never lifted; equal stances give a torso shift alone.
3. ``refinement`` and ``validation``: the travel pipeline's knot schedule, NLP, densified motion and
   independent validator.

Every failure is a ``PlanningError`` naming the stage; a foothold's names the foot and why.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from library.motion import Motion
from library.provenance import (
    Attempt,
    PosePathStats,
)
from library.validator import validate_motion
from planner.budget import WallClock
from planner.errors import PlanningError
from planner.footholds import uncovered
from planner.plan_result import PlanResult, StageTimer, common_facts, finished, nlp_stats
from planner.polygons import closest_point, convex_hull_ccw, polygon_margin
from planner.refinement import build_refinement, solve_refinement
from planner.sampler import PoseValidity
from planner.schedule import build_schedule
from planner.settings import PlannerSettings
from planner.stances import STANCE_TOLERANCE, StanceSequence, StanceSequencer
from planner.trajectory import densify
from robots.description import LEG_NAMES
from robots.model import RobotModel, load_robot
from robots.rotations import rotation_z
from scenarios.model import Scenario

__all__ = ["SNAP_HEIGHT", "plan_reposition", "snap_footholds"]

SNAP_HEIGHT = 0.02
"""How far above or below a steppable top a given foot-frame position may be and still be put on it [m]."""
_ON_TOP_TOLERANCE = 1e-3  # [m] a foothold this far outside a top's edge-margin region still counts as on it
PLANNER_NAME = "cairn reposition (one foot at a time + ipopt refinement)"
"""The ``planner`` of a reposition motion's provenance."""


@dataclass(frozen=True)
class SnappedFootholds:
    """Given foot positions put on the steppable tops under them.

    Attributes:
        footholds: Foot-frame positions, world frame [m], shape (4, 3): x and y as given, z the top's
            height plus the foot frame's height over the sole.
        regions: Per foot, the index of its region in ``SteppableRegions`` order, -1 for the ground.
        moved_m: How far each foot was moved vertically [m], shape (4,).
    """

    footholds: np.ndarray
    regions: tuple[int, ...]
    moved_m: np.ndarray


def snap_footholds(given: np.ndarray, validity: PoseValidity, label: str) -> SnappedFootholds:
    """Puts four foot-frame positions on the steppable tops under them (see the module docstring).

    Args:
        given: Foot-frame positions, world frame [m], shape (4, 3), in the order LF, RF, LH, RH.
        validity: The scenario's pose validity (its steppable regions, shrunk by ``edge_margin``).
        label: What the positions are, for errors (``start``, ``goal``).

    Returns:
        The footholds.

    Raises:
        PlanningError: Stage ``stances``, naming the foot: over no steppable top within the edge margin,
            or more than ``SNAP_HEIGHT`` above or below the nearest top under it.
    """
    regions = validity.regions
    lift = validity.workspace.foot_frame_height
    footholds = np.array(given, dtype=float).reshape(4, 3)
    labels: list[int] = []
    moved = np.zeros(4)
    for leg in range(4):
        xy, z = footholds[leg, :2], float(footholds[leg, 2])
        under: list[tuple[int, float]] = []  # (region, foot-frame height) of the tops under the foot
        nearest = math.inf
        for index, polygon in enumerate(regions.polygons_xy):
            distance = float(np.linalg.norm(closest_point(polygon, xy) - xy))
            nearest = min(nearest, distance)
            if distance <= _ON_TOP_TOLERANCE:
                under.append((index, float(regions.heights[index]) + lift))
        if regions.ground_height is not None:
            under.append((-1, regions.ground_height + lift))
        foot = f"the {LEG_NAMES[leg]} foot's {label} foothold {footholds[leg].round(3).tolist()}"
        if not under:
            where = (
                f"the nearest is {nearest:.3f} m away" if math.isfinite(nearest) else "the terrain has none"
            )
            raise PlanningError(
                "stances",
                f"{foot} is over no steppable top ({validity.edge_margin:g} m inside its edges; {where})",
            )
        region, height = min(under, key=lambda item: abs(item[1] - z))
        if abs(height - z) > SNAP_HEIGHT:
            side = "above" if z > height else "below"
            raise PlanningError(
                "stances",
                f"{foot} is {abs(z - height):.3f} m {side} the steppable top under it "
                f"(its foot frame at {height:.4f} m; at most {SNAP_HEIGHT:g} m is snapped onto it)",
            )
        moved[leg] = height - z
        footholds[leg, 2] = height
        labels.append(region)
    return SnappedFootholds(footholds, tuple(labels), moved)


def _check_stance(
    sequencer: StanceSequencer, pose: np.ndarray, footholds: np.ndarray, label: str, margin: float
) -> None:
    """Fails unless a level torso at ``pose`` reaches every foothold with its COM ``margin`` inside them.

    Raises:
        PlanningError: Stage ``stances``, naming the foot out of reach (and how far) or the COM's margin.
    """
    workspace = sequencer.workspace
    offsets = workspace.scaled_offsets(pose, footholds)
    heights = workspace.leg_heights(pose, footholds, np.arange(4))
    for leg in range(4):
        if offsets[leg] > 1.0 or not workspace.height_min <= heights[leg] <= workspace.height_max:
            raise PlanningError(
                "stances",
                f"the {label} pose {pose.round(3).tolist()} does not reach the {LEG_NAMES[leg]} foot's "
                f"{label} foothold {footholds[leg].round(3).tolist()}: {offsets[leg]:.2f} reach ellipses "
                f"from its standing position (at most 1), the base {heights[leg]:.3f} m above it "
                f"({workspace.height_min:g} to {workspace.height_max:g} m)",
            )
    hull = convex_hull_ccw(footholds[:, :2])
    inside = polygon_margin(sequencer.com_xy(pose), hull) if len(hull) >= 3 else -math.inf
    if inside < margin:
        raise PlanningError(
            "stances",
            f"at the {label} pose the centre of mass is {inside:.3f} m inside the support polygon of the "
            f"{label} footholds (at least com_margin, {margin:g} m)",
        )


def _check_risers(
    validity: PoseValidity, start: np.ndarray, goal: np.ndarray, regions: tuple[int, ...]
) -> None:
    """Fails when a moving foot's goal foothold stands within the riser margin of higher terrain."""
    for leg in range(4):
        if np.linalg.norm(goal[leg] - start[leg]) <= STANCE_TOLERANCE:
            continue
        region = regions[leg]
        top = validity.regions.ground_height if region < 0 else float(validity.regions.heights[region])
        if not uncovered(validity.terrain, goal[leg, None, :2], float(top), validity.dims)[0]:
            raise PlanningError(
                "stances",
                f"the {LEG_NAMES[leg]} foot's goal foothold {goal[leg].round(3).tolist()} is within "
                f"{validity.dims.riser_margin:g} m of higher terrain (a riser its shank would touch)",
            )


def _interpolated(start: np.ndarray, goal: np.ndarray, fraction: float) -> np.ndarray:
    """The torso pose ``fraction`` of the way from ``start`` to ``goal`` (yaw the short way round)."""
    pose = start + fraction * (goal - start)
    turn = math.remainder(float(goal[3] - start[3]), 2.0 * math.pi)
    pose[3] = start[3] + fraction * turn
    return pose


def plan_reposition(
    scenario: Scenario,
    settings: PlannerSettings,
    name: str | None = None,
    robot: RobotModel | None = None,
    progress: Callable[[str, str], None] | None = None,
) -> PlanResult:
    """Plans a validated reposition motion (see the module docstring).

    Args:
        scenario: The scenario; its task must be a reposition.
        settings: The planner settings (``planner.pipeline.effective_settings``).
        name: The motion's name; the scenario's name when ``None``.
        robot: The robot model; the scenario's robot when ``None``.
        progress: Called with ``(stage, event)`` where event is ``start`` or ``done``.

    Returns:
        The plan.

    Raises:
        PlanningError: With the stage that failed and why (a foothold's failure names the foot), the one
            attempt's outcome in ``attempts``.
    """
    task = scenario.task
    if task.kind != "reposition" or task.feet_start is None or task.feet_goal is None:
        raise PlanningError("stances", f"the scenario's task is a {task.kind}, not a reposition")
    robot = robot or load_robot(scenario.robot)
    stage = StageTimer(progress)
    clock = WallClock.start(settings.time_limit)

    try:
        validity = PoseValidity(robot, scenario, settings)
        sequencer = StanceSequencer(robot, validity, settings)
        start_base, goal_base = scenario.start, scenario.goal.base
        start = np.array([start_base.x, start_base.y, start_base.z, start_base.yaw])
        goal = np.array([goal_base.x, goal_base.y, goal_base.z, goal_base.yaw])

        def endpoints() -> int:
            for label, pose in (("start", start), ("goal", goal)):
                clearance = validity.distance.min_distance(
                    pose[:3], rotation_z(float(pose[3])), stop_below=settings.torso_clearance
                )
                if clearance < settings.torso_clearance:
                    raise PlanningError(
                        "pose_path",
                        f"the {label} pose {pose.round(3).tolist()} is not valid: the torso is "
                        f"{clearance:.3f} m from the terrain (clearance {settings.torso_clearance:g} m)",
                    )
            return 2

        checks = stage("pose_path", endpoints)

        def stances() -> StanceSequence:
            first = snap_footholds(np.array(task.feet_start), validity, "start")
            last = snap_footholds(np.array(task.feet_goal), validity, "goal")
            _check_stance(sequencer, start, first.footholds, "start", settings.com_margin)
            _check_stance(sequencer, goal, last.footholds, "goal", settings.com_margin)
            _check_risers(validity, first.footholds, last.footholds, last.regions)
            stepped = sequencer.step_to_stance(
                first.footholds,
                last.footholds,
                lambda k, n: _interpolated(start, goal, (k + 1) / (n + 1)),
                goal,
                start,
                regions=last.regions,
                what="reposition",
            )
            return StanceSequence(start, first.footholds, stepped.steps, goal.copy(), stepped.tested)

        sequence = stage("stances", stances)
        poses = np.vstack([start, *(step.torso_pose for step in sequence.steps), goal])

        def refine() -> tuple[Motion, dict]:
            schedule = build_schedule(sequence, scenario.terrain, settings, validity.dims)
            problem = build_refinement(robot, scenario, schedule, settings)
            refined = solve_refinement(problem, settings, clock)
            motion = densify(
                robot, schedule, refined, settings.sample_dt, name or scenario.name, scenario.name, {}
            )
            return motion, (nlp_stats(problem, refined), schedule.n_knots)

        motion, (nlp, knots) = stage("refinement", refine)
        report = stage("validation", lambda: validate_motion(motion, scenario, robot))
        if not report.valid:
            raise PlanningError("validation", report.summary())
    except PlanningError as error:
        raise PlanningError(
            error.stage,
            error.reason,
            cut_short=error.cut_short or clock.expired(),
            attempts=(error.reason,),
        ) from error
    facts = {
        **common_facts(PLANNER_NAME, scenario, settings, settings.seed),
        "steps": len(sequence.steps),
        "knots": int(knots),
        "pose_path": PosePathStats(int(poses.shape[0]), int(checks)),
        "stances": sequence.stats(),
        "nlp": nlp,
    }
    attempts = (Attempt(settings.seed, "validation", "valid"),)
    return finished(motion, report, sequence, poses, facts, attempts, stage.times, task.frame)
