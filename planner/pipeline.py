"""The planning pipeline: scenario to validated motion, stage by stage.

Stages: ``pose_path`` (OMPL torso poses, ``planner.sampler``), ``stances`` (the crawl,
``planner.stances``), ``refinement`` (the knot schedule, the CasADi/IPOPT NLP and the dense motion,
``planner.schedule``, ``planner.refinement``, ``planner.trajectory``) and ``validation`` (the independent
validator, ``library.validator``). Every plan passes validation before it is returned.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from library.motion import Motion
from library.provenance import Attempt, PosePathStats
from library.validator import ValidationReport, ValidatorSettings, validate_motion
from planner.budget import WallClock
from planner.centering import center_path
from planner.errors import PlanningError, StanceHeightError
from planner.footholds import region_components
from planner.plan_result import (
    STAGES,
    PlanResult,
    StageTimer,
    common_facts,
    finished,
    nlp_stats,
    package_versions,
)
from planner.refinement import RefinementProblem, build_refinement, solve_refinement
from planner.sampler import PosePath, PoseValidity, plan_pose_path, valid_endpoints
from planner.schedule import KnotSchedule, build_schedule
from planner.settings import MAX_SEED, PlannerSettings
from planner.stances import StanceSequence, StanceSequencer
from planner.trajectory import densify
from robots.description import LEG_NAMES
from robots.dimensions import robot_dimensions
from robots.model import RobotModel, load_robot
from scenarios.model import Scenario

__all__ = [
    "STAGES",
    "PlanResult",
    "attempt_seed",
    "effective_settings",
    "package_versions",
    "plan",
]


def effective_settings(scenario: Scenario, overrides: dict | None = None) -> PlannerSettings:
    """The defaults, overridden by the scenario's ``[planner]`` table, then by ``overrides``."""
    settings = PlannerSettings.for_robot(scenario.robot).replace(
        dict(scenario.planner), source=f"{scenario.source}: [planner]"
    )
    return settings.replace(overrides or {}, source="options")


def check_stance_heights(scenario: Scenario, settings: PlannerSettings, robot: RobotModel) -> None:
    """Refuses a start or goal torso height the robot cannot stand at over the top under it.

    The range is the legs' height range (``leg_height_min`` less the deepest crouch, to ``leg_height_max``)
    plus the foot frame's height over the sole. A pose over no steppable top is left to the pose path.

    Raises:
        StanceHeightError: Naming the pose, its height and the robot's range.
    """
    dims = robot_dimensions(robot)
    low = settings.leg_height_min - dims.crouch_depths[-1] + robot.foot_frame_height
    high = settings.leg_height_max + robot.foot_frame_height
    terrain = scenario.terrain
    for what, base in (("start", scenario.start), ("goal", scenario.goal.base)):
        xy = np.array([base.x, base.y])
        if not terrain.ground_steppable and not any(
            box.steppable and box.top_z < base.z and box.contains_xy(xy) for box in terrain.boxes
        ):
            continue  # over a pit: the pose path's reach test says what is wrong
        height = base.z - terrain.support_height(base.x, base.y, base.z)
        if not low - 1e-9 <= height <= high + 1e-9:
            raise StanceHeightError(
                f"{scenario.source}: the {what} torso is {height:.3f} m over the terrain under it: "
                f"{robot.robot_id} stands at {low:.3f} to {high:.3f} m (its legs' height range, a crouch, "
                f"its feet; `cairn scenario scale FILE --robot {robot.robot_id}` scales a scenario to it)"
            )


def attempt_seed(seed: int, attempt: int) -> int:
    """The seed of attempt ``attempt`` (0 is the user's own): derived, so every attempt is reproducible."""
    if attempt == 0:
        return seed
    state = np.random.SeedSequence([seed, attempt]).generate_state(1, dtype=np.uint64)[0]
    return int(state % (MAX_SEED + 1))


