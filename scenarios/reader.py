"""Reading ``cairn.scenario/1`` files (TOML) strictly into :class:`~scenarios.model.Scenario` values.

Strict: an unknown key anywhere, a wrong type (an integer is accepted where a number is expected; a boolean
is not a number), a missing required key, a vector of the wrong length, a non-finite number, a size or
tolerance that is not positive, a start or goal inside a box, an unknown robot or disturbance kind, or an
unsupported ``format`` is a :class:`~scenarios.errors.ScenarioError` naming the file, the dotted key and
what was expected.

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
import re
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from scenarios._toml_table import TomlTable, parse_toml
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
from scenarios.model import KNOWN_ROBOTS, BasePose, Box, Disturbance, Goal, Scenario, Terrain

__all__ = [
    "FORMAT",
    "FORMAT_FAMILY",
    "FORMAT_MAJOR",
    "KNOWN_ROBOTS",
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
    root = TomlTable(parse_toml(text, source), source, "")
    _check_format(root)
    name = root.string("name")
    description = root.string("description")
    robot = root.string("robot")
    if robot not in KNOWN_ROBOTS:
        raise root.error("robot", f"unknown robot {robot!r}", "one of: " + ", ".join(KNOWN_ROBOTS))
    start = _read_start(root.table("start"))
    goal = _read_goal(root.table("goal"))
    terrain = _read_terrain(root.table("terrain"))
    planner = _read_planner(root.table("planner", required=False))
    disturbances = tuple(
        _read_disturbance(table) for table in _at_most(root, "disturbances", MAX_DISTURBANCES, "disturbances")
    )
    root.finish()
    content_sha256 = hashlib.sha256(text.encode("utf-8")).hexdigest()
    return _build(
        root,
        "",
        lambda: Scenario(
            name=name,
            description=description,
            robot=robot,
            start=start,
            goal=goal,
            terrain=terrain,
            planner=planner,
            disturbances=disturbances,
            source=source,
            content_sha256=content_sha256,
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


_NOT_SCENARIOS = frozenset({"disturbances"})


def packaged_scenario_names() -> list[str]:
    """The names of the scenarios shipped with cairn.

    Returns:
        The sorted file stems of this package's ``*.toml`` files, but for the disturbance suite
        (``disturbances.toml``, see :mod:`scenarios.profiles`).
    """
    return sorted(
        path.stem for path in PACKAGE_DIR.glob("*.toml") if path.is_file() and path.stem not in _NOT_SCENARIOS
    )


def packaged_scenario_path(name: str) -> Path:
    """The file of a scenario shipped with cairn.

    Args:
        name: The scenario's name, e.g. ``"stepping_stones"``.

    Returns:
        The path of ``<name>.toml`` in this package.

    Raises:
        ScenarioError: When no packaged scenario has that name; the message lists the available ones.
    """
    names = packaged_scenario_names()
    if name not in names:
        raise ScenarioError(
            f"no packaged scenario named {name!r}",
            source="<packaged scenarios>",
            expected="one of: " + ", ".join(names),
        )
    return PACKAGE_DIR / f"{name}.toml"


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


def _check_format(root: TomlTable) -> None:
    tag = root.string("format")
    match = _FORMAT_TAG.fullmatch(tag)
    if match is None or match["family"] != FORMAT_FAMILY:
        raise root.error("format", f"not a cairn scenario: format is {tag!r}", f'"{FORMAT}"')
    if int(match["major"]) != FORMAT_MAJOR:
        raise root.error(
            "format",
            f"unsupported format version {match['major']} ({tag!r}); this reader reads version "
            f"{FORMAT_MAJOR}",
            f'"{FORMAT}"',
        )


def _build(table: TomlTable, prefix: str, make: Callable[[], _T]) -> _T:
    """Constructs a value object, re-raising its field errors with the file and the full dotted key."""
    try:
        return make()
    except FieldError as error:
        raise error.rekeyed(table.source, prefix) from error


_POSE_FIELDS = ("x", "y", "z", "yaw")


def _read_pose(table: TomlTable) -> BasePose:
    """Reads ``base`` (x, y, z, yaw); a bad element's error names it, e.g. ``goal.base[0]``."""
    x, y, z, yaw = table.vector("base", 4)
    try:
        return BasePose(x, y, z, yaw)
    except FieldError as error:
        index = _POSE_FIELDS.index(error.key) if error.key in _POSE_FIELDS else None
        key = table.path("base") + ("" if index is None else f"[{index}]")
        raise ScenarioError(error.detail, source=table.source, key=key, expected=error.expected) from error


