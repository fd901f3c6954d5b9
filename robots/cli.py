"""``cairn robots [--json]``: the packaged robots and their main facts, from their models."""

from __future__ import annotations

import argparse
import importlib.metadata
import json
from dataclasses import asdict, dataclass

__all__ = ["ROBOT_HELP", "RobotSummary", "register", "robot_id", "robot_summary"]

ROBOT_HELP = "the robot: the scenario scaled to it (scenarios/scaling.py; default: the scenario's own)"
"""The help of a command's ``--robot ID`` that scales its scenario to a robot."""


def robot_id(text: str) -> str:
    """An argparse type: a packaged robot's id."""
    from robots.registry import robot_ids

    if text not in robot_ids():
        raise argparse.ArgumentTypeError(f"unknown robot {text!r} (expected one of {', '.join(robot_ids())})")
    return text


@dataclass(frozen=True)
class RobotSummary:
    """One robot as ``cairn robots`` lists it.

    Attributes:
        id: The robot's id.
        name: Its name.
        mass_kg: Its mass [kg].
        legs: Its number of legs.
        end_effector: ``point_foot`` or ``wheel``.
        standing_height_m: The torso height over flat ground in the standing posture [m].
        leg_length_m: Hip flexion to knee plus knee to foot [m].
        source: Where its URDF comes from: the installed distribution, its version and the file.
    """

    id: str
    name: str
    mass_kg: float
    legs: int
    end_effector: str
    standing_height_m: float
    leg_length_m: float
    source: str


def robot_summary(robot_id: str) -> RobotSummary:
    """The summary of a packaged robot (loads its model)."""
    from robots.model import load_robot

    robot = load_robot(robot_id)
    source = robot.description.source
    try:
        version = importlib.metadata.version(source.distribution)
    except importlib.metadata.PackageNotFoundError:
        version = "?"
    return RobotSummary(
        id=robot.robot_id,
        name=robot.description.name,
        mass_kg=round(robot.mass, 3),
        legs=len(robot.foot_names),
        end_effector=robot.description.end_effector,
        standing_height_m=round(robot.standing_base_height, 4),
        leg_length_m=round(robot.leg_length, 4),
        source=f"{source.distribution} {version}: {source.urdf}",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn robots`` to the ``cairn`` command line."""
    parser = subparsers.add_parser(
        "robots",
        help="list the packaged robots",
        description="List every packaged robot (robots/descriptions/*.toml) with its mass, legs, end "
        "effector, standing height, leg length and model source. Exit 0.",
    )
    parser.add_argument("--json", action="store_true", help="print a JSON array of objects")
    parser.set_defaults(func=run_robots)


def run_robots(args: argparse.Namespace) -> int:
    """Prints the robots as a table, or as JSON with ``--json``."""
    from robots.registry import robot_ids

    summaries = [robot_summary(robot_id) for robot_id in robot_ids()]
    if args.json:
        print(json.dumps([asdict(summary) for summary in summaries], indent=2))
        return 0
    rows = [("id", "name", "mass", "legs", "end effector", "standing height", "leg length", "from")]
    rows += [
        (
            r.id,
            r.name,
            f"{r.mass_kg:.1f} kg",
            str(r.legs),
            r.end_effector,
            f"{r.standing_height_m:.3f} m",
            f"{r.leg_length_m:.3f} m",
            r.source.split(":")[0],
        )
        for r in summaries
    ]
    widths = [max(len(row[k]) for row in rows) for k in range(len(rows[0]))]
    for row in rows:
        print("  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=True)).rstrip())
    return 0
