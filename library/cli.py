"""The one ``cairn`` command line, and the library's own subcommands.

Each package contributes subcommands through the ``cairn.commands`` entry-point group: an entry is a
function ``register(subparsers)`` that adds parsers whose ``func`` attribute takes the parsed
arguments and returns the exit code. Packages never import each other for this.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path

from scenarios.errors import CairnError

EXIT_OK = 0
EXIT_INVALID = 1
EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors exit with code 2 and a one-line message."""

    def error(self, message: str) -> None:
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """Builds the ``cairn`` parser with every installed package's subcommands.

    Returns:
        The parser; each subcommand's namespace has a ``func`` returning an exit code.
    """
    parser = _Parser(prog="cairn", description="Plan, store and execute legged-robot motions.")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    subparsers.required = True
    for entry in sorted(entry_points(group="cairn.commands"), key=lambda e: e.name):
        entry.load()(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Runs the ``cairn`` command line.

    Args:
        argv: The arguments without the program name; ``sys.argv[1:]`` when ``None``.

    Returns:
        The process exit code.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except CairnError as error:
        print(f"cairn {args.command}: error: {error}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        print(f"cairn {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of stdout went away (``cairn library list | head``): nothing more to say to it.
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - replaces the closed pipe until exit
        return 0


def existing_file(text: str) -> Path:
    """An argparse type: a path that must name an existing file.

    Args:
        text: The argument as typed.

    Returns:
        The path.

    Raises:
        argparse.ArgumentTypeError: When no such file exists.
    """
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"no such file: {text}")
    return path


def output_file(suffix: str):
    """An argparse type: a file name ending in ``suffix`` (e.g. ``.json``) in an existing folder.

    Args:
        suffix: The required suffix, lower case with its dot.

    Returns:
        The type function, returning a ``Path``.
    """

    def parse(text: str) -> Path:
        path = Path(text)
        if path.suffix.lower() != suffix:
            raise argparse.ArgumentTypeError(f"expected a {suffix} file name, got {text!r}")
        if not path.parent.resolve().is_dir():
            raise argparse.ArgumentTypeError(f"the folder of {text!r} does not exist")
        return path

    return parse


def endpoint(text: str) -> str:
    """An argparse type: a zenoh endpoint such as ``tcp/127.0.0.1:7447``."""
    from library.service import check_endpoint

    try:
        return check_endpoint(text)
    except CairnError as error:
        raise argparse.ArgumentTypeError(str(error)) from error


def positive_seconds(text: str) -> float:
    """An argparse type: a positive, finite number of seconds."""
    try:
        value = float(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}") from error
    if not 0.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds the library's subcommands (``validate``, ``library``, ``serve``) to the ``cairn`` command line.

    Args:
        subparsers: The ``cairn`` parser's subparsers.
    """
    from library import library_cli, serve_cli, validate_cli

    validate_cli.register(subparsers)
    library_cli.register(subparsers)
    serve_cli.register(subparsers)


if __name__ == "__main__":
    sys.exit(main())
