"""``cairn library``: list, show, export, import and remove the motions of the library.

``cairn library [--library PATH] list | show NAME[@V] | export NAME[@V] -o FILE.json | import FILE.json
[--scenario SCENARIO] [--name NAME] | rm NAME[@V]``. ``--library PATH`` (before or after the subcommand) picks
the library file; without it ``$CAIRN_LIBRARY``, else the per-user location (see :mod:`library.store`).

Exit codes: 0 done; 2 bad input (a malformed reference or file, an unknown motion, a motion the validator
refused); 1 when the library file cannot be used (not a cairn library, corrupt, locked).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, TextIO

from rich.console import Console
from rich.table import Table
from rich.text import Text

from library.store import Entry, Library, parse_reference
from scenarios.errors import InputError
from scenarios.reader import resolve_scenario

EXIT_OK = 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn library`` and its subcommands.

    Args:
        subparsers: The ``cairn`` parser's subparsers.
    """
    parser = subparsers.add_parser(
        "library",
        help="list, show, export, import and remove stored motions",
        description="The motion library: a versioned store of validated motions. NAME@V names version V of "
        "NAME; a bare NAME means its latest version. Exit 0: done, 2: bad input or unknown motion, 1: the "
        "library file cannot be used.",
    )
    _library_option(parser, default=None)
    commands = parser.add_subparsers(dest="library_command", metavar="SUBCOMMAND", parser_class=type(parser))
    commands.required = True

    listing = commands.add_parser("list", help="list the stored motions", description="List every entry.")
    listing.add_argument("--json", action="store_true", help="print the entries as JSON")
    listing.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="list the library of the cairn service at this zenoh endpoint instead (repeatable)",
    )
    listing.add_argument(
        "--timeout", type=float, default=5.0, metavar="S", help="with --connect: wait this long [s]"
    )
    _library_option(listing)
    listing.set_defaults(func=run_list)

    show = commands.add_parser(
        "show", help="show an entry's metadata and validation", description="Show one entry."
    )
    show.add_argument("reference", type=_reference, metavar="NAME[@V]", help="the entry")
    show.add_argument("--json", action="store_true", help="print the metadata as JSON")
    _library_option(show)
    show.set_defaults(func=run_show)

    export = commands.add_parser(
        "export", help="write a stored motion to a file", description="Write a cairn.motion/1 file."
    )
    export.add_argument("reference", type=_reference, metavar="NAME[@V]", help="the entry")
    export.add_argument(
        "-o", "--out", required=True, type=_json_output, metavar="FILE.json", help="the file to write"
    )
    _library_option(export)
    export.set_defaults(func=run_export)

    importing = commands.add_parser(
        "import",
        help="validate a motion file and store it",
        description="Store a cairn.motion/1 file as the next version of its name, after validating it on "
        "its scenario (given, or the packaged scenario it was planned for).",
    )
    importing.add_argument("file", type=Path, metavar="FILE.json", help="the motion file")
    importing.add_argument(
        "--scenario",
        metavar="SCENARIO",
        help="the scenario to validate against: a file (.toml) or a packaged scenario's name",
    )
    importing.add_argument("--name", help="store under this name instead of the motion's own")
    _library_option(importing)
    importing.set_defaults(func=run_import)

    remove = commands.add_parser(
        "rm",
        help="remove an entry",
        description="Remove version V of NAME, or every version of a bare NAME. Versions are never reused.",
    )
    remove.add_argument("reference", type=_reference, metavar="NAME[@V]", help="the entry or name")
    _library_option(remove)
    remove.set_defaults(func=run_remove)


def list_entries(args: argparse.Namespace) -> list[dict[str, Any]]:
    """The entries ``cairn library list`` shows: from the local library, or a service's (``--connect``).

    Args:
        args: The parsed arguments (``library``, ``connect``, ``timeout``).

    Returns:
        One :meth:`~library.store.EntrySummary.to_dict` per entry, ordered by name, then version.
    """
    if getattr(args, "connect", None):
        from library.client import ServiceClient

        with ServiceClient(args.connect, timeout=args.timeout) as client:
            return client.list()
    with Library(args.library) as library:
        return [summary.to_dict() for summary in library.list()]


