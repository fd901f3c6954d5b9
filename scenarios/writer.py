"""Writing :class:`~scenarios.model.Scenario` values as ``cairn.scenario/1`` TOML documents.

The output reads back through :func:`scenarios.reader.parse_scenario` to an equal scenario (``source`` and
``content_sha256`` apart, which take no part in equality): floats are written with ``repr``, which
round-trips exactly, and every optional field is written out.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from scenarios.model import BasePose, Box, Scenario
from scenarios.reader import FORMAT

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def scenario_to_toml(scenario: Scenario) -> str:
    """Writes a scenario as a TOML document.

    Args:
        scenario: The scenario.

    Returns:
        The ``cairn.scenario/1`` text, ending in a newline.
    """
    lines = [
        f"format = {toml_value(FORMAT)}",
        f"name = {toml_value(scenario.name)}",
        f"description = {toml_value(scenario.description)}",
        f"robot = {toml_value(scenario.robot)}",
        "",
        "[start]",
        f"base = {_pose(scenario.start)}",
        "",
        "[goal]",
        f"base = {_pose(scenario.goal.base)}",
        f"position_tolerance = {toml_value(scenario.goal.position_tolerance)}",
        f"yaw_tolerance = {toml_value(scenario.goal.yaw_tolerance)}",
        "",
        "[terrain]",
        f"ground_height = {toml_value(scenario.terrain.ground_height)}",
        f"ground_steppable = {toml_value(scenario.terrain.ground_steppable)}",
    ]
    for box in scenario.terrain.boxes:
        lines += ["", "[[terrain.boxes]]", *_box(box)]
    if scenario.planner:
        lines += ["", "[planner]", *_pairs(scenario.planner.items())]
    for disturbance in scenario.disturbances:
        lines += ["", "[[disturbances]]", *_pairs(disturbance.to_dict().items())]
    if not scenario.task.is_default:
        lines += [
            "",
            "[task]",
            f"kind = {toml_value(scenario.task.kind)}",
            f"frame = {toml_value(scenario.task.frame)}",
        ]
        for key in ("feet_start", "feet_goal"):
            feet = getattr(scenario.task, key)
            if feet is not None:
                lines.append(f"{key} = [" + ", ".join(toml_value(list(foot)) for foot in feet) + "]")
        for keyframe in scenario.task.keyframes:
            lines += ["", "[[task.keyframes]]", *_pairs(keyframe.to_dict().items())]
    return "\n".join(lines) + "\n"


def toml_value(value: bool | int | float | str | list | tuple) -> str:
    """Writes a scalar or a flat array as a TOML value.

    Args:
        value: A bool, int, float (finite), str, or a list/tuple of those.

    Returns:
        The TOML text of the value.

    Raises:
        TypeError: For any other type.
        ValueError: For a non-finite float, which the scenario format forbids.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value != value or value in (float("inf"), float("-inf")):
            raise ValueError(f"non-finite number {value!r}")
        return repr(value)
    if isinstance(value, str):
        return '"' + "".join(_escape(ch) for ch in value) + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):  # an inline table (a push's step time)
        return "{ " + ", ".join(f"{_key(k)} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def _escape(ch: str) -> str:
    if ch in _ESCAPES:
        return _ESCAPES[ch]
    if ord(ch) < 0x20 or ord(ch) == 0x7F:
        return f"\\u{ord(ch):04x}"
    return ch


def _key(name: str) -> str:
    return name if _BARE_KEY.fullmatch(name) else toml_value(name)


def _pose(pose: BasePose) -> str:
    return toml_value(pose.to_list())


def _box(box: Box) -> list[str]:
    return [
        f"center = {toml_value(box.center)}",
        f"size = {toml_value(box.size)}",
        f"yaw = {toml_value(box.yaw)}",
        f"steppable = {toml_value(box.steppable)}",
    ]


def _pairs(items: Iterable[tuple[str, object]]) -> list[str]:
    return [f"{_key(k)} = {toml_value(v)}" for k, v in items]  # type: ignore[arg-type]
