"""Argument types shared by the packages' subcommands (``type=`` functions of argparse), and lazy commands."""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from pathlib import Path

from cairn.errors import CairnError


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


def motion_name(text: str) -> str:
    """An argparse type: a motion entry name, ``[A-Za-z0-9_.-]+`` (:func:`library.references.check_name`)."""
    from library.references import check_name

    try:
        return check_name(text)
    except CairnError as error:
        raise argparse.ArgumentTypeError(str(error)) from error


def motion_reference(text: str) -> str:
    """An argparse type: a motion reference, ``NAME`` or ``NAME@VERSION`` (checked, returned as given)."""
    from library.references import parse_reference

    try:
        parse_reference(text)
    except CairnError as error:
        raise argparse.ArgumentTypeError(str(error)) from error
    return text


def command(module: str, function: str) -> Callable[[argparse.Namespace], int]:
    """A subcommand's ``func`` that imports ``module`` when the command runs, not when it registers.

    Registering every subcommand then costs only argparse: ``cairn --help`` and ``cairn CMD --help`` never
    import CasADi, Pinocchio, OMPL, MuJoCo or zenoh (``tests/test_cli_imports.py``).
    """

    def run(args: argparse.Namespace) -> int:
        return getattr(importlib.import_module(module), function)(args)

    run.__qualname__ = run.__name__ = function
    return run
