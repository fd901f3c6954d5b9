"""The controller's subcommands: ``cairn run`` (and ``cairn demo``).

``cairn run --motion NAME[@V]`` fetches a library motion from the service; it first looks the entry up in the
service's list and refuses a motion that is not checked (stored with ``cairn library import --unchecked``:
not validated, or invalid, on its scenario) unless ``--allow-unchecked``. It then fetches exactly the version
it looked up, so a version stored meanwhile cannot slip in.
"""

from __future__ import annotations

import argparse
import json
import os
import uuid
from pathlib import Path
from typing import TYPE_CHECKING

from controller.errors import ControllerInputError
from controller.options import CONTROLLERS, MPC_RATE_HZ
from library.cli_args import endpoint, motion_reference, output_file, positive_seconds
from robots.cli import ROBOT_HELP, robot_id

if TYPE_CHECKING:  # the command line registers without the heavy modules; a command imports what it runs
    from rich.table import Table

    from controller.harness.report import RunReport
    from library.motion import Motion


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn run`` to the command line.

    Args:
        subparsers: The ``cairn`` parser's subparsers.
    """
    parser = subparsers.add_parser(
        "run",
        help="execute a motion in MuJoCo with a controller and whole-body inverse dynamics",
        description="Fetch a motion from the cairn service over zenoh (--motion) or read it from a file "
        "(--motion-file), build the MuJoCo world of the scenario, execute it and write the run report "
        "(cairn.run/1). Exit 0 on success, 1 when the run failed, 2 for bad input or no service.",
    )
    parser.add_argument("scenario", help="a scenario file (.toml) or a packaged scenario's name")
    parser.add_argument("--robot", type=robot_id, metavar="ID", help=ROBOT_HELP)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--motion", type=motion_reference, metavar="NAME[@V]", help="a motion of the service's library"
    )
    source.add_argument(
        "--motion-file", type=Path, metavar="FILE.json", help="a motion file (cairn.motion/1)"
    )
    source.add_argument(
        "--composition",
        metavar="FILE.toml",
        help="a composition (cairn.composition/1; a file, or a packaged one: dance, course): its motions "
        "composed onto the scenario's start and run as one trajectory (motions from --library, or from the "
        "service with --connect)",
    )
    parser.add_argument(
        "--library",
        metavar="PATH",
        help="with --composition: the library file the motions come from (default: the service with "
        "--connect, else CAIRN_LIBRARY or the per-user library)",
    )
    parser.add_argument(
        "--connect",
        action="append",
        type=endpoint,
        metavar="ENDPOINT",
        help="zenoh endpoint of the service (default tcp/127.0.0.1:7447); the run's state is published there",
    )
    parser.add_argument(
        "--timeout", type=positive_seconds, default=10.0, metavar="S", help="service timeout [s]"
    )
    parser.add_argument(
        "--allow-unchecked",
        action="store_true",
        help="with --motion: run a library motion even when it is unchecked (stored with --unchecked, not "
        "found valid on its scenario)",
    )
    parser.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default="mpc",
        help="mpc: the online MPC with the motion as its cost (default); tracking: the set-point tracker",
    )
    parser.add_argument(
        "--mpc-rate",
        type=positive_hz,
        default=MPC_RATE_HZ,
        metavar="HZ",
        help=f"how often the MPC re-solves, in simulated time (default {MPC_RATE_HZ:g} Hz)",
    )
    parser.add_argument(
        "--report", type=output_file(".json"), metavar="FILE.json", help="write the run report here"
    )
    parser.add_argument(
        "--video", type=output_file(".mp4"), metavar="FILE.mp4", help="record a video (offscreen)"
    )
    parser.add_argument(
        "--plot", type=output_file(".png"), metavar="FILE.png", help="plot motion against execution"
    )
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="pace the loop to wall time; the MPC then solves beside it, in a child process",
    )
    parser.add_argument(
        "--wall-limit",
        type=positive_seconds,
        metavar="S",
        help="end the run as a timeout after S s of wall time",
    )
    parser.add_argument(
        "--viewer", action="store_true", help="show MuJoCo's interactive viewer (needs a display)"
    )
    parser.add_argument(
        "--no-clock",
        action="store_true",
        help="no reference clock: the motion's time marches on with the simulation's (an ablation)",
    )
    parser.add_argument(
        "--no-observer",
        action="store_true",
        help="no external-wrench observer in the inverse dynamics and the MPC's model (an ablation)",
    )
    parser.set_defaults(func=run_command)
    from controller.harness import batch_cli, command_cli, compose_cli, control_cli, demo

    demo.register(subparsers)
    batch_cli.register(subparsers)
    compose_cli.register(subparsers)
    control_cli.register(subparsers)
    command_cli.register(subparsers)


def _compose(args: argparse.Namespace, scenario):
    """The composition of ``--composition`` on the run's scenario, printed junction by junction."""
    from rich.console import Console

    from controller.harness.compose_cli import junction_table
    from controller.harness.composing import compose_file, fetch_motions
    from scenarios.composition import resolve_composition

    composition = resolve_composition(args.composition, require_scenario=False)
    motions = fetch_motions(
        [step.motion for step in composition.steps],
        scenario.robot,
        library=args.library,
        connect=args.connect if args.library is None else None,
        timeout_s=args.timeout,
    )
    console = Console(stderr=True, highlight=False)
    with console.status("composing") as status:
        composed = compose_file(composition, scenario, motions, progress=lambda line: status.update(line))
    console.print(junction_table(composed))
    return composed


