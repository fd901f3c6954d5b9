"""What ``cairn plan`` does (its arguments: :mod:`planner.cli`; this module is imported only when it runs).

A local plan is stored in the library unless ``--no-store``. The library is opened (and checked writable)
before planning, so a bad library fails at once rather than after the plan; the plan is then written to
``--out`` and ``--plot`` before it is stored, so a store that still fails loses nothing: the error says where
the motion was written.

``cairn plan`` always plans (it is asked to: a cached plan is the service's and the batch's answer), through
the library's plan steps (``library.planning``): the request's settings and cache key, then, after the files,
:func:`~library.planning.store_plan`, which stores the motion under that key with the planner's validation
report, so the library does not validate the plan a second time.
"""

from __future__ import annotations

import argparse
import contextlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from cairn.errors import CairnError, InputError
from library.errors import MotionNotStoredError, ProvenanceError
from library.motion import Motion, save_motion
from library.planning import PlanRequest, plan_request, store_plan
from library.provenance import PlanProvenance
from library.store import Library
from planner.backend import PlannerBackend
from planner.pipeline import STAGES, PlanResult, plan
from planner.settings import PlannerSettings
from scenarios.model import Scenario
from scenarios.scaling import resolve_for_robot

_STAGE_TITLES = {
    "pose_path": "sampling torso poses (OMPL + coal)",
    "stances": "sequencing stances (crawl search)",
    "refinement": "refining the motion (CasADi + IPOPT)",
    "validation": "validating (Pinocchio + coal)",
}


def run_plan(args: argparse.Namespace) -> int:
    """Runs ``cairn plan``: locally (and stores the motion), or on a service with ``--connect``.

    Args:
        args: The parsed arguments.

    Returns:
        0 for a valid plan (errors raise and map to exit codes 2 and 3).

    Raises:
        MotionNotStoredError: When the plan was made but could not be stored, or ``--out`` or ``--plot``
            could not be written; it says what was kept (exit code of the cause, 2 for a file not written).
    """
    scenario = resolve_for_robot(args.scenario, args.robot)
    overrides = {"seed": args.seed, "planner": args.planner, "time_limit": args.time_limit}
    request = plan_request(PlannerBackend(), scenario, overrides, args.name)  # bad settings fail here
    out = Console(highlight=False)
    with contextlib.ExitStack() as stack:
        library = None
        if not args.connect and not args.no_store:
            library = stack.enter_context(Library(args.library))  # a bad library fails before planning
            library.check_writable("store the plan")
        if args.connect:
            motion, pose_path = _plan_remote(args, scenario), None
        else:
            result = _plan_local(scenario, PlannerSettings(**request.settings), args.name)
            motion, pose_path = result.motion, result.pose_path
        failures = _write_outputs(args, motion, scenario, pose_path)
        out.print(summary_table(motion, scenario.name))
        kept = None
        if args.connect:
            kept = "the service stored it"
            out.print(f"motion planned and stored by the service at {', '.join(args.connect)}")
        elif library is not None:
            stored = _store(library, request, result, failures)
            if stored:
                kept = f"it was stored as {stored}"
                out.print(f"motion stored as {stored} in the library {library.path}")
    _print_written(out, args, failures)
    if failures:
        raise _not_kept(failures, args.out, kept)
    return 0


def _print_written(out: Console, args: argparse.Namespace, failures: list[_Failure]) -> None:
    """Says which of ``--out`` and ``--plot`` were written."""
    for label, path in (("motion", args.out), ("plot", args.plot)):
        if path and not any(failure.what == label for failure in failures):
            out.print(f"{label} written to {path}")


@dataclass(frozen=True)
class _Failure:
    """An output of a plan that could not be kept.

    Attributes:
        what: ``"motion"`` (``--out``), ``"plot"`` (``--plot``) or ``"library"`` (storing).
        message: Why.
        exit_code: The exit code of the error.
    """

    what: str
    message: str
    exit_code: int

    @classmethod
    def of(cls, what: str, error: CairnError | OSError, path: Path | None = None) -> _Failure:
        """The failure of an output from the error it raised (``path``: the file it was writing)."""
        if isinstance(error, OSError):
            why = f"cannot write {path or error.filename or 'the file'}: {error.strerror or error}"
            return cls(what, why, InputError.exit_code)
        return cls(what, str(error), error.exit_code)

    def __str__(self) -> str:
        if self.what == "library":
            return f"the plan is valid but was not stored: {self.message}"
        return f"the plan is valid but its {self.what} was not written: {self.message}"


def _write_outputs(
    args: argparse.Namespace, motion: Motion, scenario: Scenario, pose_path: object
) -> list[_Failure]:
    """Writes ``--out`` and ``--plot``; a failure is returned, not raised, so the plan can still be stored."""
    failures = []
    if args.out:
        try:
            save_motion(motion, args.out)
        except OSError as error:
            failures.append(_Failure.of("motion", error, args.out))
    if args.plot:
        from planner.plot import plot_plan

        try:
            plot_plan(motion, scenario, args.plot, pose_path)
        except (OSError, CairnError) as error:
            failures.append(_Failure.of("plot", error, args.plot))
    return failures


