"""``cairn serve``: runs the zenoh plan service until SIGINT or SIGTERM."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from library.cli import endpoint
from library.planning import default_planner_backend
from library.service import DEFAULT_LISTEN, PlanService, ServiceConfig


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn serve`` to the command line.

    Args:
        subparsers: The ``cairn`` parser's subparsers.
    """
    parser = subparsers.add_parser(
        "serve",
        help="serve the motion library and plan on request over zenoh",
        description="Serve the motion library over zenoh: cairn/library/motions, cairn/library/motion/<name> "
        "and cairn/planner/plan. Multicast scouting is off unless --scouting; endpoints are explicit. "
        "Stops cleanly on SIGINT or SIGTERM.",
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
    parser.set_defaults(func=run_serve)


def run_serve(args: argparse.Namespace) -> int:
    """Runs the service until a signal; returns 0 after a clean shutdown."""
    config = ServiceConfig(
        library_path=args.library,
        listen=tuple(args.listen or (DEFAULT_LISTEN,)),
        connect=tuple(args.connect),
        scouting=args.scouting,
    )
    service = PlanService(config, backend=default_planner_backend())
    service.log = lambda message: print(f"cairn serve: {message}", file=sys.stderr, flush=True)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    service.start()
    print(
        f"cairn serve: service {service.id} up, library {service.library.path}, listening on "
        f"{', '.join(config.listen)}"
        + (f", connected to {', '.join(config.connect)}" if config.connect else ""),
        file=sys.stderr,
        flush=True,
    )
    try:
        while not stop.wait(0.2):
            pass
    finally:
        service.stop()
        print("cairn serve: stopped", file=sys.stderr, flush=True)
    return 0
