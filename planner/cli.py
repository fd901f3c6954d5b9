"""The planner's subcommand: ``cairn plan``."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from library.cli import endpoint, output_file, positive_seconds
from library.motion import Motion, save_motion
from library.planning import plan_key
from library.store import Library, check_name
from planner.pipeline import STAGES, PlanResult, effective_settings, plan
from planner.settings import PLANNERS
from scenarios.errors import InputError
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
        type=positive_seconds,
        metavar="S",
        help="wall-clock cap on the whole plan [s] (default 60); the searches are bounded by work, so the "
        "cap only cuts a plan short on a slow or busy machine, and the failure then says so",
    )
    parser.add_argument("--out", type=output_file(".json"), metavar="FILE.json", help="write the motion here")
    parser.add_argument("--plot", type=output_file(".png"), metavar="FILE.png", help="draw the plan here")
    parser.add_argument(
        "--name", type=_motion_name, help="store the motion under this name (default: scenario's)"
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
    parser.set_defaults(func=run_plan)


def _motion_name(text: str) -> str:
    try:
        return check_name(text)
    except InputError as error:
        raise argparse.ArgumentTypeError(str(error)) from error


def run_plan(args: argparse.Namespace) -> int:
    """Runs ``cairn plan``: locally (and stores the motion), or on a service with ``--connect``.

    Args:
        args: The parsed arguments.

    Returns:
        0 for a valid plan (errors raise and map to exit codes 2 and 3).
    """
    scenario = resolve_scenario(args.scenario)
    overrides = {"seed": args.seed, "planner": args.planner, "time_limit": args.time_limit}
    settings = effective_settings(scenario, overrides)
    out = Console(highlight=False)
    if args.connect:
        motion, pose_path, where = (
            _plan_remote(args, scenario),
            None,
            f"the service at {', '.join(args.connect)}",
        )
    else:
        result = _plan_local(scenario, settings, args.name)
        motion, pose_path = result.motion, result.pose_path
        where = None
        if not args.no_store:
            with Library(args.library) as library:
                key = plan_key(scenario.content_sha256, settings.to_dict())
                entry = library.store(motion, scenario, name=args.name, plan_key=key)
                where = f"{entry.reference} in the library {library.path}"
    if args.out:
        save_motion(motion, args.out)
    if args.plot:
        from planner.plot import plot_plan

        plot_plan(motion, scenario, args.plot, pose_path)
    out.print(summary_table(motion, scenario.name))
    if where:
        out.print(
            f"motion stored as {where}" if not args.connect else f"motion planned and stored by {where}"
        )
    if args.out:
        out.print(f"motion written to {args.out}")
    if args.plot:
        out.print(f"plot written to {args.plot}")
    return 0


def _plan_local(scenario, settings, name: str | None) -> PlanResult:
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


def _plan_remote(args: argparse.Namespace, scenario) -> Motion:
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
        if source.is_file():
            return client.plan(source, **request)
        return client.plan(packaged=scenario.name, **request)


def summary_table(motion: Motion, scenario_name: str) -> Table:
    """A one-screen summary of a planned motion, from its provenance."""
    provenance = motion.provenance
    table = Table(title=f"plan of {scenario_name} (seed {provenance.get('seed')}): valid", show_header=False)
    table.add_column("what")
    table.add_column("value", justify="right")
    timings = provenance.get("timings_s", {})
    for stage in STAGES:
        if stage in timings:
            table.add_row(f"time: {stage}", f"{timings[stage]:.2f} s")
    if "planning_time_s" in provenance:
        table.add_row("time: total", f"{provenance['planning_time_s']:.2f} s")
    table.add_row("steps", str(provenance.get("steps", "?")))
    attempts = provenance.get("attempts", [])
    if attempts:
        failed = [a for a in attempts if a.get("outcome") != "valid"]
        detail = ", ".join(f"seed {a['seed']} ended in {a['stage']}" for a in failed)
        table.add_row("attempts", f"{len(attempts)}" + (f" ({detail})" if detail else ""))
    if "stances" in provenance:
        table.add_row("crawl search", f"{provenance['stances'].get('expansions', '?')} steps tested")
    table.add_row("duration", f"{motion.duration:.2f} s")
    table.add_row("samples", f"{motion.n_samples}, at most {float(np.max(np.diff(motion.t))):.3f} s apart")
    validation = provenance.get("validation", {})
    if "min_com_margin_m" in validation:
        table.add_row("min stability margin", f"{validation['min_com_margin_m'] * 100:.1f} cm")
    if "min_torso_clearance_m" in validation:
        table.add_row("min torso clearance", f"{validation['min_torso_clearance_m'] * 100:.1f} cm")
    for group, value in validation.get("leg_clearance_by_group_m", {}).items():
        label = "min swing-foot clearance" if group == "foot" else f"min {group} clearance"
        table.add_row(label, f"{value * 100:.1f} cm")
    return table
