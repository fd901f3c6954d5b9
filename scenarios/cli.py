"""The ``cairn scenario`` subcommands: ``check``, ``generate``, ``scale`` and ``list``.

``generate`` knows the seeded generators' kinds (``stones``, ``curved``, ``overhead``, each at a difficulty)
and the generalization benchmark's families (:mod:`scenarios.families`) as ``bench-<family>`` kinds, whose
``--seed`` is the family index.

``check`` reads the file within the reader's limits (:mod:`scenarios.reader`) and, when the scenario has a
``[planner]`` table and a planner is installed (the ``cairn.planner`` entry point), checks those settings'
names and ranges as planning would.

Registered on the ``cairn`` command line through the ``cairn.commands`` entry point (see
:mod:`cairn.cli`). Handlers return the exit code; bad input raises
:class:`~cairn.errors.InputError` (a :class:`~scenarios.errors.ScenarioError`, or the planner's
settings error), which the dispatcher turns into exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import entry_points
from pathlib import Path
from typing import TYPE_CHECKING

from robots.cli import robot_id
from scenarios.errors import ScenarioError
from scenarios.kinds import DIFFICULTIES, FAMILY_NAMES, INFEASIBLE_NAMES, KINDS

if TYPE_CHECKING:  # the command line registers without NumPy; a command imports what it runs
    from scenarios.model import Scenario

FAMILY_PREFIX = "bench-"
"""The prefix of the benchmark families' kinds: ``bench-steps`` is the ``steps`` family."""

FAMILY_KINDS: tuple[str, ...] = tuple(FAMILY_PREFIX + name for name in (*FAMILY_NAMES, *INFEASIBLE_NAMES))
"""The ``generate`` kinds of the benchmark families."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn scenario {check,generate,scale,list}`` to the ``cairn`` command line.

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

    gen = commands.add_parser(
        "generate",
        help="generate a scenario as TOML",
        description="Generate a seeded scenario: a generator kind at a difficulty, or a scenario of one of "
        "the generalization benchmark's families (bench-<family>, --seed is its index; see "
        "scenarios/families.py for the families' parameter ranges).",
    )
    gen.add_argument(
        "kind",
        metavar="KIND",
        choices=(*KINDS, *FAMILY_KINDS),
        help="a generator kind, one of: "
        + ", ".join(KINDS)
        + "; or a benchmark family, one of: "
        + ", ".join(FAMILY_KINDS),
    )
    gen.add_argument(
        "--seed", type=int, required=True, help="the random seed (>= 0); a benchmark family's index"
    )
    gen.add_argument("--difficulty", choices=DIFFICULTIES, help="default: moderate (generator kinds only)")
    gen.add_argument(
        "--robot",
        type=robot_id,
        metavar="ID",
        help="the robot: the scenario's terrain scaled by its leg length over ANYmal C's, its torso heights "
        "by its stance (default anymal_c, the generators' own; cairn robots lists them)",
    )
    gen.add_argument("--out", type=Path, metavar="FILE.toml", help="write here instead of to stdout")
    gen.set_defaults(func=generate_command)

    scale = commands.add_parser(
        "scale",
        help="scale a scenario to another robot",
        description="Scale a scenario from its robot to another: the terrain, positions and offsets by the "
        "ratio of their leg lengths, the torso heights by their stances (scenarios/scaling.py).",
    )
    scale.add_argument(
        "scenario", metavar="FILE_OR_NAME", help="a scenario file or a packaged scenario's name"
    )
    scale.add_argument("--robot", type=robot_id, required=True, metavar="ID", help="the robot to scale it to")
    scale.add_argument("--out", type=Path, metavar="FILE.toml", help="write here instead of to stdout")
    scale.set_defaults(func=scale_command)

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
        InputError: When its ``[planner]`` table holds a setting the installed planner refuses.
    """
    from scenarios.reader import resolve_scenario

    scenario = resolve_scenario(args.scenario)
    check_planner_settings(scenario)
    print(summary(scenario))
    return 0


