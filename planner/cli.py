"""The planner's subcommand: ``cairn plan``."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from library.motion import save_motion
from planner.pipeline import STAGES, PlanResult, effective_settings, plan
from planner.settings import PLANNERS
from scenarios.reader import resolve_scenario

_STAGE_TITLES = {
    "pose_path": "sampling torso poses (OMPL + coal)",
    "stances": "sequencing stances (crawl search)",
    "refinement": "refining the motion (CasADi + IPOPT)",
    "validation": "validating (Pinocchio + coal)",
}


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from error
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}") from error
    if not value > 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return value


def _output_path(suffix: str):
    def parse(text: str) -> Path:
        path = Path(text)
        if path.suffix.lower() != suffix:
            raise argparse.ArgumentTypeError(f"expected a {suffix} file name, got {text!r}")
        if not path.parent.resolve().is_dir():
            raise argparse.ArgumentTypeError(f"the folder of {text!r} does not exist")
        return path

    return parse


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
    parser.add_argument("--seed", type=_non_negative_int, help="random seed (default: scenario's, else 0)")
    parser.add_argument("--planner", choices=PLANNERS, help="OMPL planner of the torso-pose path")
    parser.add_argument(
        "--time-limit",
        type=_positive_float,
        metavar="S",
        help="time allowed to each search stage [s] (default 10)",
    )
    parser.add_argument(
        "--out", type=_output_path(".json"), metavar="FILE.json", help="write the motion here"
    )
    parser.add_argument("--plot", type=_output_path(".png"), metavar="FILE.png", help="draw the plan here")
    parser.set_defaults(func=run_plan)


def run_plan(args: argparse.Namespace) -> int:
    """Runs ``cairn plan``.

    Args:
        args: The parsed arguments.

    Returns:
        0 for a valid plan (errors raise and map to exit codes 2 and 3).
    """
    scenario = resolve_scenario(args.scenario)
    overrides = {"seed": args.seed, "planner": args.planner, "time_limit": args.time_limit}
    settings = effective_settings(scenario, overrides)
    err = Console(stderr=True, highlight=False)
    out = Console(highlight=False)
    status = err.status("planning", spinner="dots")
    status.start()

    def progress(stage: str, event: str) -> None:
        if event == "start":
            status.update(f"[{STAGES.index(stage) + 1}/{len(STAGES)}] {_STAGE_TITLES[stage]}")
        else:
            err.print(f"  done: {_STAGE_TITLES[stage]}")

    try:
        result = plan(scenario, settings, progress=progress)
    finally:
        status.stop()
    if args.out:
        save_motion(result.motion, args.out)
    if args.plot:
        from planner.plot import plot_plan

        plot_plan(result.motion, scenario, args.plot, result.pose_path)
    out.print(summary_table(result, scenario.name, settings.seed))
    if args.out:
        out.print(f"motion written to {args.out}")
    if args.plot:
        out.print(f"plot written to {args.plot}")
    return 0


def summary_table(result: PlanResult, scenario_name: str, seed: int) -> Table:
    """A one-screen summary of a plan."""
    table = Table(title=f"plan of {scenario_name} (seed {seed}): valid", show_header=False)
    table.add_column("what")
    table.add_column("value", justify="right")
    for stage in STAGES:
        table.add_row(f"time: {stage}", f"{result.stage_times_s[stage]:.2f} s")
    table.add_row("time: total", f"{result.total_time_s:.2f} s")
    motion = result.motion
    table.add_row("steps", str(len(result.sequence.steps)))
    table.add_row("duration", f"{motion.duration:.2f} s")
    table.add_row("samples", f"{motion.n_samples}, at most {float(np.max(np.diff(motion.t))):.3f} s apart")
    table.add_row("min stability margin", f"{result.report.min_com_margin_m * 100:.1f} cm")
    table.add_row("min torso clearance", f"{result.report.min_torso_clearance_m * 100:.1f} cm")
    return table
