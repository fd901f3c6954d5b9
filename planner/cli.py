"""The planner's subcommand: ``cairn plan`` (its arguments; what it does: :mod:`planner.plan_command`)."""

from __future__ import annotations

import argparse

from library.cli_args import command, endpoint, motion_name, output_file, positive_seconds
from planner.planners import PLANNERS
from robots.cli import ROBOT_HELP, robot_id


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from error
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn plan`` to the command line.

    Args:
        subparsers: The ``cairn`` parser's subparsers.
    """
    parser = subparsers.add_parser(
        "plan",
        help="plan a statically stable motion for a scenario",
        description="Plan a statically stable whole-body motion: OMPL torso poses, a crawl, an IPOPT "
        "refinement and validation. Exit 0 for a valid plan, 2 for bad input, 3 when no plan was found.",
    )
    parser.add_argument("scenario", help="a scenario file (.toml) or the name of a packaged scenario")
    parser.add_argument("--robot", type=robot_id, metavar="ID", help=ROBOT_HELP)
    parser.add_argument("--seed", type=_non_negative_int, help="random seed (default: scenario's, else 0)")
    parser.add_argument("--planner", choices=PLANNERS, help="OMPL planner of the torso-pose path")
    parser.add_argument(
        "--time-limit",
        type=positive_seconds,
        metavar="S",
        help="wall-clock cap on the whole plan [s] (default 60); the searches are bounded by work, so the "
        "cap only cuts a plan short on a slow or busy machine, and the failure then says so",
    )
    parser.add_argument("--out", type=output_file(".json"), metavar="FILE.json", help="write the motion here")
    parser.add_argument("--plot", type=output_file(".png"), metavar="FILE.png", help="draw the plan here")
    parser.add_argument(
        "--name", type=motion_name, help="store the motion under this name (default: scenario's)"
    )
    parser.add_argument("--no-store", action="store_true", help="do not store the motion in the library")
    parser.add_argument(
        "--library", metavar="PATH", help="the library file (default: CAIRN_LIBRARY or per-user)"
    )
    parser.add_argument(
        "--connect",
        action="append",
        type=endpoint,
        metavar="ENDPOINT",
        help="plan on the cairn service at this zenoh endpoint instead (repeatable); it stores the motion",
    )
    parser.add_argument(
        "--timeout",
        type=positive_seconds,
        default=300.0,
        metavar="S",
        help="with --connect: wait this long [s]",
    )
    parser.set_defaults(func=command("planner.plan_command", "run_plan"))
