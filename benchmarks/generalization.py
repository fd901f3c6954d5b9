"""Generalization benchmark: valid plans, planning times and margins per scenario family.

Usage: python benchmarks/generalization.py [--robot ID] [--per-family 8] [--seeds 3] [--families steps,stones]
[--jobs 1] [--execute [--execute-limit N]] [--json FILE]

Plans every scenario of ``scenarios.families.benchmark_suite(per_family)`` and of the infeasible family
(``infeasible_suite``), scaled to ``--robot`` (default ANYmal C, the families' own:
``scenarios.scaling.scaled_for_robot``), with planner seeds 0..N-1 (``planner.pipeline.plan``), one (family,
scenario, seed) run after another in this process (``--jobs 1``, the default, so that wall times are honest)
or in a pool of worker processes. A run counts as valid only when ``plan`` returns a plan and the
independent validator (``library.validator.validate_motion``, run again on the returned motion) passes it; a
``PlanningError`` (exit code 3) is recorded with its stage and reason, any other exception as an ``error``.

Prints one row per feasible family (valid / runs; median, p95 and max wall time of planning over all
runs; the smallest COM margin, torso clearance and leg clearance over the valid plans; failures by
stage), a row for the infeasible family (how many failed with a ``PlanningError`` and how long that
took), and the targets: at least 98 % of the runs valid, no family below 95 %, every plan within 10 s,
every infeasible run failing within 10 s. With ``--execute`` the valid seed-0 plan of each scenario (the
first ``--execute-limit`` scenarios) also runs closed loop in MuJoCo with the MPC
(``controller.harness.run``),
and each family's row gets its closed-loop successes. ``--json FILE`` writes every run's record.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# This file's folder holds controller.py: keep it off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.progress import (  # noqa: E402
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table  # noqa: E402

from robots.errors import RobotModelError  # noqa: E402
from scenarios.families import FAMILIES, INFEASIBLE, benchmark_suite, infeasible_suite  # noqa: E402
from scenarios.model import Scenario  # noqa: E402
from scenarios.scaling import scaled_for_robot  # noqa: E402
from scenarios.writer import scenario_to_toml  # noqa: E402

TARGET_VALID_OVERALL = 0.98
"""The share of all (scenario, seed) runs of the feasible families that must be valid."""

TARGET_VALID_FAMILY = 0.95
"""The share of each feasible family's runs that must be valid."""

TARGET_WALL_S = 10.0
"""The wall time within which every plan, and every infeasible run's failure, must come [s]."""

DEFAULT_EXECUTE_WALL_LIMIT_S = 900.0
"""The wall-time limit of a closed-loop run [s] (that of ``cairn batch``)."""

VALID, INVALID, PLANNING_ERROR, ERROR = "valid", "invalid", "planning_error", "error"
"""A run's outcome: a valid plan; a plan the re-validation rejects; a ``PlanningError``; another error."""

_REASON_CHARS = 2000


@dataclass(frozen=True)
class Task:
    """One planning run (everything a worker needs; picklable).

    Attributes:
        family: The scenario's family.
        scenario: The scenario's name.
        scenario_text: Its TOML text.
        seed: The planner seed.
        execute: Whether to run a valid plan closed loop afterwards.
        execute_wall_limit_s: The closed-loop run's wall-time limit [s].
    """

    family: str
    scenario: str
    scenario_text: str
    seed: int
    execute: bool = False
    execute_wall_limit_s: float = DEFAULT_EXECUTE_WALL_LIMIT_S