def check_planner_settings(scenario: Scenario) -> bool:
    """Checks a scenario's ``[planner]`` table with the installed planner, as planning would.

    The planner is found through the ``cairn.planner`` entry point (this package never imports it), and
    only loaded when the table is not empty.

    Args:
        scenario: The scenario.

    Returns:
        Whether the settings were checked: False when the table is empty or no planner is installed.

    Raises:
        InputError: For an unknown setting or a value of the wrong type or out of its range (the planner's
            ``PlannerSettingsError``, naming the file, the setting and its range).
    """
    if not scenario.planner:
        return False
    for entry in entry_points(group="cairn.planner"):
        if entry.name == "default":
            entry.load()().settings(scenario, {})
            return True
    return False


def generate_command(args: argparse.Namespace) -> int:
    """Generates a scenario and writes its TOML to stdout or to ``--out``.

    Args:
        args: ``kind``, ``seed``, ``difficulty`` (``None`` for the default) and ``out`` (a path or ``None``).

    Returns:
        0.

    Raises:
        ScenarioError: On a bad seed, a difficulty for a benchmark family, or when the output file cannot
            be written.
    """
    from scenarios.writer import scenario_to_toml

    return _write(scenario_to_toml(generated(args.kind, args.seed, args.difficulty, args.robot)), args.out)


def scale_command(args: argparse.Namespace) -> int:
    """Scales a scenario to another robot and writes its TOML to stdout or to ``--out``.

    Raises:
        ScenarioError: When the scenario cannot be read, scaled or written.
        RobotModelError: When a robot cannot be loaded.
    """
    from scenarios.reader import resolve_scenario
    from scenarios.scaling import scaled_for_robot
    from scenarios.writer import scenario_to_toml

    return _write(scenario_to_toml(scaled_for_robot(resolve_scenario(args.scenario), args.robot)), args.out)


def _write(text: str, out: Path | None) -> int:
    if out is None:
        sys.stdout.write(text)
        return 0
    try:
        out.write_text(text, encoding="utf-8")
    except OSError as error:
        raise ScenarioError(f"cannot write: {error.strerror or error}", source=str(out)) from error
    print(f"wrote {out}", file=sys.stderr)
    return 0


def generated(kind: str, seed: int, difficulty: str | None = None, robot: str | None = None) -> Scenario:
    """The scenario of a ``generate`` kind.

    Args:
        kind: A generator kind (:data:`scenarios.generator.KINDS`) or a benchmark family's kind
            (:data:`FAMILY_KINDS`).
        seed: The seed, or the family index.
        difficulty: The generator's difficulty (``moderate`` when ``None``); must be ``None`` for a family.
        robot: The robot to scale the scenario to (:func:`scenarios.scaling.scaled_for_robot`); the
            generators' own (ANYmal C) when ``None``.

    Returns:
        The scenario.

    Raises:
        ScenarioError: On an unknown kind or difficulty, a bad seed, or a difficulty for a family.
    """
    scenario = _generated(kind, seed, difficulty)
    if robot is None or robot == scenario.robot:
        return scenario
    from scenarios.scaling import scaled_for_robot

    return scaled_for_robot(scenario, robot)


def _generated(kind: str, seed: int, difficulty: str | None) -> Scenario:
    from scenarios.families import FAMILIES, INFEASIBLE
    from scenarios.generator import generate

    if not kind.startswith(FAMILY_PREFIX):
        return generate(kind, seed, difficulty or "moderate")
    family = kind.removeprefix(FAMILY_PREFIX)
    families = {**FAMILIES, **INFEASIBLE}
    if family not in families:
        raise ScenarioError(
            f"unknown kind {kind!r}",
            source="<generator>",
            key="kind",
            expected="one of: " + ", ".join(FAMILY_KINDS),
        )
    if difficulty is not None:
        raise ScenarioError(
            f"a benchmark family takes no difficulty, got {difficulty!r}",
            source="<generator>",
            key="difficulty",
            expected="no --difficulty with a bench-<family> kind",
        )
    return families[family](seed)


def list_command(args: argparse.Namespace) -> int:
    """Prints the names of the packaged scenarios, one a line.

    Args:
        args: Unused.

    Returns:
        0.
    """
    from scenarios.reader import packaged_scenario_names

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
