"""``cairn serve``: runs the zenoh plan service until SIGINT or SIGTERM."""

from __future__ import annotations

import argparse
import sys
import threading

from library.cli_args import endpoint
from library.service_names import (
    DEFAULT_LISTEN,
    DEFAULT_TIME_LIMIT_S,
    LIMIT_CEILING_S,
    MAX_TIME_LIMIT_S,
    MIN_PLAN_S,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn serve`` to the command line.

    Args:
        subparsers: The ``cairn`` parser's subparsers.
    """
    parser = subparsers.add_parser(
        "serve",
        help="serve the motion library and plan on request over zenoh",
        description="Serve the motion library over zenoh: cairn/library/motions[?robot=ID], "
        "cairn/library/motion/<name>[?robot=ID;version=N] and cairn/planner/plan. Multicast scouting is off "
        "unless --scouting; endpoints are explicit. Stops cleanly on SIGINT or SIGTERM.",
    )
    parser.add_argument(
        "--library", metavar="PATH", help="the library file (default: CAIRN_LIBRARY or per-user)"
    )
    parser.add_argument(
        "--listen",
        action="append",
        type=endpoint,
        metavar="ENDPOINT",
        help=f"zenoh endpoint to listen on, repeatable (default {DEFAULT_LISTEN})",
    )
    parser.add_argument(
        "--connect",
        action="append",
        type=endpoint,
        metavar="ENDPOINT",
        default=[],
        help="zenoh endpoint (a router or peer) to connect to, repeatable",
    )
    parser.add_argument("--scouting", action="store_true", help="turn zenoh multicast scouting on")
    parser.add_argument(
        "--allow-store",
        action="store_true",
        help="store the plans it makes in the library and allow name= on plan requests (off: plans are "
        "answered and kept in memory only, name= is refused)",
    )
    parser.add_argument(
        "--workers",
        type=_count(1, 16),
        default=1,
        metavar="N",
        help="planner processes, each planning one request at a time (1..16, default 1)",
    )
    parser.add_argument(
        "--queue-size",
        type=_count(1, 1024),
        default=16,
        metavar="N",
        help="plan requests that may wait for a planner; more are answered busy (default 16)",
    )
    parser.add_argument(
        "--time-limit",
        type=_seconds,
        default=DEFAULT_TIME_LIMIT_S,
        metavar="S",
        help=f"wall-clock cap of a plan request without time_limit [s] (default {DEFAULT_TIME_LIMIT_S:g})",
    )
    parser.add_argument(
        "--max-time-limit",
        type=_seconds,
        default=MAX_TIME_LIMIT_S,
        metavar="S",
        help=f"the largest time_limit a request may ask for [s] (default {MAX_TIME_LIMIT_S:g}, at most "
        f"{LIMIT_CEILING_S:g})",
    )
    parser.add_argument(
        "--zenoh-config",
        metavar="FILE.json5",
        help="a zenoh configuration file to start from (TLS, access control: see docs/service.md); "
        "--listen, --connect and --scouting apply over it",
    )
    parser.set_defaults(func=run_serve, takes_stop_signals=True)  # cairn.cli keeps them blocked


def _count(low: int, high: int):
    def parse(text: str) -> int:
        if not (text.isascii() and text.isdigit()) or not low <= int(text) <= high:
            raise argparse.ArgumentTypeError(f"expected an integer in {low}..{high}, got {text!r}")
        return int(text)

    return parse


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not MIN_PLAN_S <= value <= LIMIT_CEILING_S:
        raise argparse.ArgumentTypeError(
            f"expected seconds in [{MIN_PLAN_S:g}, {LIMIT_CEILING_S:g}], got {text!r}"
        )
    return value


def run_serve(args: argparse.Namespace) -> int:
    """Runs the service until SIGINT or SIGTERM; returns 0 after a clean shutdown (within 2 s).

    Raises:
        InputError: For a bad option combination or zenoh configuration file (exit code 2).
        ServiceError: When the session cannot be opened (exit code 2).
    """
    from library.planning import default_planner_backend
    from library.service import PlanService, ServiceConfig
    from library.stop_signals import StopSignals

    with StopSignals() as signals:
        listen = tuple(args.listen) if args.listen else (None if args.zenoh_config else (DEFAULT_LISTEN,))
        config = ServiceConfig(
            library_path=args.library,
            listen=listen,
            connect=tuple(args.connect),
            scouting=args.scouting,
            plan_queue_size=args.queue_size,
            planner_workers=args.workers,
            allow_store=args.allow_store,
            default_time_limit=min(args.time_limit, args.max_time_limit),
            max_time_limit=args.max_time_limit,
            zenoh_config_path=args.zenoh_config,
        )
        service = PlanService(config, backend=default_planner_backend())
        lock = threading.Lock()  # one line at a time, whichever thread writes it

        def log(message: str) -> None:
            with lock:
                sys.stderr.write(f"cairn serve: {message}\n")
                sys.stderr.flush()

        service.log = log
        service.start()
        try:
            log(
                f"service {service.id} up, library {service.library.path}"
                + (f", listening on {', '.join(listen)}" if listen else "")
                + (f", connected to {', '.join(config.connect)}" if config.connect else "")
                + f", {config.planner_workers} planner worker(s) starting, storing "
                + ("on" if config.allow_store else "off (--allow-store)")
            )
            while signals.wait(0.1) is None:
                pass
        finally:
            service.stop()
            log("stopped")
    return 0