@dataclass(frozen=True)
class PlanRecord:
    """What one planning run gave.

    Attributes:
        family: The scenario's family.
        scenario: The scenario's name.
        seed: The planner seed.
        outcome: ``valid``, ``invalid`` (re-validation failed), ``planning_error`` or ``error``.
        stage: The failed stage (``PlanningError.stage``; ``revalidation`` or ``error``), ``None`` if valid.
        reason: Why it failed, ``None`` if valid.
        wall_time_s: The wall time of ``plan`` [s], whatever its outcome.
        cut_short: Whether the planner's wall-clock cap ended a failed plan (``PlanningError.cut_short``).
        min_com_margin_m: The smallest COM margin of the plan [m], or ``None``.
        min_torso_clearance_m: The smallest torso clearance of the plan [m], or ``None``.
        min_leg_clearance_m: The smallest leg clearance of the plan [m], or ``None`` (also when the
            validator does not report it).
        leg_clearance_by_group_m: The leg clearance per link group [m], when the validator reports it.
        duration_s: The motion's duration [s], or ``None``.
        steps: The crawl's steps, or ``None``.
    """

    family: str
    scenario: str
    seed: int
    outcome: str
    stage: str | None
    reason: str | None
    wall_time_s: float
    cut_short: bool = False
    min_com_margin_m: float | None = None
    min_torso_clearance_m: float | None = None
    min_leg_clearance_m: float | None = None
    leg_clearance_by_group_m: dict[str, float] = field(default_factory=dict)
    duration_s: float | None = None
    steps: int | None = None

    def __post_init__(self) -> None:
        if self.outcome not in (VALID, INVALID, PLANNING_ERROR, ERROR):
            raise ValueError(f"PlanRecord.outcome: unknown outcome {self.outcome!r}")
        if (self.outcome == VALID) != (self.stage is None):
            raise ValueError("PlanRecord.stage: expected a stage exactly when the run is not valid")
        if not math.isfinite(self.wall_time_s) or self.wall_time_s < 0:
            raise ValueError(f"PlanRecord.wall_time_s: expected a time >= 0, got {self.wall_time_s}")

    @property
    def valid(self) -> bool:
        """Whether the run gave a valid plan."""
        return self.outcome == VALID


@dataclass(frozen=True)
class ExecutionRecord:
    """What one closed-loop run (MPC, MuJoCo) of a valid plan gave.

    Attributes:
        family: The scenario's family.
        scenario: The scenario's name.
        seed: The plan's seed.
        success: Whether the run succeeded (``cairn.run/1`` ``success``).
        failure: Its failure kind, or ``None``.
        failure_detail: When and where it failed, or ``None``.
        wall_time_s: The run's wall time [s].
        sim_time_s: The simulated time [s].
    """

    family: str
    scenario: str
    seed: int
    success: bool
    failure: str | None
    failure_detail: str | None
    wall_time_s: float
    sim_time_s: float


def _short(text: str, limit: int = _REASON_CHARS) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _finite(value: Any) -> float | None:
    return float(value) if value is not None and math.isfinite(float(value)) else None


def leg_clearance(report: Any) -> tuple[float | None, dict[str, float]]:
    """The smallest leg clearance a validation report gives, and the clearance per link group.

    Reads ``min_leg_clearance_m`` (a number, or a dict per link group) and ``leg_clearance_by_group_m``
    with ``getattr``: validators without them give ``(None, {})``.

    Args:
        report: A ``library.validator.ValidationReport``.

    Returns:
        The smallest clearance [m] or ``None``, and the clearance per group [m].
    """
    value = getattr(report, "min_leg_clearance_m", None)
    groups = getattr(report, "leg_clearance_by_group_m", None) or {}
    if isinstance(value, Mapping):
        groups = groups or value
        finite = [v for v in (_finite(x) for x in value.values()) if v is not None]
        value = min(finite) if finite else None
    groups = {str(k): v for k, v in ((k, _finite(x)) for k, x in dict(groups).items()) if v is not None}
    return _finite(value), groups


