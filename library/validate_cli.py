"""``cairn validate MOTION SCENARIO``: checks that a motion file is statically stable on a scenario.

Exit codes: 0 when the motion is valid, 1 when a check fails, 2 for bad input (a missing or malformed motion
or scenario file: the :class:`~cairn.errors.InputError` subclasses, mapped by the ``cairn`` dispatcher).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:  # the command line registers without the heavy modules; the command imports what it runs
    from library.validator import ValidationReport

EXIT_VALID = 0
EXIT_INVALID = 1


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds the ``validate`` subcommand.

    Args:
        subparsers: The ``cairn`` parser's subparsers.
    """
    parser = subparsers.add_parser(
        "validate",
        help="check that a motion is statically stable on a scenario",
        description="Check a cairn.motion/1 file against a scenario at every sample. "
        "Exit code 0: valid, 1: a check failed, 2: bad input.",
    )
    parser.add_argument("motion", metavar="MOTION.json", help="the motion file (cairn.motion/1)")
    parser.add_argument(
        "scenario",
        metavar="SCENARIO",
        help="the scenario file (cairn.scenario/1), or a packaged scenario's name",
    )
    parser.add_argument("--json", action="store_true", help="print the report as JSON instead of a summary")
    parser.set_defaults(func=run_validate)


def run_validate(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Runs ``cairn validate``.

    Args:
        args: The parsed arguments: ``motion`` and ``scenario`` (paths or a scenario name) and ``json``.
        out: Where to print the report; standard output when ``None``.

    Returns:
        0 when the motion is valid, 1 when it is not.

    Raises:
        MotionFormatError: When the motion file is missing or malformed (exit code 2).
        ScenarioError: When the scenario is missing or malformed (exit code 2).
        RobotModelError: When the robot model cannot be loaded (exit code 2).
    """
    from library.motion import load_motion
    from library.validator import validate_motion
    from scenarios.reader import resolve_scenario

    out = sys.stdout if out is None else out
    motion = load_motion(args.motion)
    scenario = resolve_scenario(args.scenario)
    report = validate_motion(motion, scenario)
    if args.json:
        print(json.dumps(report.to_dict(), indent=2), file=out)
    else:
        _print_summary(report, out)
    return EXIT_VALID if report.valid else EXIT_INVALID


def _print_summary(report: ValidationReport, out: TextIO) -> None:
    """Prints the summary as a table with rich when the output is a terminal, else as plain text."""
    if not out.isatty():
        print(report.summary(), file=out)
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{report.motion} on {report.scenario}: {'VALID' if report.valid else 'INVALID'}")
    table.add_column("check")
    table.add_column("result")
    table.add_column("failing samples", justify="right")
    table.add_column("details")
    times = report.sample_times_s
    for check in report.checks:
        first = ", ".join(f"{i} (t={times[i]:.3f} s)" for i in check.failing_samples[:3])
        more = ", ..." if len(check.failing_samples) > 3 else ""
        table.add_row(
            check.name,
            "[green]ok[/green]" if check.passed else "[red]FAIL[/red]",
            f"{len(check.failing_samples)}" + (f" ({first}{more})" if first else ""),
            check.message,
        )
    Console(file=out).print(table)
