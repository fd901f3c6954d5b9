"""Disturbances: what the simulator does differently from what the planner assumed.

Only the simulator applies these; the planner never sees them. In a scenario file each is a
``[[disturbances]]`` table with a ``kind`` and that kind's fields; a scenario holds at most 100
(:data:`~scenarios.limits.MAX_DISTURBANCES`). Units: metres, radians, seconds, newtons, kilograms. The
fields (this is the project's definition of them; every number is finite and within the range given, each
element of a vector too, see :data:`FIELD_RANGES`):

``push`` (:class:`Push`) — an external force on the torso.
    ``at`` [s], in [0, 10000]: when the push starts, after the start of execution; or ``{ step = K, phase =
    P }`` (:mod:`scenarios.step_time`): the moment a fraction ``P`` in [0, 1) of the way through the
    ``K``-th step of the executed motion (``K`` from 0; a step from its lift-off to the next lift-off),
    resolved when the motion is run.
    ``duration`` [s], in (0, 10000]: how long the force is applied.
    ``force`` [N], 3 numbers, each in [-10000, 10000]: the force, world frame, applied at the torso's
    origin (no torque).

``box_offset`` (:class:`BoxOffset`) — a misplaced box: the simulator moves box ``box`` by ``offset`` from
where the planner (and the scenario's terrain) believes it to be.
    ``box``, an integer in [0, 1999]: the index into ``terrain.boxes``.
    ``offset`` [m], 3 numbers, each in [-10, 10]: the displacement, world frame.

``friction`` (:class:`Friction`) — the contact friction coefficient of every foot-terrain contact.
    ``value``, in (0, 10]: the Coulomb coefficient (dimensionless).

``payload`` (:class:`Payload`) — an unmodelled point mass rigidly attached to the torso.
    ``mass`` [kg], in (0, 1000].
    ``offset`` [m], 3 numbers, each in [-10, 10], optional (default ``[0, 0, 0]``): its position, base
    (torso) frame.

``sensor_noise`` (:class:`SensorNoise`) — zero-mean Gaussian noise on the estimated state the controller
receives, drawn independently per sample and component; every standard deviation is optional, in [0, 10],
default 0 (no noise).
    ``base_position_std`` [m]: on the torso position, world frame.
    ``base_orientation_std`` [rad]: on the torso orientation, as a rotation vector in the base frame.
    ``base_linear_velocity_std`` [m/s]: on the torso linear velocity, world frame.
    ``base_angular_velocity_std`` [rad/s]: on the torso angular velocity, world frame.
    ``joint_position_std`` [rad]: on every joint position.
    ``joint_velocity_std`` [rad/s]: on every joint velocity.
    ``seed``, an integer in [0, 2**63 - 1], optional (default 0): the seed of the noise generator
    (``numpy.random.default_rng(seed)``).

``latency`` (:class:`Latency`) — the estimated state reaches the controller late.
    ``delay`` [s], in [0, 0.5]: how old the state is when it arrives.

The kinds of the gap between the offline plan and its online execution (issue 14):

``start_offset`` (:class:`StartOffset`) — the simulated robot starts away from the motion's first pose; the
motion is not moved to it (it still starts at the scenario's start).
    ``position`` [m], 2 numbers, each in [-0.5, 0.5], optional (default ``[0, 0]``): the torso's
    displacement along the motion's first heading (x forward, y left).
    ``yaw`` [rad], in [-0.8, 0.8], optional (default 0): the torso's extra turn about the vertical.

``resample`` (:class:`Resample`) — the controller is given the motion resampled coarsely (its samples at 0,
``interval``, 2 ``interval``, ... and the last one, each with its contact flags) and interpolates the rest;
the simulation and the checks keep the original motion.
    ``interval`` [s], in [0.1, 0.5]: the time between the samples the controller receives.

``time_scale`` (:class:`TimeScale`) — the motion is executed ``factor`` times faster: its time axis (and its
contact schedule) divided by ``factor``; the controller and the checks both use the faster motion.
    ``factor``, in [1, 4] (dimensionless).

``terrain_patch`` (:class:`TerrainPatch`) — an unmapped box in the simulated world only (the planner and the
controllers' terrain never see it), steppable on its top face.
    ``center`` [m], 3 numbers, each in [-1000, 1000]: its centre, world frame.
    ``size`` [m], 3 numbers, each in (0, 2]: its edge lengths along its own axes.
    ``yaw``, ``pitch``, ``roll`` [rad], each in [-0.5, 0.5], optional (default 0): its orientation,
    ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (a tilted patch is a wedge).

``model_error`` (:class:`ModelError`) — the simulated robot differs from the model the controllers use
(their Pinocchio model is unchanged).
    ``mass_scale``, in [0.5, 1.5], optional (default 1): every robot body's mass and inertia scaled.
    ``com_offset`` [m], 3 numbers, each in [-0.1, 0.1], optional (default ``[0, 0, 0]``): the torso's centre
    of mass moved, base frame (its inertia about it unchanged).
    ``torque_scale``, in (0, 1.5], optional (default 1): every motor's gain and torque limit scaled (a
    commanded torque ``tau`` gives ``torque_scale * tau``, at most ``torque_scale`` times the URDF limit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from scenarios import _checks
from scenarios.limits import INT64_MAX, MAX_BOXES, MAX_COORDINATE_M
from scenarios.step_time import StepTime

Vector3 = tuple[float, float, float]

MAX_TIME_S = 10_000.0
"""The latest push start and the longest push [s]: the longest motion (200 000 samples 0.05 s apart)."""

MAX_FORCE_N = 10_000.0
"""The largest push force component [N], some 20 times the robot's weight."""

