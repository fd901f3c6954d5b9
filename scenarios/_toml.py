"""Bounded TOML parsing: the input limits applied before and while a scenario or suite document is parsed.

:func:`parse_toml` parses a scenario or suite document within the limits of :mod:`scenarios.limits`: at
most :data:`~scenarios.limits.MAX_SCENARIO_BYTES` of text, nesting at most
:data:`~scenarios.limits.MAX_NESTING_DEPTH` deep and 64-bit integers, each violation a
:class:`~scenarios.errors.ScenarioError` naming the file and the line or key.

The parsed document's schema (types, required and unknown keys) is checked afterwards, by the pydantic models
of :mod:`scenarios.reader` and :mod:`scenarios.profiles` (:mod:`scenarios._schema`).
"""

from __future__ import annotations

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
    toml_key_at_line,
    toml_skeleton,
)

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
