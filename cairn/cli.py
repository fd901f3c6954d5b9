"""The one ``cairn`` command line: finds every package's subcommands and runs one.

Each package contributes subcommands through the ``cairn.commands`` entry-point group: an entry is a
function ``register(subparsers)`` that adds parsers whose ``func`` attribute takes the parsed
arguments and returns the exit code. Packages never import each other for this.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
from importlib.metadata import entry_points

from cairn.errors import CairnError
from cairn.signals import STOP_SIGNALS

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
    # SIGINT and SIGTERM blocked before anything starts a thread (OpenBLAS starts its own at numpy's
    # import): a long-lived command (``takes_stop_signals``) takes them in its main thread only
    # (library.stop_signals), and a thread that did not block them could hand them to a solver's own
    # handler, which loses them. Every other command has them back at once; a caller in this process
    # has its mask back on return, whatever happened.
    unblocked = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        args = build_parser().parse_args(argv)
        if not getattr(args, "takes_stop_signals", False):
            signal.pthread_sigmask(signal.SIG_SETMASK, unblocked)
        return _run(args)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, unblocked)


def _run(args: argparse.Namespace) -> int:
    """Runs the parsed command: its exit code, errors and interrupts made exit codes."""
    # SIGTERM ends a command as Ctrl-C does: its cleanup runs (children stopped, files closed), exit 130.
    # The long-lived commands (serve, control) take both signals themselves and exit 0.
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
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
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
