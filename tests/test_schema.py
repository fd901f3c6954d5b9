"""Tests of scenarios._schema: strict file models; errors name the file, key, what was got and expected."""

from __future__ import annotations

import typing

import pydantic
import pytest

from scenarios._schema import FileModel, refuse, tables, toml_type, validate, vector
from scenarios.errors import ScenarioError


def _positive(value: float) -> float:
    if value <= 0:
        raise refuse(f"got {value!r}", "a number > 0")
    return value


def _digits(value: list[int]) -> list[int]:
    for i, digit in enumerate(value):
        if not 0 <= digit <= 9:
            raise refuse(f"got {digit}", "a digit", at=f"[{i}]")
    return value


class _Cube(FileModel):
    kind: typing.Literal["cube"]
    edge: typing.Annotated[float, pydantic.AfterValidator(_positive)]


class _Ball(FileModel):
    kind: typing.Literal["ball"]
    radius: float


_Shape = typing.Annotated[_Cube | _Ball, pydantic.Field(discriminator="kind")]


class _Item(FileModel):
    center: vector(3)
    count: int = 1
    visible: bool = True
    label: str = ""
    digits: typing.Annotated[list[int], pydantic.AfterValidator(_digits)] = pydantic.Field(
        default_factory=list
    )


class _Document(FileModel):
    name: str
    items: tables(_Item, 2, at_least=1) = pydantic.Field(default_factory=list, validate_default=True)
    shapes: tables(_Shape, 3) = pydantic.Field(default_factory=list)
    extra: dict[str, int] = pydantic.Field(default_factory=dict)


GOOD = {"name": "n", "items": [{"center": [0, 1.5, 2]}]}


def _error(data: dict) -> ScenarioError:
    with pytest.raises(ScenarioError) as caught:
        validate(_Document, data, "doc.toml")
    assert isinstance(caught.value.__cause__, pydantic.ValidationError)
    assert str(caught.value).startswith("doc.toml: ")
    return caught.value


def _with(**item: object) -> dict:
    return {"name": "n", "items": [{"center": [0, 0, 0], **item}]}


def test_a_good_document_validates_and_integers_become_floats() -> None:
    document = validate(_Document, GOOD, "doc.toml")
    assert document.items[0].center == [0.0, 1.5, 2.0] and isinstance(document.items[0].center[0], float)
    assert document.items[0].count == 1 and document.shapes == []


CASES = [
    (
        "string_for_number",
        _with(center=["1", 0, 0]),
        "items[0].center[0]",
        "got a string ('1')",
        "a finite number",
    ),
    (
        "bool_for_number",
        _with(center=[0, True, 0]),
        "items[0].center[1]",
        "got a boolean (True)",
        "a finite number",
    ),
    ("float_for_int", _with(count=1.0), "items[0].count", "got a float (1.0)", "an integer"),
    ("bool_for_int", _with(count=False), "items[0].count", "got a boolean (False)", "an integer"),
    ("string_for_int", _with(count="1"), "items[0].count", "got a string ('1')", "an integer"),
    ("int_for_bool", _with(visible=1), "items[0].visible", "got an integer (1)", "a boolean (true or false)"),
    ("int_for_string", _with(label=3), "items[0].label", "got an integer (3)", "a string"),
    ("nan", _with(center=[float("nan"), 0, 0]), "items[0].center[0]", "got nan", "a finite number"),
    ("inf", _with(center=[0, 0, float("-inf")]), "items[0].center[2]", "got -inf", "a finite number"),
    (
        "short_vector",
        _with(center=[0, 0]),
        "items[0].center",
        "got an array of 2 elements",
        "an array of 3 numbers",
    ),
    (
        "long_vector",
        _with(center=[0] * 4),
        "items[0].center",
        "got an array of 4 elements",
        "an array of 3 numbers",
    ),
    ("not_a_vector", _with(center=3), "items[0].center", "got an integer (3)", "an array of 3 numbers"),
    (
        "unknown_key",
        _with(colour=1),
        "items[0].colour",
        "unknown key 'colour'",
        "one of: center, count, digits",
    ),
    ("missing_key", {"items": [{"center": [0, 0, 0]}]}, "name", "missing required key", None),
    ("not_a_table", {"name": "n", "items": [3]}, "items[0]", "got an integer (3)", "a table"),
    (
        "not_tables",
        {"name": "n", "items": 3},
        "items",
        "got an integer (3)",
        "an array of tables ([[items]])",
    ),
    ("too_many", {"name": "n", "items": [{"center": [0, 0, 0]}] * 3}, "items", "3 items", "at most 2 items"),
    ("too_few", {"name": "n"}, "items", "no items", "one or more [[items]]"),
    ("our_check", {**GOOD, "shapes": [{"kind": "cube", "edge": -1}]}, "shapes[0].edge", "got -1.0", "> 0"),
    ("our_check_below", _with(digits=[1, 12]), "items[0].digits[1]", "got 12", "a digit"),
    (
        "missing_tag",
        {**GOOD, "shapes": [{"edge": 1}]},
        "shapes[0].kind",
        "missing required key",
        "cube, ball",
    ),
    (
        "unknown_tag",
        {**GOOD, "shapes": [{"kind": "cone"}]},
        "shapes[0].kind",
        "unknown shape kind 'cone'",
        "ball",
    ),
    (
        "member_field",
        {**GOOD, "shapes": [{"kind": "ball", "radius": "r"}]},
        "shapes[0].radius",
        "got a string",
        None,
    ),
    (
        "member_key",
        {**GOOD, "shapes": [{"kind": "ball", "radius": 1, "x": 1}]},
        "shapes[0].x",
        "unknown key",
        "kind",
    ),
    ("mapping_value", {**GOOD, "extra": {"a": 1.5}}, "extra.a", "got a float (1.5)", "an integer"),
]


@pytest.mark.parametrize(
    ("data", "key", "got", "expected"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_errors_name_the_key_what_was_got_and_what_was_expected(
    data: dict, key: str, got: str, expected: str | None
) -> None:
    error = _error(data)
    assert error.source == "doc.toml" and error.key == key
    assert str(error).startswith(f"doc.toml: {key}: {got}"), str(error)
    if expected is not None:
        assert expected in (error.expected or ""), str(error)


def test_the_first_error_is_reported_in_field_order() -> None:
    error = _error({"items": [{"center": [0, 0]}], "colour": 1})
    assert error.key == "name"


def test_refuse_keeps_braces_and_placeholders_of_user_text() -> None:
    error = _error({**GOOD, "shapes": [{"kind": "cube", "edge": 0}]})
    assert error.expected == "a number > 0"

    def braces(value: str) -> str:
        raise refuse(f"bad {value!r}", "{expected}")

    class Braced(FileModel):
        text: typing.Annotated[str, pydantic.AfterValidator(braces)]

    with pytest.raises(ScenarioError, match=r"^x: text: bad '\{message\} \{' \(expected \{expected\}\)$"):
        validate(Braced, {"text": "{message} {"}, "x")


def test_toml_type_names_values_as_toml_does() -> None:
    assert toml_type(True) == "a boolean (True)" and toml_type(3) == "an integer (3)"
    assert toml_type([1]) == "an array" and toml_type({}) == "a table"
    assert toml_type("x" * 100) == "a string" and toml_type(10**30) == "an integer (an integer of 31 digits)"
    assert toml_type(__import__("datetime").date(1979, 5, 27)) == "a date"