def _store(
    library: Library, request: PlanRequest, result: PlanResult, failures: list[_Failure]
) -> str | None:
    """Stores a plan with its report: its reference, or ``None`` with the failure appended to ``failures``.

    The failure is not raised, so that what was written can still be reported.
    """
    try:
        return store_plan(library, request, result.motion, result.report).reference
    except CairnError as error:
        failures.append(_Failure.of("library", error))
        return None


def _not_kept(failures: list[_Failure], out: Path | None, stored: str | None) -> MotionNotStoredError:
    """One error for every output that failed, saying where the motion is kept, if anywhere.

    Args:
        failures: What failed.
        out: The ``--out`` file, if any.
        stored: Where the motion was stored (e.g. ``"it was stored as walk@2"``), or ``None``.
    """
    kept = [stored] if stored else []
    if out and not any(failure.what == "motion" for failure in failures):
        kept.append(f"the motion was written to {out}")
    where = " and ".join(kept) if kept else "the motion was not kept (give --out FILE.json to write it)"
    message = "; ".join([*(str(failure) for failure in failures), where])
    return MotionNotStoredError(message, exit_code=max(failure.exit_code for failure in failures))


def _plan_local(scenario: Scenario, settings: PlannerSettings, name: str | None) -> PlanResult:
    err = Console(stderr=True, highlight=False)
    status = err.status("planning", spinner="dots")
    status.start()

    def progress(stage: str, event: str) -> None:
        if event == "start":
            status.update(f"[{STAGES.index(stage) + 1}/{len(STAGES)}] {_STAGE_TITLES[stage]}")
        else:
            err.print(f"  done: {_STAGE_TITLES[stage]}")

    try:
        return plan(scenario, settings, name=name, progress=progress)
    finally:
        status.stop()


def _plan_remote(args: argparse.Namespace, scenario: Scenario) -> Motion:
    from library.client import ServiceClient

    err = Console(stderr=True, highlight=False)
    with (
        err.status(f"planning on {', '.join(args.connect)}", spinner="dots"),
        ServiceClient(args.connect, timeout=args.timeout) as client,
    ):
        source = Path(args.scenario)
        request = {
            "seed": args.seed,
            "planner": args.planner,
            "time_limit": args.time_limit,
            "name": args.name,
        }
        if args.robot:  # scaled to --robot here: the service plans the scaled scenario's text
            return client.plan(scenario.text, **request)
        if source.is_file():
            return client.plan(source, **request)
        return client.plan(packaged=scenario.name, **request)


def summary_table(motion: Motion, scenario_name: str) -> Table:
    """A one-screen summary of a planned motion, from its (typed) provenance.

    A motion whose provenance is not cairn's planner's (e.g. from a service of another version) gets the
    rows that do not need it, and one saying why the rest are missing.
    """
    try:
        provenance: PlanProvenance | None = PlanProvenance.from_dict(motion.provenance)
        why = ""
    except ProvenanceError as error:
        provenance, why = None, str(error)
    seed = "?" if provenance is None else provenance.seed
    table = Table(title=f"plan of {scenario_name} (seed {seed}): valid", show_header=False)
    table.add_column("what")
    table.add_column("value", justify="right")
    if provenance is not None:
        _provenance_rows(table, provenance)
    else:
        table.add_row("provenance", f"not the planner's ({why})")
    table.add_row("duration", f"{motion.duration:.2f} s")
    table.add_row("samples", f"{motion.n_samples}, at most {float(np.max(np.diff(motion.t))):.3f} s apart")
    if provenance is not None:
        _validation_rows(table, provenance)
    return table


def _provenance_rows(table: Table, provenance: PlanProvenance) -> None:
    """The timing, step, attempt and search rows of :func:`summary_table`."""
    for stage in STAGES:
        if stage in provenance.timings_s:
            table.add_row(f"time: {stage}", f"{provenance.timings_s[stage]:.2f} s")
    table.add_row("time: total", f"{provenance.planning_time_s:.2f} s")
    stances = provenance.stances
    special = [
        f"{count} {what}"
        for count, what in ((stances.swing_steps, "swing"), (stances.crouched_steps, "crouched"))
        if count
    ]
    table.add_row("steps", str(provenance.steps) + (f" ({', '.join(special)})" if special else ""))
    failed = [attempt for attempt in provenance.attempts if attempt.outcome != "valid"]
    detail = ", ".join(f"seed {attempt.seed} ended in {attempt.stage}" for attempt in failed)
    table.add_row("attempts", f"{len(provenance.attempts)}" + (f" ({detail})" if detail else ""))
    table.add_row("crawl search", f"{provenance.stances.expansions} steps tested")


def _validation_rows(table: Table, provenance: PlanProvenance) -> None:
    """The clearance and margin rows of :func:`summary_table`."""
    validation = provenance.validation
    if validation.min_com_margin_m is not None:
        table.add_row("min stability margin", f"{validation.min_com_margin_m * 100:.1f} cm")
    if validation.min_torso_clearance_m is not None:
        table.add_row("min torso clearance", f"{validation.min_torso_clearance_m * 100:.1f} cm")
    for group, value in validation.leg_clearance_by_group_m.items():
        label = "min swing-foot clearance" if group == "foot" else f"min {group} clearance"
        table.add_row(label, f"{value * 100:.1f} cm")
