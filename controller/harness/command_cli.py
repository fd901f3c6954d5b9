"""``cairn command``: sends a composition to a running ``cairn control`` and prints its evaluation.

The controller is the one with ``--id``, else the single live ``cairn/controller/*`` liveliness token (none
or several: refused, naming them). The composition is read and checked here first (errors name the file),
then sent as its text to ``cairn/controller/<id>/execute``. Exit 0 when it was accepted, 2 when it was
refused, for bad input or when no controller answers; with ``--wait`` the command then polls
``cairn/controller/<id>/status?id=N`` until the composition has finished: 0 on success, 1 on a failure
(or when it was cancelled, or the controller stopped answering).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller.errors import ControllerInputError
from controller.harness.control_cli import DEFAULT_CONNECT, controller_id
from controller.harness.control_names import KEY_CONTROLLER_PREFIX
from library.cli_args import endpoint, positive_seconds

if TYPE_CHECKING:  # the command line registers without the heavy modules; the command imports what it runs
    from rich.console import Console
    from rich.table import Table

    from controller.harness.report import RunReport

__all__ = [
    "CommandRefusedError",
    "find_controller",
    "junction_rows",
    "outcome_table",
    "query_json",
    "register",
]

POLL_S = 0.2
"""How often ``--wait`` asks for the status [s]."""
FIND_TIMEOUT_S = 5.0
"""How long to look for the controller's liveliness token at most [s]."""


class CommandRefusedError(ControllerInputError):
    """The controller answered a ``reply_err``: its code and message (exit code 2)."""

    def __init__(self, code: str, message: str) -> None:
        self.code = code
        super().__init__(f"{code}: {message}")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn command``."""
    parser = subparsers.add_parser(
        "command",
        help="send a composition to a running cairn control and print its evaluation",
        description="Send a composition (cairn.composition/1, its scenario line optional) to a running "
        "controller (cairn control): the one with --id, else the only one running. Prints the junctions. "
        "Exit 0 accepted, 2 refused, bad input or no controller; with --wait, 0 when it then succeeded and "
        "1 when it failed.",
    )
    parser.add_argument("composition", type=Path, help="the composition file (.toml)")
    parser.add_argument(
        "--connect",
        action="append",
        type=endpoint,
        metavar="ENDPOINT",
        default=[],
        help=f"zenoh endpoint of the controller, the service or a router (default {DEFAULT_CONNECT})",
    )
    parser.add_argument("--id", type=controller_id, metavar="ID", help="the controller's id")
    parser.add_argument(
        "--wait", action="store_true", help="wait until the composition has finished; exit 1 if it failed"
    )
    parser.add_argument(
        "--timeout",
        type=positive_seconds,
        default=60.0,
        metavar="S",
        help="how long to wait for the controller and for its answer [s] (composing may take seconds)",
    )
    parser.set_defaults(func=command_command)


def command_command(args: argparse.Namespace) -> int:
    """Runs ``cairn command``."""
    import zenoh
    from rich.console import Console

    from library.client import CONFIG_ENVIRONMENT
    from library.service import zenoh_config
    from scenarios.composition import load_composition

    composition = load_composition(args.composition, require_scenario=False)
    console = Console(highlight=False)
    endpoints = list(args.connect) or [DEFAULT_CONNECT]
    config = zenoh_config(
        (),
        endpoints,
        False,
        mode="client",
        base_path=os.environ.get(CONFIG_ENVIRONMENT) or None,
    )
    try:
        session = zenoh.open(config)
    except zenoh.ZError as error:
        raise ControllerInputError(
            f"no controller, service or router reachable at {', '.join(endpoints)}: {error}"
        ) from error
    try:
        target = find_controller(session, args.id, min(args.timeout, FIND_TIMEOUT_S))
        with console.status(f"controller {target} composing {composition.name}"):
            reply = query_json(
                session, f"{KEY_CONTROLLER_PREFIX}/{target}/execute", composition.text, args.timeout
            )
        console.print(junction_table(reply))
        goal = reply["goal"]
        waiting = [item["id"] for item in reply["queue"] if item["id"] != reply["id"]]
        console.print(
            f"composition {reply['id']} ({reply['name']}) accepted by controller {target}: "
            f"{reply['duration_s']:.2f} s, starts at t = {reply['starts_at_s']:.2f} s"
            + (f" after {waiting}" if waiting else "")
            + f", ends at x {goal['position'][0]:.3f} m, y {goal['position'][1]:.3f} m, "
            f"z {goal['position'][2]:.3f} m, yaw {goal['yaw']:.3f} rad"
        )
        if not args.wait:
            return 0
        return _wait(session, target, reply, args.timeout, console)
    finally:
        session.close()


def find_controller(session: Any, wanted: str | None, timeout_s: float) -> str:
    """The id of the controller to command: ``wanted`` once its token is live, else the only live one.

    Raises:
        ControllerInputError: When none is live within ``timeout_s``, or several are and none was chosen.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        remaining = max(0.05, deadline - time.monotonic())
        replies = session.liveliness().get(f"{KEY_CONTROLLER_PREFIX}/*", timeout=min(1.0, remaining))
        ids = sorted({str(reply.ok.key_expr).rsplit("/", 1)[-1] for reply in replies if reply.ok is not None})
        if wanted is not None and wanted in ids:
            return wanted
        if wanted is None and len(ids) == 1:
            return ids[0]
        if wanted is None and len(ids) > 1:
            raise ControllerInputError(
                f"{len(ids)} controllers are running ({', '.join(ids[:20])}): choose one with --id"
            )
        if time.monotonic() >= deadline:
            which = f"controller {wanted!r}" if wanted is not None else "controller"
            others = f" (running: {', '.join(ids[:20])})" if ids else ""
            raise ControllerInputError(f"no {which} answered within {timeout_s:g} s{others}")
        time.sleep(0.1)


