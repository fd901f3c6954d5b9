"""The ``cairn scenario`` subcommands: ``check``, ``generate`` and ``list``.

Registered on the ``cairn`` command line through the ``cairn.commands`` entry point (see
:mod:`library.cli`). Handlers return the exit code; bad input raises
:class:`~scenarios.errors.ScenarioError`, which the dispatcher turns into exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scenarios.errors import ScenarioError
from scenarios.generator import DIFFICULTIES, KINDS, generate
from scenarios.model import Scenario
from scenarios.reader import packaged_scenario_names, resolve_scenario
from scenarios.writer import scenario_to_toml


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn scenario {check,generate,list}`` to the ``cairn`` command line.

    Args:
        subparsers: The ``cairn`` parser's subparsers.
    """
    scenario = subparsers.add_parser("scenario", help="check, generate and list scenarios")
    commands = scenario.add_subparsers(dest="scenario_command", metavar="SUBCOMMAND")
    commands.required = True

    check = commands.add_parser("check", help="read a scenario and print a summary")
    check.add_argument(
        "scenario", metavar="FILE_OR_NAME", help="a scenario file or a packaged scenario's name"
    )
    check.set_defaults(func=check_command)

    gen = commands.add_parser("generate", help="generate a scenario as TOML")
    gen.add_argument("kind", metavar="KIND", choices=KINDS, help="one of: " + ", ".join(KINDS))
    gen.add_argument("--seed", type=int, required=True, help="the random seed (>= 0)")
    gen.add_argument("--difficulty", choices=DIFFICULTIES, default="moderate", help="default: moderate")
    gen.add_argument("--out", type=Path, metavar="FILE.toml", help="write here instead of to stdout")
    gen.set_defaults(func=generate_command)

    names = commands.add_parser("list", help="list the packaged scenarios")
    names.set_defaults(func=list_command)


def check_command(args: argparse.Namespace) -> int:
    """Reads a scenario and prints a summary.

    Args:
        args: ``scenario``: a path or a packaged name.

    Returns:
        0.

    Raises:
        ScenarioError: When the scenario cannot be read or is invalid.
    """
    print(summary(resolve_scenario(args.scenario)))
    return 0


def generate_command(args: argparse.Namespace) -> int:
    """Generates a scenario and writes its TOML to stdout or to ``--out``.

    Args:
        args: ``kind``, ``seed``, ``difficulty`` and ``out`` (a path or ``None``).

    Returns:
        0.

    Raises:
        ScenarioError: On a bad seed, or when the output file cannot be written.
    """
    text = scenario_to_toml(generate(args.kind, args.seed, args.difficulty))
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        args.out.write_text(text, encoding="utf-8")
    except OSError as error:
        raise ScenarioError(f"cannot write: {error.strerror or error}", source=str(args.out)) from error
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


def list_command(args: argparse.Namespace) -> int:
    """Prints the names of the packaged scenarios, one a line.

    Args:
        args: Unused.

    Returns:
        0.
    """
    for name in packaged_scenario_names():
        print(name)
    return 0


def summary(scenario: Scenario) -> str:
    """A short human-readable summary of a scenario.

    Args:
        scenario: The scenario.

    Returns:
        Several lines: name, source, robot, boxes, start, goal, disturbances.
    """
    terrain = scenario.terrain
    ground = "steppable ground" if terrain.ground_steppable else "pit"
    disturbances = ", ".join(d.kind for d in scenario.disturbances) or "none"
    goal = scenario.goal
    return "\n".join(
        [
            f"scenario {scenario.name}: {scenario.description}",
            f"  source:       {scenario.source}",
            f"  robot:        {scenario.robot}",
            f"  terrain:      {len(terrain.boxes)} boxes, {scenario.steppable_count} steppable, "
            f"{ground} at z = {terrain.ground_height:g} m",
            f"  start:        {_pose(scenario.start.to_list())}",
            f"  goal:         {_pose(goal.base.to_list())} "
            f"(within {goal.position_tolerance:g} m, {goal.yaw_tolerance:g} rad)",
            f"  planner:      {dict(scenario.planner) or 'defaults'}",
            f"  disturbances: {disturbances}",
        ]
    )


def _pose(base: list[float]) -> str:
    x, y, z, yaw = base
    return f"x={x:g} y={y:g} z={z:g} m, yaw={yaw:g} rad"
