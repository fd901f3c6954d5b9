"""Field checks shared by the value classes' ``__post_init__`` methods.

Each check returns the normalised value (a ``float``, an ``int`` or a tuple of floats) or raises
:class:`~scenarios.errors.FieldError` naming the field. A ``bool`` is never accepted as a number, although
Python makes it an ``int``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from numbers import Integral, Real
from typing import Any

import numpy as np

from scenarios.errors import FieldError


def is_number(value: Any) -> bool:
    """Tells whether a value is a real number (an ``int`` or ``float``, numpy included) and not a bool.

    Args:
        value: Any value.

    Returns:
        True for a real, non-bool number.
    """
    return isinstance(value, Real) and not isinstance(value, bool | np.bool_)


def number(
    value: Any,
    key: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    positive: bool = False,
) -> float:
    """Checks a finite number, optionally within bounds.

    Args:
        value: The value to check.
        key: The field's name, for the error.
        minimum: The smallest allowed value (inclusive), or ``None``.
        maximum: The largest allowed value (inclusive), or ``None``.
        positive: Whether the value must be strictly greater than zero.

    Returns:
        The value as a ``float``.

    Raises:
        FieldError: When the value is not a finite number or out of bounds.
    """
    expected = _number_expectation(minimum, maximum, positive)
    if not is_number(value):
        raise FieldError(f"got {_describe(value)}", key=key, expected=expected)
    result = float(value)
    if not math.isfinite(result):
        raise FieldError(f"got {result!r}", key=key, expected=expected)
    if (
        (positive and result <= 0.0)
        or (minimum is not None and result < minimum)
        or (maximum is not None and result > maximum)
    ):
        raise FieldError(f"got {result!r}", key=key, expected=expected)
    return result


def integer(value: Any, key: str, *, minimum: int | None = None) -> int:
    """Checks an integer (not a bool), optionally bounded below.

    Args:
        value: The value to check.
        key: The field's name, for the error.
        minimum: The smallest allowed value (inclusive), or ``None``.

    Returns:
        The value as an ``int``.

    Raises:
        FieldError: When the value is not an integer or below ``minimum``.
    """
    expected = "an integer" + (f" >= {minimum}" if minimum is not None else "")
    if not isinstance(value, Integral) or isinstance(value, bool | np.bool_):
        raise FieldError(f"got {_describe(value)}", key=key, expected=expected)
    if minimum is not None and int(value) < minimum:
        raise FieldError(f"got {int(value)}", key=key, expected=expected)
    return int(value)


def vector(value: Any, key: str, length: int, *, positive: bool = False) -> tuple[float, ...]:
    """Checks a sequence of finite numbers of a given length.

    Args:
        value: The value to check: a list, tuple or 1-D numpy array.
        key: The field's name, for the error.
        length: The required number of elements.
        positive: Whether every element must be strictly greater than zero.

    Returns:
        The elements as a tuple of floats.

    Raises:
        FieldError: When the value is not a sequence of ``length`` finite (positive) numbers.
    """
    kind = "positive numbers" if positive else "numbers"
    expected = f"an array of {length} {kind}"
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise FieldError(f"got {_describe(value)}", key=key, expected=expected)
    if len(value) != length:
        raise FieldError(f"got {len(value)} elements", key=key, expected=expected)
    return tuple(number(element, f"{key}[{i}]", positive=positive) for i, element in enumerate(value))


def boolean(value: Any, key: str) -> bool:
    """Checks a boolean.

    Args:
        value: The value to check.
        key: The field's name, for the error.

    Returns:
        The value as a ``bool``.

    Raises:
        FieldError: When the value is not a bool.
    """
    if not isinstance(value, bool | np.bool_):
        raise FieldError(f"got {_describe(value)}", key=key, expected="a boolean")
    return bool(value)


def string(value: Any, key: str) -> str:
    """Checks a string.

    Args:
        value: The value to check.
        key: The field's name, for the error.

    Returns:
        The string.

    Raises:
        FieldError: When the value is not a string.
    """
    if not isinstance(value, str):
        raise FieldError(f"got {_describe(value)}", key=key, expected="a string")
    return value


def _number_expectation(minimum: float | None, maximum: float | None, positive: bool) -> str:
    parts = ["a finite number"]
    if positive:
        parts.append("> 0")
    if minimum is not None and maximum is not None:
        parts.append(f"in [{minimum:g}, {maximum:g}]")
    elif minimum is not None:
        parts.append(f">= {minimum:g}")
    elif maximum is not None:
        parts.append(f"<= {maximum:g}")
    return " ".join(parts)


def _describe(value: Any) -> str:
    """A short description of a wrong value for an error message: its type and, if short, its value."""
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{type(value).__name__} {text}"
