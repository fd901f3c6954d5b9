"""Bounded TOML parsing, and strict, typed access to one table of a parsed document.

:func:`parse_toml` parses a scenario or suite document within the limits of :mod:`scenarios.limits`: at
most :data:`~scenarios.limits.MAX_SCENARIO_BYTES` of text, nesting at most
:data:`~scenarios.limits.MAX_NESTING_DEPTH` deep and 64-bit integers, each violation a
:class:`~scenarios.errors.ScenarioError` naming the file and the line or key.

A :class:`TomlTable` hands out its values one key at a time, checking each one's type, and
:meth:`TomlTable.finish` then rejects every key nobody asked for, so that a misspelt key is an error rather
than silently ignored.
"""

from __future__ import annotations

import math
import sys
import tomllib
from typing import Any

from scenarios.errors import ScenarioError
from scenarios.limits import (
    MAX_NESTING_DEPTH,
    MAX_SCENARIO_BYTES,
    describe_integer,
    is_int64,
    long_dotted_key,
    long_integer,
    nesting_violation,
    short_repr,
    toml_key_at_line,
    toml_skeleton,
)

_MISSING = object()
_INT64_EXPECTED = "an integer in [-2**63, 2**63 - 1] (TOML integers are 64-bit)"


def parse_toml(text: str, source: str, invalid: str = "invalid TOML") -> dict[str, Any]:
    """Parses a TOML document within the input limits.

    Before ``tomllib`` runs, the text's size, its brackets' nesting and its dotted keys' lengths are checked
    on a skeleton of the text, so that the parser never recurses deeply nor takes long; afterwards every
    integer must fit in 64 bits and no table may nest deeper than the limit.

    Args:
        text: The TOML text.
        source: Where the text came from, for errors.
        invalid: How the error message of a syntax error begins.

    Returns:
        The parsed document.

    Raises:
        ScenarioError: For a text over :data:`~scenarios.limits.MAX_SCENARIO_BYTES` bytes, nested deeper
            than :data:`~scenarios.limits.MAX_NESTING_DEPTH`, invalid TOML, or an integer beyond 64 bits,
            naming the line or the dotted key.
    """
    _check_size(text, source)
    skeleton = toml_skeleton(text)
    line = nesting_violation(skeleton)
    if line is not None:
        raise ScenarioError(
            f"line {line}: arrays or inline tables nested more than {MAX_NESTING_DEPTH} deep",
            source=source,
            expected=f"at most {MAX_NESTING_DEPTH} levels of nesting",
        )
    line = long_dotted_key(skeleton)
    if line is not None:
        raise ScenarioError(
            f"line {line}: a dotted key of more than {MAX_NESTING_DEPTH} parts",
            source=source,
            expected=f"keys of at most {MAX_NESTING_DEPTH} parts",
        )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"{invalid}: {error}", source=source, expected="a TOML document") from error
    except RecursionError as error:  # the nesting check above keeps the parser from recursing this deep
        raise ScenarioError(
            f"{invalid}: nested too deeply to parse",
            source=source,
            expected=f"at most {MAX_NESTING_DEPTH} levels of nesting",
        ) from error
    except ValueError as error:  # int() refused a literal of more digits than Python converts
        raise _long_integer_error(skeleton, source, invalid) from error
    _check_values(data, source)
    return data


def _check_size(text: str, source: str) -> None:
    too_long = ScenarioError(
        f"the text is more than {MAX_SCENARIO_BYTES} bytes",
        source=source,
        expected=f"at most {MAX_SCENARIO_BYTES} bytes (1 MB) of UTF-8 text",
    )
    if len(text) > MAX_SCENARIO_BYTES:
        raise too_long
    try:
        size = len(text.encode("utf-8"))
    except UnicodeEncodeError as error:  # a lone surrogate, from a caller that did not decode UTF-8
        raise ScenarioError(
            f"character {error.start} is not text ({error.reason})", source=source, expected="UTF-8 text"
        ) from error
    if size > MAX_SCENARIO_BYTES:
        raise too_long


def _long_integer_error(skeleton: str, source: str, invalid: str) -> ScenarioError:
    limit = sys.get_int_max_str_digits()
    found = long_integer(skeleton, limit) if limit else None
    if found is None:
        return ScenarioError(
            f"{invalid}: a number too long to convert", source=source, expected=_INT64_EXPECTED
        )
    line, digits = found
    return ScenarioError(
        f"line {line}: got an integer of {digits} digits",
        source=source,
        key=toml_key_at_line(skeleton, line),
        expected=_INT64_EXPECTED,
    )


