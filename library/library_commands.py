"""What ``cairn library``'s subcommands do.

Their arguments and behaviour are :mod:`library.library_cli`'s (and its docstring); this module is imported
only when one of them runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table
from rich.text import Text

from cairn.errors import CairnError, InputError
from library.errors import (
    AmbiguousMotionError,
    LibraryError,
    LibraryNotFoundError,
    MotionRejectedError,
    MotionUncheckedError,
)
from library.planning import PlanRequest, default_planner_backend, fetch_plan, plan_request, store_plan
from library.provenance import plan_provenance_of
from library.store import Entry, Library, format_reference, parse_reference
from scenarios.primitive_set import load_primitives
from scenarios.reader import resolve_scenario

EXIT_OK = 0
UNCHECKED_HINT = (
    "give its scenario with --scenario FILE.toml (or a packaged scenario's name), or store it flagged "
    "unchecked with --unchecked"
)
"""What ``import`` tells the user when a motion cannot be validated."""
REJECTED_HINT = "to store it anyway, flagged unchecked, add --unchecked"
"""What ``import`` tells the user when the validator refused a motion."""


class PrimitivesNotPlannedError(LibraryError):
    """``add-primitives`` could not plan some primitives (the others were stored); exit code 3, as no plan.

    Attributes:
        failed: The names of the primitives that were not planned.
    """

    exit_code = 3

    def __init__(self, message: str, failed: tuple[str, ...]) -> None:
        self.failed = failed
        super().__init__(message)


def list_entries(args: argparse.Namespace) -> list[dict[str, Any]]:
    """The entries ``cairn library list`` shows: from the local library, or a service's (``--connect``).

    Args:
        args: The parsed arguments (``library``, ``connect``, ``timeout``; ``robot``: only this robot's
            entries, when given).

    Returns:
        One :meth:`~library.store.EntrySummary.to_dict` per entry, ordered by name, then robot, then version;
        a local library's entries also have ``frame``, the stored motion's (``world`` or ``relative``).
    """
    robot = getattr(args, "robot", None)
    if getattr(args, "connect", None):
        from library.client import ServiceClient

        with ServiceClient(args.connect, timeout=args.timeout) as client:
            return client.list(robot=robot)
    try:
        library = Library(args.library, read_only=True)
    except LibraryNotFoundError:
        return []  # nothing stored yet: an empty list, and nothing is created
    with library:
        return [
            {**summary.to_dict(), "frame": _motion_frame(library.get(summary.reference, robot=summary.robot))}
            for summary in library.list(robot)
        ]


def run_list(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Runs ``cairn library list``.

    Args:
        args: The parsed arguments: ``library`` and ``json``.
        out: Where to print; standard output when ``None``.

    Returns:
        0.
    """
    entries = list_entries(args)
    out = sys.stdout if out is None else out
    if args.json:
        print(json.dumps(entries, indent=2), file=out)
        return EXIT_OK
    console = _console(out)
    robot = getattr(args, "robot", None)
    if not entries:
        console.print("the library is empty" if robot is None else f"the library has no motion for {robot}")
        return EXIT_OK
    of_robot = "" if robot is None else f" for {robot}"
    table = Table(title=f"{len(entries)} stored motion{'s' if len(entries) != 1 else ''}{of_robot}")
    table.add_column("name", no_wrap=True)
    table.add_column("version", justify="right")
    table.add_column("scenario", no_wrap=True)
    table.add_column("duration", justify="right", no_wrap=True)
    table.add_column("frame", no_wrap=True)
    table.add_column("robot", no_wrap=True)
    table.add_column("created (UTC)", no_wrap=True)
    table.add_column("checked", no_wrap=True)
    for entry in entries:
        table.add_row(
            Text(entry["name"]),
            str(entry["version"]),
            Text(entry["scenario"]),
            f"{entry['duration_s']:.2f} s",
            Text(str(entry.get("frame", "unknown"))),
            Text(str(entry.get("robot", "unknown"))),
            Text(str(entry["created"])),
            _checked_cell(entry.get("checked")),
        )
    console.print(table)
    unchecked = sum(1 for entry in entries if entry.get("checked") is False)
    if unchecked:
        console.print(
            f"{unchecked} unchecked (not found valid on their scenario when stored): cairn run refuses "
            f"{'it' if unchecked == 1 else 'them'} without --allow-unchecked"
        )
    return EXIT_OK