def run_task(task: Task) -> tuple[PlanRecord, ExecutionRecord | None]:
    """Plans one (scenario, seed), re-validates the plan and, if asked and valid, runs it closed loop.

    The worker's function: it imports the planner (and the controller) itself. The robot model is loaded
    (once per process) before the clock starts.

    Args:
        task: The run.

    Returns:
        The planning record, and the execution record or ``None``.
    """
    from library.validator import validate_motion
    from planner.errors import PlanningError
    from planner.pipeline import effective_settings, plan
    from robots.model import load_robot
    from scenarios.reader import parse_scenario

    scenario = parse_scenario(task.scenario_text, source=f"<{task.scenario}>")
    robot = load_robot(scenario.robot)
    common = {"family": task.family, "scenario": task.scenario, "seed": task.seed}
    began = time.perf_counter()
    try:
        result = plan(scenario, effective_settings(scenario, {"seed": task.seed}), robot=robot)
    except PlanningError as error:
        wall = time.perf_counter() - began
        record = PlanRecord(
            **common,
            outcome=PLANNING_ERROR,
            stage=error.stage,
            reason=_short(error.reason),
            wall_time_s=wall,
            cut_short=bool(getattr(error, "cut_short", False)),
        )
        return record, None
    except Exception as error:  # a benchmark records a crash and goes on
        wall = time.perf_counter() - began
        reason = _short(f"{type(error).__name__}: {error}")
        return PlanRecord(**common, outcome=ERROR, stage=ERROR, reason=reason, wall_time_s=wall), None
    wall = time.perf_counter() - began
    report = validate_motion(result.motion, scenario, robot)
    leg, groups = leg_clearance(report)
    valid = bool(result.report.valid and report.valid)
    record = PlanRecord(
        **common,
        outcome=VALID if valid else INVALID,
        stage=None if valid else "revalidation",
        reason=None if valid else _short(report.summary()),
        wall_time_s=wall,
        min_com_margin_m=_finite(report.min_com_margin_m),
        min_torso_clearance_m=_finite(report.min_torso_clearance_m),
        min_leg_clearance_m=leg,
        leg_clearance_by_group_m=groups,
        duration_s=float(result.motion.duration),
        steps=len(result.sequence.steps),
    )
    if not (task.execute and valid):
        return record, None
    return record, _execute(task, scenario, result.motion, robot)


def _execute(task: Task, scenario: Scenario, motion: Any, robot: Any) -> ExecutionRecord:
    """Runs a motion closed loop with the MPC, as ``cairn run`` and ``cairn batch`` do."""
    from controller.errors import ControllerError
    from controller.harness.run import run_motion
    from library.errors import MotionMismatchError

    began = time.perf_counter()
    try:
        report = run_motion(
            scenario, motion, "mpc", robot=robot, wall_time_limit=task.execute_wall_limit_s
        ).report
    except (ControllerError, MotionMismatchError) as error:
        return ExecutionRecord(
            task.family,
            task.scenario,
            task.seed,
            False,
            "error",
            str(error),
            time.perf_counter() - began,
            0.0,
        )
    return ExecutionRecord(
        task.family,
        task.scenario,
        task.seed,
        report.success,
        None if report.failure is None else report.failure.kind.value,
        report.failure_detail,
        float(report.wall_time_s),
        float(report.sim_time_s),
    )


def make_tasks(
    suite: Sequence[tuple[str, Scenario]],
    seeds: Iterable[int],
    execute: bool = False,
    execute_limit: int | None = None,
    execute_wall_limit_s: float = DEFAULT_EXECUTE_WALL_LIMIT_S,
) -> list[Task]:
    """The runs of a suite: every scenario with every seed, scenario by scenario.

    Args:
        suite: ``(family, scenario)`` pairs.
        seeds: The planner seeds.
        execute: Whether seed 0's plan of each feasible scenario also runs closed loop.
        execute_limit: At most this many scenarios run closed loop (the first ones), ``None`` for all.
        execute_wall_limit_s: A closed-loop run's wall-time limit [s].

    Returns:
        The tasks.
    """
    seeds = list(seeds)
    tasks, executed = [], 0
    for family, scenario in suite:
        text = scenario_to_toml(scenario)
        run_it = execute and family not in INFEASIBLE and 0 in seeds
        run_it = run_it and (execute_limit is None or executed < execute_limit)
        executed += int(run_it)
        for seed in seeds:
            tasks.append(Task(family, scenario.name, text, seed, run_it and seed == 0, execute_wall_limit_s))
    return tasks


