"""``cairn compose``: compose library motions, print the junctions and their costs, write the composed motion.

Exit 0 when every junction passes, 2 for bad input or a refused composition (the message names the junction
and its costs).
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import TYPE_CHECKING

from library.cli_args import endpoint, output_file, positive_seconds
from robots.cli import ROBOT_HELP, robot_id

if TYPE_CHECKING:  # the command line registers without the heavy modules; the command imports what it runs
    from rich.table import Table

    from controller.compose.composer import ComposedMotion

__all__ = ["junction_table", "register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn compose``."""
    parser = subparsers.add_parser(
        "compose",
        help="compose library motions into one trajectory and evaluate each junction with one MPC iteration",
        description="Read a composition (cairn.composition/1), fetch its motions, align each onto where the "
        "previous one ends, check it on the scenario's terrain, bridge each junction (none, time, reposition "
        "or the cheapest that passes for auto) and evaluate it with one MPC iteration. Exit 0 when every "
        "junction passes, 2 for bad input or a refused composition.",
    )
    parser.add_argument("--robot", type=robot_id, metavar="ID", help=ROBOT_HELP)
    parser.add_argument(
        "composition", help="a composition file (.toml) or a packaged composition's name (dance, course)"
    )
    source = parser.add_mutually_exclusive_group()
    source.add_argument(
        "--library", metavar="PATH", help="the library file (default: CAIRN_LIBRARY or per-user)"
    )
    source.add_argument(
        "--connect", action="append", type=endpoint, metavar="ENDPOINT", help="fetch from the cairn service"
    )
    parser.add_argument(
        "--timeout", type=positive_seconds, default=10.0, metavar="S", help="service timeout [s]"
    )
    parser.add_argument(
        "--out", type=output_file(".json"), metavar="FILE.json", help="write the composed motion"
    )
    parser.add_argument("--plot", type=output_file(".png"), metavar="FILE.png", help="plot the composition")
    parser.add_argument("--dry-run", action="store_true", help="evaluate and print; write nothing")
    parser.set_defaults(func=compose_command)


def compose_command(args: argparse.Namespace) -> int:
    """Runs ``cairn compose``."""
    from rich.console import Console

    from controller.harness.composing import compose_file, fetch_motions, scenario_of
    from library.motion import save_motion
    from scenarios.composition import resolve_composition
    from scenarios.scaling import scaled_for_robot

    console = Console(highlight=False)
    composition = resolve_composition(args.composition)
    scenario = scenario_of(composition)
    if args.robot is not None:
        scenario = scaled_for_robot(scenario, args.robot)
    motions = fetch_motions(
        [step.motion for step in composition.steps],
        scenario.robot,
        library=args.library,
        connect=args.connect,
        timeout_s=args.timeout,
    )
    with console.status("composing") as status:
        composed = compose_file(composition, scenario, motions, progress=lambda line: status.update(line))
    console.print(junction_table(composed))
    goal = composed.goal
    console.print(
        f"composed {composition.name}: {len(composed.parts)} parts, {composed.motion.duration:.2f} s, "
        f"ends at x {goal.position[0]:.3f} m, y {goal.position[1]:.3f} m, z {goal.position[2]:.3f} m, "
        f"yaw {goal.yaw:.3f} rad"
    )
    if args.dry_run:
        return 0
    if args.out:
        motion = dataclasses.replace(composed.motion, extra={"composition": composed.to_dict()})
        save_motion(motion, args.out)
        console.print(f"composed motion written to {args.out}")
    if args.plot:
        from controller.harness.compose_plot import plot_composition

        plot_composition(composed, scenario, args.plot)
        console.print(f"plot written to {args.plot}")
    return 0


def junction_table(composed: ComposedMotion) -> Table:
    """The junctions: the gap, the strategies tried with their costs, the one taken."""
    from rich.table import Table

    table = Table(title=f"junctions of {composed.name}")
    for column in (
        "#",
        "into",
        "at [s]",
        "gap torso / feet [m]",
        "continuous",
        "threshold",
        "tried",
        "taken",
    ):
        table.add_column(column, justify="right" if column not in ("into", "tried", "taken") else "left")
    for junction in composed.junctions:
        tried = ", ".join(
            f"{c.strategy} {'-' if c.cost is None else f'{c.cost.cost:.1f}'}{'' if c.passed else ' x'}"
            for c in junction.candidates
        )
        table.add_row(
            str(junction.index),
            junction.into,
            f"{junction.motion_start_s:.2f}",
            f"{junction.torso_gap_m:.3f} / {junction.foot_gap_m:.3f}",
            f"{junction.baseline.cost:.1f}",
            f"{junction.threshold:.1f}",
            tried,
            f"{junction.strategy} ({junction.cost.cost:.1f})",
        )
    return table