def run_list(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Runs ``cairn library list``.

    Args:
        args: The parsed arguments: ``library`` and ``json``.
        out: Where to print; standard output when ``None``.

    Returns:
        0.
    """
    entries = list_entries(args)
    out = sys.stdout if out is None else out
    if args.json:
        print(json.dumps(entries, indent=2), file=out)
        return EXIT_OK
    console = _console(out)
    if not entries:
        console.print("the library is empty")
        return EXIT_OK
    table = Table(title=f"{len(entries)} stored motion{'s' if len(entries) != 1 else ''}")
    table.add_column("name", no_wrap=True)
    table.add_column("version", justify="right")
    table.add_column("scenario", no_wrap=True)
    table.add_column("duration", justify="right", no_wrap=True)
    table.add_column("created (UTC)", no_wrap=True)
    for entry in entries:
        table.add_row(
            Text(entry["name"]),
            str(entry["version"]),
            Text(entry["scenario"]),
            f"{entry['duration_s']:.2f} s",
            Text(str(entry["created"])),
        )
    console.print(table)
    return EXIT_OK


def run_show(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Runs ``cairn library show NAME[@V]``.

    Args:
        args: The parsed arguments: ``library``, ``reference`` and ``json``.
        out: Where to print; standard output when ``None``.

    Returns:
        0.

    Raises:
        MotionNotFoundError: When no entry matches (exit code 2).
    """
    out = sys.stdout if out is None else out
    with Library(args.library) as library:
        entry = library.get(args.reference)
    if args.json:
        print(json.dumps(entry.to_metadata_dict(), indent=2), file=out)
        return EXIT_OK
    console = _console(out)
    console.print(_metadata_table(entry))
    print(_validation_text(entry.validation), file=out)
    return EXIT_OK


def run_export(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Runs ``cairn library export NAME[@V] -o FILE.json``.

    Args:
        args: The parsed arguments: ``library``, ``reference`` and ``out``.
        out: Where to print; standard output when ``None``.

    Returns:
        0.

    Raises:
        MotionNotFoundError: When no entry matches (exit code 2).
        InputError: When the file cannot be written (exit code 2).
    """
    with Library(args.library) as library:
        entry = library.get(args.reference)
        try:
            library.export(entry.reference, args.out)
        except OSError as error:
            raise InputError(f"cannot write {args.out}: {error.strerror or error}") from error
    print(f"exported {entry.reference} to {args.out}", file=sys.stdout if out is None else out)
    return EXIT_OK


def run_import(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Runs ``cairn library import FILE.json [--scenario SCENARIO] [--name NAME]``.

    Args:
        args: The parsed arguments: ``library``, ``file``, ``scenario`` and ``name``.
        out: Where to print; standard output when ``None``.

    Returns:
        0.

    Raises:
        MotionFormatError: When the file is missing or not a valid motion (exit code 2).
        ScenarioError: When the scenario is missing or invalid (exit code 2).
        MotionRejectedError: When the validator refuses the motion, with its reasons (exit code 2).
    """
    scenario = resolve_scenario(args.scenario) if args.scenario is not None else None
    with Library(args.library) as library:
        entry = library.import_file(args.file, scenario, name=args.name)
    validation = entry.validation
    how = (
        f"validated on scenario {entry.scenario!r}"
        if validation.get("validated")
        else f"not validated: {validation.get('reason', 'no scenario known')}"
    )
    print(f"stored {entry.reference} ({how})", file=sys.stdout if out is None else out)
    return EXIT_OK


def run_remove(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Runs ``cairn library rm NAME[@V]``.

    Args:
        args: The parsed arguments: ``library`` and ``reference``.
        out: Where to print; standard output when ``None``.

    Returns:
        0.

    Raises:
        MotionNotFoundError: When no entry matches (exit code 2).
    """
    with Library(args.library) as library:
        removed = library.remove(args.reference)
    what = "entry" if removed == 1 else "entries"
    print(f"removed {removed} {what}: {args.reference}", file=sys.stdout if out is None else out)
    return EXIT_OK


def _library_option(parser: argparse.ArgumentParser, default: object = argparse.SUPPRESS) -> None:
    """``--library PATH``; on a subcommand its default is suppressed so it keeps a value given before it."""
    parser.add_argument(
        "--library",
        metavar="PATH",
        default=default,
        help="the library file (default: $CAIRN_LIBRARY, else $XDG_DATA_HOME/cairn/library.sqlite3, "
        "XDG_DATA_HOME defaulting to ~/.local/share)",
    )


def _reference(text: str) -> str:
    """An argparse type: a motion reference ``NAME`` or ``NAME@VERSION``."""
    try:
        parse_reference(text)
    except InputError as error:
        raise argparse.ArgumentTypeError(str(error)) from error
    return text


def _json_output(text: str) -> Path:
    """An argparse type: a ``.json`` file whose folder exists."""
    path = Path(text)
    if path.suffix.lower() != ".json":
        raise argparse.ArgumentTypeError(f"expected a .json file name, got {text!r}")
    if not path.parent.resolve().is_dir():
        raise argparse.ArgumentTypeError(f"the folder of {text!r} does not exist")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, expected a file name")
    return path


def _console(out: TextIO) -> Console:
    return Console(file=out, highlight=False, width=None if out.isatty() else 120)


def _metadata_table(entry: Entry) -> Table:
    provenance = entry.provenance
    table = Table(title=f"motion {entry.reference}", show_header=False)
    table.add_column("field", no_wrap=True)
    table.add_column("value", overflow="fold")
    rows = [
        ("name", entry.name),
        ("version", str(entry.version)),
        ("scenario", entry.scenario),
        ("scenario sha256", entry.scenario_sha256 or "unknown"),
        ("scenario text", "stored" if entry.scenario_text is not None else "not stored"),
        ("robot", entry.robot),
        ("duration", f"{entry.duration_s:.2f} s"),
        ("samples", str(entry.n_samples)),
        ("created (UTC)", entry.created),
        ("motion sha256", entry.motion_sha256),
        ("plan key", entry.plan_key or "none"),
        ("planner", str(provenance.get("planner", "unknown"))),
        ("seed", str(provenance.get("seed", "unknown"))),
    ]
    if "planning_time_s" in provenance:
        rows.append(("planning time", f"{provenance['planning_time_s']} s"))
    for field, value in rows:
        table.add_row(field, Text(value))
    return table


def _validation_text(validation: dict[str, Any]) -> str:
    """The stored validation summary in words: the verdict, then one line per check."""
    if not validation.get("validated"):
        return f"validation: not validated ({validation.get('reason', 'no scenario known')})"
    verdict = "VALID" if validation.get("valid") else "INVALID"
    lines = [f"validation on scenario {validation.get('scenario')!r}: {verdict}"]
    margin = validation.get("min_com_margin_m")
    clearance = validation.get("min_torso_clearance_m")
    if margin is not None:
        lines.append(f"  min stability margin: {margin * 100:.1f} cm")
    if clearance is not None:
        lines.append(f"  min torso clearance: {clearance * 100:.1f} cm")
    for check in validation.get("checks", []):
        mark = "ok  " if check.get("passed") else "FAIL"
        lines.append(f"  {mark} {check.get('name')}: {check.get('message')}")
    return "\n".join(lines)