def plan(
    scenario: Scenario,
    settings: PlannerSettings,
    name: str | None = None,
    robot: RobotModel | None = None,
    progress: Callable[[str, str], None] | None = None,
) -> PlanResult:
    """Plans a validated, statically stable motion for a scenario.

    Each attempt samples a pose path (attempt ``k`` with :func:`attempt_seed` of the settings' seed),
    sequences a crawl along it (the path centred over the stones first, then the sampled one) and refines
    and validates it; a failed attempt is followed by the next until ``settings.attempts`` are spent or
    the wall-clock cap ``settings.time_limit`` passes.

    Args:
        scenario: The scenario.
        settings: The planner settings (see :func:`effective_settings`).
        name: The motion's name; the scenario's name when ``None``.
        robot: The robot model; the scenario's robot when ``None``.
        progress: Called with ``(stage, event)`` where event is ``start`` or ``done``.

    Returns:
        The plan.

    Raises:
        PlanningError: With the stage that failed and why (the last attempt's), the earlier attempts in
            ``attempts``, and ``cut_short`` when the wall-clock cap ended it.
    """
    robot = robot or load_robot(scenario.robot)
    check_stance_heights(scenario, settings, robot)
    if scenario.task.kind == "reposition":  # given footholds, one foot at a time: planner/reposition.py
        from planner.reposition import plan_reposition

        return plan_reposition(scenario, settings, name, robot, progress)
    if scenario.task.kind == "pose":  # all four feet fixed, the torso through keyframes: planner/pose_task.py
        from planner.pose_task import plan_pose_task

        return plan_pose_task(scenario, settings, name, robot, progress)
    stage = StageTimer(progress)
    clock = WallClock.start(settings.time_limit)

    validity = PoseValidity(robot, scenario, settings)
    start, goal = valid_endpoints(validity, scenario)

    _check_terrain_connected(validity, start, goal)
    attempts: list[Attempt] = []
    failure: PlanningError | None = None
    searched: dict[bytes, PlanningError] = {}  # pose paths whose crawl search failed, by their poses
    for index in range(settings.attempts):
        attempt_settings = dataclasses.replace(settings, seed=attempt_seed(settings.seed, index))
        try:
            result = _attempt(
                robot, scenario, attempt_settings, settings, validity, clock, stage, name, searched
            )
        except PlanningError as error:
            failure = error
            attempts.append(Attempt(attempt_settings.seed, error.stage, error.reason))
            if error.cut_short or clock.expired():
                break
            continue
        attempts.append(Attempt(attempt_settings.seed, "validation", "valid"))
        return finished(
            result.motion,
            result.report,
            result.sequence,
            result.path.poses,
            result.facts,
            tuple(attempts),
            stage.times,
            scenario.task.frame,
        )
    if failure is None:  # pragma: no cover - settings.attempts >= 1
        raise PlanningError("pose_path", "no attempt was made")
    cut = failure.cut_short or clock.expired()
    tried = f"{len(attempts)} attempt{'s' if len(attempts) != 1 else ''}"
    why = (
        f"{failure.reason} (the last of {tried}; the wall-clock cap of {clock.limit_s:g} s ended the plan)"
        if cut and len(attempts) < settings.attempts
        else f"{failure.reason} (the last of {tried})"
    )
    raise PlanningError(failure.stage, why, cut_short=cut, attempts=tuple(a.outcome for a in attempts))


def _check_terrain_connected(validity: PoseValidity, start: np.ndarray, goal: np.ndarray) -> None:
    """Fails at once when a foot cannot get from the tops it reaches at the start to those at the goal.

    A necessary condition of any crawl: tops further apart than one step (the reach ellipse's diameter)
    cannot be crossed, so every leg needs a chain of tops, each within a step of the next, from one of
    the tops it reaches at the start pose to one it reaches at the goal pose.

    Raises:
        PlanningError: Stage ``stances``, naming the leg and the step length.
    """
    regions = validity.regions
    if regions.ground_height is not None or regions.polygons_xy.shape[0] == 0:
        return
    workspace = validity.workspace
    max_step = workspace.max_swing_step
    labels = region_components(regions, max_step)
    at_start, _ = workspace.region_distances(start, regions)
    at_goal, _ = workspace.region_distances(goal, regions)
    for leg in range(4):
        start_groups = set(labels[at_start[leg] <= 1.0].tolist())
        goal_groups = set(labels[at_goal[leg] <= 1.0].tolist())
        if start_groups and goal_groups and not start_groups & goal_groups:
            raise PlanningError(
                "stances",
                f"no crawl exists at this resolution: the steppable tops the {LEG_NAMES[leg]} foot reaches "
                f"at the start and those it reaches at the goal are separated by gaps wider than one step "
                f"({max_step:.2f} m, the swing's reach ellipse's diameter, footholds "
                f"{validity.edge_margin:g} m from the edges)",
            )


