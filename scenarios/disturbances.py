"""Disturbances: what the simulator does differently from what the planner assumed.

Only the simulator applies these; the planner never sees them. In a scenario file each is a
``[[disturbances]]`` table with a ``kind`` and that kind's fields; a scenario holds at most 100
(:data:`~scenarios.limits.MAX_DISTURBANCES`). Units: metres, radians, seconds, newtons, kilograms. The
fields (this is the project's definition of them; every number is finite and within the range given, each
element of a vector too, see :data:`FIELD_RANGES`):

``push`` (:class:`Push`) — an external force on the torso.
    ``at`` [s], in [0, 10000]: when the push starts, after the start of execution.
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
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, ClassVar

from scenarios import _checks
from scenarios.limits import INT64_MAX, MAX_BOXES

Vector3 = tuple[float, float, float]

MAX_TIME_S = 10_000.0
"""The latest push start and the longest push [s]: the longest motion (200 000 samples 0.05 s apart)."""

MAX_FORCE_N = 10_000.0
"""The largest push force component [N], some 20 times the robot's weight."""

MAX_OFFSET_M = 10.0
"""The largest component of a box offset or a payload position [m]."""

MAX_DELAY_S = 0.5
"""The longest latency [s]."""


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

    def check_vector(self, value: Any, key: str) -> tuple[float, float, float]:
        """Checks a 3-vector, every element in the range.

        Args:
            value: The value.
            key: The field's name, for the error.

        Returns:
            The elements as floats.

        Raises:
            FieldError: When it is not 3 finite numbers in the range.
        """
        minimum = None if self.positive else self.minimum
        x, y, z = _checks.vector(
            value, key, 3, minimum=minimum, maximum=self.maximum, positive=self.positive, unit=self.unit
        )
        return x, y, z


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
}
"""The range of every number field of every disturbance kind, by kind and field (the module docstring's)."""

INTEGER_RANGES: dict[str, dict[str, tuple[int, int]]] = {
    "box_offset": {"box": (0, MAX_BOXES - 1)},
    "sensor_noise": {"seed": (0, INT64_MAX)},
}
"""The range ``(minimum, maximum)`` of every integer field, by kind and field (both inclusive)."""


def _number(kind: str, name: str, value: Any) -> float:
    return FIELD_RANGES[kind][name].check(value, name)


def _vector(kind: str, name: str, value: Any) -> tuple[float, float, float]:
    return FIELD_RANGES[kind][name].check_vector(value, name)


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
            result[f.name] = list(value) if isinstance(value, tuple) else value
        return result


@dataclass(frozen=True)
class Push(_Disturbance):
    """A force on the torso, world frame.

    Attributes:
        at: The start time after the start of execution [s], in [0, 10000].
        duration: How long the force acts [s], in (0, 10000].
        force: The force, world frame [N], each component in [-10000, 10000].
    """

    kind: ClassVar[str] = "push"
    at: float
    duration: float
    force: Vector3

    def __post_init__(self) -> None:
        object.__setattr__(self, "at", _number(self.kind, "at", self.at))
        object.__setattr__(self, "duration", _number(self.kind, "duration", self.duration))
        object.__setattr__(self, "force", _vector(self.kind, "force", self.force))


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


Disturbance = Push | BoxOffset | Friction | Payload | SensorNoise | Latency
"""Any disturbance."""

DISTURBANCE_KINDS: dict[str, type[_Disturbance]] = {
    cls.kind: cls for cls in (Push, BoxOffset, Friction, Payload, SensorNoise, Latency)
}
"""The disturbance classes by their ``kind``."""