def run_tasks(
    tasks: Sequence[Task],
    jobs: int = 1,
    on_done: Callable[[Task, PlanRecord, ExecutionRecord | None], None] | None = None,
    worker: Callable[[Task], tuple[PlanRecord, ExecutionRecord | None]] | None = None,
) -> tuple[list[PlanRecord], list[ExecutionRecord]]:
    """Runs the tasks, in this process (``jobs`` 1) or in ``jobs`` spawned worker processes.

    Args:
        tasks: The runs.
        jobs: The number of processes, >= 1.
        on_done: Called with each task and its records as it finishes (progress).
        worker: What runs a task; :func:`run_task` when ``None`` (tests substitute it).

    Returns:
        The planning records and the execution records, in the tasks' order.

    Raises:
        ValueError: When ``jobs`` < 1.
    """
    if jobs < 1:
        raise ValueError(f"jobs: expected >= 1, got {jobs}")
    worker = worker or run_task
    results: list[tuple[PlanRecord, ExecutionRecord | None] | None] = [None] * len(tasks)
    if jobs == 1:
        for i, task in enumerate(tasks):
            results[i] = worker(task)
            if on_done is not None:
                on_done(task, *results[i])
    else:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
            futures = {pool.submit(worker, task): i for i, task in enumerate(tasks)}
            for future in as_completed(futures):
                i = futures[future]
                results[i] = future.result()
                if on_done is not None:
                    on_done(tasks[i], *results[i])
    done = [r for r in results if r is not None]
    return [plan for plan, _ in done], [run for _, run in done if run is not None]


@dataclass(frozen=True)
class FamilyStats:
    """One feasible family's row.

    Attributes:
        family: The family.
        runs: The (scenario, seed) runs.
        valid: The valid ones.
        wall_median_s: The median wall time of planning over all runs [s], ``None`` without runs.
        wall_p95_s: Its 95th percentile [s].
        wall_max_s: Its maximum [s].
        over_limit: The runs longer than :data:`TARGET_WALL_S`.
        min_com_margin_m: The smallest COM margin over the valid plans [m], or ``None``.
        min_torso_clearance_m: The smallest torso clearance over the valid plans [m], or ``None``.
        min_leg_clearance_m: The smallest leg clearance over the valid plans [m], or ``None`` (also when
            the validator does not report it).
        failures: The runs that were not valid, by stage (``revalidation`` and ``error`` included).
        executed: The closed-loop runs.
        execution_successes: The successful ones.
    """

    family: str
    runs: int
    valid: int
    wall_median_s: float | None
    wall_p95_s: float | None
    wall_max_s: float | None
    over_limit: int
    min_com_margin_m: float | None
    min_torso_clearance_m: float | None
    min_leg_clearance_m: float | None
    failures: dict[str, int]
    executed: int = 0
    execution_successes: int = 0

    @property
    def valid_fraction(self) -> float | None:
        """valid / runs, ``None`` without runs."""
        return self.valid / self.runs if self.runs else None


@dataclass(frozen=True)
class InfeasibleStats:
    """The infeasible family's row.

    Attributes:
        runs: The (scenario, seed) runs.
        planning_errors: The runs that failed with a ``PlanningError`` (exit code 3), as they must.
        within_limit: Those of them that failed within :data:`TARGET_WALL_S`.
        wall_max_s: The longest run [s], ``None`` without runs.
        plans: The runs that returned a plan (valid or not): a plan on an infeasible course is a bug.
        errors: The runs that failed with another exception.
        failures: The ``PlanningError`` runs by stage.
    """

    runs: int
    planning_errors: int
    within_limit: int
    wall_max_s: float | None
    plans: int
    errors: int
    failures: dict[str, int]


