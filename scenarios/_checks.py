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
from scenarios.limits import describe_integer, short_repr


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
    unit: str = "",
) -> float:
    """Checks a finite number, optionally within bounds.

    Args:
        value: The value to check.
        key: The field's name, for the error.
        minimum: The smallest allowed value (inclusive), or ``None``.
        maximum: The largest allowed value (inclusive), or ``None``.
        positive: Whether the value must be strictly greater than zero.
        unit: The unit shown after the bounds in the error, e.g. ``"m"``; empty for none.

    Returns:
        The value as a ``float``.

    Raises:
        FieldError: When the value is not a finite number or out of bounds.
    """
    expected = _number_expectation(minimum, maximum, positive, unit)
    if not is_number(value):
        raise FieldError(f"got {_describe(value)}", key=key, expected=expected)
    try:
        result = float(value)
    except OverflowError:  # an integer beyond the float range
        raise FieldError(f"got {_describe(value)}", key=key, expected=expected) from None
    if not math.isfinite(result):
        raise FieldError(f"got {result!r}", key=key, expected=expected)
    if (
        (positive and result <= 0.0)
        or (minimum is not None and result < minimum)
        or (maximum is not None and result > maximum)
    ):
        raise FieldError(f"got {result!r}", key=key, expected=expected)
    return result


def integer(value: Any, key: str, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """Checks an integer (not a bool), optionally bounded.

    Args:
        value: The value to check.
        key: The field's name, for the error.
        minimum: The smallest allowed value (inclusive), or ``None``.
        maximum: The largest allowed value (inclusive), or ``None``.

    Returns:
        The value as an ``int``.

    Raises:
        FieldError: When the value is not an integer or out of bounds.
    """
    if minimum is not None and maximum is not None:
        expected = f"an integer in [{minimum}, {maximum}]"
    else:
        expected = "an integer" + (f" >= {minimum}" if minimum is not None else "")
        expected += f" <= {maximum}" if maximum is not None else ""
    if not isinstance(value, Integral) or isinstance(value, bool | np.bool_):
        raise FieldError(f"got {_describe(value)}", key=key, expected=expected)
    result = int(value)
    if (minimum is not None and result < minimum) or (maximum is not None and result > maximum):
        raise FieldError(f"got {describe_integer(result)}", key=key, expected=expected)
    return result


def vector(
    value: Any,
    key: str,
    length: int,
    *,
    positive: bool = False,
    minimum: float | None = None,
    maximum: float | None = None,
    unit: str = "",
) -> tuple[float, ...]:
    """Checks a sequence of finite numbers of a given length, each optionally within bounds.

    Args:
        value: The value to check: a list, tuple or 1-D numpy array.
        key: The field's name, for the error.
        length: The required number of elements.
        positive: Whether every element must be strictly greater than zero.
        minimum: The smallest allowed element (inclusive), or ``None``.
        maximum: The largest allowed element (inclusive), or ``None``.
        unit: The elements' unit, for the error.

    Returns:
        The elements as a tuple of floats.

    Raises:
        FieldError: When the value is not a sequence of ``length`` finite numbers within the bounds.
    """
    kind = "positive numbers" if positive else "numbers"
    expected = f"an array of {length} {kind}"
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise FieldError(f"got {_describe(value)}", key=key, expected=expected)
    if len(value) != length:
        raise FieldError(f"got {len(value)} elements", key=key, expected=expected)
    return tuple(
        number(element, f"{key}[{i}]", positive=positive, minimum=minimum, maximum=maximum, unit=unit)
        for i, element in enumerate(value)
    )


def angle(value: Any, key: str) -> float:
    """Checks a finite angle and normalises it into (-pi, pi].

    An angle in (-pi, pi] is returned unchanged (bit for bit); any other finite angle is replaced by the one
    in (-pi, pi] of the same direction, which keeps its meaning as an angle.

    Args:
        value: The angle [rad].
        key: The field's name, for the error.

    Returns:
        The angle in (-pi, pi] [rad].

    Raises:
        FieldError: When the value is not a finite number.
    """
    result = number(value, key, unit="rad")
    if -math.pi < result <= math.pi:
        return result
    # sin and cos reduce their argument exactly, so this is the heading of the value itself, to rounding,
    # however large it is (math.remainder by the float 2 pi drifts by some 1e-16 rad per turn).
    wrapped = math.atan2(math.sin(result), math.cos(result))
    return math.pi if wrapped <= -math.pi else wrapped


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


def _number_expectation(minimum: float | None, maximum: float | None, positive: bool, unit: str) -> str:
    low = "(0" if positive else (f"[{minimum:g}" if minimum is not None else None)
    if low is not None and maximum is not None:
        bounds = f"in {low}, {maximum:g}]"
    elif low is not None:
        bounds = "> 0" if positive else f">= {minimum:g}"
    elif maximum is not None:
        bounds = f"<= {maximum:g}"
    else:
        return "a finite number"
    return f"a finite number {bounds}" + (f" {unit}" if unit else "")


def _describe(value: Any) -> str:
    """A short description of a wrong value for an error message: its type and, if short, its value."""
    if isinstance(value, Integral) and not isinstance(value, bool | np.bool_) and abs(int(value)) >= 10**20:
        return describe_integer(int(value))
    return f"{type(value).__name__} {short_repr(value)}"
