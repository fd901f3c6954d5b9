"""``cairn control``: the long-lived controller (:mod:`controller.harness.control_service`) until a signal.

Exit 0 after a clean stop on SIGINT or SIGTERM (within 2 s), 1 when the simulation stopped by itself (the
robot could not be held), 2 for bad options, a scenario the robot cannot stand in, or no zenoh session.
"""

from __future__ import annotations

import argparse
import os
import sys
import uuid

from controller.errors import ControllerInputError
from controller.harness.control_names import KEY_CONTROLLER_PREFIX, MAX_QUEUED, check_controller_id
from controller.options import CONTROLLERS, MPC_RATE_HZ
from library.cli_args import endpoint
from library.service_names import DEFAULT_LISTEN
from robots.cli import ROBOT_HELP, robot_id

__all__ = ["DEFAULT_CONNECT", "controller_id", "rate_hz", "register", "run_control"]

DEFAULT_CONNECT = DEFAULT_LISTEN
"""Where ``cairn control`` connects when given no endpoint: the cairn service or a router there."""


def controller_id(text: str) -> str:
    """An argparse type: a controller id (1 to 64 of ``A-Z a-z 0-9 _ -``)."""
    try:
        return check_controller_id(text)
    except ControllerInputError as error:
        raise argparse.ArgumentTypeError(str(error)) from error


def rate_hz(text: str) -> float:
    """An argparse type: the MPC's rate in (0, 400] Hz (at most the inverse dynamics' rate)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 < value <= 400.0:
        raise argparse.ArgumentTypeError(f"expected a rate in (0, 400] Hz, got {text!r}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn control``."""
    parser = subparsers.add_parser(
        "control",
        help="a long-lived controller: the simulated robot stands and executes compositions sent over zenoh",
        description="Stand the robot at the scenario's start in MuJoCo and keep it standing; execute each "
        f"composition (cairn.composition/1) sent to {KEY_CONTROLLER_PREFIX}/<id>/execute, composed onto "
        f"where the robot stands or onto the end of the last one waiting (at most {MAX_QUEUED} wait); answer "
        f"{KEY_CONTROLLER_PREFIX}/<id>/status; publish the state on {KEY_CONTROLLER_PREFIX}/<id>/state. "
        "Stops cleanly on SIGINT or SIGTERM (exit 0).",
    )
    parser.add_argument("scenario", help="a scenario file (.toml) or a packaged scenario's name")
    parser.add_argument("--robot", type=robot_id, metavar="ID", help=ROBOT_HELP)
    parser.add_argument(
        "--connect",
        action="append",
        type=endpoint,
        metavar="ENDPOINT",
        default=[],
        help="zenoh endpoint (the service, a router or a peer) to connect to, repeatable (default "
        f"{DEFAULT_CONNECT} when no --listen is given either)",
    )
    parser.add_argument(
        "--listen",
        action="append",
        type=endpoint,
        metavar="ENDPOINT",
        default=[],
        help="zenoh endpoint to listen on, repeatable",
    )
    parser.add_argument(
        "--library",
        metavar="PATH",
        help="the library file the motions come from (default: CAIRN_LIBRARY or per-user)",
    )
    parser.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default="mpc",
        help="mpc: the online MPC with the composed motion as its cost (default); tracking: the set-point "
        "tracker",
    )
    parser.add_argument(
        "--id", type=controller_id, metavar="ID", help="the controller's id (default: a random 12-hex id)"
    )
    parser.add_argument("--realtime", action="store_true", help="pace the simulation to wall time")
    parser.add_argument(
        "--mpc-rate",
        type=rate_hz,
        default=MPC_RATE_HZ,
        metavar="HZ",
        help="how often the MPC re-solves, in simulated time (default 50 Hz)",
    )
    parser.set_defaults(func=run_control, takes_stop_signals=True)  # cairn.cli keeps them blocked


def run_control(args: argparse.Namespace) -> int:
    """Runs ``cairn control`` until SIGINT or SIGTERM.

    Returns:
        0 after a clean stop, 1 when the simulation stopped by itself.

    Raises:
        InputError: For a bad scenario, or one the robot cannot stand in (exit code 2).
        ControllerError: When the zenoh session cannot be opened.
    """
    from controller.control.mpc_problem import MpcSettings
    from controller.harness.control_service import ControlConfig, ControlService
    from library.stop_signals import StopSignals
    from library.store import resolve_library_path
    from robots.model import load_robot
    from scenarios.scaling import resolve_for_robot

    with StopSignals() as signals:
        scenario = resolve_for_robot(args.scenario, args.robot)
        connect = list(args.connect) or ([] if args.listen else [DEFAULT_CONNECT])
        from library.client import CONFIG_ENVIRONMENT

        config = ControlConfig(
            scenario=scenario,
            scenario_reference=args.scenario,
            controller_id=args.id or uuid.uuid4().hex[:12],
            library_path=args.library,
            listen=tuple(args.listen),
            connect=tuple(connect),
            controller=args.controller,
            realtime=args.realtime,
            mpc_settings=MpcSettings.for_robot(load_robot(scenario.robot), rate_hz=args.mpc_rate),
            zenoh_config_path=os.environ.get(CONFIG_ENVIRONMENT) or None,
        )

        def log(line: str) -> None:
            print(f"cairn control: {line}", file=sys.stderr, flush=True)

        service = ControlService(config, log=log)
        service.start()
        where = [f"listening on {', '.join(config.listen)}"] if config.listen else []
        where += [f"connected to {', '.join(config.connect)}"] if config.connect else []
        log(
            f"controller {config.controller_id} up: scenario {scenario.name}, {config.controller}, "
            f"{'realtime' if config.realtime else 'lockstep'}, {', '.join(where)}, library "
            f"{resolve_library_path(config.library_path)}"
        )
        try:
            while signals.wait(0.05) is None:
                if service.dead.is_set():
                    break
        finally:
            service.stop()
            log("stopped")
    code = 1 if service.dead.is_set() else 0
    lingering = service.lingering()
    if lingering:
        # A daemon thread inside C++ code (a repositioning plan) aborts the interpreter's finalization
        # ("terminate called without an active exception"): leave without it, everything else is closed.
        log(f"leaving {', '.join(lingering)} behind")
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code
