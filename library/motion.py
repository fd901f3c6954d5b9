"""Motions: time-sampled whole-body trajectories, and the strict ``cairn.motion/1`` JSON reader and writer.

A :class:`Motion` is the in-memory form of a ``cairn.motion/1`` document (see ``docs/formats.md``). Its arrays
are read-only numpy arrays; world frame (z up), metres, radians, seconds, newtons. Quaternions are unit
Hamilton quaternions in ``x, y, z, w`` order. Samples need not be uniform, but no gap between consecutive
samples exceeds :data:`MAX_SAMPLE_GAP_S`, so that a reader may interpolate linearly (:meth:`Motion.sample`).

The reader is strict: a wrong or unsupported ``format`` tag, a missing required key, a wrong type (a boolean
is never a number), an array of the wrong length or shape, a non-finite number, a non-unit quaternion or a
bad time axis is a :class:`~library.errors.MotionFormatError` naming the source, the field and what was
expected; so is a key that appears twice in one object, and a top-level key that is neither the format's,
nor one cairn adds (:data:`EXTENSION_KEYS`), nor a user's own ``x_*`` key. Those two kinds are kept in
:attr:`Motion.extra` and written back unchanged.

Limits, so that a motion file bounds the work it can cause: at most :data:`MAX_MOTION_SAMPLES` (200 000)
samples, every number of its arrays within +-1e6 (:data:`MAX_MOTION_VALUE`), at most
:data:`MAX_MOTION_BYTES` (300 MB) of JSON, nesting at most 64 deep
(:data:`scenarios.limits.MAX_NESTING_DEPTH`, checked on the text before the JSON parser runs, and in
``provenance`` and ``extra``), and numbers within the float range (an integer literal of more digits than
Python converts is an error naming its line).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
import re
import sys
import tempfile
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from library.errors import MotionFormatError, MotionMismatchError
from robots.model import RobotModel, load_robot
from scenarios.limits import (
    MAX_NESTING_DEPTH,
    describe_integer,
    json_skeleton,
    long_integer,
    nesting_violation,
    read_at_most,
    short_repr,
)

FORMAT_FAMILY = "cairn.motion"
FORMAT_MAJOR = 1
FORMAT = f"{FORMAT_FAMILY}/{FORMAT_MAJOR}"
"""The format tag this module reads and writes."""

MAX_SAMPLE_GAP_S = 0.05
"""The largest allowed time between consecutive samples [s]."""

QUATERNION_NORM_TOLERANCE = 1e-6
"""How far from 1 a quaternion's norm may be."""

NAME_PATTERN = re.compile(r"[A-Za-z0-9_.-]+")
"""What the ``name``, ``robot`` and ``scenario`` fields must match (in full)."""

MAX_MOTION_SAMPLES = 200_000
"""The most samples of a motion: 2.2 hours at the planner's 0.04 s (the planner checks it before sampling)."""

MAX_MOTION_VALUE = 1e6
"""The largest magnitude of any number of a motion's arrays (SI units: 1000 km, 1e6 rad, 1 MN), so that no
check overflows."""

MAX_MOTION_BYTES = 300_000_000
"""The largest motion document [bytes]: 200 000 samples with every optional array take about 270 MB."""

_GAP_SLACK_S = 1e-9
_FORMAT_TAG = re.compile(r"(?P<family>[a-z0-9_.]+)/(?P<major>[0-9]+)")

# The array fields: name -> the shape of one sample, "J" standing for len(joint_names), "F" for len(feet).
_REQUIRED_ARRAYS: dict[str, tuple[int | str, ...]] = {
    "base_position": (3,),
    "base_orientation": (4,),
    "joint_positions": ("J",),
    "contact": ("F",),
    "foot_positions": ("F", 3),
}
_OPTIONAL_ARRAYS: dict[str, tuple[int | str, ...]] = {
    "base_linear_velocity": (3,),
    "base_angular_velocity": (3,),
    "joint_velocities": ("J",),
    "contact_forces": ("F", 3),
}
_STRING_FIELDS = ("name", "robot", "scenario")
_KNOWN_KEYS = frozenset(
    {
        "format",
        *_STRING_FIELDS,
        "joint_names",
        "feet",
        "t",
        *_REQUIRED_ARRAYS,
        *_OPTIONAL_ARRAYS,
        "provenance",
        "frame",
    }
)
EXTENSION_KEYS = frozenset({"composition"})
"""Top-level keys cairn adds beside the format's (``composition``: what ``cairn compose --out`` composed)."""
EXTENSION_PREFIX = "x_"
"""The prefix of a user's own top-level keys (``x_note``), kept in ``extra`` as they are."""
MOTION_FRAMES = ("world", "relative")
"""A motion's ``frame``: tied to the terrain it was planned on, or planned from its own start (movable)."""


