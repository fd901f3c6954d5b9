"""The file schemas' building blocks: strict pydantic models whose errors read like cairn's.

A file schema is a :class:`FileModel` per table (a discriminated union of them, by their ``kind``, for an
array of tables of several kinds), checked strictly: no ``"1"`` for 1, no boolean for a number, no float for
an integer, every float finite, every unknown key refused. :func:`vector` and :func:`tables` type arrays;
a validator raises :func:`refuse` for a check of cairn's own.
:func:`validate` checks a parsed document against one and re-raises pydantic's first error as a
:class:`~scenarios.errors.ScenarioError` naming the file, the dotted key (``terrain.boxes[3].size``), what
was got and what was expected. Ranges are not checked here but by the value classes' ``__post_init__``
(``scenarios._checks``), whose :class:`~scenarios.errors.FieldError` the reader re-keys.
"""

from __future__ import annotations

import types
import typing
from typing import Annotated, Any, TypeVar

import annotated_types
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from pydantic.fields import FieldInfo
from pydantic_core import ErrorDetails, PydanticCustomError

from scenarios.errors import ScenarioError
from scenarios.limits import short_repr

__all__ = [
    "FileModel",
    "refuse",
    "tables",
    "toml_type",
    "validate",
    "vector",
]


class FileModel(BaseModel):
    """A table of a file: strict types, finite floats, unknown keys refused.

    Strict: a ``float`` field takes an integer (as a float) but no boolean or string, an ``int`` field no
    float or boolean, a ``str`` field no date; a list must be an array, a model a table.
    """

    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False, frozen=True)


_M = TypeVar("_M", bound=BaseModel)
_CUSTOM = "cairn"  # the type of the errors raised by refuse()


def vector(length: int) -> Any:
    """The type of an array of ``length`` finite numbers.

    Args:
        length: The number of elements.

    Returns:
        An annotated ``list[float]`` type.
    """
    return Annotated[list[float], Field(min_length=length, max_length=length)]


def tables(model: type[BaseModel], limit: int, *, at_least: int = 0) -> Any:
    """The type of an array of tables (``[[name]]``) of at most ``limit`` elements.

    Args:
        model: The tables' model.
        limit: The most tables.
        at_least: The fewest tables.

    Returns:
        An annotated ``list[model]`` type.
    """
    return Annotated[list[model], Field(min_length=at_least, max_length=limit)]  # type: ignore[valid-type]


def refuse(message: str, expected: str | None = None, at: str = "") -> PydanticCustomError:
    """An error for a validator to raise, rendered as ``"<key><at>: <message> (expected <expected>)"``.

    Args:
        message: What is wrong.
        expected: What was expected, or ``None``.
        at: The key of the wrong part below the validated value's, e.g. ``"[1].choice[0]"``; empty for the
            value itself.

    Returns:
        The error (to raise).
    """
    return PydanticCustomError(_CUSTOM, "{message}", {"message": message, "expected": expected, "at": at})


def validate(model: type[_M], data: Any, source: str) -> _M:
    """Checks a parsed document against a schema.

    Args:
        model: The document's model.
        data: The parsed document.
        source: The file, for errors.

    Returns:
        The validated model.

    Raises:
        ScenarioError: For the first error, naming the file, the dotted key, what was got and expected.
    """
    try:
        return model.model_validate(data)
    except ValidationError as error:
        raise _render(error.errors(include_url=False)[0], model, source) from error


def _render(error: ErrorDetails, model: type[BaseModel], source: str) -> ScenarioError:
    """One pydantic error as a :class:`ScenarioError` in cairn's words."""
    key, parent, info, kind = _walk(model, error["loc"])
    value, ctx, what = error["input"], error.get("ctx") or {}, key.rpartition(".")[2].partition("[")[0]
    expected = _EXPECTED.get(error["type"], error["msg"])  # pydantic's words for a check cairn does not use
    message = f"got {toml_type(value)}"
    if error["type"] == _CUSTOM:
        message, expected, key = ctx["message"], ctx["expected"], key + ctx["at"]
    elif error["type"] == "missing":
        message, expected = "missing required key", None
    elif error["type"] == "extra_forbidden":
        known = ", ".join(sorted(parent.model_fields)) if parent is not None else "none"
        message, expected = f"unknown key {what!r}", f"one of: {known}"
    elif error["type"] == "finite_number":
        message = f"got {value!r}"
    elif error["type"] in ("union_tag_not_found", "union_tag_invalid"):
        tag = str(ctx["discriminator"]).strip("'")
        key = f"{key}.{tag}"
        expected = "one of: " + ", ".join(_union_members(kind))
        noun = what.removesuffix("s")  # the array's name: "disturbances[2]" holds a disturbance
        got = value.get(tag) if isinstance(value, dict) else None
        message = f"unknown {noun} {tag} {short_repr(got)}" if "tag" in ctx else "missing required key"
    elif error["type"] == "literal_error":
        expected = "one of: " + str(ctx.get("expected", "")).replace("'", "")
    elif error["type"] in ("list_type", "too_short", "too_long"):
        message, expected = _array_error(error, key, what, info, kind)
    return ScenarioError(message, source=source, key=key or None, expected=expected)