@dataclass(frozen=True)
class Target:
    """A target and whether it is met.

    Attributes:
        name: What is targeted.
        measured: What was measured, in words.
        met: Whether it is met; ``None`` when it was not measured.
    """

    name: str
    measured: str
    met: bool | None


def _percentile(values: Sequence[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def _smallest(values: Iterable[float | None]) -> float | None:
    present = [v for v in values if v is not None]
    return min(present) if present else None


def _by_stage(records: Iterable[PlanRecord]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for record in records:
        if not record.valid:
            key = record.stage or record.outcome
            counts[key] = counts.get(key, 0) + 1
    return dict(sorted(counts.items(), key=lambda item: (-item[1], item[0])))


def family_stats(
    records: Sequence[PlanRecord], executions: Sequence[ExecutionRecord] = ()
) -> list[FamilyStats]:
    """Aggregates the planning (and closed-loop) records of the feasible families, a row per family.

    Args:
        records: Planning records; those of the infeasible family are left out.
        executions: Closed-loop records.

    Returns:
        The rows, in the order the families first appear in ``records``.
    """
    families = list(dict.fromkeys(r.family for r in records if r.family not in INFEASIBLE))
    rows = []
    for family in families:
        mine = [r for r in records if r.family == family]
        valid = [r for r in mine if r.valid]
        walls = [r.wall_time_s for r in mine]
        runs = [e for e in executions if e.family == family]
        rows.append(
            FamilyStats(
                family=family,
                runs=len(mine),
                valid=len(valid),
                wall_median_s=_percentile(walls, 50),
                wall_p95_s=_percentile(walls, 95),
                wall_max_s=max(walls) if walls else None,
                over_limit=sum(w > TARGET_WALL_S for w in walls),
                min_com_margin_m=_smallest(r.min_com_margin_m for r in valid),
                min_torso_clearance_m=_smallest(r.min_torso_clearance_m for r in valid),
                min_leg_clearance_m=_smallest(r.min_leg_clearance_m for r in valid),
                failures=_by_stage(mine),
                executed=len(runs),
                execution_successes=sum(e.success for e in runs),
            )
        )
    return rows


def infeasible_stats(records: Sequence[PlanRecord]) -> InfeasibleStats | None:
    """Aggregates the infeasible family's records.

    Args:
        records: Planning records; only the infeasible family's count.

    Returns:
        The row, or ``None`` when there are no infeasible runs.
    """
    mine = [r for r in records if r.family in INFEASIBLE]
    if not mine:
        return None
    errors = [r for r in mine if r.outcome == PLANNING_ERROR]
    return InfeasibleStats(
        runs=len(mine),
        planning_errors=len(errors),
        within_limit=sum(r.wall_time_s <= TARGET_WALL_S for r in errors),
        wall_max_s=max(r.wall_time_s for r in mine),
        plans=sum(r.outcome in (VALID, INVALID) for r in mine),
        errors=sum(r.outcome == ERROR for r in mine),
        failures=_by_stage(errors),
    )


def assess(rows: Sequence[FamilyStats], infeasible: InfeasibleStats | None) -> list[Target]:
    """The benchmark's targets, each with what was measured and whether it is met.

    Args:
        rows: The feasible families' rows.
        infeasible: The infeasible family's row, or ``None`` when it was not run.

    Returns:
        The targets: the overall valid share, the lowest family's, the plans over the time limit, and the
        infeasible runs' failures.
    """
    runs = sum(r.runs for r in rows)
    valid = sum(r.valid for r in rows)
    targets = []
    share = valid / runs if runs else None
    targets.append(
        Target(
            f"valid runs overall >= {TARGET_VALID_OVERALL:.0%}",
            f"{valid}/{runs} = {share:.1%}" if share is not None else "no runs",
            None if share is None else share >= TARGET_VALID_OVERALL,
        )
    )
    measured = [r for r in rows if r.runs]
    lowest = min(measured, key=lambda r: (r.valid_fraction, r.family), default=None)
    below = [r.family for r in measured if r.valid_fraction < TARGET_VALID_FAMILY]
    targets.append(
        Target(
            f"no family below {TARGET_VALID_FAMILY:.0%} valid",
            "no runs"
            if lowest is None
            else f"lowest {lowest.family} {lowest.valid_fraction:.1%}"
            + (f"; below: {', '.join(below)}" if below else ""),
            None if lowest is None else not below,
        )
    )
    over = sum(r.over_limit for r in rows)
    longest = max((r.wall_max_s for r in rows if r.wall_max_s is not None), default=None)
    targets.append(
        Target(
            f"every plan within {TARGET_WALL_S:g} s",
            "no runs"
            if longest is None
            else f"{over} of {runs} over {TARGET_WALL_S:g} s (longest {longest:.1f} s)",
            None if longest is None else over == 0,
        )
    )
    if infeasible is None:
        targets.append(
            Target(f"infeasible: every run fails (exit 3) within {TARGET_WALL_S:g} s", "not run", None)
        )
    else:
        targets.append(
            Target(
                f"infeasible: every run fails (exit 3) within {TARGET_WALL_S:g} s",
                f"{infeasible.within_limit}/{infeasible.runs} (longest {infeasible.wall_max_s:.1f} s)",
                infeasible.within_limit == infeasible.runs,
            )
        )
    return targets


def _seconds(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f} s"


def _cm(value: float | None) -> str:
    return "-" if value is None else f"{value * 100:.1f} cm"


def _stages(failures: Mapping[str, int]) -> str:
    return ", ".join(f"{stage} {n}" for stage, n in failures.items()) or "-"


def _verdict(met: bool | None) -> str:
    return {True: "[green]met[/green]", False: "[red]not met[/red]", None: "[yellow]not measured[/yellow]"}[
        met
    ]


def render(
    console: Console,
    rows: Sequence[FamilyStats],
    infeasible: InfeasibleStats | None,
    targets: Sequence[Target],
    executed: bool = False,
    title: str = "cairn generalization benchmark",
) -> None:
    """Prints the families' table, the infeasible row and the targets.

    Args:
        console: Where to print.
        rows: The feasible families' rows.
        infeasible: The infeasible family's row, or ``None``.
        targets: The targets (:func:`assess`).
        executed: Whether closed-loop runs were made (adds their column).
        title: The table's title.
    """
    table = Table(title=title)
    columns = ["family", "valid / runs", "valid", "median", "p95", "max", f"> {TARGET_WALL_S:g} s"]
    columns += ["min COM margin", "min torso clearance", "min leg clearance", "failures by stage"]
    if executed:
        columns.append("closed loop (MPC)")
    for column in columns:
        table.add_column(column, justify="left" if column in ("family", "failures by stage") else "right")
    for row in rows:
        share = row.valid_fraction
        colour = "green" if share is not None and share >= TARGET_VALID_FAMILY else "red"
        cells = [
            row.family,
            f"{row.valid}/{row.runs}",
            f"[{colour}]{share:.0%}[/{colour}]" if share is not None else "-",
            _seconds(row.wall_median_s),
            _seconds(row.wall_p95_s),
            _seconds(row.wall_max_s),
            str(row.over_limit),
            _cm(row.min_com_margin_m),
            _cm(row.min_torso_clearance_m),
            _cm(row.min_leg_clearance_m),
            _stages(row.failures),
        ]
        if executed:
            cells.append(f"{row.execution_successes}/{row.executed}" if row.executed else "-")
        table.add_row(*cells)
    console.print(table)
    if infeasible is not None:
        console.print(_infeasible_table(infeasible))
    summary = Table(title="targets")
    for column in ("target", "measured", "verdict"):
        summary.add_column(column)
    for target in targets:
        summary.add_row(target.name, target.measured, _verdict(target.met))
    console.print(summary)


def _infeasible_table(infeasible: InfeasibleStats) -> Table:
    """The infeasible family's row: every run must fail with a ``PlanningError`` within the time limit."""
    table = Table(title="infeasible family (no plan exists: every run must fail, exit code 3)")
    columns = ("family", "PlanningError / runs", f"of them within {TARGET_WALL_S:g} s", "max wall time")
    for column in (*columns, "failures by stage", "plans found", "other errors"):
        table.add_column(column, justify="left" if column in ("family", "failures by stage") else "right")
    table.add_row(
        "infeasible",
        f"{infeasible.planning_errors}/{infeasible.runs}",
        str(infeasible.within_limit),
        _seconds(infeasible.wall_max_s),
        _stages(infeasible.failures),
        f"[red]{infeasible.plans}[/red]" if infeasible.plans else "0",
        str(infeasible.errors),
    )
    return table


def to_json(
    plans: Sequence[PlanRecord],
    executions: Sequence[ExecutionRecord],
    rows: Sequence[FamilyStats],
    infeasible: InfeasibleStats | None,
    targets: Sequence[Target],
    settings: Mapping[str, Any],
) -> dict[str, Any]:
    """The benchmark's records and results as a JSON-compatible dict.

    Args:
        plans: The planning records.
        executions: The closed-loop records.
        rows: The feasible families' rows.
        infeasible: The infeasible family's row, or ``None``.
        targets: The targets.
        settings: The benchmark's options.

    Returns:
        ``{"benchmark", "settings", "families", "infeasible", "targets", "plans", "executions"}``.
    """
    return {
        "benchmark": "generalization",
        "settings": dict(settings),
        "families": [{**dataclasses.asdict(r), "valid_fraction": r.valid_fraction} for r in rows],
        "infeasible": None if infeasible is None else dataclasses.asdict(infeasible),
        "targets": [dataclasses.asdict(t) for t in targets],
        "plans": [dataclasses.asdict(p) for p in plans],
        "executions": [dataclasses.asdict(e) for e in executions],
    }


def select_suite(
    per_family: int, families: Sequence[str] | None = None, robot: str | None = None
) -> list[tuple[str, Scenario]]:
    """The benchmark's scenarios: the fixed suite and the infeasible family, optionally a subset.

    Args:
        per_family: Scenarios per family.
        families: The families to keep (feasible or ``infeasible``); ``None`` for all.
        robot: The robot the scenarios are scaled to; the families' own (ANYmal C) when ``None``.

    Returns:
        ``(family, scenario)`` pairs, the feasible families first.

    Raises:
        ValueError: On an unknown family.
    """
    known = [*FAMILIES, *INFEASIBLE]
    unknown = [f for f in families or () if f not in known]
    if unknown:
        raise ValueError(f"unknown families {', '.join(unknown)} (expected some of: {', '.join(known)})")
    suite = [*benchmark_suite(per_family), *infeasible_suite(per_family)]
    chosen = [(f, s) for f, s in suite if families is None or f in families]
    return chosen if robot is None else [(f, scaled_for_robot(s, robot)) for f, s in chosen]


def _progress_line(task: Task, plan: PlanRecord, execution: ExecutionRecord | None) -> str | None:
    if plan.valid and execution is None:
        return None
    head = f"{task.scenario} seed {task.seed} ({plan.wall_time_s:.1f} s)"
    if execution is not None:
        verdict = "closed loop ok" if execution.success else f"closed loop {execution.failure}"
        return f"{head}: valid; {verdict} ({execution.wall_time_s:.1f} s)"
    reason = ((plan.reason or "").splitlines() or [""])[0][:160]
    colour = "yellow" if plan.family in INFEASIBLE and plan.outcome == PLANNING_ERROR else "red"
    return f"[{colour}]{head}: {plan.outcome} in {plan.stage}: {reason}[/{colour}]"


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the benchmark and prints the tables.

    Args:
        argv: The command line's arguments; ``sys.argv[1:]`` when ``None``.

    Returns:
        The exit code: 0 (the targets are reported, not enforced).
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", metavar="ID", help="scale the scenarios to this robot (default anymal_c)")
    parser.add_argument("--per-family", type=int, default=8, metavar="K", help="scenarios per family (8)")
    parser.add_argument("--seeds", type=int, default=3, metavar="N", help="planner seeds 0..N-1 (3)")
    parser.add_argument(
        "--families",
        metavar="A,B",
        help="only these families, comma-separated, of: " + ", ".join([*FAMILIES, *INFEASIBLE]),
    )
    parser.add_argument(
        "--jobs", type=int, default=1, metavar="J", help="worker processes (1: honest timings)"
    )
    parser.add_argument("--execute", action="store_true", help="run seed 0's valid plans closed loop (MPC)")
    parser.add_argument("--execute-limit", type=int, metavar="N", help="run at most N scenarios closed loop")
    parser.add_argument(
        "--execute-wall-limit",
        type=float,
        default=DEFAULT_EXECUTE_WALL_LIMIT_S,
        metavar="S",
        help=f"a closed-loop run's wall-time limit (default {DEFAULT_EXECUTE_WALL_LIMIT_S:g} s)",
    )
    parser.add_argument("--json", type=Path, metavar="FILE", help="write every run's record here")
    args = parser.parse_args(argv)
    for name in ("per_family", "seeds", "jobs"):
        if getattr(args, name) < (0 if name == "per_family" else 1):
            parser.error(f"--{name.replace('_', '-')} is too small: {getattr(args, name)}")
    if args.execute_limit is not None and args.execute_limit < 0:
        parser.error("--execute-limit must be >= 0")
    families = [f.strip() for f in args.families.split(",") if f.strip()] if args.families else None
    try:
        suite = select_suite(args.per_family, families, args.robot)
    except (ValueError, RobotModelError) as error:
        parser.error(str(error))
    tasks = make_tasks(suite, range(args.seeds), args.execute, args.execute_limit, args.execute_wall_limit)
    console = Console(width=200)
    console.print(
        f"{args.robot or 'anymal_c'}: {len(suite)} scenarios x {args.seeds} seeds = {len(tasks)} plans, "
        f"{args.jobs} process(es)"
        + (f", closed loop for {sum(t.execute for t in tasks)} scenarios" if args.execute else "")
    )
    began = time.perf_counter()
    with Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
    ) as progress:
        bar = progress.add_task("planning", total=len(tasks))

        def on_done(task: Task, plan: PlanRecord, execution: ExecutionRecord | None) -> None:
            line = _progress_line(task, plan, execution)
            if line is not None:
                progress.console.print(line)
            progress.update(bar, advance=1, description=f"planning (last: {task.scenario} seed {task.seed})")

        plans, executions = run_tasks(tasks, args.jobs, on_done)
    rows = family_stats(plans, executions)
    infeasible = infeasible_stats(plans)
    targets = assess(rows, infeasible)
    render(console, rows, infeasible, targets, executed=args.execute)
    console.print(f"total wall time {time.perf_counter() - began:.0f} s")
    if args.json is not None:
        settings = {
            "robot": args.robot or "anymal_c",
            "per_family": args.per_family,
            "seeds": args.seeds,
            "families": families,
            "jobs": args.jobs,
            "execute": args.execute,
            "execute_limit": args.execute_limit,
        }
        document = to_json(plans, executions, rows, infeasible, targets, settings)
        args.json.write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")
        console.print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
