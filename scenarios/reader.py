"""Reading ``cairn.scenario/1`` files (TOML) strictly into :class:`~scenarios.model.Scenario` values.

Strict: an unknown key anywhere, a wrong type (an integer is accepted where a number is expected; a boolean
is not a number), a missing required key, a vector of the wrong length, a non-finite number, a size or
tolerance that is not positive, a start or goal inside a box, an unknown robot or disturbance kind, or an
unsupported ``format`` is a :class:`~scenarios.errors.ScenarioError` naming the file, the dotted key and
what was expected. The file's schema is the pydantic models at the end of this module (strict types, unknown
keys refused, see :mod:`scenarios._schema`); the ranges and the rest are the value classes' own checks.

Limits: a scenario bounds the work it can cause. Beyond these, the reader raises a
:class:`~scenarios.errors.ScenarioError` naming the file and the key or line (the constants are in
:mod:`scenarios.limits`; ``README.md`` "Limits" and ``docs/formats.md`` repeat this list):

* the file: at most 1 MB (:data:`MAX_SCENARIO_BYTES`, 1 000 000 bytes of UTF-8 text, the plan service's
  payload limit too); arrays and tables nested at most 64 deep and dotted keys of at most 64 parts
  (:data:`MAX_NESTING_DEPTH`, checked before the TOML parser runs); integers of 64 bits (TOML's own rule:
  from -2**63 to 2**63 - 1; a longer literal is an error naming the line and the key);
* the terrain: at most 2000 boxes (:data:`MAX_BOXES`); every box centre coordinate and
  ``terrain.ground_height`` within +-1000 m (:data:`MAX_COORDINATE_M`); every box edge in (0, 100] m
  (:data:`MAX_BOX_SIZE_M`);
* the start and the goal: ``base`` x, y and z within +-1000 m;
* at most 100 disturbances (:data:`MAX_DISTURBANCES`), each field within the range
  :mod:`scenarios.disturbances` documents;
* ``[planner]`` values: scalars, integers of 64 bits; the planner checks their names and ranges
  (``planner/settings.py``).

Angles: ``start.base`` and ``goal.base`` yaw and a box's ``yaw`` may be any finite number [rad]; they are
normalised into (-pi, pi] when read (an angle already in that range is kept bit for bit), which keeps their
meaning: the same heading.

The scenarios shipped with cairn are the ``*.toml`` files of this package; :func:`resolve_scenario` takes
either a path or such a name.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import re
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import pydantic

from robots.registry import robot_ids
from scenarios._schema import FileModel, refuse, tables, validate, vector
from scenarios._toml import parse_toml
from scenarios.disturbances import DISTURBANCE_KINDS
from scenarios.errors import FieldError, ScenarioError
from scenarios.limits import (
    MAX_BOX_SIZE_M,
    MAX_BOXES,
    MAX_COORDINATE_M,
    MAX_DISTURBANCES,
    MAX_NESTING_DEPTH,
    MAX_SCENARIO_BYTES,
    read_at_most,
)
from scenarios.model import BasePose, Box, Disturbance, Goal, PlannerValue, Scenario, Terrain
from scenarios.step_time import StepTime
from scenarios.task import MAX_KEYFRAMES, PoseKeyframe, Task

__all__ = [
    "FORMAT",
    "FORMAT_FAMILY",
    "FORMAT_MAJOR",
    "MAX_BOXES",
    "MAX_BOX_SIZE_M",
    "MAX_COORDINATE_M",
    "MAX_DISTURBANCES",
    "MAX_NESTING_DEPTH",
    "MAX_SCENARIO_BYTES",
    "load_scenario",
    "packaged_scenario_names",
    "packaged_scenario_path",
    "parse_scenario",
    "resolve_scenario",
]

FORMAT_FAMILY = "cairn.scenario"
"""The family part of the ``format`` tag."""

FORMAT_MAJOR = 1
"""The only major version this reader understands."""

FORMAT = f"{FORMAT_FAMILY}/{FORMAT_MAJOR}"
"""The ``format`` tag of the documents this reader reads (and the writer writes)."""

PACKAGE_DIR = Path(__file__).resolve().parent
"""The directory of the packaged scenario files."""

_FORMAT_TAG = re.compile(r"(?P<family>[A-Za-z0-9_.-]+)/(?P<major>[0-9]+)")
_T = TypeVar("_T")


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """Parses the text of a scenario file.

    Args:
        text: The TOML text.
        source: Where the text came from (a path, or a ``"<...>"`` description), for errors and provenance.

    Returns:
        The scenario, with ``source``, ``text`` and ``content_sha256`` (the sha256 hex of ``text`` as UTF-8)
        set.

    Raises:
        ScenarioError: When the text is over the limits (see the module docstring), not valid TOML or not a
            valid ``cairn.scenario/1`` document.
    """
    document = validate(_ScenarioFile, parse_toml(text, source), source)
    start = _pose(document.start.base, "start.base", source)
    goal_file = document.goal
    goal_base = _pose(goal_file.base, "goal.base", source)
    goal = _build(
        source, "goal", lambda: Goal(goal_base, goal_file.position_tolerance, goal_file.yaw_tolerance)
    )
    terrain = _build(source, "terrain", lambda: _terrain(document.terrain, source))
    disturbances = tuple(
        _build(source, f"disturbances[{i}]", lambda d=d: _disturbance(d))
        for i, d in enumerate(document.disturbances)
    )
    task = _task(document.task, source)
    return _build(
        source,
        "",
        lambda: Scenario(
            name=document.name,
            description=document.description,
            robot=document.robot,
            start=start,
            goal=goal,
            terrain=terrain,
            planner=document.planner,
            disturbances=disturbances,
            task=task,
            source=source,
            content_sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
            text=text,
        ),
    )


def load_scenario(path: str | Path) -> Scenario:
    """Reads a scenario file.

    Args:
        path: The file.

    Returns:
        The scenario, with ``source`` the path as given.

    Raises:
        ScenarioError: When the file is missing, a directory, unreadable, larger than
            :data:`MAX_SCENARIO_BYTES`, not UTF-8, or not a valid scenario.
    """
    path = Path(path)
    source = str(path)
    if not path.exists():
        raise ScenarioError("no such file", source=source, expected="an existing scenario file")
    if path.is_dir():
        raise ScenarioError("is a directory", source=source, expected="a scenario file")
    try:
        data = read_at_most(path, MAX_SCENARIO_BYTES)
    except OSError as error:
        raise ScenarioError(f"cannot read: {error.strerror or error}", source=source) from error
    if data is None:
        raise ScenarioError(
            f"the file is larger than {MAX_SCENARIO_BYTES} bytes",
            source=source,
            expected=f"a scenario file of at most {MAX_SCENARIO_BYTES} bytes (1 MB)",
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ScenarioError(
            f"not UTF-8 text (byte {error.start}: {error.reason})",
            source=source,
            expected="a UTF-8 TOML file",
        ) from error
    return parse_scenario(text, source=source)


_NOT_SCENARIOS = frozenset({"disturbances", "offline_online_gap", "push_sweep"})  # the disturbance suites


def scenario_names_in(directory: Path, skip: frozenset[str] = frozenset()) -> list[str]:
    """The sorted stems of the ``*.toml`` files in a folder, but for those in ``skip``."""
    return sorted(path.stem for path in directory.glob("*.toml") if path.is_file() and path.stem not in skip)


def scenario_path_in(directory: Path, name: str, names: list[str], what: str) -> Path:
    """The file ``<name>.toml`` of a folder of shipped scenario files.

    Args:
        directory: The folder.
        name: The scenario's name.
        names: The names available there (for the check and the error).
        what: What the files are, for the error (``"packaged scenario"``).

    Raises:
        ScenarioError: When ``name`` is not among ``names``; the message lists them.
    """
    if name not in names:
        raise ScenarioError(
            f"no {what} named {name!r}", source=f"<{what}s>", expected="one of: " + ", ".join(names)
        )
    return directory / f"{name}.toml"


def packaged_scenario_names() -> list[str]:
    """The names of the scenarios shipped with cairn.

    Returns:
        The sorted file stems of this package's ``*.toml`` files, but for the disturbance suites
        (``disturbances.toml``, ``offline_online_gap.toml``, ``push_sweep.toml``: :mod:`scenarios.profiles`).
    """
    return scenario_names_in(PACKAGE_DIR, _NOT_SCENARIOS)


def packaged_scenario_path(name: str) -> Path:
    """The file of a scenario shipped with cairn.

    Args:
        name: The scenario's name, e.g. ``"stepping_stones"``.

    Returns:
        The path of ``<name>.toml`` in this package.

    Raises:
        ScenarioError: When no packaged scenario has that name; the message lists the available ones.
    """
    return scenario_path_in(PACKAGE_DIR, name, packaged_scenario_names(), "packaged scenario")


def resolve_scenario(name_or_path: str | Path) -> Scenario:
    """Reads a scenario given by a path or by the name of a packaged scenario.

    An existing file, a :class:`~pathlib.Path`, or text that looks like a path (contains a path separator or
    ends in ``.toml``) is read as a file; anything else is looked up among the packaged scenarios.

    Args:
        name_or_path: The path or name.

    Returns:
        The scenario.

    Raises:
        ScenarioError: When the file or name does not exist or the scenario is invalid.
    """
    if isinstance(name_or_path, Path):
        return load_scenario(name_or_path)
    text = str(name_or_path)
    if Path(text).exists() or "/" in text or "\\" in text or text.endswith(".toml"):
        return load_scenario(text)
    return load_scenario(packaged_scenario_path(text))


def _check_format(tag: str) -> str:
    match = _FORMAT_TAG.fullmatch(tag)
    if match is None or match["family"] != FORMAT_FAMILY:
        raise refuse(f"not a cairn scenario: format is {tag!r}", f'"{FORMAT}"')
    if int(match["major"]) != FORMAT_MAJOR:
        raise refuse(
            f"unsupported format version {match['major']} ({tag!r}); "
            f"this reader reads version {FORMAT_MAJOR}",
            f'"{FORMAT}"',
        )
    return tag


def _check_robot(robot: str) -> str:
    if robot not in robot_ids():
        raise refuse(f"unknown robot {robot!r}", "one of: " + ", ".join(robot_ids()))
    return robot


def _check_planner_value(value: Any) -> PlannerValue:
    if isinstance(value, float) and not math.isfinite(value):
        raise refuse(f"got {value!r}", "a finite number")
    if not isinstance(value, bool | str | int | float):
        raise refuse("planner settings must be scalars", "an integer, number, string or boolean")
    return value


_Vector3 = vector(3)
_Vector4 = vector(4)
_PlannerValue = typing.Annotated[Any, pydantic.AfterValidator(_check_planner_value)]


class _StartFile(FileModel):
    base: _Vector4


class _GoalFile(FileModel):
    base: _Vector4
    position_tolerance: float
    yaw_tolerance: float


class _BoxFile(FileModel):
    center: _Vector3
    size: _Vector3
    yaw: float = 0.0
    steppable: bool = True


class _TerrainFile(FileModel):
    ground_height: float
    ground_steppable: bool
    boxes: tables(_BoxFile, MAX_BOXES) = pydantic.Field(default_factory=list)


def _disturbance_file(cls: type) -> type[FileModel]:
    """The schema of a disturbance table, from its class's fields (a push's ``at``: any, checked by Push)."""
    hints = typing.get_type_hints(cls)
    schema: dict[str, Any] = {"kind": (typing.Literal[cls.kind], ...)}  # type: ignore[attr-defined]
    for field in dataclasses.fields(cls):
        hint = hints[field.name]
        if hint == float | StepTime:
            kind = Any  # seconds or a table, checked by the disturbance (StepTime.of)
        elif typing.get_origin(hint) is tuple:
            kind = vector(len(typing.get_args(hint)))
        else:
            kind = hint
        required = field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING
        schema[field.name] = (kind, ... if required else None)
    return pydantic.create_model(f"_{cls.__name__}File", __base__=FileModel, **schema)


_DisturbanceFile = typing.Annotated[
    typing.Union[tuple(_disturbance_file(cls) for cls in DISTURBANCE_KINDS.values())],  # noqa: UP007
    pydantic.Field(discriminator="kind"),
]


class _KeyframeFile(FileModel):
    t: float
    offset: vector(6)


class _TaskFile(FileModel):
    kind: typing.Literal["travel", "pose", "reposition"] = "travel"
    frame: typing.Literal["world", "relative"] = "world"
    keyframes: tables(_KeyframeFile, MAX_KEYFRAMES) = pydantic.Field(default_factory=list)
    feet_start: typing.Annotated[list[_Vector3], pydantic.Field(min_length=4, max_length=4)] | None = None
    feet_goal: typing.Annotated[list[_Vector3], pydantic.Field(min_length=4, max_length=4)] | None = None


class _ScenarioFile(FileModel):
    format: typing.Annotated[str, pydantic.AfterValidator(_check_format)]
    name: str
    description: str
    robot: typing.Annotated[str, pydantic.AfterValidator(_check_robot)]
    start: _StartFile
    goal: _GoalFile
    terrain: _TerrainFile
    planner: dict[str, _PlannerValue] = pydantic.Field(default_factory=dict)
    disturbances: tables(_DisturbanceFile, MAX_DISTURBANCES) = pydantic.Field(default_factory=list)
    task: _TaskFile | None = None


def _task(task: _TaskFile | None, source: str) -> Task:
    if task is None:
        return Task()
    keyframes = tuple(
        _build(source, f"task.keyframes[{i}]", lambda k=k: PoseKeyframe(k.t, tuple(k.offset)))
        for i, k in enumerate(task.keyframes)
    )
    feet = {
        key: None if value is None else tuple(tuple(foot) for foot in value)
        for key, value in (("feet_start", task.feet_start), ("feet_goal", task.feet_goal))
    }
    return _build(source, "task", lambda: Task(task.kind, task.frame, keyframes, **feet))


def _build(source: str, prefix: str, make: Callable[[], _T]) -> _T:
    """Constructs a value object, re-raising its field errors with the file and the full dotted key."""
    try:
        return make()
    except FieldError as error:
        raise error.rekeyed(source, prefix) from error


_POSE_FIELDS = ("x", "y", "z", "yaw")


def _pose(base: list[float], key: str, source: str) -> BasePose:
    """A ``base`` (x, y, z, yaw) pose; a bad element's error names it, e.g. ``goal.base[0]``."""
    try:
        return BasePose(*base)
    except FieldError as error:
        index = _POSE_FIELDS.index(error.key) if error.key in _POSE_FIELDS else None
        key += "" if index is None else f"[{index}]"
        raise ScenarioError(error.detail, source=source, key=key, expected=error.expected) from error


def _terrain(terrain: _TerrainFile, source: str) -> Terrain:
    boxes = tuple(
        _build(
            source, f"terrain.boxes[{i}]", lambda b=b: Box(tuple(b.center), tuple(b.size), b.yaw, b.steppable)
        )
        for i, b in enumerate(terrain.boxes)
    )
    return Terrain(terrain.ground_height, terrain.ground_steppable, boxes)


def _disturbance(table: FileModel) -> Disturbance:
    values = {name: getattr(table, name) for name in table.model_fields_set if name != "kind"}

    return DISTURBANCE_KINDS[table.kind](**values)  # type: ignore[attr-defined]
