"""Disturbances: what the simulator does differently from what the planner assumed.

Only the simulator applies these; the planner never sees them. In a scenario file each is a
``[[disturbances]]`` table with a ``kind`` and that kind's fields. Units: metres, radians, seconds, newtons,
kilograms. The fields (this is the project's definition of them):

``push`` (:class:`Push`) — an external force on the torso.
    ``at`` [s], >= 0: when the push starts, after the start of execution.
    ``duration`` [s], > 0: how long the force is applied.
    ``force`` [N], 3 numbers: the force, world frame, applied at the torso's origin (no torque).

``box_offset`` (:class:`BoxOffset`) — a misplaced box: the simulator moves box ``box`` by ``offset`` from
where the planner (and the scenario's terrain) believes it to be.
    ``box``, an integer: the index into ``terrain.boxes``.
    ``offset`` [m], 3 numbers: the displacement, world frame.

``friction`` (:class:`Friction`) — the contact friction coefficient of every foot-terrain contact.
    ``value``, > 0: the Coulomb coefficient (dimensionless).

``payload`` (:class:`Payload`) — an unmodelled point mass rigidly attached to the torso.
    ``mass`` [kg], > 0.
    ``offset`` [m], 3 numbers, optional (default ``[0, 0, 0]``): its position, base (torso) frame.

``sensor_noise`` (:class:`SensorNoise`) — zero-mean Gaussian noise on the estimated state the controller
receives, drawn independently per sample and component; every standard deviation is optional, >= 0,
default 0 (no noise).
    ``base_position_std`` [m]: on the torso position, world frame.
    ``base_orientation_std`` [rad]: on the torso orientation, as a rotation vector in the base frame.
    ``base_linear_velocity_std`` [m/s]: on the torso linear velocity, world frame.
    ``base_angular_velocity_std`` [rad/s]: on the torso angular velocity, world frame.
    ``joint_position_std`` [rad]: on every joint position.
    ``joint_velocity_std`` [rad/s]: on every joint velocity.
    ``seed``, an integer >= 0, optional (default 0): the seed of the noise generator
    (``numpy.random.default_rng(seed)``).

``latency`` (:class:`Latency`) — the estimated state reaches the controller late.
    ``delay`` [s], in [0, 0.5]: how old the state is when it arrives.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, ClassVar

from scenarios import _checks

Vector3 = tuple[float, float, float]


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
        at: The start time after the start of execution [s], >= 0.
        duration: How long the force acts [s], > 0.
        force: The force, world frame [N].
    """

    kind: ClassVar[str] = "push"
    at: float
    duration: float
    force: Vector3

    def __post_init__(self) -> None:
        object.__setattr__(self, "at", _checks.number(self.at, "at", minimum=0.0))
        object.__setattr__(self, "duration", _checks.number(self.duration, "duration", positive=True))
        object.__setattr__(self, "force", _checks.vector(self.force, "force", 3))


@dataclass(frozen=True)
class BoxOffset(_Disturbance):
    """A box the simulator places elsewhere than the planner believes.

    Attributes:
        box: The index into the terrain's boxes, >= 0 (the scenario checks it is in range).
        offset: The displacement, world frame [m].
    """

    kind: ClassVar[str] = "box_offset"
    box: int
    offset: Vector3

    def __post_init__(self) -> None:
        object.__setattr__(self, "box", _checks.integer(self.box, "box", minimum=0))
        object.__setattr__(self, "offset", _checks.vector(self.offset, "offset", 3))


@dataclass(frozen=True)
class Friction(_Disturbance):
    """The friction coefficient of every foot-terrain contact.

    Attributes:
        value: The Coulomb coefficient, > 0.
    """

    kind: ClassVar[str] = "friction"
    value: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", _checks.number(self.value, "value", positive=True))


@dataclass(frozen=True)
class Payload(_Disturbance):
    """An unmodelled point mass attached to the torso.

    Attributes:
        mass: The mass [kg], > 0.
        offset: Its position, base frame [m].
    """

    kind: ClassVar[str] = "payload"
    mass: float
    offset: Vector3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", _checks.number(self.mass, "mass", positive=True))
        object.__setattr__(self, "offset", _checks.vector(self.offset, "offset", 3))


@dataclass(frozen=True)
class SensorNoise(_Disturbance):
    """Zero-mean Gaussian noise on the estimated state; every standard deviation >= 0.

    Attributes:
        base_position_std: On the torso position, world frame [m].
        base_orientation_std: On the torso orientation, a rotation vector in the base frame [rad].
        base_linear_velocity_std: On the torso linear velocity, world frame [m/s].
        base_angular_velocity_std: On the torso angular velocity, world frame [rad/s].
        joint_position_std: On every joint position [rad].
        joint_velocity_std: On every joint velocity [rad/s].
        seed: The seed of the noise generator, >= 0.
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
                object.__setattr__(self, "seed", _checks.integer(value, "seed", minimum=0))
            else:
                object.__setattr__(self, f.name, _checks.number(value, f.name, minimum=0.0))


@dataclass(frozen=True)
class Latency(_Disturbance):
    """The estimated state reaches the controller late.

    Attributes:
        delay: How old the state is on arrival [s], in [0, 0.5].
    """

    kind: ClassVar[str] = "latency"
    MAX_DELAY_S: ClassVar[float] = 0.5
    delay: float

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "delay", _checks.number(self.delay, "delay", minimum=0.0, maximum=self.MAX_DELAY_S)
        )


Disturbance = Push | BoxOffset | Friction | Payload | SensorNoise | Latency
"""Any disturbance."""

DISTURBANCE_KINDS: dict[str, type[_Disturbance]] = {
    cls.kind: cls for cls in (Push, BoxOffset, Friction, Payload, SensorNoise, Latency)
}
"""The disturbance classes by their ``kind``."""