def _fetch(args: argparse.Namespace, robot: str) -> Motion:
    """The motion to run: the file's, or the service's motion of that name for ``robot``."""
    from controller.harness.references import checked_reference
    from library.motion import load_motion

    if args.motion_file is not None:
        return load_motion(args.motion_file)
    from library.client import ServiceClient
    from library.service import DEFAULT_LISTEN

    with ServiceClient(args.connect or [DEFAULT_LISTEN], timeout=args.timeout) as client:
        listing = client.list(robot=robot)
        reference = checked_reference(listing, args.motion, robot, allow_unchecked=args.allow_unchecked)
        return client.get(reference, robot=robot)


def run_command(args: argparse.Namespace) -> int:
    """Runs ``cairn run``.

    Args:
        args: The parsed arguments.

    Returns:
        0 when the run succeeded, 1 when it failed (bad input raises and maps to exit code 2).
    """
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from controller.control.mpc_problem import MpcSettings
    from controller.harness.run import run_motion
    from controller.harness.state_publisher import StatePublisher
    from robots.model import load_robot
    from scenarios.scaling import resolve_for_robot

    scenario = resolve_for_robot(args.scenario, args.robot)
    if args.viewer and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise ControllerInputError("--viewer needs a display (DISPLAY is not set); use --video to record one")
    composed = None
    if args.composition is not None:
        composed = _compose(args, scenario)
        motion = composed.motion
        run_scenario = composed.goal_scenario(scenario)
    else:
        if args.library is not None:
            raise ControllerInputError("--library is for --composition (--motion fetches from the service)")
        motion = _fetch(args, scenario.robot)
        run_scenario = scenario
    run_id = uuid.uuid4().hex[:12]
    console = Console(highlight=False)
    recorder = None  # built at the first tick, once the world exists
    viewer = None
    publisher = StatePublisher.connected(args.connect, run_id) if args.connect else None
    progress = Progress(
        TextColumn("[bold]running"),
        BarColumn(),
        TextColumn("{task.fields[t]:.1f} / {task.total:.1f} s sim"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    )
    task = progress.add_task("run", total=motion.duration + 1.0, t=0.0)

    def on_tick(sim, wall: float) -> None:
        nonlocal recorder, viewer
        if args.viewer:
            if viewer is None:
                import mujoco.viewer

                viewer = mujoco.viewer.launch_passive(sim.world.mjmodel, sim.data)
            viewer.sync()
        if args.video is not None:
            if recorder is None:
                from controller.sim.render import VideoRecorder

                recorder = VideoRecorder(sim.world, args.video, fps=20, width=480, height=360)
            if recorder.capture_due(sim.data):
                recorder.capture(sim.data)
        if publisher is not None:
            publisher.maybe_publish(sim)
        progress.update(task, completed=sim.time, t=sim.time)

    try:
        with progress:
            result = run_motion(
                run_scenario,
                motion,
                args.controller,
                realtime=args.realtime,
                on_tick=on_tick,
                wall_time_limit=args.wall_limit,
                mpc_settings=MpcSettings.for_robot(load_robot(run_scenario.robot), rate_hz=args.mpc_rate),
                wrench_observer=not args.no_observer,
                reference_clock=not args.no_clock,
            )
    finally:
        if recorder is not None:
            recorder.close()
        if publisher is not None:
            publisher.close()
        if viewer is not None:
            viewer.close()
    report = result.report.with_run_id(run_id)
    if composed is not None:
        report = report.with_composition(composed.to_dict(), list(composed.motion_references))
    if args.report:
        args.report.write_text(json.dumps(report.to_dict(), indent=1) + "\n")
    if args.plot:
        from controller.harness.plot import plot_run

        if composed is not None:
            from controller.harness.compose_plot import plot_composition

            mpc = result.controller if getattr(result.controller, "name", "") == "mpc" else None
            plot_composition(composed, scenario, args.plot, result.record, mpc)
        else:
            plot_run(motion, result.record, scenario, args.plot, mpc=result.controller)
    console.print(summary_table(report))
    for label, path in (("report", args.report), ("video", args.video), ("plot", args.plot)):
        if path:
            console.print(f"{label} written to {path}")
    return 0 if report.success else 1


def summary_table(report: RunReport) -> Table:
    """A one-screen summary of a run report."""
    from rich.table import Table

    outcome = "success" if report.failure is None else f"FAILED: {report.failure.kind.value}"
    table = Table(title=f"run of {report.scenario} with {report.controller}: {outcome}", show_header=False)
    table.add_column("what")
    table.add_column("value", justify="right")
    if report.failure_detail:
        table.add_row("failure", report.failure_detail)
    table.add_row("simulated time", f"{report.sim_time_s:.2f} s")
    table.add_row("wall time", f"{report.wall_time_s:.2f} s")
    table.add_row("real-time factor", f"{report.real_time_factor or 0.0:.2f}")
    goal = report.goal_error
    table.add_row("goal error", f"{goal.position_m:.3f} m, {goal.yaw_rad:.3f} rad")
    table.add_row("torso position RMSE", f"{report.tracking.base_position_rmse_m * 100:.2f} cm")
    table.add_row("foot position RMSE", f"{report.tracking.foot_position_rmse_m * 100:.2f} cm")
    table.add_row("leg contacts (ticks)", str(report.leg_contacts))
    solve = report.timing.inverse_dynamics.solve_ms
    table.add_row("inverse dynamics p50 / p95", f"{solve.p50:.2f} / {solve.p95:.2f} ms")
    mpc = report.timing.mpc
    if mpc is not None:
        table.add_row(
            f"MPC iteration p50 / p95 ({mpc.rate_hz:g} Hz)",
            f"{mpc.solve_ms.p50:.2f} / {mpc.solve_ms.p95:.2f} ms",
        )
        table.add_row("MPC share in OSQP", f"{100 * (mpc.osqp_share or 0):.0f} %")
        reasons = ", ".join(f"{reason} {count}" for reason, count in mpc.rejected_solves)
        table.add_row("MPC failed solves", str(mpc.failed_solves) + (f" ({reasons})" if reasons else ""))
    pacing = report.timing.realtime
    if pacing is not None:
        kept = "kept up" if pacing.kept_up else "fell behind"
        table.add_row(
            "realtime pacing", f"{kept}: {pacing.late_ticks} late ticks, lag <= {pacing.max_lag_s:.3f} s"
        )
    return table


def positive_hz(text: str) -> float:
    """An argparse type: a rate in (0, 400] Hz."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a rate in Hz, got {text!r}") from None
    if not 0.0 < value <= 400.0:
        raise argparse.ArgumentTypeError(
            f"expected a rate in (0, 400] Hz (the inverse dynamics' rate), got {text}"
        )
    return value
