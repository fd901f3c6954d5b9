"""The scenario value classes: start and goal poses, the scenario, and (re-exported) terrain and disturbances.

A :class:`Scenario` is the in-memory form of a ``cairn.scenario/1`` file (see ``docs/formats.md``). Every
class is a frozen dataclass that checks its fields on construction and raises
:class:`~scenarios.errors.FieldError` (a :class:`~scenarios.errors.ScenarioError`) on a bad one. World frame
throughout: z up, metres, radians. The terrain classes live in :mod:`scenarios.terrain` and the disturbance
classes, whose module docstring defines every disturbance field, in :mod:`scenarios.disturbances`; both are
re-exported here.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robots.registry import robot_ids
from scenarios import _checks
from scenarios.disturbances import (
    DISTURBANCE_KINDS,
    BoxOffset,
    Disturbance,
    Friction,
    Latency,
    ModelError,
    Payload,
    Push,
    Resample,
    SensorNoise,
    StartOffset,
    TerrainPatch,
    TimeScale,
)
from scenarios.errors import FieldError
from scenarios.limits import INT64_MAX, INT64_MIN, MAX_COORDINATE_M, MAX_DISTURBANCES
from scenarios.task import Task
from scenarios.terrain import Box, Terrain

__all__ = [
    "DISTURBANCE_KINDS",
    "NAME_PATTERN",
    "BasePose",
    "Box",
    "BoxOffset",
    "Disturbance",
    "Friction",
    "Goal",
    "Latency",
    "ModelError",
    "Payload",
    "PlannerSettings",
    "Push",
    "Resample",
    "Scenario",
    "SensorNoise",
    "StartOffset",
    "Terrain",
    "TerrainPatch",
    "TimeScale",
]


NAME_PATTERN = re.compile(r"[a-z0-9_-]+")
"""What a scenario name must match (in full)."""

PlannerValue = int | float | str | bool


@dataclass(frozen=True)
class BasePose:
    """A torso pose: position and heading, world frame.

    Attributes:
        x: Torso position x [m], within +-1000 m (:data:`~scenarios.limits.MAX_COORDINATE_M`).
        y: Torso position y [m], within +-1000 m.
        z: Torso position z [m], within +-1000 m.
        yaw: Heading, the rotation about z [rad]; any finite angle, normalised into (-pi, pi] (an angle in
            that range is kept as it is).
    """

    x: float
    y: float
    z: float
    yaw: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "z"):
            value = _checks.number(
                getattr(self, name), name, minimum=-MAX_COORDINATE_M, maximum=MAX_COORDINATE_M, unit="m"
            )
            object.__setattr__(self, name, value)
        object.__setattr__(self, "yaw", _checks.angle(self.yaw, "yaw"))

    @property
    def position(self) -> np.ndarray:
        """The torso position ``[x, y, z]``, world frame, shape (3,) [m]."""
        return np.array([self.x, self.y, self.z])

    def to_list(self) -> list[float]:
        """The pose as a scenario file's ``base`` array.

        Returns:
            ``[x, y, z, yaw]`` [m, m, m, rad].
        """
        return [self.x, self.y, self.z, self.yaw]


@dataclass(frozen=True)
class Goal:
    """Where the torso must end.

    Attributes:
        base: The goal torso pose, world frame.
        position_tolerance: The largest allowed horizontal distance of the torso to the goal's x, y [m], > 0.
        yaw_tolerance: The largest allowed heading error [rad], > 0.
    """

    base: BasePose
    position_tolerance: float
    yaw_tolerance: float

    def __post_init__(self) -> None:
        if not isinstance(self.base, BasePose):
            raise FieldError(f"got {type(self.base).__name__}", key="base", expected="a BasePose")
        for name in ("position_tolerance", "yaw_tolerance"):
            object.__setattr__(self, name, _checks.number(getattr(self, name), name, positive=True))


class PlannerSettings(Mapping[str, PlannerValue]):
    """A read-only, hashable mapping of planner setting overrides (scalar values only).

    The scenario only checks the shape (string keys, 64-bit int, finite float, str or bool values); the
    planner checks the keys and the ranges. Insertion order is kept.
    """

    __slots__ = ("_items",)

    def __init__(self, items: Mapping[str, PlannerValue] | None = None) -> None:
        """Copies and checks the settings.

        Args:
            items: The settings; ``None`` for none.

        Raises:
            FieldError: On a non-string key, or a value that is not a (finite) int, float, str or bool.
        """
        checked: list[tuple[str, PlannerValue]] = []
        for key, value in (items or {}).items():
            if not isinstance(key, str):
                raise FieldError(f"got key {key!r}", key=None, expected="string keys")
            checked.append((key, _planner_value(value, key)))
        self._items: tuple[tuple[str, PlannerValue], ...] = tuple(checked)

    def __getitem__(self, key: str) -> PlannerValue:
        for k, v in self._items:
            if k == key:
                return v
        raise KeyError(key)

    def __iter__(self) -> Iterator[str]:
        return (k for k, _ in self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(frozenset(self._items))

    def __eq__(self, other: object) -> bool:
        if isinstance(other, PlannerSettings):
            return dict(self._items) == dict(other._items)
        if isinstance(other, Mapping):
            return dict(self._items) == dict(other.items())
        return NotImplemented

    def __repr__(self) -> str:
        return f"PlannerSettings({dict(self._items)!r})"


def _planner_value(value: Any, key: str) -> PlannerValue:
    if isinstance(value, bool | str):
        return value
    if isinstance(value, int):
        return _checks.integer(value, key, minimum=INT64_MIN, maximum=INT64_MAX)
    if isinstance(value, float):
        return _checks.number(value, key)
    raise FieldError(f"got {type(value).__name__}", key=key, expected="an integer, number, string or boolean")


@dataclass(frozen=True)
class Scenario:
    """A scenario: the terrain, where the robot starts and where it must go, and what the simulator changes.

    ``source``, ``content_sha256`` and ``text`` say where the scenario came from, not what it is: they take no
    part in equality or hashing, so a scenario written and read back equals the original.

    Attributes:
        name: The scenario's name, matching ``[a-z0-9_-]+``.
        description: One line for people.
        robot: The robot's id, one of :func:`robots.registry.robot_ids` (``cairn robots`` lists them).
        start: The start torso pose, world frame.
        goal: The goal.
        terrain: The terrain.
        planner: Planner setting overrides (read-only, hashable).
        disturbances: What the simulator applies, at most 100 (:data:`~scenarios.limits.MAX_DISTURBANCES`);
            the planner never sees them.
        task: What the planner is asked for (:class:`~scenarios.task.Task`): a ``travel`` in the ``world``
            frame unless the file has a ``[task]`` table.
        source: The file the scenario was read from, or a ``"<...>"`` description.
        content_sha256: The sha256 hex digest of the file's text (UTF-8), or ``""``.
        text: The TOML text the scenario was parsed from (``content_sha256`` is its digest), or ``None`` for a
            scenario built in memory.
    """

    name: str
    description: str
    robot: str
    start: BasePose
    goal: Goal
    terrain: Terrain
    planner: Mapping[str, PlannerValue] = field(default_factory=PlannerSettings)
    disturbances: tuple[Disturbance, ...] = ()
    task: Task = field(default_factory=Task)
    source: str = field(default="<memory>", compare=False)
    content_sha256: str = field(default="", compare=False)
    text: str | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        name = _checks.string(self.name, "name")
        if not NAME_PATTERN.fullmatch(name):
            raise FieldError(f"bad name {name!r}", key="name", expected="a name matching [a-z0-9_-]+")
        _checks.string(self.description, "description")
        robot = _checks.string(self.robot, "robot")
        if robot not in robot_ids():
            raise FieldError(
                f"unknown robot {robot!r}", key="robot", expected=f"one of {', '.join(robot_ids())}"
            )
        for key, value, cls in (
            ("start", self.start, BasePose),
            ("goal", self.goal, Goal),
            ("terrain", self.terrain, Terrain),
        ):
            if not isinstance(value, cls):
                raise FieldError(f"got {type(value).__name__}", key=key, expected=f"a {cls.__name__}")
        if not isinstance(self.planner, PlannerSettings):
            object.__setattr__(self, "planner", PlannerSettings(self.planner))
        object.__setattr__(self, "disturbances", tuple(self.disturbances))
        self._check_disturbances()
        self._check_task()
        self._check_outside_boxes("start.base", self.start)
        self._check_outside_boxes("goal.base", self.goal.base)
        if self.text is not None and not isinstance(self.text, str):
            raise FieldError(f"got {type(self.text).__name__}", key="text", expected="the TOML text or None")

    def _check_disturbances(self) -> None:
        if len(self.disturbances) > MAX_DISTURBANCES:
            raise FieldError(
                f"{len(self.disturbances)} disturbances",
                key="disturbances",
                expected=f"at most {MAX_DISTURBANCES} disturbances",
            )
        known = tuple(DISTURBANCE_KINDS.values())
        for i, disturbance in enumerate(self.disturbances):
            if not isinstance(disturbance, known):
                raise FieldError(
                    f"got {type(disturbance).__name__}",
                    key=f"disturbances[{i}]",
                    expected="a disturbance (" + ", ".join(DISTURBANCE_KINDS) + ")",
                )
            if isinstance(disturbance, BoxOffset) and disturbance.box >= len(self.terrain.boxes):
                raise FieldError(
                    f"box index {disturbance.box} is out of range, the terrain has "
                    f"{len(self.terrain.boxes)} boxes",
                    key=f"disturbances[{i}].box",
                    expected=_index_expectation(len(self.terrain.boxes)),
                )

    def _check_task(self) -> None:
        if not isinstance(self.task, Task):
            raise FieldError(f"got {type(self.task).__name__}", key="task", expected="a Task")
        if self.task.kind == "pose":
            start, goal = np.array(self.start.to_list()), np.array(self.goal.base.to_list())
            if np.max(np.abs(start - goal)) > 1e-6:
                raise FieldError(
                    f"the goal {goal.tolist()} is not the start {start.tolist()}",
                    key="goal.base",
                    expected="a pose task's goal equal to its start (the motion returns to where it began)",
                )

    def _check_outside_boxes(self, key: str, pose: BasePose) -> None:
        for i, box in enumerate(self.terrain.boxes):
            if box.contains_point(pose.position):
                raise FieldError(
                    f"torso position {pose.to_list()[:3]} lies inside terrain.boxes[{i}]",
                    key=key,
                    expected="a torso position outside every box",
                )

    @property
    def steppable_count(self) -> int:
        """The number of steppable boxes."""
        return len(self.terrain.steppable_boxes())


def _index_expectation(count: int) -> str:
    return "an index into terrain.boxes" + (f" in [0, {count - 1}]" if count else " (there are no boxes)")
