"""What a scenario asks the planner for: its ``[task]`` table.

Three kinds of task (the table is optional; without it a scenario is a ``travel`` task in the ``world``
frame, as every scenario before the table was):

* ``travel``: get the torso from the start to the goal, a crawl over the terrain (the default);
* ``pose``: a whole-body pose motion with all four feet fixed at their nominal footholds under the start
  pose: the torso passes through ``keyframes`` (offsets from the start pose) and returns to the start pose;
  the scenario's goal must be its start;
* ``reposition``: move each foot, one at a time, from ``feet_start`` to ``feet_goal`` (foot-frame positions,
  world frame [m]) while the torso goes from the start pose to the goal pose; the composer's repositioning
  gait between two motions whose footholds do not meet.

``frame`` says how the motion may be used: ``world`` (tied to the terrain it was planned on, like the
stepping stones) or ``relative`` (planned on a local frame from its own start; a composer may move it by
a planar transform and a height offset onto where the robot stands).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from scenarios import _checks
from scenarios.errors import FieldError

__all__ = [
    "FRAMES",
    "MAX_KEYFRAMES",
    "TASK_KINDS",
    "PoseKeyframe",
    "Task",
]

TASK_KINDS: tuple[str, ...] = ("travel", "pose", "reposition")
"""The task kinds, in the order the docs list them."""

FRAMES: tuple[str, ...] = ("world", "relative")
"""The frames a motion may be planned in."""

MAX_KEYFRAMES = 64
"""The most keyframes of a pose task (a bound on the work a scenario can cause)."""

MAX_KEYFRAME_TIME_S = 120.0
"""The latest keyframe time [s]."""

MAX_POSE_OFFSET_M = 0.5
"""The largest torso offset of a keyframe from the start pose, per axis [m]."""

MAX_POSE_ANGLE_RAD = 1.0
"""The largest roll, pitch or yaw of a keyframe relative to the start pose [rad]."""


@dataclass(frozen=True)
class PoseKeyframe:
    """A torso pose a pose task passes through.

    Attributes:
        t: Time after the start of the motion [s], in (0, 120].
        offset: The torso's ``(dx, dy, dz, roll, pitch, yaw)`` relative to the start pose [m, rad]: the
            position offset in the start pose's heading frame (x forward, y left, z up), the angles
            about the start's heading frame's axes (roll about x, pitch about y, yaw about z, applied
            z-y-x). Positions within +-0.5 m, angles within +-1 rad.
    """

    t: float
    offset: tuple[float, float, float, float, float, float]

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "t", _checks.number(self.t, "t", positive=True, maximum=MAX_KEYFRAME_TIME_S, unit="s")
        )
        values = _checks.vector(self.offset, "offset", 6)
        for i, value in enumerate(values):
            bound, unit = (MAX_POSE_OFFSET_M, "m") if i < 3 else (MAX_POSE_ANGLE_RAD, "rad")
            if abs(value) > bound:
                raise FieldError(
                    f"got {value!r}", key=f"offset[{i}]", expected=f"a number within +-{bound:g} {unit}"
                )
        object.__setattr__(self, "offset", values)

    def to_dict(self) -> dict[str, object]:
        """The keyframe as its TOML table's fields."""
        return {"t": self.t, "offset": list(self.offset)}


Foothold = tuple[float, float, float]
Footholds = tuple[Foothold, Foothold, Foothold, Foothold]


@dataclass(frozen=True)
class Task:
    """A scenario's task.

    Attributes:
        kind: ``travel``, ``pose`` or ``reposition`` (:data:`TASK_KINDS`).
        frame: ``world`` or ``relative`` (:data:`FRAMES`), recorded in the planned motion.
        keyframes: A pose task's torso keyframes, at least one, at strictly increasing times; empty for
            the other kinds.
        feet_start: A reposition task's foot-frame positions at the start, world frame [m], in the order
            LF, RF, LH, RH (a motion's ``feet``); ``None`` for the other kinds.
        feet_goal: A reposition task's foot-frame positions at the end, same frame and order.
    """

    kind: Literal["travel", "pose", "reposition"] = "travel"
    frame: Literal["world", "relative"] = "world"
    keyframes: tuple[PoseKeyframe, ...] = field(default=())
    feet_start: Footholds | None = None
    feet_goal: Footholds | None = None

    def __post_init__(self) -> None:
        if self.kind not in TASK_KINDS:
            raise FieldError(f"unknown task kind {self.kind!r}", key="kind", expected=_one_of(TASK_KINDS))
        if self.frame not in FRAMES:
            raise FieldError(f"unknown frame {self.frame!r}", key="frame", expected=_one_of(FRAMES))
        object.__setattr__(self, "keyframes", tuple(self.keyframes))
        self._check_keyframes()
        for key in ("feet_start", "feet_goal"):
            value = getattr(self, key)
            if self.kind != "reposition":
                if value is not None:
                    raise FieldError(
                        f"{key} is given for a {self.kind} task",
                        key=key,
                        expected='no feet_start or feet_goal except for kind = "reposition"',
                    )
                continue
            if value is None:
                raise FieldError(
                    "missing required key", key=key, expected="4 foot positions [[x, y, z], ...]"
                )
            if len(value) != 4:
                raise FieldError(
                    f"got {len(value)} feet", key=key, expected="4 foot positions (LF, RF, LH, RH)"
                )
            footholds = tuple(
                _checks.vector(foot, f"{key}[{i}]", 3, minimum=-1000.0, maximum=1000.0, unit="m")
                for i, foot in enumerate(value)
            )
            object.__setattr__(self, key, footholds)

    def _check_keyframes(self) -> None:
        if self.kind != "pose":
            if self.keyframes:
                raise FieldError(
                    f"keyframes are given for a {self.kind} task",
                    key="keyframes",
                    expected='no keyframes except for kind = "pose"',
                )
            return
        if not self.keyframes:
            raise FieldError("no keyframes", key="keyframes", expected="one or more [[task.keyframes]]")
        if len(self.keyframes) > MAX_KEYFRAMES:
            raise FieldError(
                f"{len(self.keyframes)} keyframes", key="keyframes", expected=f"at most {MAX_KEYFRAMES}"
            )
        previous = 0.0
        for i, keyframe in enumerate(self.keyframes):
            if not isinstance(keyframe, PoseKeyframe):
                raise FieldError(
                    f"got {type(keyframe).__name__}", key=f"keyframes[{i}]", expected="a PoseKeyframe"
                )
            if keyframe.t <= previous:
                raise FieldError(
                    f"t = {keyframe.t!r} is not after the previous keyframe's ({previous!r})",
                    key=f"keyframes[{i}].t",
                    expected="keyframe times strictly increasing, after 0",
                )
            previous = keyframe.t

    @property
    def is_default(self) -> bool:
        """Whether this is the task of a scenario without a ``[task]`` table."""
        return self == Task()

    def to_dict(self) -> dict[str, object]:
        """The task as its TOML table's scalar fields (keyframes apart)."""
        values: dict[str, object] = {"kind": self.kind, "frame": self.frame}
        if self.feet_start is not None and self.feet_goal is not None:
            values["feet_start"] = [list(foot) for foot in self.feet_start]
            values["feet_goal"] = [list(foot) for foot in self.feet_goal]
        return values


def _one_of(values: tuple[str, ...]) -> str:
    return "one of: " + ", ".join(values)
