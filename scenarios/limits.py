"""Bounds on what an input file may hold, and the cheap lexical checks that enforce them before a parser runs.

The scenario limits (the user-facing list is the module docstring of :mod:`scenarios.reader`; README
"Limits" and ``docs/formats.md`` repeat it) keep the work one scenario can cause bounded: the planner's
sampling bounds, collision checks and the simulator all grow with the terrain's extent and box count.

The lexical checks run on a *skeleton* of the text: the text with its strings and comments blanked out
(newlines kept, so that line numbers still hold). They find what would make a parser recurse or work
without bound before it runs: brackets nested deeper than :data:`MAX_NESTING_DEPTH` (``tomllib`` and
``json`` recurse once per level) and TOML dotted keys of more parts than that (``tomllib``'s time grows
faster than the square of their length: 30 s for 40 000 parts). :func:`long_integer` finds, after a parser
refused one, an integer literal too long for Python's ``int`` (more than ``sys.get_int_max_str_digits()``
digits) so that the error can say where.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

MAX_SCENARIO_BYTES = 1_000_000
"""The largest scenario file (its UTF-8 text) [bytes]; the plan service's payload limit is the same."""

MAX_NESTING_DEPTH = 64
"""The deepest nesting of arrays and tables (inline or dotted) in a scenario, suite or motion document."""

MAX_BOXES = 2000
"""The most boxes a scenario's terrain may hold."""

MAX_COORDINATE_M = 1000.0
"""The largest absolute world coordinate of a box centre, a start or goal position or the ground [m]."""

MAX_BOX_SIZE_M = 100.0
"""The largest edge length of a box [m]."""

MAX_DISTURBANCES = 100
"""The most disturbances of one scenario (and of one profile of a disturbance suite)."""

MAX_PROFILES = 1000
"""The most profiles of one disturbance suite."""

MAX_CHOICES = 100
"""The most values of one ``{ choice = [...] }`` draw of a disturbance suite."""

INT64_MIN = -(2**63)
"""The smallest TOML integer (TOML integers are 64-bit signed)."""

INT64_MAX = 2**63 - 1
"""The largest TOML integer."""

_SHORT_DIGITS = 4000  # integers with fewer bits than this many digits are shown exactly
_CHUNK = 1 << 22  # bytes of skeleton counted at once by nesting_violation

# TOML strings (multi-line basic and literal first: they start like the single-line ones) and comments.
_TOML_SKIPPED = re.compile(
    r'"""[^"\\]*(?:(?:\\[\s\S]|"(?!""))[^"\\]*)*"{3,5}'
    r"|'''[\s\S]*?'{3,5}"
    r'|"[^"\\\n]*(?:\\.[^"\\\n]*)*"'
    r"|'[^'\n]*'"
    r"|#[^\n]*"
)
_JSON_SKIPPED = re.compile(r'"[^"\\]*(?:\\[\s\S][^"\\]*)*"')
_BLANK = "\x00"  # what a single-line string becomes in a skeleton: no key, number or bracket character
# A dotted key of more than MAX_NESTING_DEPTH parts (a quoted part is _BLANK); possessive and anchored at the
# start of a part, so the search is linear in the text's length.
_LONG_DOTTED_KEY = re.compile(rf"(?<![\w\x00-])(?:(?:[\w-]++|\x00)[ \t]*+\.[ \t]*+){{{MAX_NESTING_DEPTH},}}")
_LONG_INTEGER = re.compile(r"(?<![\w.+-])[+-]?[0-9][0-9_]*+(?![\w.])")
_TOML_ASSIGNMENT = re.compile(r"^\s*([\w.\x00-]+?)\s*=")
_TOML_HEADER = re.compile(r"^\s*(\[\[?)\s*([\w.\s-]+?)\s*\]")

_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")
_DELTAS = np.zeros(256, dtype=np.int8)
_DELTAS[[ord("["), ord("{")]] = 1
_DELTAS[[ord("]"), ord("}")]] = -1


def toml_skeleton(text: str) -> str:
    """A TOML text with its strings and comments blanked out.

    Args:
        text: The TOML text.

    Returns:
        The text with every single-line string replaced by one NUL character, every multi-line string by
        its newlines, and every comment removed: line numbers are kept, column numbers are not.
    """
    return _TOML_SKIPPED.sub(_blank, text)


def json_skeleton(text: str) -> str:
    """A JSON text with its strings blanked out (as :func:`toml_skeleton`).

    Args:
        text: The JSON text.

    Returns:
        The text with every string replaced by one NUL character (or by the newlines it held).
    """
    return _JSON_SKIPPED.sub(_blank, text)


def nesting_violation(skeleton: str, limit: int = MAX_NESTING_DEPTH) -> int | None:
    """The line where brackets (``[`` and ``{``) first nest deeper than a limit.

    Counts with numpy over the brackets alone, so that a large motion file is checked in a small fraction of
    its parse time; only a text that nests too deep is scanned again, in chunks, for the line.

    Args:
        skeleton: A skeleton from :func:`toml_skeleton` or :func:`json_skeleton`.
        limit: The deepest allowed nesting.

    Returns:
        The 1-based line, or ``None`` when the nesting stays within the limit.
    """
    data = skeleton.encode("utf-8", "replace")
    brackets = np.frombuffer(data.translate(None, _NOT_BRACKETS), dtype=np.uint8)
    if not brackets.size or np.cumsum(_DELTAS[brackets], dtype=np.int64).max() <= limit:
        return None
    depth = 0
    for begin in range(0, len(data), _CHUNK):
        chunk = np.frombuffer(data, dtype=np.uint8, count=min(_CHUNK, len(data) - begin), offset=begin)
        levels = depth + np.cumsum(_DELTAS[chunk], dtype=np.int64)
        too_deep = np.flatnonzero(levels > limit)
        if too_deep.size:
            return data.count(b"\n", 0, begin + int(too_deep[0])) + 1
        depth = int(levels[-1])
    return None  # pragma: no cover - the first pass found a level over the limit