MAX_OFFSET_M = 10.0
"""The largest component of a box offset or a payload position [m]."""

MAX_DELAY_S = 0.5
"""The longest latency [s]."""

MAX_START_OFFSET_M = 0.5
"""The largest component of a start offset [m]."""

MAX_START_YAW_RAD = 0.8
"""The largest start yaw offset [rad] (about 46 degrees)."""

MAX_PATCH_SIZE_M = 2.0
"""The longest edge of a terrain patch [m]."""

MAX_PATCH_ANGLE_RAD = 0.5
"""The largest yaw, pitch or roll of a terrain patch [rad] (about 29 degrees)."""


@dataclass(frozen=True)
class NumberRange:
    """The allowed values of a number field (or of each element of a vector field).

    Attributes:
        minimum: The smallest value (inclusive, or exclusive when ``positive``).
        maximum: The largest value (inclusive).
        unit: The unit, for errors (empty when dimensionless).
        positive: Whether the value must be strictly greater than zero (``minimum`` is then 0).
    """

    minimum: float
    maximum: float
    unit: str = ""
    positive: bool = False

    def check(self, value: Any, key: str) -> float:
        """Checks one number.

        Args:
            value: The value.
            key: The field's name, for the error.

        Returns:
            The value as a float.

        Raises:
            FieldError: When it is not a finite number in the range.
        """
        minimum = None if self.positive else self.minimum
        return _checks.number(
            value, key, minimum=minimum, maximum=self.maximum, positive=self.positive, unit=self.unit
        )

    def check_vector(self, value: Any, key: str, length: int = 3) -> tuple[float, ...]:
        """Checks a vector (3 numbers unless ``length`` says otherwise), every element in the range.

        Args:
            value: The value.
            key: The field's name, for the error.
            length: The number of elements.

        Returns:
            The elements as floats.

        Raises:
            FieldError: When it is not ``length`` finite numbers in the range.
        """
        minimum = None if self.positive else self.minimum
        return _checks.vector(
            value, key, length, minimum=minimum, maximum=self.maximum, positive=self.positive, unit=self.unit
        )