_EXPECTED = {
    "float_type": "a finite number",
    "finite_number": "a finite number",
    "int_type": "an integer",
    "bool_type": "a boolean (true or false)",
    "string_type": "a string",
    "model_type": "a table",
    "model_attributes_type": "a table",
    "dict_type": "a table",
}


def _array_error(
    error: ErrorDetails, key: str, what: str, info: FieldInfo | None, kind: Any
) -> tuple[str, str]:
    """The message and expectation of an array that is not one, or of the wrong length."""
    ctx = error.get("ctx") or {}
    if typing.get_args(kind) == (float,):  # a vector
        metadata = info.metadata if info is not None else []
        length = next((m.min_length for m in metadata if isinstance(m, annotated_types.MinLen)), None)
        expected = f"an array of {length} numbers"
        if error["type"] == "list_type":
            return f"got {toml_type(error['input'])}", expected
        return f"got an array of {ctx['actual_length']} elements", expected
    if error["type"] == "list_type":
        return f"got {toml_type(error['input'])}", f"an array of tables ([[{key}]])"
    if error["type"] == "too_short":
        return f"no {what}", f"one or more [[{key}]]"
    return f"{ctx['actual_length']} {what}", f"at most {ctx['max_length']} {what}"


def _walk(model: type[BaseModel], loc: tuple[int | str, ...]) -> tuple[str, Any, FieldInfo | None, Any]:
    """Follows an error's location through the schema.

    Returns:
        The dotted key, the model of the table holding the last key (or ``None``), the last field's
        ``FieldInfo`` (or ``None``) and the type at the location (a discriminated union's tag, which pydantic
        puts in the location, is not part of the key).
    """
    key, parent, info, kind = "", None, None, _bare(model)
    for item in loc:
        members = _union_members(kind)
        if members and isinstance(item, str):  # a discriminated union's tag
            kind = members.get(item, Any)
            continue
        if isinstance(item, int):
            key, info = f"{key}[{item}]", None
            args = typing.get_args(kind)
            kind = _bare(args[0]) if args else Any
        elif isinstance(kind, type) and issubclass(kind, BaseModel):
            key, parent, info = f"{key}.{item}" if key else item, kind, kind.model_fields.get(item)
            kind = _bare(info.annotation) if info is not None else Any
        else:  # a mapping's key
            key, parent, info = f"{key}.{item}" if key else item, None, None
            args = typing.get_args(kind)
            kind = _bare(args[-1]) if args else Any
    return key, parent, info, kind


def _bare(kind: Any) -> Any:
    """The type without ``Annotated`` and without ``None`` in an optional."""
    while typing.get_origin(kind) is Annotated:
        kind = typing.get_args(kind)[0]
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        members = [arg for arg in typing.get_args(kind) if arg is not type(None)]
        if len(members) == 1:
            return _bare(members[0])
    return kind


def _union_members(kind: Any) -> dict[str, type[BaseModel]]:
    """The models of a union of models, by the value of their ``kind`` field (the schemas' discriminator)."""
    if typing.get_origin(kind) not in (typing.Union, types.UnionType):
        return {}
    members = {}
    for arg in typing.get_args(kind):
        arg = _bare(arg)
        field = arg.model_fields.get("kind") if isinstance(arg, type) and issubclass(arg, BaseModel) else None
        if field is not None:
            members[typing.get_args(field.annotation)[0]] = arg
    return members


def toml_type(value: Any) -> str:
    """Names a parsed TOML value's type the way the TOML specification does, with the value if short.

    Args:
        value: A parsed TOML value.

    Returns:
        E.g. ``"a string ('low')"``, ``"an array"``.
    """
    names = {bool: "a boolean", int: "an integer", float: "a float", str: "a string", list: "an array"}
    names[dict] = "a table"
    for cls, label in names.items():
        if isinstance(value, cls):
            shown = short_repr(value, 41)
            return label if cls in (list, dict) or len(shown) > 40 else f"{label} ({shown})"
    return f"a {type(value).__name__}"