class _FieldError(MotionFormatError):
    """A bad field found building a :class:`Motion`; keeps the bare message to re-raise with a source."""

    def __init__(self, detail: str, field_name: str) -> None:
        self.detail = detail
        super().__init__(detail, field=field_name)


@dataclass(frozen=True)
class MotionSample:
    """The state of a motion at one time, interpolated between its samples.

    Attributes:
        time_s: The time [s], within ``[0, duration]``.
        base_position: Torso position, world frame [m], shape (3,).
        base_orientation: Torso orientation, unit quaternion x, y, z, w, world frame, shape (4,).
        joint_positions: Joint positions in the motion's ``joint_names`` order [rad], shape (J,).
        foot_positions: Foot frame positions in the motion's ``feet`` order, world frame [m], shape (F, 3).
        contact: Per foot, the contact flag of the latest sample at or before ``time_s``, shape (F,).
    """

    time_s: float
    base_position: np.ndarray
    base_orientation: np.ndarray
    joint_positions: np.ndarray
    foot_positions: np.ndarray
    contact: np.ndarray

    def __post_init__(self) -> None:
        n_feet = np.shape(self.contact)[0] if np.ndim(self.contact) == 1 else -1
        expected = {
            "base_position": (3,),
            "base_orientation": (4,),
            "foot_positions": (n_feet, 3),
        }
        for name, shape in expected.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(
                    f"MotionSample.{name}: expected shape {shape}, got {np.shape(getattr(self, name))}"
                )
        if np.ndim(self.joint_positions) != 1:
            raise ValueError("MotionSample.joint_positions: expected a vector")
        if np.asarray(self.contact).dtype != np.bool_:
            raise ValueError("MotionSample.contact: expected booleans")