FIELD_RANGES: dict[str, dict[str, NumberRange]] = {
    "push": {
        "at": NumberRange(0.0, MAX_TIME_S, "s"),
        "duration": NumberRange(0.0, MAX_TIME_S, "s", positive=True),
        "force": NumberRange(-MAX_FORCE_N, MAX_FORCE_N, "N"),
    },
    "box_offset": {"offset": NumberRange(-MAX_OFFSET_M, MAX_OFFSET_M, "m")},
    "friction": {"value": NumberRange(0.0, 10.0, positive=True)},
    "payload": {
        "mass": NumberRange(0.0, 1000.0, "kg", positive=True),
        "offset": NumberRange(-MAX_OFFSET_M, MAX_OFFSET_M, "m"),
    },
    "sensor_noise": {
        "base_position_std": NumberRange(0.0, 10.0, "m"),
        "base_orientation_std": NumberRange(0.0, 10.0, "rad"),
        "base_linear_velocity_std": NumberRange(0.0, 10.0, "m/s"),
        "base_angular_velocity_std": NumberRange(0.0, 10.0, "rad/s"),
        "joint_position_std": NumberRange(0.0, 10.0, "rad"),
        "joint_velocity_std": NumberRange(0.0, 10.0, "rad/s"),
    },
    "latency": {"delay": NumberRange(0.0, MAX_DELAY_S, "s")},
    "start_offset": {
        "position": NumberRange(-MAX_START_OFFSET_M, MAX_START_OFFSET_M, "m"),
        "yaw": NumberRange(-MAX_START_YAW_RAD, MAX_START_YAW_RAD, "rad"),
    },
    "resample": {"interval": NumberRange(0.1, 0.5, "s")},
    "time_scale": {"factor": NumberRange(1.0, 4.0)},
    "terrain_patch": {
        "center": NumberRange(-MAX_COORDINATE_M, MAX_COORDINATE_M, "m"),
        "size": NumberRange(0.0, MAX_PATCH_SIZE_M, "m", positive=True),
        "yaw": NumberRange(-MAX_PATCH_ANGLE_RAD, MAX_PATCH_ANGLE_RAD, "rad"),
        "pitch": NumberRange(-MAX_PATCH_ANGLE_RAD, MAX_PATCH_ANGLE_RAD, "rad"),
        "roll": NumberRange(-MAX_PATCH_ANGLE_RAD, MAX_PATCH_ANGLE_RAD, "rad"),
    },
    "model_error": {
        "mass_scale": NumberRange(0.5, 1.5),
        "com_offset": NumberRange(-0.1, 0.1, "m"),
        "torque_scale": NumberRange(0.0, 1.5, positive=True),
    },
}
"""The range of every number field of every disturbance kind, by kind and field (the module docstring's)."""

INTEGER_RANGES: dict[str, dict[str, tuple[int, int]]] = {
    "box_offset": {"box": (0, MAX_BOXES - 1)},
    "sensor_noise": {"seed": (0, INT64_MAX)},
}
"""The range ``(minimum, maximum)`` of every integer field, by kind and field (both inclusive)."""


def _number(kind: str, name: str, value: Any) -> float:
    return FIELD_RANGES[kind][name].check(value, name)


def _vector(kind: str, name: str, value: Any, length: int = 3) -> tuple[float, ...]:
    return FIELD_RANGES[kind][name].check_vector(value, name, length)


def _integer(kind: str, name: str, value: Any) -> int:
    minimum, maximum = INTEGER_RANGES[kind][name]
    return _checks.integer(value, name, minimum=minimum, maximum=maximum)


class _Disturbance:
    """Behaviour shared by the disturbance classes: ``kind`` and :meth:`to_dict`."""

    kind: ClassVar[str]

    def to_dict(self) -> dict[str, Any]:
        """The disturbance as the table of a scenario file.

        Returns:
            ``{"kind": ..., field: value, ...}`` with vectors as lists, every field included.
        """
        result: dict[str, Any] = {"kind": self.kind}
        for f in fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if isinstance(value, StepTime):
                value = value.to_dict()
            result[f.name] = list(value) if isinstance(value, tuple) else value
        return result


@dataclass(frozen=True)
class Push(_Disturbance):
    """A force on the torso, world frame.

    Attributes:
        at: The start time after the start of execution [s], in [0, 10000], or a :class:`StepTime` (resolved
            against the executed motion, :meth:`resolved`).
        duration: How long the force acts [s], in (0, 10000].
        force: The force, world frame [N], each component in [-10000, 10000].
    """

    kind: ClassVar[str] = "push"
    at: float | StepTime
    duration: float
    force: Vector3

    def __post_init__(self) -> None:
        at = self.at
        at = StepTime.of(at) if isinstance(at, dict | StepTime) else _number(self.kind, "at", at)
        object.__setattr__(self, "at", at)
        object.__setattr__(self, "duration", _number(self.kind, "duration", self.duration))
        object.__setattr__(self, "force", _vector(self.kind, "force", self.force))

    def resolved(self, lift_offs_s: np.ndarray, duration_s: float) -> Push:
        """This push with a step time resolved to seconds (itself when ``at`` is in seconds).

        Args:
            lift_offs_s: The executed motion's lift-off times [s] (``step_time.lift_off_times_s``).
            duration_s: The executed motion's duration [s].

        Raises:
            ScenarioError: When the motion has no such step.
        """
        if not isinstance(self.at, StepTime):
            return self
        return Push(self.at.resolve(lift_offs_s, duration_s), self.duration, self.force)


def time_scale_of(disturbances: tuple[Disturbance, ...]) -> float:
    """How many times faster the motion is executed: the product of the ``time_scale`` factors (1: none)."""
    return float(math.prod(d.factor for d in disturbances if isinstance(d, TimeScale)))