def run_show(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Runs ``cairn library show NAME[@V]``.

    Args:
        args: The parsed arguments: ``library``, ``reference``, ``robot`` and ``json``.
        out: Where to print; standard output when ``None``.

    Returns:
        0.

    Raises:
        MotionNotFoundError: When no entry matches (exit code 2).
        AmbiguousMotionError: When no robot is given and several robots have the name (exit code 2).
    """
    out = sys.stdout if out is None else out
    with Library(args.library, read_only=True) as library, _robot_hint():
        entry = library.get(args.reference, robot=getattr(args, "robot", None))
    if args.json:
        print(json.dumps(entry.to_metadata_dict(), indent=2), file=out)
        return EXIT_OK
    console = _console(out)
    console.print(_metadata_table(entry))
    print(_validation_text(entry.validation), file=out)
    return EXIT_OK


def run_export(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Runs ``cairn library export NAME[@V] -o FILE.json``.

    Args:
        args: The parsed arguments: ``library``, ``reference``, ``robot`` and ``out``.
        out: Where to print; standard output when ``None``.

    Returns:
        0.

    Raises:
        MotionNotFoundError: When no entry matches (exit code 2).
        AmbiguousMotionError: When no robot is given and several robots have the name (exit code 2).
        InputError: When the file cannot be written (exit code 2).
    """
    with Library(args.library, read_only=True) as library:
        with _robot_hint():
            entry = library.get(args.reference, robot=getattr(args, "robot", None))
        try:
            library.export(entry.reference, args.out, robot=entry.robot)
        except OSError as error:
            raise InputError(f"cannot write {args.out}: {error.strerror or error}") from error
    print(f"exported {entry.reference} to {args.out}", file=sys.stdout if out is None else out)
    return EXIT_OK


def run_import(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Runs ``cairn library import FILE.json [--scenario SCENARIO] [--name NAME] [--unchecked]``.

    Args:
        args: The parsed arguments: ``library``, ``file``, ``scenario``, ``name`` and ``unchecked``.
        out: Where to print; standard output when ``None``.

    Returns:
        0.

    Raises:
        MotionFormatError: When the file is missing or not a valid motion (exit code 2).
        ScenarioError: When the scenario is missing or invalid (exit code 2).
        MotionUncheckedError: When no scenario is known and not ``--unchecked`` (exit code 2).
        MotionRejectedError: When the validator refuses the motion and not ``--unchecked``, with its reasons
            (exit code 2).
        ReadOnlyLibraryError: When the library is read-only (exit code 2).
    """
    scenario = resolve_scenario(args.scenario) if args.scenario is not None else None
    unchecked = bool(getattr(args, "unchecked", False))
    with Library(args.library) as library:
        try:
            entry = library.import_file(args.file, scenario, name=args.name, unchecked=unchecked)
        except MotionUncheckedError as error:
            raise MotionUncheckedError(error.name, error.reason, UNCHECKED_HINT) from None
        except MotionRejectedError as error:
            note = "; ".join(part for part in (error.note, REJECTED_HINT) if part)
            raise MotionRejectedError(error.name, error.report, note) from None
    print(f"stored {entry.reference} ({_how_stored(entry)})", file=sys.stdout if out is None else out)
    return EXIT_OK


def run_remove(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Runs ``cairn library rm NAME[@V] [--robot ID] [--all]``: one robot's latest, V-th or every version.

    Args:
        args: The parsed arguments: ``library``, ``reference``, ``robot`` and ``all``.
        out: Where to print; standard output when ``None``.

    Returns:
        0.

    Raises:
        MotionNotFoundError: When no entry matches (exit code 2).
        AmbiguousMotionError: When no robot is given and several robots have the name (exit code 2).
        ReferenceFormatError: For ``--all`` with ``NAME@V`` (exit code 2).
        LibraryNotFoundError: When there is no library (exit code 2); none is created.
        ReadOnlyLibraryError: When the library is read-only (exit code 2).
    """
    all_versions = bool(getattr(args, "all", False))
    name, version = parse_reference(args.reference)
    with Library(args.library, create=False) as library, _robot_hint():
        robot = library.robot_of(args.reference, getattr(args, "robot", None))
        removed = library.remove(args.reference, robot=robot, all_versions=all_versions)
        left = library.versions(name, robot)
    what = "entry" if len(removed) == 1 else "entries"
    line = f"removed {len(removed)} {what} of {robot}: {', '.join(removed)}"
    if version is None and not all_versions:
        line += (
            f" ({name} now means {format_reference(name, left[-1])})"
            if left
            else f" (no version of {name} is left)"
        )
    print(line, file=sys.stdout if out is None else out)
    return EXIT_OK


@dataclass(frozen=True)
class PrimitiveRow:
    """One row of ``add-primitives``'s table.

    Attributes:
        name: The primitive's name (its entry's name).
        robot: The robot it is planned for (its scenario's).
        kind: Its task's kind (``travel`` or ``pose``).
        frame: The stored motion's frame (the task's when it was not planned).
        duration_s: The motion's duration [s], or ``None`` when it was not planned.
        planning_time_s: How long planning it took [s] (for a fetched motion, when it was planned), or
            ``None`` when unknown or not planned.
        outcome: ``stored NAME@V``, ``already stored NAME@V`` or ``FAILED: why``.
    """

    name: str
    robot: str
    kind: str
    frame: str
    duration_s: float | None
    planning_time_s: float | None
    outcome: str


def run_add_primitives(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Runs ``cairn library add-primitives [--seed N] [--robot ID]``: plans or fetches every primitive.

    The primitives are those of the robot (``scenarios.primitive_set.load_primitives``), each stored under its
    name for that robot.

    Every request is resolved (settings, cache key) before anything is planned, so bad settings fail at once.
    Each primitive is then fetched from the library when a plan with its key is stored under its name, else
    planned through the ``cairn.planner`` entry point and stored with the planner's validation report.
    Progress goes to standard error; the table to ``out``.

    Args:
        args: The parsed arguments: ``library``, ``seed`` and ``robot`` (``None``: the files' own robot).
        out: Where to print the table; standard output when ``None``.

    Returns:
        0 when every primitive is stored.

    Raises:
        PrimitivesNotPlannedError: When some primitive could not be planned, after the others were stored and
            the table printed (exit code 3).
        PlannerUnavailableError: When no planner is installed (exit code 2).
        ReadOnlyLibraryError: When the library is read-only (exit code 2).
    """
    out = sys.stdout if out is None else out
    backend = default_planner_backend()
    overrides = {} if args.seed is None else {"seed": args.seed}
    scenarios = load_primitives(getattr(args, "robot", None))
    requests = [plan_request(backend, scenario, overrides, scenario.name) for scenario in scenarios]
    rows: list[PrimitiveRow] = []
    failures: list[str] = []
    with Library(args.library) as library:
        library.check_writable("store the primitives")
        progress = Progress(
            SpinnerColumn(),
            TextColumn("[bold]primitives"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.description}"),
            TimeElapsedColumn(),
            console=Console(stderr=True, highlight=False),
            transient=True,
        )
        with progress:
            task = progress.add_task("", total=len(requests))
            for request in requests:

                def show(stage: str, event: str, name: str = request.name or "") -> None:
                    if event == "start":
                        progress.update(task, description=f"{name}: {stage}")

                row = _add_primitive(library, backend, request, show)
                rows.append(row)
                if row.outcome.startswith("FAILED"):
                    failures.append(f"{row.name}: {row.outcome.removeprefix('FAILED: ')}")
                    progress.console.print(f"{row.name}: {row.outcome}")
                progress.update(task, advance=1)
    _console(out).print(_primitives_table(rows, library.path))
    if failures:
        raise PrimitivesNotPlannedError(
            f"{len(failures)} of {len(rows)} primitives were not planned: " + "; ".join(failures),
            tuple(row.name for row in rows if row.outcome.startswith("FAILED")),
        )
    return EXIT_OK


def _add_primitive(
    library: Library, backend: Any, request: PlanRequest, show: Callable[[str, str], None]
) -> PrimitiveRow:
    """Fetches or plans and stores one primitive; a planning failure is a row, not an exception."""
    scenario = request.scenario
    name = request.name or scenario.name
    show("looking it up in the library", "start")
    cached = fetch_plan(library, request)
    if cached is not None:
        entry, outcome = cached, f"already stored {cached.reference}"
    else:
        try:
            planned = backend.plan(scenario, request.settings, name=name, progress=show)
        except CairnError as error:
            if error.exit_code != PrimitivesNotPlannedError.exit_code:
                raise  # bad input is not a failed plan: it stops the command (exit 2)
            task = scenario.task
            return PrimitiveRow(name, scenario.robot, task.kind, task.frame, None, None, f"FAILED: {error}")
        entry = store_plan(library, request, planned.motion, planned.report)
        outcome = f"stored {entry.reference}"
    provenance = plan_provenance_of(entry.provenance)
    planning_time = None if provenance is None else float(provenance.planning_time_s)
    return PrimitiveRow(
        name, entry.robot, scenario.task.kind, _motion_frame(entry), entry.duration_s, planning_time, outcome
    )


def _primitives_table(rows: list[PrimitiveRow], path: Path) -> Table:
    """The table ``add-primitives`` prints: one row per primitive, the robot in the title."""
    stored = sum(1 for row in rows if not row.outcome.startswith("FAILED"))
    robots = ", ".join(dict.fromkeys(row.robot for row in rows))
    table = Table(title=f"{stored} of {len(rows)} primitives of {robots} in the library {path}")
    for header in ("name", "kind", "frame"):
        table.add_column(header, no_wrap=True)
    table.add_column(Text("duration [s]"), justify="right", no_wrap=True)  # Text: "[s]" is not markup
    table.add_column(Text("planning time [s]"), justify="right", no_wrap=True)
    table.add_column("stored", overflow="fold")
    for row in rows:
        table.add_row(
            Text(row.name),
            row.kind,
            row.frame,
            "-" if row.duration_s is None else f"{row.duration_s:.2f}",
            "-" if row.planning_time_s is None else f"{row.planning_time_s:.2f}",
            Text(row.outcome, style="bold" if row.outcome.startswith("FAILED") else ""),
        )
    return table


def _motion_frame(entry: Entry) -> str:
    """The stored motion's ``frame`` (``world`` when the document has none, as the motion format reads it)."""
    frame = json.loads(entry.motion_json).get("frame", "world")
    return frame if isinstance(frame, str) else "unknown"


@contextmanager
def _robot_hint() -> Iterator[None]:
    """Re-raises an ambiguous reference saying how to give the robot on the command line."""
    try:
        yield
    except AmbiguousMotionError as error:
        raise AmbiguousMotionError(
            error.reference, error.robots, where=error.where, hint="give the robot with --robot ID"
        ) from None


def _checked_cell(checked: object) -> Text:
    """The list's ``checked`` cell: yes, NO (bold), or unknown (a service that does not say)."""
    if checked is None:
        return Text("unknown")
    return Text("yes") if checked else Text("NO", style="bold")


def _how_stored(entry: Entry) -> str:
    """How ``import`` stored an entry: validated, or unchecked and why."""
    validation = entry.validation
    if entry.checked:
        return f"validated on scenario {entry.scenario!r}"
    if validation.get("validated"):
        failed = [check.get("name") for check in validation.get("checks", []) if not check.get("passed")]
        why = f"INVALID on scenario {entry.scenario!r}, failed: {', '.join(map(str, failed)) or 'unknown'}"
    else:
        why = f"not validated: {validation.get('reason', 'no scenario known')}"
    return f"UNCHECKED, {why}; cairn run refuses it without --allow-unchecked"


def _checked_text(entry: Entry) -> str:
    """The ``checked`` row of ``show``."""
    if entry.checked:
        return "yes: valid on its scenario when stored"
    if entry.validation.get("validated"):
        return "NO: found invalid on its scenario when stored (--unchecked)"
    return "NO: not validated when stored (no scenario was known)"


def _console(out: TextIO) -> Console:
    return Console(file=out, highlight=False, width=None if out.isatty() else 120)


def _metadata_table(entry: Entry) -> Table:
    provenance = plan_provenance_of(entry.provenance)
    title = f"motion {entry.reference}" + ("" if entry.checked else " (UNCHECKED)")
    table = Table(title=title, show_header=False)
    table.add_column("field", no_wrap=True)
    table.add_column("value", overflow="fold")
    rows = [
        ("name", entry.name),
        ("version", str(entry.version)),
        ("scenario", entry.scenario),
        ("scenario sha256", entry.scenario_sha256 or "unknown"),
        ("scenario text", "stored" if entry.scenario_text is not None else "not stored"),
        ("robot", entry.robot),
        ("duration", f"{entry.duration_s:.2f} s"),
        ("samples", str(entry.n_samples)),
        ("created (UTC)", entry.created),
        ("motion sha256", entry.motion_sha256),
        ("checked", _checked_text(entry)),
        ("plan key", entry.plan_key or "none"),
    ]
    if provenance is None:
        rows += [("planner", "unknown (not made by cairn's planner)"), ("seed", "unknown")]
    else:
        rows += [
            ("planner", provenance.planner),
            ("seed", str(provenance.seed)),
            ("planning time", f"{provenance.planning_time_s} s"),
        ]
    for field, value in rows:
        table.add_row(field, Text(value))
    return table


def _validation_text(validation: dict[str, Any]) -> str:
    """The stored validation summary in words: the verdict, then one line per check."""
    if not validation.get("validated"):
        return f"validation: not validated ({validation.get('reason', 'no scenario known')})"
    verdict = "VALID" if validation.get("valid") else "INVALID"
    lines = [f"validation on scenario {validation.get('scenario')!r}: {verdict}"]
    margin = validation.get("min_com_margin_m")
    clearance = validation.get("min_torso_clearance_m")
    if margin is not None:
        lines.append(f"  min stability margin: {margin * 100:.1f} cm")
    if clearance is not None:
        lines.append(f"  min torso clearance: {clearance * 100:.1f} cm")
    for check in validation.get("checks", []):
        mark = "ok  " if check.get("passed") else "FAIL"
        lines.append(f"  {mark} {check.get('name')}: {check.get('message')}")
    if validation.get("note"):
        lines.append(f"  note: {validation['note']}")
    return "\n".join(lines)