@dataclass(frozen=True, eq=False)
class Motion:
    """A time-sampled whole-body trajectory (``cairn.motion/1``).

    Equality compares every field exactly (arrays element by element); motions are not hashable.

    Attributes:
        name: The motion's name, matching ``[A-Za-z0-9_.-]+``.
        robot: The robot model id (e.g. ``anymal_c``).
        scenario: The name of the scenario the motion was planned for.
        joint_names: The joint names, the column order of ``joint_positions`` and ``joint_velocities``.
        feet: The foot frame names, the order of ``contact``, ``foot_positions`` and ``contact_forces``.
        t: Sample times [s], shape (N,), 2 <= N <= 200 000: first 0, strictly increasing, gaps <= 0.05 s.
        base_position: Torso (floating-base frame) position, world frame [m], shape (N, 3).
        base_orientation: Torso orientation, unit quaternions x, y, z, w, world frame, shape (N, 4).
        joint_positions: Joint positions [rad], shape (N, J).
        contact: Whether each foot bears weight, shape (N, F), booleans.
        foot_positions: Foot frame positions, world frame [m], shape (N, F, 3).
        provenance: How the motion was made (free-form, JSON-compatible).
        base_linear_velocity: Torso linear velocity, world frame [m/s], shape (N, 3), or ``None``.
        base_angular_velocity: Torso angular velocity, world frame [rad/s], shape (N, 3), or ``None``.
        joint_velocities: Joint velocities [rad/s], shape (N, J), or ``None``.
        contact_forces: Contact forces on the feet, world frame [N], shape (N, F, 3), or ``None``.
        frame: ``world`` (tied to the terrain it was planned on) or ``relative`` (planned on a local frame
            from its own start; a composer may move it by a planar transform and a height offset), one of
            :data:`MOTION_FRAMES`. cairn's field (``"frame"`` in the document, ``world`` when absent).
        extra: Top-level document fields the format does not define, kept as read (JSON-compatible).
    """

    name: str
    robot: str
    scenario: str
    joint_names: tuple[str, ...]
    feet: tuple[str, ...]
    t: np.ndarray
    base_position: np.ndarray
    base_orientation: np.ndarray
    joint_positions: np.ndarray
    contact: np.ndarray
    foot_positions: np.ndarray
    provenance: dict[str, Any] = field(default_factory=dict)
    base_linear_velocity: np.ndarray | None = None
    base_angular_velocity: np.ndarray | None = None
    joint_velocities: np.ndarray | None = None
    contact_forces: np.ndarray | None = None
    frame: str = "world"
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in _STRING_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, str) or not NAME_PATTERN.fullmatch(value):
                raise _FieldError(f"got {value!r}, expected a string matching {NAME_PATTERN.pattern}", name)
        if self.frame not in MOTION_FRAMES:
            raise _FieldError(f"got {self.frame!r}, expected one of: {', '.join(MOTION_FRAMES)}", "frame")
        object.__setattr__(self, "joint_names", _names(self.joint_names, "joint_names"))
        object.__setattr__(self, "feet", _names(self.feet, "feet"))
        sizes = {"J": len(self.joint_names), "F": len(self.feet)}
        object.__setattr__(self, "t", _time_axis(self.t))
        n = len(self.t)
        for name, tail in {**_REQUIRED_ARRAYS, **_OPTIONAL_ARRAYS}.items():
            value = getattr(self, name)
            if value is None:
                if name in _REQUIRED_ARRAYS:
                    raise _FieldError("missing", name)
                continue
            shape = (n, *(sizes[d] if isinstance(d, str) else d for d in tail))
            object.__setattr__(self, name, _array(value, name, shape, boolean=name == "contact"))
        norms = np.linalg.norm(self.base_orientation, axis=1)
        bad = np.flatnonzero(np.abs(norms - 1.0) >= QUATERNION_NORM_TOLERANCE)
        if bad.size:
            raise _FieldError(
                f"sample {bad[0]} has norm {norms[bad[0]]!r}, expected unit quaternions (x, y, z, w) within "
                f"{QUATERNION_NORM_TOLERANCE}",
                f"base_orientation[{bad[0]}]",
            )
        for name in ("provenance", "extra"):
            value = getattr(self, name)
            if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
                raise _FieldError(f"got {type(value).__name__}, expected an object with string keys", name)
            _check_depth(value, name)
            object.__setattr__(self, name, copy.deepcopy(value))
        clash = sorted(set(self.extra) & _KNOWN_KEYS)
        if clash:
            raise _FieldError(f"keys {clash} are fields of the format, expected only other keys", "extra")
        unknown = sorted(key for key in self.extra if not _is_extension(key))
        if unknown:
            raise _FieldError(
                f"keys {unknown[:10]} are not extension keys, expected {', '.join(sorted(EXTENSION_KEYS))} "
                f"or keys starting with {EXTENSION_PREFIX!r}",
                "extra",
            )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Motion):
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if a is None or b is None or a.shape != b.shape or not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]

    @property
    def n_samples(self) -> int:
        """The number of samples N."""
        return len(self.t)

    @property
    def duration(self) -> float:
        """The time of the last sample [s]."""
        return float(self.t[-1])

    def sample(self, time_s: float) -> MotionSample:
        """The state at a time, interpolated linearly between the two samples around it.

        Positions are interpolated linearly, the orientation by spherical linear interpolation. The contact
        flags are those of the latest sample at or before the time (held, not interpolated).

        Args:
            time_s: The time [s]; clamped to ``[0, duration]``.

        Returns:
            The interpolated state.
        """
        time = min(max(float(time_s), 0.0), self.duration)
        latest = int(np.searchsorted(self.t, time, side="right")) - 1
        i = min(latest, self.n_samples - 2)
        alpha = (time - self.t[i]) / (self.t[i + 1] - self.t[i])

        def lerp(array: np.ndarray) -> np.ndarray:
            return (1.0 - alpha) * array[i] + alpha * array[i + 1]

        return MotionSample(
            time_s=time,
            base_position=lerp(self.base_position),
            base_orientation=_slerp(self.base_orientation[i], self.base_orientation[i + 1], alpha),
            joint_positions=lerp(self.joint_positions),
            foot_positions=lerp(self.foot_positions),
            contact=self.contact[latest].copy(),
        )

    def joint_order(self, robot: RobotModel) -> np.ndarray:
        """The column of ``joint_positions`` holding each of the robot's joints.

        Args:
            robot: The robot model.

        Returns:
            Indices into ``joint_names``, one per ``robot.joint_names`` entry, shape (12,).

        Raises:
            MotionMismatchError: When the motion's joint names are not the robot's (as sets).
        """
        return self._columns("joint names", self.joint_names, robot.joint_names, robot)

    def foot_order(self, robot: RobotModel) -> np.ndarray:
        """The column of ``feet`` (and of ``foot_positions``, ``contact``) holding each of the robot's feet.

        Args:
            robot: The robot model.

        Returns:
            Indices into ``feet``, one per ``robot.foot_names`` entry, shape (4,).

        Raises:
            MotionMismatchError: When the motion's feet are not the robot's (as sets): a motion planned for
                another foot point of the robot, or for another robot.
        """
        return self._columns("feet", self.feet, robot.foot_names, robot, "; plan it again for this model")

    def _columns(
        self, what: str, mine: tuple[str, ...], wanted: tuple[str, ...], robot: RobotModel, hint: str = ""
    ) -> np.ndarray:
        """The index in ``mine`` of each of ``wanted``; refused naming both when they differ as sets."""
        if sorted(mine) != sorted(wanted):
            raise MotionMismatchError(
                f"motion {self.name!r}: {what} {list(mine)} are not those of robot {robot.robot_id!r} "
                f"({list(wanted)}){hint}"
            )
        return np.array([mine.index(name) for name in wanted])

    def configurations(self, robot: RobotModel | None = None) -> np.ndarray:
        """Every sample's Pinocchio configuration, joints in the robot model's order.

        Args:
            robot: The robot model; the motion's ``robot`` model when ``None``.

        Returns:
            ``q`` per sample: base position, quaternion x, y, z, w, joint positions; shape (N, 19).

        Raises:
            MotionMismatchError: When the motion's joint names are not the robot's.
        """
        robot = load_robot(self.robot) if robot is None else robot
        order = self.joint_order(robot)
        return np.concatenate(
            [self.base_position, self.base_orientation, self.joint_positions[:, order]], axis=1
        )

    def configuration(self, index: int, robot: RobotModel | None = None) -> np.ndarray:
        """One sample's Pinocchio configuration, joints in the robot model's order.

        Args:
            index: The sample index (negative counts from the end).
            robot: The robot model; the motion's ``robot`` model when ``None``.

        Returns:
            ``q``: base position, quaternion x, y, z, w, joint positions; shape (19,).

        Raises:
            IndexError: When there is no such sample.
            MotionMismatchError: When the motion's joint names are not the robot's.
        """
        robot = load_robot(self.robot) if robot is None else robot
        order = self.joint_order(robot)
        return robot.configuration(
            self.base_position[index], self.base_orientation[index], self.joint_positions[index][order]
        )