def with_push_times(
    disturbances: tuple[Disturbance, ...], lift_offs_s: np.ndarray, duration_s: float
) -> tuple[Disturbance, ...]:
    """The disturbances with every push's step time resolved to seconds (:meth:`Push.resolved`).

    Raises:
        ScenarioError: When a push names a step the motion does not have.
    """
    return tuple(d.resolved(lift_offs_s, duration_s) if isinstance(d, Push) else d for d in disturbances)


@dataclass(frozen=True)
class BoxOffset(_Disturbance):
    """A box the simulator places elsewhere than the planner believes.

    Attributes:
        box: The index into the terrain's boxes, in [0, 1999] (the scenario checks it is in range).
        offset: The displacement, world frame [m], each component in [-10, 10].
    """

    kind: ClassVar[str] = "box_offset"
    box: int
    offset: Vector3

    def __post_init__(self) -> None:
        object.__setattr__(self, "box", _integer(self.kind, "box", self.box))
        object.__setattr__(self, "offset", _vector(self.kind, "offset", self.offset))


@dataclass(frozen=True)
class Friction(_Disturbance):
    """The friction coefficient of every foot-terrain contact.

    Attributes:
        value: The Coulomb coefficient, in (0, 10].
    """

    kind: ClassVar[str] = "friction"
    value: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", _number(self.kind, "value", self.value))


@dataclass(frozen=True)
class Payload(_Disturbance):
    """An unmodelled point mass attached to the torso.

    Attributes:
        mass: The mass [kg], in (0, 1000].
        offset: Its position, base frame [m], each component in [-10, 10].
    """

    kind: ClassVar[str] = "payload"
    mass: float
    offset: Vector3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", _number(self.kind, "mass", self.mass))
        object.__setattr__(self, "offset", _vector(self.kind, "offset", self.offset))


@dataclass(frozen=True)
class SensorNoise(_Disturbance):
    """Zero-mean Gaussian noise on the estimated state; every standard deviation in [0, 10].

    Attributes:
        base_position_std: On the torso position, world frame [m].
        base_orientation_std: On the torso orientation, a rotation vector in the base frame [rad].
        base_linear_velocity_std: On the torso linear velocity, world frame [m/s].
        base_angular_velocity_std: On the torso angular velocity, world frame [rad/s].
        joint_position_std: On every joint position [rad].
        joint_velocity_std: On every joint velocity [rad/s].
        seed: The seed of the noise generator, in [0, 2**63 - 1].
    """

    kind: ClassVar[str] = "sensor_noise"
    base_position_std: float = 0.0
    base_orientation_std: float = 0.0
    base_linear_velocity_std: float = 0.0
    base_angular_velocity_std: float = 0.0
    joint_position_std: float = 0.0
    joint_velocity_std: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "seed":
                object.__setattr__(self, "seed", _integer(self.kind, "seed", value))
            else:
                object.__setattr__(self, f.name, _number(self.kind, f.name, value))


@dataclass(frozen=True)
class Latency(_Disturbance):
    """The estimated state reaches the controller late.

    Attributes:
        delay: How old the state is on arrival [s], in [0, 0.5].
    """

    kind: ClassVar[str] = "latency"
    MAX_DELAY_S: ClassVar[float] = MAX_DELAY_S
    delay: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "delay", _number(self.kind, "delay", self.delay))


@dataclass(frozen=True)
class StartOffset(_Disturbance):
    """The simulated robot starts away from the motion's first pose (the motion is not moved to it).

    Attributes:
        position: The torso's displacement in the motion's first heading frame (x forward, y left) [m],
            each component in [-0.5, 0.5].
        yaw: The torso's extra turn about the vertical [rad], in [-0.8, 0.8].
    """

    kind: ClassVar[str] = "start_offset"
    position: tuple[float, float] = (0.0, 0.0)
    yaw: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vector(self.kind, "position", self.position, 2))
        object.__setattr__(self, "yaw", _number(self.kind, "yaw", self.yaw))


@dataclass(frozen=True)
class Resample(_Disturbance):
    """The controller is given the motion resampled every ``interval`` seconds (and at its end).

    Attributes:
        interval: The time between the samples the controller receives [s], in [0.1, 0.5].
    """

    kind: ClassVar[str] = "resample"
    interval: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "interval", _number(self.kind, "interval", self.interval))