def _read_start(table: TomlTable) -> BasePose:
    pose = _read_pose(table)
    table.finish()
    return pose


def _read_goal(table: TomlTable) -> Goal:
    base = _read_pose(table)
    position_tolerance = table.number("position_tolerance")
    yaw_tolerance = table.number("yaw_tolerance")
    table.finish()
    return _build(table, table.key, lambda: Goal(base, position_tolerance, yaw_tolerance))


def _read_terrain(table: TomlTable) -> Terrain:
    ground_height = table.number("ground_height")
    ground_steppable = table.boolean("ground_steppable")
    boxes = tuple(_read_box(box) for box in _at_most(table, "boxes", MAX_BOXES, "boxes"))
    table.finish()
    return _build(table, table.key, lambda: Terrain(ground_height, ground_steppable, boxes))


def _at_most(table: TomlTable, name: str, limit: int, what: str) -> list[TomlTable]:
    """An array of tables, refused before any is read when it holds more than ``limit``."""
    tables = table.tables(name)
    if len(tables) > limit:
        raise table.error(table.path(name), f"{len(tables)} {what}", f"at most {limit} {what}")
    return tables


def _read_box(table: TomlTable) -> Box:
    center = table.vector("center", 3)
    size = table.vector("size", 3)
    yaw = table.number("yaw", required=False, default=0.0)
    steppable = table.boolean("steppable", required=False, default=True)
    table.finish()
    return _build(table, table.key, lambda: Box(center, size, yaw, steppable))


def _read_planner(table: TomlTable | None) -> dict[str, int | float | str | bool]:
    if table is None:
        return {}
    settings: dict[str, int | float | str | bool] = {}
    for name, value in table.items():
        if isinstance(value, bool | str | int):
            settings[name] = value
        elif isinstance(value, float):
            settings[name] = table.number(name)
        else:
            raise table.error(
                table.path(name), "planner settings must be scalars", "an integer, number, string or boolean"
            )
    return settings


def _read_disturbance(table: TomlTable) -> Disturbance:
    kind = table.string("kind")
    cls = DISTURBANCE_KINDS.get(kind)
    if cls is None:
        raise table.error(
            table.path("kind"),
            f"unknown disturbance kind {kind!r}",
            "one of: " + ", ".join(DISTURBANCE_KINDS),
        )
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for field_name, required in _init_fields(cls):
        if not table.has(field_name):
            table.raw(field_name, required=required)
            continue
        values[field_name] = _read_typed(table, field_name, hints[field_name])
    table.finish()
    return _build(table, table.key, lambda: cls(**values))


def _init_fields(cls: type) -> list[tuple[str, bool]]:
    """The ``(name, required)`` pairs of a dataclass's fields."""
    return [
        (f.name, f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING)
        for f in dataclasses.fields(cls)
    ]


def _read_typed(table: TomlTable, name: str, hint: Any) -> Any:
    """Reads a disturbance field by its type hint: ``float``, ``int`` or ``tuple[float, ...]``."""
    if hint is float:
        return table.number(name)
    if hint is int:
        return table.integer(name)
    if typing.get_origin(hint) is tuple:
        return table.vector(name, len(typing.get_args(hint)))
    raise TypeError(f"unsupported disturbance field type {hint!r}")  # a programming error, not bad input