def time_scaled(motion: Motion, factor: float) -> Motion:
    """The motion executed ``factor`` times faster: its time axis divided by ``factor``.

    The samples (poses, feet, contact flags) are the same, each reached ``factor`` times sooner, so the
    contact schedule scales with them; velocities, when the motion has them, are multiplied by ``factor``.
    The gaps between samples shrink, so the result is a valid ``cairn.motion/1`` motion.

    Args:
        motion: The motion.
        factor: The speed-up, > 0 (the ``time_scale`` disturbance allows [1, 4]).

    Returns:
        The faster motion (the motion itself when ``factor`` is 1).

    Raises:
        ValueError: When ``factor`` is not a finite positive number.
    """
    if not (isinstance(factor, int | float) and math.isfinite(factor) and factor > 0.0):
        raise ValueError(f"time_scaled: expected a positive finite factor, got {factor!r}")
    if factor == 1.0:
        return motion

    def faster(array: np.ndarray | None) -> np.ndarray | None:
        return None if array is None else array * factor

    return dataclasses.replace(
        motion,
        t=motion.t / factor,
        base_linear_velocity=faster(motion.base_linear_velocity),
        base_angular_velocity=faster(motion.base_angular_velocity),
        joint_velocities=faster(motion.joint_velocities),
    )


def touchdown_footholds(motion: Motion) -> np.ndarray:
    """Where the motion's feet touch down: the sole positions at the first sample of each later stance.

    A stance that begins after the first sample (a foot whose contact flag turns on) gives its first
    sample's foot position; the feet standing at the first sample are not touchdowns. A motion in which no
    foot touches down (it stands) gives the feet in contact at its first sample instead.

    Args:
        motion: The motion.

    Returns:
        The footholds in time order (then in ``feet`` order), world frame [m], shape (K, 3).
    """
    contact = motion.contact
    touchdown = contact[1:] & ~contact[:-1]
    samples, feet = np.nonzero(touchdown)
    if samples.size:
        return np.array(motion.foot_positions[samples + 1, feet])
    return np.array(motion.foot_positions[0][contact[0]]).reshape(-1, 3)