def long_dotted_key(skeleton: str) -> int | None:
    """The line of the first TOML dotted key (or table header) of more than :data:`MAX_NESTING_DEPTH` parts.

    Args:
        skeleton: A skeleton from :func:`toml_skeleton`.

    Returns:
        The 1-based line, or ``None``.
    """
    match = _LONG_DOTTED_KEY.search(skeleton)
    return None if match is None else skeleton.count("\n", 0, match.start()) + 1


def long_integer(skeleton: str, digits: int) -> tuple[int, int] | None:
    """The first integer literal of more than ``digits`` digits.

    Digits of a float (its fraction or exponent, or a mantissa followed by ``.`` or ``e``) do not count:
    Python parses floats of any length.

    Args:
        skeleton: A skeleton from :func:`toml_skeleton` or :func:`json_skeleton`.
        digits: The most digits allowed.

    Returns:
        ``(line, number of digits)`` of the first longer literal (1-based line), or ``None``.
    """
    for match in _LONG_INTEGER.finditer(skeleton):
        literal = match.group()
        count = sum(character.isdigit() for character in literal) if len(literal) > digits else 0
        if count > digits:
            return skeleton.count("\n", 0, match.start()) + 1, count
    return None


def toml_key_at_line(skeleton: str, line: int) -> str | None:
    """The dotted key a TOML value on a line most likely belongs to, for an error message.

    Takes the nearest assignment at or above the line and the nearest table header above that (with the
    index of an array of tables), e.g. ``terrain.boxes[3].center``. Quoted keys are not recovered.

    Args:
        skeleton: A skeleton from :func:`toml_skeleton`.
        line: The 1-based line of the value.

    Returns:
        The dotted key, or ``None`` when no bare key is found.
    """
    lines = skeleton.split("\n")[:line]
    key = None
    for index in range(len(lines) - 1, -1, -1):
        match = _TOML_ASSIGNMENT.match(lines[index])
        if match is not None:
            key, lines = match.group(1), lines[:index]
            break
    if key is None or _BLANK in key:
        return None
    for index in range(len(lines) - 1, -1, -1):
        header = _TOML_HEADER.match(lines[index])
        if header is not None:
            return f"{_indexed_table(lines[: index + 1])}.{key}"
    return key


def _indexed_table(lines: list[str]) -> str:
    """The dotted key of the table the last of these lines heads, with the indices of arrays of tables."""
    counts: dict[str, int] = {}
    table = ""
    for text in lines:
        header = _TOML_HEADER.match(text)
        if header is None:
            continue
        table = re.sub(r"\s+", "", header.group(2))
        if header.group(1) == "[[":
            counts[table] = counts.get(table, 0) + 1
            for inner in [name for name in counts if name.startswith(table + ".")]:
                del counts[inner]
    parts = table.split(".")
    shown = []
    for i, part in enumerate(parts):
        prefix = ".".join(parts[: i + 1])
        shown.append(f"{part}[{counts[prefix] - 1}]" if prefix in counts else part)
    return ".".join(shown)


def read_at_most(path: Path, limit: int) -> bytes | None:
    """Reads a file, reading no more than one byte over a limit (a device or a pipe included).

    Args:
        path: The file.
        limit: The most bytes allowed.

    Returns:
        The file's bytes, or ``None`` when it holds more than ``limit`` bytes.

    Raises:
        OSError: When the file cannot be read.
    """
    with path.open("rb") as file:
        data = file.read(limit + 1)
    return None if len(data) > limit else data


def describe_integer(value: int) -> str:
    """A short description of an integer that may be too long to print.

    Args:
        value: The integer.

    Returns:
        ``"integer 12"``, or ``"an integer of 400 digits"`` for a long one (never converting an integer
        longer than Python allows to text).
    """
    if abs(value) < 10**20:
        return f"integer {value}"
    shown = min(sys.get_int_max_str_digits() or _SHORT_DIGITS, _SHORT_DIGITS) - 1
    if value.bit_length() <= shown * math.log2(10):
        return f"an integer of {len(str(abs(value)))} digits"
    return f"an integer of more than {shown} digits"


def short_repr(value: Any, width: int = 40) -> str:
    """A value's ``repr`` cut to a width, safe for integers of any length.

    Args:
        value: Any value.
        width: The most characters.

    Returns:
        The text.
    """
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**20:
        return describe_integer(value)
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def is_int64(value: Any) -> bool:
    """Tells whether a value is an integer a TOML document may hold (64-bit signed).

    Args:
        value: Any value.

    Returns:
        True for an ``int`` (not a bool) in [-2**63, 2**63 - 1].
    """
    return isinstance(value, int) and not isinstance(value, bool) and INT64_MIN <= value <= INT64_MAX


def _blank(match: re.Match[str]) -> str:
    newlines = match.group().count("\n")
    return "\n" * newlines if newlines else _BLANK
