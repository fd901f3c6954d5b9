"""What every kind of plan returns, and the parts of making one that travel, pose and reposition plans share.

The travel pipeline (``planner.pipeline``), pose tasks (``planner.pose_task``) and reposition tasks
(``planner.reposition``) each return a :class:`PlanResult`, time their stages with a :class:`StageTimer`
(the same four stage names, :data:`STAGES`) and write the motion's provenance with :func:`finished`.
"""

from __future__ import annotations

import dataclasses
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from typing import Any, TypeVar

import numpy as np

from library.motion import Motion
from library.provenance import Attempt, NlpStats, PlanProvenance, ValidationSummary
from library.validator import ValidationReport
from planner.refinement import RefinementProblem, RefinementResult
from planner.settings import PlannerSettings
from planner.stances import StanceSequence
from scenarios.model import Scenario

__all__ = [
    "STAGES",
    "PlanResult",
    "StageTimer",
    "common_facts",
    "finished",
    "nlp_stats",
    "package_versions",
]

STAGES: tuple[str, ...] = ("pose_path", "stances", "refinement", "validation")
"""The stages of a plan, in order (a pose or reposition plan has the same four)."""

_PACKAGES = ("cairn", "ompl", "coal", "casadi", "pin", "numpy", "scipy")
_T = TypeVar("_T")


@dataclass(frozen=True)
class PlanResult:
    """A validated plan and how it was made.

    Attributes:
        motion: The motion; its ``provenance`` is :attr:`provenance`'s dict.
        report: The validator's report (valid) of the motion on the scenario: ``Library.store(report=...)``
            takes it instead of validating again.
        sequence: The stance sequence behind it.
        pose_path: Torso poses ``(x, y, z, yaw)`` of the sampled path (a pose plan: the poses it is pinned
            to; a reposition: the start, each step's pose and the goal), shape (M, 4).
        stage_times_s: Wall time per stage over all attempts [s].
        attempts: The attempts, the last one the plan's.
    """

    motion: Motion
    report: ValidationReport
    sequence: StanceSequence
    pose_path: np.ndarray
    stage_times_s: dict[str, float]
    attempts: tuple[Attempt, ...] = ()

    @property
    def total_time_s(self) -> float:
        """Total planning time [s]."""
        return float(sum(self.stage_times_s.values()))

    @property
    def provenance(self) -> PlanProvenance:
        """The motion's provenance, typed."""
        return PlanProvenance.from_dict(self.motion.provenance)


class StageTimer:
    """Runs a plan's stages, reporting each start and end and summing their wall times [s]."""

    def __init__(self, progress: Callable[[str, str], None] | None = None) -> None:
        """Starts with every stage at 0 s.

        Args:
            progress: Called with ``(stage, event)``, event ``start`` or ``done``; nothing when ``None``.
        """
        self.times: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self._progress = progress or (lambda stage, event: None)

    def __call__(self, label: str, work: Callable[[], _T]) -> _T:
        """Runs ``work`` as stage ``label`` and returns what it returns."""
        self._progress(label, "start")
        began = time.perf_counter()
        try:
            return work()
        finally:
            self.times[label] += time.perf_counter() - began
            self._progress(label, "done")


def package_versions() -> dict[str, str]:
    """Versions of the packages a plan depends on (and of Python)."""
    versions = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            versions[name] = version(name)
        except PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def nlp_stats(problem: RefinementProblem, refined: RefinementResult) -> NlpStats:
    """The provenance's account of a solved refinement NLP."""
    return NlpStats(
        status=str(refined.status),
        iterations=int(refined.iterations),
        variables=int(problem.x0.shape[0]),
        constraints=int(problem.lbg.shape[0]),
    )


def common_facts(
    planner: str, scenario: Scenario, user_settings: PlannerSettings, attempt_seed: int
) -> dict[str, Any]:
    """The provenance fields every kind of plan writes the same way.

    Args:
        planner: The provenance's ``planner``.
        scenario: The scenario.
        user_settings: The settings as the user gave them (their ``seed`` is the user's).
        attempt_seed: The seed of the attempt that gave the plan.
    """
    return {
        "planner": planner,
        "settings": user_settings.to_dict(),
        "seed": user_settings.seed,
        "attempt_seed": attempt_seed,
        "scenario_sha256": scenario.content_sha256,
        "versions": package_versions(),
    }


def finished(
    motion: Motion,
    report: ValidationReport,
    sequence: StanceSequence,
    pose_path: np.ndarray,
    facts: dict[str, Any],
    attempts: tuple[Attempt, ...],
    times: dict[str, float],
    frame: str,
) -> PlanResult:
    """A plan's result: the motion with its provenance written (once the plan is done) and its frame.

    Args:
        motion: The validated motion (provenance still empty).
        report: The validator's report of it.
        sequence: The stance sequence behind it.
        pose_path: The torso poses behind it, (M, 4).
        facts: The :class:`~library.provenance.PlanProvenance` fields but ``validation``, ``attempts``,
            ``timings_s`` and ``planning_time_s``.
        attempts: The attempts, the last one the plan's.
        times: Wall time per stage [s].
        frame: The motion's frame (the scenario's task's).

    Returns:
        The result. Neither the provenance nor the frame is part of what the validator judged, so the report
        stays the motion's.
    """
    provenance = PlanProvenance(
        **facts,
        validation=ValidationSummary.from_report(report),
        attempts=attempts,
        timings_s={key: round(value, 4) for key, value in times.items()},
        planning_time_s=round(sum(times.values()), 4),
    )
    motion = dataclasses.replace(motion, provenance=provenance.to_dict(), frame=frame)
    return PlanResult(motion, report, sequence, pose_path, times, attempts)
