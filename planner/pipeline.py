"""The planning pipeline: scenario to validated motion, stage by stage.

Stages: ``pose_path`` (OMPL torso poses, ``planner.sampler``), ``stances`` (the crawl,
``planner.stances``), ``refinement`` (the knot schedule, the CasADi/IPOPT NLP and the dense motion,
``planner.schedule``, ``planner.refinement``, ``planner.trajectory``) and ``validation`` (the independent
validator, ``library.validator``). Every plan passes validation before it is returned.
"""

from __future__ import annotations

import dataclasses
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version

import numpy as np

from library.motion import Motion
from library.robot import RobotModel, load_robot
from library.validator import ValidationReport, validate_motion
from planner.centering import center_path
from planner.errors import PlanningError
from planner.refinement import build_refinement, solve_refinement
from planner.sampler import PosePath, PoseValidity, plan_pose_path
from planner.schedule import build_schedule
from planner.settings import PlannerSettings
from planner.stances import StanceSequence, StanceSequencer
from planner.trajectory import densify
from scenarios.model import Scenario

STAGES: tuple[str, ...] = ("pose_path", "stances", "refinement", "validation")
_PACKAGES = ("cairn", "ompl", "coal", "casadi", "pin", "numpy", "scipy")


@dataclass(frozen=True)
class PlanResult:
    """A validated plan and how it was made.

    Attributes:
        motion: The motion.
        report: The validator's report (valid).
        sequence: The stance sequence behind it.
        pose_path: Torso poses ``(x, y, z, yaw)`` of the sampled path, shape (M, 4).
        stage_times_s: Wall time per stage [s].
    """

    motion: Motion
    report: ValidationReport
    sequence: StanceSequence
    pose_path: np.ndarray
    stage_times_s: dict[str, float]

    @property
    def total_time_s(self) -> float:
        """Total planning time [s]."""
        return float(sum(self.stage_times_s.values()))


def package_versions() -> dict[str, str]:
    """Versions of the packages a plan depends on (and of Python)."""
    versions = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            versions[name] = version(name)
        except PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def effective_settings(scenario: Scenario, overrides: dict | None = None) -> PlannerSettings:
    """The defaults, overridden by the scenario's ``[planner]`` table, then by ``overrides``."""
    settings = PlannerSettings().replace(dict(scenario.planner), source=f"{scenario.source}: [planner]")
    return settings.replace(overrides or {}, source="options")


def plan(
    scenario: Scenario,
    settings: PlannerSettings,
    name: str | None = None,
    robot: RobotModel | None = None,
    progress: Callable[[str, str], None] | None = None,
) -> PlanResult:
    """Plans a validated, statically stable motion for a scenario.

    Args:
        scenario: The scenario.
        settings: The planner settings (see :func:`effective_settings`).
        name: The motion's name; the scenario's name when ``None``.
        robot: The robot model; the scenario's robot when ``None``.
        progress: Called with ``(stage, event)`` where event is ``start`` or ``done``.

    Returns:
        The plan.

    Raises:
        PlanningError: With the stage that failed and why.
    """
    robot = robot or load_robot(scenario.robot)
    report_progress = progress or (lambda stage, event: None)
    times: dict[str, float] = {}

    def stage(label: str, work: Callable):
        report_progress(label, "start")
        began = time.perf_counter()
        try:
            return work()
        finally:
            times[label] = time.perf_counter() - began
            report_progress(label, "done")

    validity = PoseValidity(robot, scenario, settings)

    def pose_paths() -> tuple[PosePath, PosePath]:
        found = plan_pose_path(robot, scenario, settings)
        return found, dataclasses.replace(
            found, poses=center_path(found.poses, validity, settings.path_resolution)
        )

    sampled, centred = stage("pose_path", pose_paths)

    def stances() -> tuple[StanceSequence, PosePath]:
        # The path centred over the stones first; the sampled path when no crawl follows the centred one.
        try:
            return StanceSequencer(robot, validity, settings).sequence(centred), centred
        except PlanningError as first:
            if np.array_equal(centred.poses, sampled.poses):
                raise
            try:
                return StanceSequencer(robot, validity, settings).sequence(sampled), sampled
            except PlanningError:
                raise first from None

    sequence, path = stage("stances", stances)

    def refine() -> Motion:
        schedule = build_schedule(sequence, scenario.terrain, settings)
        problem = build_refinement(robot, scenario, schedule, settings)
        refined = solve_refinement(problem, settings)
        provenance = {
            "planner": f"cairn sampling+optimization ({settings.planner} + crawl + ipopt refinement)",
            "settings": settings.to_dict(),
            "seed": settings.seed,
            "scenario_sha256": scenario.content_sha256,
            "steps": len(sequence.steps),
            "knots": schedule.n_knots,
            "pose_path": {"states": int(path.poses.shape[0]), "validity_checks": path.validity_checks},
            "nlp": {
                "status": refined.status,
                "iterations": refined.iterations,
                "variables": int(problem.x0.shape[0]),
                "constraints": int(problem.lbg.shape[0]),
            },
            "versions": package_versions(),
        }
        return densify(
            robot, schedule, refined, settings.sample_dt, name or scenario.name, scenario.name, provenance
        )

    motion = stage("refinement", refine)
    report = stage("validation", lambda: validate_motion(motion, scenario, robot))
    motion.provenance["timings_s"] = {key: round(value, 4) for key, value in times.items()}
    motion.provenance["planning_time_s"] = round(sum(times.values()), 4)
    motion.provenance["validation"] = {
        "valid": report.valid,
        "min_com_margin_m": report.min_com_margin_m,
        "min_torso_clearance_m": report.min_torso_clearance_m,
    }
    if not report.valid:
        raise PlanningError("validation", report.summary())
    return PlanResult(motion, report, sequence, path.poses, times)