def query_json(session: Any, selector: str, payload: str | None, timeout_s: float) -> dict[str, Any]:
    """The JSON answer of a controller's queryable.

    Raises:
        CommandRefusedError: For a ``reply_err`` (its code and message).
        ControllerInputError: When nothing answers within ``timeout_s``.
    """
    replies = session.get(
        selector, payload=None if payload is None else payload.encode("utf-8"), timeout=timeout_s
    )
    for reply in replies:
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_string())
        text = reply.err.payload.to_string()
        try:
            document = json.loads(text)
            code, message = str(document["error"]), str(document["message"])
        except (ValueError, KeyError, TypeError):
            code, message = "internal", f"an unreadable error: {text[:200]!r}"
        raise CommandRefusedError(code, message)
    raise ControllerInputError(f"{selector.split('?')[0]} got no answer within {timeout_s:g} s")


def junction_rows(junctions: Sequence[dict[str, Any]]) -> list[tuple[str, ...]]:
    """The junction table's rows of an execute answer's ``junctions`` (``Junction.to_dict`` each)."""
    rows = []
    for junction in junctions:
        tried = ", ".join(
            f"{c['strategy']} {_cost(c['cost'])}" + ("" if c["passed"] else " x")
            for c in junction["candidates"]
        )
        gap = junction["gap"]
        rows.append(
            (
                str(junction["index"]),
                junction["into"],
                f"{junction['motion_start_s']:.2f}",
                f"{gap['torso_m']:.3f} / {gap['feet_m']:.3f}",
                f"{junction['baseline']['cost']:.1f}",
                f"{junction['threshold']:.1f}",
                tried,
                f"{junction['strategy']} ({junction['cost']['cost']:.1f})",
            )
        )
    return rows


def _cost(cost: dict[str, Any] | None) -> str:
    return "-" if cost is None else f"{cost['cost']:.1f}"


def junction_table(reply: dict[str, Any]) -> Table:
    """The junctions of an accepted composition, as ``cairn compose`` prints them."""
    from rich.table import Table

    table = Table(title=f"junctions of {reply['name']}")
    columns = ("#", "into", "at [s]", "gap torso / feet [m]", "continuous", "threshold", "tried", "taken")
    for column in columns:
        table.add_column(column, justify="left" if column in ("into", "tried", "taken") else "right")
    for row in junction_rows(reply["junctions"]):
        table.add_row(*row)
    return table


def _wait(session: Any, target: str, reply: dict[str, Any], timeout_s: float, console: Console) -> int:
    """Polls the status until the composition has finished; its exit code (0 success, 1 otherwise)."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from controller.harness.report import RunReport

    selector = f"{KEY_CONTROLLER_PREFIX}/{target}/status?id={reply['id']}"
    total = float(reply["duration_s"]) + 1.0
    progress = Progress(
        TextColumn("[bold]{task.fields[what]}"),
        BarColumn(),
        TextColumn("{task.completed:.1f} / {task.total:.1f} s sim"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    )
    silent_since = None
    with progress:
        task = progress.add_task("wait", total=total, what="queued")
        while True:
            try:
                status = query_json(session, selector, None, min(timeout_s, 5.0))
                silent_since = None
            except CommandRefusedError:
                raise
            except ControllerInputError:
                silent_since = silent_since or time.monotonic()
                if time.monotonic() - silent_since > timeout_s:
                    console.print(
                        f"controller {target} stopped answering; composition {reply['id']} unfinished"
                    )
                    return 1
                continue
            entry = status["composition"]
            if entry["state"] == "executing" and status["executing"] is not None:
                progress.update(
                    task, completed=min(status["executing"]["elapsed_s"], total), what="executing"
                )
            elif entry["state"] == "finished":
                break
            elif entry["state"] in ("cancelled", "unknown"):
                console.print(
                    f"composition {reply['id']} was {entry['state']}: {entry['reason'] or 'no reason kept'}"
                )
                return 1
            time.sleep(POLL_S)
    report = RunReport.from_dict(entry["report"])
    console.print(outcome_table(report, reply["id"]))
    return 0 if report.success else 1


def outcome_table(report: RunReport, composition_id: int) -> Table:
    """The outcome of an executed composition (a ``RunReport``): success, errors, timing."""
    from rich.table import Table

    outcome = "success" if report.failure is None else f"FAILED: {report.failure.kind.value}"
    name = (report.composition or {}).get("name", "?")
    table = Table(title=f"composition {composition_id} ({name}) with {report.controller}: {outcome}")
    table.add_column("what")
    table.add_column("value", justify="right")
    if report.failure_detail:
        table.add_row("failure", report.failure_detail)
    table.add_row("simulated time", f"{report.sim_time_s:.2f} s")
    table.add_row("real-time factor", f"{report.real_time_factor or 0.0:.2f}")
    goal = report.goal_error
    table.add_row("goal error", f"{goal.position_m:.3f} m, {goal.yaw_rad:.3f} rad")
    table.add_row(
        "torso / foot position RMSE",
        f"{100 * report.tracking.base_position_rmse_m:.2f} / "
        f"{100 * report.tracking.foot_position_rmse_m:.2f} cm",
    )
    mpc = report.timing.mpc
    if mpc is not None:
        table.add_row("MPC iteration p50 / p95", f"{mpc.solve_ms.p50:.2f} / {mpc.solve_ms.p95:.2f} ms")
    return table