def _check_values(data: dict[str, Any], source: str) -> None:
    """Rejects integers beyond 64 bits and arrays and tables nested too deep, in document order.

    Dotted keys and table headers nest tables without brackets, which the lexical check does not see.
    """
    stack: list[tuple[Any, str, int]] = [(data, "", 0)]
    while stack:
        value, key, depth = stack.pop()
        if isinstance(value, dict | list) and depth > MAX_NESTING_DEPTH:
            raise ScenarioError(
                f"arrays and tables nested more than {MAX_NESTING_DEPTH} deep",
                source=source,
                key=key,
                expected=f"at most {MAX_NESTING_DEPTH} levels of nesting",
            )
        if isinstance(value, dict):
            items = [(item, f"{key}.{name}" if key else name, depth + 1) for name, item in value.items()]
            stack.extend(reversed(items))
        elif isinstance(value, list):
            stack.extend(reversed([(item, f"{key}[{i}]", depth + 1) for i, item in enumerate(value)]))
        elif isinstance(value, int) and not isinstance(value, bool) and not is_int64(value):
            raise ScenarioError(
                f"got {describe_integer(value)}", source=source, key=key, expected=_INT64_EXPECTED
            )


class TomlTable:
    """A TOML table being read.

    Attributes:
        source: The file the table came from, for errors.
        key: The table's dotted key (``""`` for the document, ``"terrain.boxes[2]"`` for an array element).
    """

    def __init__(self, data: Any, source: str, key: str) -> None:
        """Wraps a parsed table.

        Args:
            data: The value at ``key``; must be a ``dict``.
            source: The file, for errors.
            key: The dotted key of ``data``.

        Raises:
            ScenarioError: When ``data`` is not a table.
        """
        self.source = source
        self.key = key
        if not isinstance(data, dict):
            raise self.error(key, f"got {_toml_type(data)}", "a table")
        self._data: dict[str, Any] = data
        self._taken: set[str] = set()

    def path(self, name: str) -> str:
        """The dotted key of one of the table's keys.

        Args:
            name: The key in this table.

        Returns:
            ``"<table key>.<name>"``, or ``name`` in the document's root.
        """
        return f"{self.key}.{name}" if self.key else name

    def error(self, key: str | None, message: str, expected: str | None = None) -> ScenarioError:
        """Makes an error about a key of this document.

        Args:
            key: The full dotted key, or ``None``.
            message: What is wrong.
            expected: What was expected, or ``None``.

        Returns:
            The error (to raise).
        """
        return ScenarioError(message, source=self.source, key=key, expected=expected)

    def has(self, name: str) -> bool:
        """Tells whether the table has a key.

        Args:
            name: The key.

        Returns:
            True when present.
        """
        return name in self._data

    def raw(self, name: str, *, required: bool = True, default: Any = None) -> Any:
        """Takes a key's value without a type check.

        Args:
            name: The key.
            required: Whether a missing key is an error.
            default: The value of a missing, optional key.

        Returns:
            The value, or ``default``.

        Raises:
            ScenarioError: When a required key is missing.
        """
        self._taken.add(name)
        value = self._data.get(name, _MISSING)
        if value is _MISSING:
            if required:
                raise self.error(self.path(name), "missing required key")
            return default
        return value

    def number(self, name: str, *, required: bool = True, default: float | None = None) -> float | None:
        """Takes a finite number (an integer is accepted; a boolean is not).

        Args:
            name: The key.
            required: Whether a missing key is an error.
            default: The value of a missing, optional key.

        Returns:
            The value as a float, or ``default``.

        Raises:
            ScenarioError: When missing (and required), not a number, or not finite.
        """
        value = self.raw(name, required=required, default=_MISSING)
        if value is _MISSING:
            return default
        return self._check_number(value, self.path(name), "a finite number")

    def integer(self, name: str, *, required: bool = True, default: int | None = None) -> int | None:
        """Takes an integer (a boolean is not one).

        Args:
            name: The key.
            required: Whether a missing key is an error.
            default: The value of a missing, optional key.

        Returns:
            The value, or ``default``.

        Raises:
            ScenarioError: When missing (and required) or not an integer.
        """
        value = self.raw(name, required=required, default=_MISSING)
        if value is _MISSING:
            return default
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(self.path(name), f"got {_toml_type(value)}", "an integer")
        return value

    def boolean(self, name: str, *, required: bool = True, default: bool | None = None) -> bool | None:
        """Takes a boolean.

        Args:
            name: The key.
            required: Whether a missing key is an error.
            default: The value of a missing, optional key.

        Returns:
            The value, or ``default``.

        Raises:
            ScenarioError: When missing (and required) or not a boolean.
        """
        value = self.raw(name, required=required, default=_MISSING)
        if value is _MISSING:
            return default
        if not isinstance(value, bool):
            raise self.error(self.path(name), f"got {_toml_type(value)}", "a boolean (true or false)")
        return value

    def string(self, name: str, *, required: bool = True, default: str | None = None) -> str | None:
        """Takes a string.

        Args:
            name: The key.
            required: Whether a missing key is an error.
            default: The value of a missing, optional key.

        Returns:
            The value, or ``default``.

        Raises:
            ScenarioError: When missing (and required) or not a string.
        """
        value = self.raw(name, required=required, default=_MISSING)
        if value is _MISSING:
            return default
        if not isinstance(value, str):
            raise self.error(self.path(name), f"got {_toml_type(value)}", "a string")
        return value

    def vector(
        self, name: str, length: int, *, required: bool = True, default: tuple[float, ...] | None = None
    ) -> tuple[float, ...] | None:
        """Takes an array of finite numbers of a given length.

        Args:
            name: The key.
            length: The required number of elements.
            required: Whether a missing key is an error.
            default: The value of a missing, optional key.

        Returns:
            The elements as floats, or ``default``.

        Raises:
            ScenarioError: When missing (and required), not an array, of another length, or an element is not
                a finite number.
        """
        value = self.raw(name, required=required, default=_MISSING)
        if value is _MISSING:
            return default
        key = self.path(name)
        expected = f"an array of {length} numbers"
        if not isinstance(value, list):
            raise self.error(key, f"got {_toml_type(value)}", expected)
        if len(value) != length:
            raise self.error(key, f"got an array of {len(value)} elements", expected)
        return tuple(self._check_number(v, f"{key}[{i}]", "a finite number") for i, v in enumerate(value))

    def table(self, name: str, *, required: bool = True) -> TomlTable | None:
        """Takes a sub-table.

        Args:
            name: The key.
            required: Whether a missing key is an error.

        Returns:
            The sub-table, or ``None`` when missing and optional.

        Raises:
            ScenarioError: When missing (and required) or not a table.
        """
        value = self.raw(name, required=required, default=_MISSING)
        if value is _MISSING:
            return None
        return TomlTable(value, self.source, self.path(name))

    def tables(self, name: str) -> list[TomlTable]:
        """Takes an optional array of tables (``[[name]]``).

        Args:
            name: The key.

        Returns:
            The tables, ``[]`` when the key is missing.

        Raises:
            ScenarioError: When the value is not an array of tables.
        """
        value = self.raw(name, required=False, default=[])
        key = self.path(name)
        if not isinstance(value, list):
            raise self.error(key, f"got {_toml_type(value)}", f"an array of tables ([[{key}]])")
        return [TomlTable(item, self.source, f"{key}[{i}]") for i, item in enumerate(value)]

    def items(self) -> list[tuple[str, Any]]:
        """Takes every key of the table.

        Returns:
            The ``(key, value)`` pairs in document order.
        """
        self._taken.update(self._data)
        return list(self._data.items())

    def finish(self) -> None:
        """Rejects the keys nobody took.

        Raises:
            ScenarioError: Naming the first unknown key and the known ones.
        """
        unknown = [name for name in self._data if name not in self._taken]
        if unknown:
            known = ", ".join(sorted(self._taken)) or "none"
            raise self.error(self.path(unknown[0]), "unknown key", f"one of: {known}")

    def _check_number(self, value: Any, key: str, expected: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"got {_toml_type(value)}", expected)
        try:
            result = float(value)
        except OverflowError:  # an integer beyond the float range (parse_toml keeps them within 64 bits)
            raise self.error(key, f"got {describe_integer(value)}", expected) from None
        if not math.isfinite(result):
            raise self.error(key, f"got {value!r}", expected)
        return result


def _toml_type(value: Any) -> str:
    """Names a parsed TOML value's type the way the TOML specification does."""
    names = {
        bool: "a boolean",
        int: "an integer",
        float: "a float",
        str: "a string",
        list: "an array",
        dict: "a table",
    }
    for cls, label in names.items():
        if isinstance(value, cls):
            shown = short_repr(value, 41)
            return label if cls in (list, dict) or len(shown) > 40 else f"{label} ({shown})"
    return f"a {type(value).__name__}"