def _attempt(
    robot: RobotModel,
    scenario: Scenario,
    settings: PlannerSettings,
    user_settings: PlannerSettings,
    validity: PoseValidity,
    clock: WallClock,
    stage: StageTimer,
    name: str | None,
    searched: dict[bytes, PlanningError],
) -> _Attempted:
    """One attempt: a pose path with the attempt's seed, a crawl, the refinement and the validation.

    A pose path whose crawl search failed in an earlier attempt (``searched``, updated here) is not
    searched again: the search is deterministic, so it would fail the same way.
    """

    def pose_paths() -> tuple[PosePath, PosePath]:
        found = plan_pose_path(robot, scenario, settings, clock)
        return found, dataclasses.replace(
            found, poses=center_path(found.poses, validity, settings.path_resolution, clock)
        )

    sampled, centred = stage("pose_path", pose_paths)

    def stances(check_legs: bool = False) -> tuple[StanceSequence, PosePath]:
        # The path centred over the stones first; the sampled path when no crawl follows the centred one.
        first: PlanningError | None = None
        for path in (centred, sampled):
            key = path.poses.tobytes() + bytes([check_legs])
            if key in searched:
                first = first or searched[key]
                continue
            try:
                return StanceSequencer(robot, validity, settings, check_legs).sequence(path, clock), path
            except PlanningError as error:
                if error.cut_short:
                    raise
                searched[key] = error
                first = first or error
        if first is None:  # pragma: no cover - the loop sees at least one path
            raise PlanningError("stances", "no pose path to search")
        raise first

    sequence, path = stage("stances", stances)

    def refined(schedule: KnotSchedule, problem: RefinementProblem) -> tuple[Motion, dict[str, Any]]:
        solution = solve_refinement(problem, settings, clock)
        planner = f"cairn sampling+optimization ({settings.planner} + crawl + ipopt refinement)"
        facts: dict[str, Any] = {
            **common_facts(planner, scenario, user_settings, settings.seed),
            "steps": len(sequence.steps),
            "knots": schedule.n_knots,
            "pose_path": PosePathStats(int(path.poses.shape[0]), int(path.validity_checks)),
            "stances": sequence.stats(),
            "nlp": nlp_stats(problem, solution),
        }
        # The provenance is written once the plan is done (PlanProvenance, in plan()).
        motion = densify(
            robot, schedule, solution, settings.sample_dt, name or scenario.name, scenario.name, {}
        )
        return motion, facts

    def refine() -> tuple[Motion, dict[str, Any]]:
        schedule = build_schedule(sequence, scenario.terrain, settings, validity.dims)
        return refined(schedule, build_refinement(robot, scenario, schedule, settings))

    def refine_holding_upper_legs() -> tuple[Motion, dict[str, Any]] | None:
        """The NLP holding the upper legs under boxes over them; ``None`` when no box is over a leg."""
        schedule = build_schedule(sequence, scenario.terrain, settings, validity.dims)
        clearance = ValidatorSettings().min_leg_clearance
        problem = build_refinement(robot, scenario, schedule, settings, upper_leg_clearance=clearance)
        if "upper_leg_clearance" not in {group for group, _ in problem.constraint_labels}:
            return None  # the NLP that just failed, which would fail the same way
        return refined(schedule, problem)

    motion, facts = stage("refinement", refine)
    report = stage("validation", lambda: validate_motion(motion, scenario, robot))
    if not report.valid and "leg_clearance" in report.failed:
        # The legs touched the terrain, which the NLP does not see: the crawl again, checking them.
        sequence, path = stage("stances", lambda: stances(check_legs=True))
        motion, facts = stage("refinement", refine)
        report = stage("validation", lambda: validate_motion(motion, scenario, robot))
    if not report.valid and "leg_clearance" in report.failed:
        # Still: an upper leg under a box overhead, which the crawl cannot move.
        again = stage("refinement", refine_holding_upper_legs)
        if again is not None:
            motion, facts = again
            report = stage("validation", lambda: validate_motion(motion, scenario, robot))
    if not report.valid:
        raise PlanningError("validation", report.summary())
    return _Attempted(motion, report, sequence, path, facts)


@dataclass(frozen=True)
class _Attempted:
    """A successful attempt: the motion (provenance still empty), its report, and the provenance's facts.

    The report stays the motion's when the provenance is written: it is bound to the motion's content,
    which leaves out the provenance (``library.motion.motion_content_sha256``).
    """

    motion: Motion
    report: ValidationReport
    sequence: StanceSequence
    path: PosePath
    facts: dict[str, Any]
