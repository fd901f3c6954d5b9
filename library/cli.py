"""The library's subcommands of the ``cairn`` command line (``validate``, ``library``, ``serve``)."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds the library's subcommands (``validate``, ``library``, ``serve``) to the ``cairn`` command line.

    Args:
        subparsers: The ``cairn`` parser's subparsers.
    """
    from library import library_cli, serve_cli, validate_cli

    validate_cli.register(subparsers)
    library_cli.register(subparsers)
    serve_cli.register(subparsers)