def motion_from_dict(document: Any, source: str = "<motion>") -> Motion:
    """Builds a motion from a parsed ``cairn.motion/1`` document, strictly.

    Args:
        document: The parsed JSON document (a dict).
        source: Where the document came from, for errors.

    Returns:
        The motion; ``composition`` and ``x_*`` top-level keys go to ``extra``.

    Raises:
        MotionFormatError: On any deviation from the format, naming the field and what was expected.
    """
    if not isinstance(document, dict):
        raise MotionFormatError(f"got {_kind(document)}, expected a JSON object", source=source)
    _check_format_tag(document, source)
    missing = [
        key
        for key in ("name", "robot", "scenario", "joint_names", "feet", "t", *_REQUIRED_ARRAYS)
        if key not in document
    ]
    if missing:
        raise MotionFormatError("required key is missing", source=source, field=missing[0])
    values: dict[str, Any] = {}
    for key in _STRING_FIELDS:
        if not isinstance(document[key], str):
            raise MotionFormatError(
                f"got {_kind(document[key])}, expected a string", source=source, field=key
            )
        values[key] = document[key]
    for key in ("joint_names", "feet"):
        items = document[key]
        if not isinstance(items, list) or not all(isinstance(item, str) for item in items):
            raise MotionFormatError(
                f"got {_kind(items)}, expected an array of strings", source=source, field=key
            )
        values[key] = tuple(items)
    sizes = {"J": len(values["joint_names"]), "F": len(values["feet"])}
    if isinstance(document["t"], list) and len(document["t"]) > MAX_MOTION_SAMPLES:
        raise MotionFormatError(
            f"has {len(document['t'])} samples, expected at most {MAX_MOTION_SAMPLES}",
            source=source,
            field="t",
        )
    values["t"] = _read_array(document["t"], "t", (), None, source, boolean=False)
    n = len(values["t"])
    if n < 2:
        raise MotionFormatError(f"has {n} samples, expected at least 2", source=source, field="t")
    for key, tail in {**_REQUIRED_ARRAYS, **_OPTIONAL_ARRAYS}.items():
        if key not in document:
            continue
        if document[key] is None and key in _OPTIONAL_ARRAYS:
            continue
        shape = tuple(sizes[d] if isinstance(d, str) else d for d in tail)
        values[key] = _read_array(document[key], key, shape, n, source, boolean=key == "contact")
    provenance = document.get("provenance", {})
    if not isinstance(provenance, dict):
        raise MotionFormatError(
            f"got {_kind(provenance)}, expected an object", source=source, field="provenance"
        )
    values["provenance"] = provenance
    frame = document.get("frame", "world")
    if not isinstance(frame, str):
        raise MotionFormatError(f"got {_kind(frame)}, expected a string", source=source, field="frame")
    values["frame"] = frame
    values["extra"] = {key: value for key, value in document.items() if key not in _KNOWN_KEYS}
    unknown = [key for key in values["extra"] if not _is_extension(key)]
    if unknown:
        raise MotionFormatError(
            f"unknown top-level key {unknown[0][:64]!r}: expected the format's keys, "
            f"{', '.join(sorted(EXTENSION_KEYS))} or a key of your own starting with {EXTENSION_PREFIX!r}",
            source=source,
        )
    try:
        return Motion(**values)
    except _FieldError as problem:
        raise MotionFormatError(problem.detail, source=source, field=problem.field) from None


def _is_extension(key: str) -> bool:
    return key in EXTENSION_KEYS or (key.startswith(EXTENSION_PREFIX) and len(key) > len(EXTENSION_PREFIX))


