"""Motion references and names: ``NAME`` or ``NAME@VERSION``, and robot ids given beside them.

Light on purpose (the standard library only): the command line checks references while it registers.
"""

from __future__ import annotations

import re

from library.errors import ReferenceFormatError

__all__ = ["MAX_VERSION", "NAME_PATTERN", "check_name", "check_robot", "format_reference", "parse_reference"]

NAME_PATTERN = re.compile(r"[A-Za-z0-9_.-]+")
"""What an entry name must match (in full); the same rule as a motion's ``name``."""

MAX_VERSION = 2**63 - 1
"""The largest version number (SQLite's 64-bit integers)."""
_VERSION = re.compile(r"[0-9]+")
_REFERENCE_FORM = f"NAME or NAME@VERSION, NAME matching {NAME_PATTERN.pattern} and VERSION a positive integer"


def check_name(name: object) -> str:
    """Checks a motion entry name.

    Args:
        name: The name.

    Returns:
        The name.

    Raises:
        ReferenceFormatError: When it is not a string matching ``[A-Za-z0-9_.-]+``.
    """
    if not isinstance(name, str):
        raise ReferenceFormatError(
            f"bad motion name {name!r}: got {type(name).__name__}, expected a string matching "
            f"{NAME_PATTERN.pattern}",
            reference=name,
        )
    if not NAME_PATTERN.fullmatch(name):
        what = "it is empty" if not name else "it has characters outside [A-Za-z0-9_.-]"
        raise ReferenceFormatError(
            f"bad motion name {name!r}: {what}; expected a name matching {NAME_PATTERN.pattern}",
            reference=name,
        )
    return name


def check_robot(robot: object) -> str:
    """Checks a robot id given beside a reference.

    Only its form: a library may hold motions of robots this cairn does not know (e.g. imported unchecked).

    Args:
        robot: The robot id, e.g. ``"go2"``.

    Returns:
        The robot id.

    Raises:
        ReferenceFormatError: When it is not a string matching ``[A-Za-z0-9_.-]+``.
    """
    if not isinstance(robot, str) or not NAME_PATTERN.fullmatch(robot):
        shown = robot[:64] if isinstance(robot, str) else type(robot).__name__
        raise ReferenceFormatError(
            f"bad robot id {shown!r}: expected a robot id matching {NAME_PATTERN.pattern}, e.g. anymal_c",
            reference=robot,
        )
    return robot


def parse_reference(reference: object) -> tuple[str, int | None]:
    """Splits a motion reference into its name and version.

    Args:
        reference: ``NAME`` (the latest version) or ``NAME@VERSION``, e.g. ``"stepping_stones@3"``.

    Returns:
        ``(name, version)``, the version ``None`` for a bare name.

    Raises:
        ReferenceFormatError: When the reference is not a string of that form, naming what is wrong.
    """

    def bad(what: str) -> ReferenceFormatError:
        return ReferenceFormatError(
            f"bad motion reference {reference!r}: {what}; expected {_REFERENCE_FORM}", reference=reference
        )

    if not isinstance(reference, str):
        raise bad(f"got {type(reference).__name__}")
    if not reference:
        raise bad("it is empty")
    name, at, version_text = reference.partition("@")
    if not name:
        raise bad("the name is empty")
    if not NAME_PATTERN.fullmatch(name):
        raise bad(f"the name {name!r} has characters outside [A-Za-z0-9_.-]")
    if not at:
        return name, None
    if not version_text:
        raise bad("the version after '@' is empty")
    if not _VERSION.fullmatch(version_text):
        raise bad(f"the version {version_text!r} is not a positive integer")
    version = int(version_text)
    if not 1 <= version <= MAX_VERSION:
        raise bad(f"the version {version_text} is out of range 1 to 2^63-1")
    return name, version


def format_reference(name: str, version: int | None = None) -> str:
    """The reference text of a name and version: ``name@version``, or the bare name.

    Args:
        name: The entry name.
        version: The version, or ``None`` for the latest.

    Returns:
        The reference.
    """
    return name if version is None else f"{name}@{version}"
