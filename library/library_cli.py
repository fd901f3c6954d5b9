"""``cairn library``: list, show, export, import and remove the library's motions, and add the primitives.

``cairn library [--library PATH] list [--robot ID] [--json] [--connect ENDPOINT] | show NAME[@V] [--robot ID]
| export NAME[@V] [--robot ID] -o FILE.json | import FILE.json [--scenario SCENARIO] [--name NAME]
[--unchecked] | rm NAME[@V] [--robot ID] [--all] | add-primitives [--seed N]``. ``--library PATH`` (before or
after the subcommand) picks the library file; without it ``$CAIRN_LIBRARY``, else the per-user location (see
:mod:`library.store`).

- An entry is identified by its robot, name and version: the same name may be stored for several robots,
  and versions count per robot and name. ``list`` shows each entry's robot, ``--robot`` lists one robot's.
  ``show``, ``export`` and ``rm`` take ``--robot``; without it a name stored for one robot means that
  robot's, and a name stored for several robots is refused, naming them (exit 2). ``import`` stores the
  motion under its own robot. An unknown robot id is refused (exit 2), naming the known ones.

- The reading commands (``list``, ``show``, ``export``) open the library read-only: they never create,
  migrate or change it, and they work on a library in a read-only folder. On a missing library ``list``
  prints that the library is empty and ``show`` and ``export`` fail with "no library at PATH"; neither
  creates a file or a folder. ``import`` creates a missing library, ``rm`` does not (nothing to remove).
- ``list`` shows each motion's ``frame`` (``world`` or ``relative``), read from the stored motion.
- ``import`` validates the motion on its scenario (``--scenario``, else the packaged scenario it names) and
  refuses it when it is invalid or no scenario is known, unless ``--unchecked``: then it is stored flagged
  unchecked, which ``list`` and ``show`` display and ``cairn run`` refuses without ``--allow-unchecked``.
- ``rm NAME`` removes the latest version (a bare name means the latest everywhere), ``rm NAME@V`` that
  version, ``rm NAME --all`` every version; it prints what it removed.
- ``add-primitives [--robot ID]`` plans every packaged primitive (``scenarios.primitive_set``, scaled to the
  robot) through the ``cairn.planner`` entry point, or fetches it when the library holds a plan with the same
  key (robot model, scenario content and settings, seed included) under its name, and stores each under its
  primitive's name for the robot, validated; it prints one row per primitive. A primitive that cannot be
  planned does not stop the others.

Exit codes: 0 done; 3 a primitive could not be planned (``add-primitives``, the others stored); 2 bad input
(a malformed reference or file, an unknown motion, a motion the validator refused or could not validate, a
missing library for reading, a write to a read-only library, a library path that is a folder, no planner
installed); 1 when the library file cannot be used (not a cairn library, corrupt, locked).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from library.cli_args import command, motion_name, motion_reference
from robots.cli import robot_id

_COMMANDS = "library.library_commands"
"""Where the subcommands run (imported when one runs)."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn library`` and its subcommands.

    Args:
        subparsers: The ``cairn`` parser's subparsers.
    """
    parser = subparsers.add_parser(
        "library",
        help="list, show, export, import and remove stored motions; add the packaged primitives",
        description="The motion library: a versioned store of validated motions, per robot. NAME@V names "
        "version V of NAME; a bare NAME means its latest version; --robot ID picks the robot when the name "
        "is stored for several. list, show and export only read the library (a missing "
        "one is never created). Exit 0: done, 2: bad input, unknown motion, missing or read-only library, 1: "
        "the library file cannot be used, 3: add-primitives could not plan a primitive.",
    )
    _library_option(parser, default=None)
    commands = parser.add_subparsers(dest="library_command", metavar="SUBCOMMAND", parser_class=type(parser))
    commands.required = True

    listing = commands.add_parser(
        "list", help="list the stored motions", description="List every entry, or one robot's."
    )
    listing.add_argument("--robot", type=robot_id, metavar="ID", help="list only this robot's entries")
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
    listing.set_defaults(func=command(_COMMANDS, "run_list"))

    show = commands.add_parser(
        "show", help="show an entry's metadata and validation", description="Show one entry."
    )
    show.add_argument("reference", type=motion_reference, metavar="NAME[@V]", help="the entry")
    _robot_option(show)
    show.add_argument("--json", action="store_true", help="print the metadata as JSON")
    _library_option(show)
    show.set_defaults(func=command(_COMMANDS, "run_show"))

    export = commands.add_parser(
        "export", help="write a stored motion to a file", description="Write a cairn.motion/1 file."
    )
    export.add_argument("reference", type=motion_reference, metavar="NAME[@V]", help="the entry")
    _robot_option(export)
    export.add_argument(
        "-o", "--out", required=True, type=_json_output, metavar="FILE.json", help="the file to write"
    )
    _library_option(export)
    export.set_defaults(func=command(_COMMANDS, "run_export"))

    importing = commands.add_parser(
        "import",
        help="validate a motion file and store it",
        description="Store a cairn.motion/1 file as the next version of its name for its robot, after "
        "validating it on its scenario (given, or the packaged scenario it was planned for). A motion that "
        "is invalid, or whose scenario is not known, is refused unless --unchecked.",
    )
    importing.add_argument("file", type=Path, metavar="FILE.json", help="the motion file")
    importing.add_argument(
        "--scenario",
        metavar="SCENARIO",
        help="the scenario to validate against: a file (.toml) or a packaged scenario's name",
    )
    importing.add_argument(
        "--name", type=motion_name, help="store under this name instead of the motion's own"
    )
    importing.add_argument(
        "--unchecked",
        action="store_true",
        help="store it even when it cannot be validated or is invalid, flagged unchecked (cairn run then "
        "refuses it without --allow-unchecked)",
    )
    _library_option(importing)
    importing.set_defaults(func=command(_COMMANDS, "run_import"))

    remove = commands.add_parser(
        "rm",
        help="remove an entry",
        description="Remove the latest version of NAME, version V of NAME@V, or every version of NAME with "
        "--all, of one robot. Versions are never reused.",
    )
    remove.add_argument("reference", type=motion_reference, metavar="NAME[@V]", help="the entry or name")
    _robot_option(remove)
    remove.add_argument("--all", action="store_true", help="remove every version of NAME")
    _library_option(remove)
    remove.set_defaults(func=command(_COMMANDS, "run_remove"))

    primitives = commands.add_parser(
        "add-primitives",
        help="plan the packaged motion primitives and store them",
        description="Plan every packaged primitive (walk, turns, steps, pose motions: scenarios/primitives/) "
        "and store each under its name, validated; a primitive already stored with the same scenario and "
        "settings is fetched, not planned again. Exit 0: done, 3: a primitive could not be planned (the "
        "others are stored), 2: bad input, a read-only library or no planner installed.",
    )
    primitives.add_argument(
        "--seed", type=_seed, default=None, help="the planner's seed (default: each primitive's, else 0)"
    )
    primitives.add_argument(
        "--robot",
        type=robot_id,
        metavar="ID",
        default=None,
        help="plan the primitives for this robot, scaled to it (default: the files' own, anymal_c)",
    )
    _library_option(primitives)
    primitives.set_defaults(func=command(_COMMANDS, "run_add_primitives"))


def _seed(text: str) -> int:
    """An argparse type: a non-negative integer seed (the planner checks its range)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer seed, got {text!r}")
    return value


def _robot_option(parser: argparse.ArgumentParser) -> None:
    """``--robot ID``: the robot whose entry a reference means (needed when several robots have the name)."""
    parser.add_argument(
        "--robot",
        type=robot_id,
        metavar="ID",
        help="the robot whose entry it is (default: the one robot that has the name)",
    )


def _library_option(parser: argparse.ArgumentParser, default: object = argparse.SUPPRESS) -> None:
    """``--library PATH``; on a subcommand its default is suppressed so it keeps a value given before it."""
    parser.add_argument(
        "--library",
        metavar="PATH",
        default=default,
        help="the library file (default: $CAIRN_LIBRARY, else $XDG_DATA_HOME/cairn/library.sqlite3, "
        "XDG_DATA_HOME defaulting to ~/.local/share)",
    )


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