class _DuplicateKey(Exception):  # noqa: N818 - a signal from the parser's hook, never raised to a caller
    def __init__(self, key: str) -> None:
        self.key = key


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object, refusing a key it has twice (the parser would keep the last silently)."""
    document: dict[str, Any] = {}
    for key, value in pairs:
        if key in document:
            raise _DuplicateKey(key)
        document[key] = value
    return document


def motion_to_dict(motion: Motion) -> dict[str, Any]:
    """The ``cairn.motion/1`` document of a motion.

    Args:
        motion: The motion.

    Returns:
        A new JSON-compatible dict (Python floats, bools, lists; provenance and extra copied); optional arrays
        that are ``None`` are left out.
    """
    document: dict[str, Any] = {
        "format": FORMAT,
        "name": motion.name,
        "robot": motion.robot,
        "scenario": motion.scenario,
        "joint_names": list(motion.joint_names),
        "feet": list(motion.feet),
        "frame": motion.frame,
    }
    for key in ("t", *_REQUIRED_ARRAYS, *_OPTIONAL_ARRAYS):
        value = getattr(motion, key)
        if value is not None:
            document[key] = value.tolist()
    document["provenance"] = copy.deepcopy(motion.provenance)  # the caller's to change, not the motion's
    document.update(copy.deepcopy(motion.extra))
    return document


def motion_content_sha256(motion: Motion) -> str:
    """The sha256 hex digest of what a motion *does*: everything the validator judges, not its metadata.

    The digest covers ``robot``, ``scenario``, ``joint_names``, ``feet``, ``t`` and every array (the optional
    ones when present), exactly (the float64 bytes; a motion read back from its JSON text has the same
    digest). It leaves out ``name``, ``provenance`` and ``extra``, which say how a motion was made or what it
    is called, so renaming a motion or adding to its provenance keeps its content digest: a validation
    report stays the report of the motion (:attr:`~library.validator.ValidationReport.motion_sha256`).

    Args:
        motion: The motion.

    Returns:
        The hex digest.
    """
    digest = hashlib.sha256()
    header = {
        "format": FORMAT,
        "robot": motion.robot,
        "scenario": motion.scenario,
        "joint_names": list(motion.joint_names),
        "feet": list(motion.feet),
    }
    digest.update(json.dumps(header, sort_keys=True).encode("utf-8"))
    for key in ("t", *_REQUIRED_ARRAYS, *_OPTIONAL_ARRAYS):
        value = getattr(motion, key)
        if value is None:
            digest.update(f"|{key}:absent".encode())
            continue
        array = np.ascontiguousarray(value, dtype=np.uint8 if value.dtype == bool else "<f8")
        digest.update(f"|{key}:{array.dtype.str}{array.shape}".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def motion_from_json(text: str, source: str = "<motion>") -> Motion:
    """Parses a ``cairn.motion/1`` JSON document.

    Args:
        text: The JSON text.
        source: Where the text came from, for errors.

    Returns:
        The motion.

    Raises:
        MotionFormatError: When the text is over the limits (see the module docstring), not JSON (``NaN``
            and ``Infinity`` are rejected) or not a valid motion.
    """
    if len(text) > MAX_MOTION_BYTES:
        raise MotionFormatError(
            f"is more than {MAX_MOTION_BYTES} characters, expected at most {MAX_MOTION_BYTES} bytes",
            source=source,
        )
    skeleton = json_skeleton(text)
    line = nesting_violation(skeleton)
    if line is not None:
        raise MotionFormatError(
            f"line {line}: arrays or objects nested more than {MAX_NESTING_DEPTH} deep, expected at most "
            f"{MAX_NESTING_DEPTH} levels of nesting",
            source=source,
        )
    try:
        document = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_unique_keys)
    except _DuplicateKey as duplicate:
        raise MotionFormatError(
            f"the key {duplicate.key[:64]!r} appears twice in one object, expected each key once",
            source=source,
        ) from None
    except json.JSONDecodeError as error:
        raise MotionFormatError(
            f"not valid JSON: {error.msg} at line {error.lineno} column {error.colno}", source=source
        ) from None
    except RecursionError as error:  # the nesting check above keeps the parser from recursing this deep
        raise MotionFormatError(
            f"not valid JSON: nested too deeply to parse, expected at most {MAX_NESTING_DEPTH} levels",
            source=source,
        ) from error
    except ValueError as error:
        raise _number_error(skeleton, error, source) from error
    return motion_from_dict(document, source)


def _number_error(skeleton: str, error: ValueError, source: str) -> MotionFormatError:
    """The error for a literal the JSON parser refused: ``NaN``/``Infinity``, or an integer too long."""
    limit = sys.get_int_max_str_digits()
    found = long_integer(skeleton, limit) if limit else None
    if found is None:
        return MotionFormatError(f"not valid JSON: {error}", source=source)
    line, digits = found
    return MotionFormatError(
        f"line {line}: an integer of {digits} digits, expected a finite number (at most {limit} digits)",
        source=source,
    )


def motion_to_json(motion: Motion) -> str:
    """The ``cairn.motion/1`` JSON text of a motion: one sample per line, floats at full precision.

    Args:
        motion: The motion.

    Returns:
        The JSON text, ending with a newline; :func:`motion_from_json` reads back an equal motion.

    Raises:
        ValueError: When ``provenance`` or ``extra`` hold values JSON cannot represent.
    """
    document = motion_to_dict(motion)
    try:
        json.dumps(document["provenance"], allow_nan=False)
        json.dumps(motion.extra, allow_nan=False)
    except TypeError as error:
        raise ValueError(
            f"motion {motion.name!r}: provenance or extra is not JSON-compatible: {error}"
        ) from None
    lines = []
    for key, value in document.items():
        if key in _REQUIRED_ARRAYS or key in _OPTIONAL_ARRAYS:
            rows = ",\n    ".join(json.dumps(row, allow_nan=False) for row in value)
            text = f"[\n    {rows}\n  ]"
        else:
            text = json.dumps(value, allow_nan=False)
        lines.append(f"  {json.dumps(key)}: {text}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def load_motion(path: str | Path) -> Motion:
    """Reads a ``cairn.motion/1`` file.

    Args:
        path: The file.

    Returns:
        The motion.

    Raises:
        MotionFormatError: When the file is missing or unreadable, larger than :data:`MAX_MOTION_BYTES`, not
            UTF-8, or not a valid motion.
    """
    path = Path(path)
    source = str(path)
    if not path.exists():
        raise MotionFormatError("no such file, expected an existing motion file", source=source)
    if path.is_dir():
        raise MotionFormatError("is a directory, expected a motion file", source=source)
    try:
        data = read_at_most(path, MAX_MOTION_BYTES)
    except OSError as error:
        raise MotionFormatError(f"cannot read: {error.strerror or error}", source=source) from error
    if data is None:
        raise MotionFormatError(
            f"the file is larger than {MAX_MOTION_BYTES} bytes, expected a motion file of at most that",
            source=source,
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise MotionFormatError(
            f"not UTF-8 text (byte {error.start}: {error.reason}), expected a UTF-8 JSON file", source=source
        ) from None
    return motion_from_json(text, source)


def save_motion(motion: Motion, path: str | Path) -> Path:
    """Writes a motion as a ``cairn.motion/1`` file, atomically (a temporary file, then a rename).

    Args:
        motion: The motion.
        path: The file to write; its directory must exist. An existing file is replaced.

    Returns:
        The path written.

    Raises:
        OSError: When the file cannot be written (no partial file is left behind).
        ValueError: When ``provenance`` or ``extra`` hold values JSON cannot represent.
    """
    return write_text_atomically(path, motion_to_json(motion))


def write_text_atomically(path: str | Path, text: str) -> Path:
    """Writes a text file so that readers see either the old file or the whole new one.

    The text goes to a temporary file in the same folder, is synced to disk, then replaces ``path``.

    Args:
        path: The file to write.
        text: Its new content (UTF-8).

    Returns:
        The path.
    """
    path = Path(path)
    handle, temp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as file:
            file.write(text)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temp_name, path)
    except BaseException:
        Path(temp_name).unlink(missing_ok=True)
        raise
    return path


def _check_format_tag(document: dict[str, Any], source: str) -> None:
    if "format" not in document:
        raise MotionFormatError(
            f"required key is missing, expected {FORMAT!r}", source=source, field="format"
        )
    tag = document["format"]
    match = _FORMAT_TAG.fullmatch(tag) if isinstance(tag, str) else None
    if match is None or match["family"] != FORMAT_FAMILY:
        raise MotionFormatError(f"got {tag!r}, expected {FORMAT!r}", source=source, field="format")
    if int(match["major"]) != FORMAT_MAJOR:
        raise MotionFormatError(
            f"unsupported major version {match['major']} ({tag!r}), expected {FORMAT!r}",
            source=source,
            field="format",
        )


def _read_array(
    value: Any, key: str, tail: tuple[int, ...], n: int | None, source: str, *, boolean: bool
) -> np.ndarray:
    """Checks a JSON array of N samples, each of shape ``tail``, and returns it as a numpy array."""
    if not isinstance(value, list):
        raise MotionFormatError(f"got {_kind(value)}, expected an array", source=source, field=key)
    if n is not None and len(value) != n:
        raise MotionFormatError(
            f"has {len(value)} samples, expected {n} (the length of t)", source=source, field=key
        )
    leaf = "a boolean" if boolean else "a number"
    for i, item in enumerate(value):
        _check_nested(item, tail, f"{key}[{i}]", leaf, source)
    if not value:
        return np.zeros((0, *tail), dtype=bool if boolean else float)
    return np.array(value, dtype=bool if boolean else float)


def _check_nested(item: Any, shape: tuple[int, ...], key: str, leaf: str, source: str) -> None:
    if not shape:
        ok = isinstance(item, bool) if leaf == "a boolean" else _is_number(item)
        if not ok:
            raise MotionFormatError(f"got {_kind(item)}, expected {leaf}", source=source, field=key)
        if not isinstance(item, bool) and not _is_finite(item):
            raise MotionFormatError(
                f"got {short_repr(item)}, expected a finite number", source=source, field=key
            )
        return
    if not isinstance(item, list) or len(item) != shape[0]:
        got = f"{len(item)} elements" if isinstance(item, list) else _kind(item)
        what = " x ".join(str(s) for s in shape)
        raise MotionFormatError(
            f"got {got}, expected an array of {what} ({leaf[2:]}s)", source=source, field=key
        )
    for j, sub in enumerate(item):
        _check_nested(sub, shape[1:], f"{key}[{j}]", leaf, source)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_finite(value: int | float) -> bool:
    """Whether a number is finite as a float (an integer beyond the float range is not)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _check_depth(value: dict[str, Any], key: str) -> None:
    """Rejects a free-form object (``provenance``, ``extra``) nested more than the limit deep."""
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if depth > MAX_NESTING_DEPTH:
            raise _FieldError(f"is nested more than {MAX_NESTING_DEPTH} deep, expected at most that", key)
        if isinstance(item, dict):
            stack.extend((inner, depth + 1) for inner in item.values() if isinstance(inner, dict | list))
        elif isinstance(item, list | tuple):
            stack.extend((inner, depth + 1) for inner in item if isinstance(inner, dict | list | tuple))


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"boolean {value!r}".lower()
    if isinstance(value, list):
        return f"an array of {len(value)} elements"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, str):
        return f"string {short_repr(value)}"
    if isinstance(value, int) and abs(value) >= 10**20:
        return describe_integer(value)
    return f"{type(value).__name__} {short_repr(value)}"


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a finite number")