@dataclass(frozen=True)
class TimeScale(_Disturbance):
    """The motion is executed ``factor`` times faster (controller and checks alike).

    Attributes:
        factor: The speed-up, in [1, 4].
    """

    kind: ClassVar[str] = "time_scale"
    factor: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "factor", _number(self.kind, "factor", self.factor))


@dataclass(frozen=True)
class TerrainPatch(_Disturbance):
    """An unmapped, steppable box in the simulated world only (the planner never sees it).

    Attributes:
        center: Its centre, world frame [m], each coordinate in [-1000, 1000].
        size: Its edge lengths along its own x, y, z axes [m], each in (0, 2].
        yaw: Rotation about z [rad], in [-0.5, 0.5].
        pitch: Rotation about y [rad], in [-0.5, 0.5].
        roll: Rotation about x [rad], in [-0.5, 0.5]; world-from-patch ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
    """

    kind: ClassVar[str] = "terrain_patch"
    center: Vector3
    size: Vector3
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector(self.kind, "center", self.center))
        object.__setattr__(self, "size", _vector(self.kind, "size", self.size))
        for name in ("yaw", "pitch", "roll"):
            object.__setattr__(self, name, _number(self.kind, name, getattr(self, name)))

    @property
    def rotation(self) -> np.ndarray:
        """The rotation world-from-patch ``Rz(yaw) Ry(pitch) Rx(roll)``, shape (3, 3)."""
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
        return rz @ ry @ rx

    @property
    def quaternion_wxyz(self) -> tuple[float, float, float, float]:
        """The same rotation as a unit quaternion ``w, x, y, z`` (MuJoCo's order)."""
        hy, hp, hr = 0.5 * self.yaw, 0.5 * self.pitch, 0.5 * self.roll
        cy, sy, cp, sp, cr, sr = (
            math.cos(hy),
            math.sin(hy),
            math.cos(hp),
            math.sin(hp),
            math.cos(hr),
            math.sin(hr),
        )
        return (
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        )

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """Points in the patch's frame (origin at its centre, axes along its edges).

        Args:
            points: World points [m], shape (3,) or (n, 3).

        Returns:
            The same points in the patch frame, same shape [m].
        """
        return (np.asarray(points, dtype=float) - np.array(self.center)) @ self.rotation

    def top_height_at(self, xy: np.ndarray) -> float | None:
        """The height of the top face above a horizontal point [m], or ``None`` when it is not over it.

        Args:
            xy: A horizontal point, world frame [m], shape (2,).
        """
        rotation = self.rotation
        up = rotation[:, 2]
        half = 0.5 * np.array(self.size)
        x, y = float(xy[0]) - self.center[0], float(xy[1]) - self.center[1]
        # The top face's plane: up . (p - center) = half_z.
        dz = (half[2] - up[0] * x - up[1] * y) / up[2]
        local = np.array([x, y, dz]) @ rotation
        if abs(local[0]) > half[0] or abs(local[1]) > half[1]:
            return None
        return self.center[2] + float(dz)


@dataclass(frozen=True)
class ModelError(_Disturbance):
    """The simulated robot differs from the controllers' model (which is unchanged).

    Attributes:
        mass_scale: Every robot body's mass and inertia scaled, in [0.5, 1.5].
        com_offset: The torso's centre of mass moved, base frame [m], each component in [-0.1, 0.1].
        torque_scale: Every motor's gain and torque limit scaled, in (0, 1.5].
    """

    kind: ClassVar[str] = "model_error"
    mass_scale: float = 1.0
    com_offset: Vector3 = (0.0, 0.0, 0.0)
    torque_scale: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass_scale", _number(self.kind, "mass_scale", self.mass_scale))
        object.__setattr__(self, "com_offset", _vector(self.kind, "com_offset", self.com_offset))
        object.__setattr__(self, "torque_scale", _number(self.kind, "torque_scale", self.torque_scale))


Disturbance = (
    Push
    | BoxOffset
    | Friction
    | Payload
    | SensorNoise
    | Latency
    | StartOffset
    | Resample
    | TimeScale
    | TerrainPatch
    | ModelError
)
"""Any disturbance."""

DISTURBANCE_KINDS: dict[str, type[_Disturbance]] = {
    cls.kind: cls
    for cls in (
        Push,
        BoxOffset,
        Friction,
        Payload,
        SensorNoise,
        Latency,
        StartOffset,
        Resample,
        TimeScale,
        TerrainPatch,
        ModelError,
    )
}
"""The disturbance classes by their ``kind``."""