def _names(value: Any, key: str) -> tuple[str, ...]:
    if isinstance(value, str) or not all(isinstance(item, str) and item for item in value):
        raise _FieldError(f"got {value!r}, expected a sequence of non-empty strings", key)
    names = tuple(value)
    if not names:
        raise _FieldError("is empty, expected at least one name", key)
    if len(set(names)) != len(names):
        raise _FieldError(f"has duplicates in {list(names)}, expected distinct names", key)
    return names


def _time_axis(value: Any) -> np.ndarray:
    t = _array(value, "t", None, boolean=False)
    if t.ndim != 1 or len(t) < 2:
        raise _FieldError(f"got shape {t.shape}, expected a vector of at least 2 sample times", "t")
    if len(t) > MAX_MOTION_SAMPLES:
        raise _FieldError(f"has {len(t)} samples, expected at most {MAX_MOTION_SAMPLES}", "t")
    if t[0] != 0.0:
        raise _FieldError(f"starts at {t[0]!r}, expected 0", "t[0]")
    gaps = np.diff(t)
    bad = np.flatnonzero(gaps <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise _FieldError(f"{t[i]!r} follows {t[i - 1]!r}, expected strictly increasing times", f"t[{i}]")
    bad = np.flatnonzero(gaps > MAX_SAMPLE_GAP_S + _GAP_SLACK_S)
    if bad.size:
        i = int(bad[0]) + 1
        raise _FieldError(
            f"gap of {gaps[i - 1]!r} s after t[{i - 1}], expected gaps of at most {MAX_SAMPLE_GAP_S} s",
            f"t[{i}]",
        )
    return t


def _array(value: Any, key: str, shape: tuple[int, ...] | None, *, boolean: bool) -> np.ndarray:
    """A read-only copy of an array field, checked for shape, dtype and finiteness."""
    try:
        array = np.array(value)
    except (TypeError, ValueError):
        raise _FieldError(f"got {type(value).__name__}, expected an array", key) from None
    if not boolean:
        if array.dtype.kind not in "iuf":
            raise _FieldError(f"got dtype {array.dtype}, expected numbers", key)
        array = array.astype(float)
    if shape is not None and array.shape != shape:
        raise _FieldError(f"got shape {array.shape}, expected {shape}", key)
    if boolean:
        if array.dtype != np.bool_:
            raise _FieldError(f"got dtype {array.dtype}, expected booleans", key)
    elif not np.all(np.isfinite(array)):
        index = tuple(int(i) for i in np.argwhere(~np.isfinite(array))[0])
        raise _FieldError(
            f"got {array[index]!r}, expected finite numbers", key + "".join(f"[{i}]" for i in index)
        )
    elif array.size and np.abs(array).max() > MAX_MOTION_VALUE:
        index = tuple(int(i) for i in np.argwhere(np.abs(array) > MAX_MOTION_VALUE)[0])
        raise _FieldError(
            f"got {float(array[index])!r}, expected numbers within +-{MAX_MOTION_VALUE:g}",
            key + "".join(f"[{i}]" for i in index),
        )
    array.flags.writeable = False
    return array


def _slerp(q0: np.ndarray, q1: np.ndarray, alpha: float) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions (x, y, z, w) along the shorter arc."""
    dot = float(q0 @ q1)
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = (1.0 - alpha) * q0 + alpha * q1
    else:
        theta = math.acos(dot)
        q = (math.sin((1.0 - alpha) * theta) * q0 + math.sin(alpha * theta) * q1) / math.sin(theta)
    return q / np.linalg.norm(q)
