"""A scenario's disturbances resolved once, into the values the world, the simulator and the sensor apply.

:meth:`ResolvedDisturbances.resolve` reads a scenario's ``[[disturbances]]`` (and the optional overrides a
caller passes, e.g. ``build_world(friction=...)``) and combines several of a kind the way the project
documents (``docs/formats.md``):

* ``friction``: the last one wins, else :data:`DEFAULT_FRICTION` (an override replaces both);
* ``box_offset``: summed per box (an override mapping replaces them all);
* ``payload``: lumped into one point mass at their centre of mass (an override replaces them);
* ``push``: kept in order, each applied for its own window (they add up while they overlap);
* ``sensor_noise``: the variances add, the first one's seed is used;
* ``latency``: the delays add;
* ``start_offset``: the displacements add, and so do the yaws;
* ``resample``: the last one wins;
* ``time_scale``: the factors multiply;
* ``terrain_patch``: kept in order, one box each;
* ``model_error``: the mass scales multiply, the centre-of-mass offsets add, the torque scales multiply.

The world builder reads ``friction``, ``box_offsets_m``, ``payload``, ``patches`` and the model error
(``mass_scale``, ``com_offset_m``, ``torque_scale``); the simulator schedules ``pushes``; the sensor applies
``latency_s`` and ``sensor_noise``; the run loop starts the robot at :meth:`ResolvedDisturbances.start_pose`
and gives the controller the motion at ``time_scale`` and resampled every ``resample_interval_s``.
``use_disturbances=False`` resolves a scenario as if it had none (the overrides still apply).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from controller.errors import ControllerInputError
from robots.rotations import yaw_of
from scenarios.disturbances import (
    BoxOffset,
    Friction,
    Latency,
    ModelError,
    Payload,
    Push,
    Resample,
    SensorNoise,
    StartOffset,
    TerrainPatch,
    time_scale_of,
)
from scenarios.errors import ScenarioError

if TYPE_CHECKING:
    from scenarios.model import Scenario

DEFAULT_FRICTION = 0.8
"""The Coulomb friction coefficient of every contact when the scenario has no ``friction`` disturbance."""

BoxOffsets = tuple[tuple[int, tuple[float, float, float]], ...]
"""Box displacements ``(box index, (dx, dy, dz) [m], world frame)``, sorted by index, one per box."""


def combined_sensor_noise(noises: tuple[SensorNoise, ...]) -> SensorNoise | None:
    """Several ``sensor_noise`` disturbances as one: the variances add, the first one's seed is used.

    Args:
        noises: The disturbances, in the scenario's order.

    Returns:
        The combined noise (a ``sensor_noise`` of the summed standard deviations), or ``None`` when there is
        none.
    """
    if not noises:
        return None
    names = [f.name for f in fields(SensorNoise) if f.name != "seed"]
    stds = {name: math.sqrt(sum(getattr(n, name) ** 2 for n in noises)) for name in names}
    return SensorNoise(**stds, seed=noises[0].seed)


@dataclass(frozen=True)
class ResolvedDisturbances:
    """What the simulation applies, resolved once from a scenario (see the module's docstring).

    Attributes:
        friction: The Coulomb friction coefficient of every robot-terrain contact, > 0.
        box_offsets_m: The simulated boxes' displacements, world frame [m], by box index.
        payload: The point mass on the torso (several lumped into one), or ``None``.
        pushes: The pushes on the torso, in the scenario's order.
        sensor_noise: The measured state's noise, or ``None`` for none.
        latency_s: How old a measured state is [s], >= 0.
        start_offset_m: The simulated torso's start displacement in the motion's first heading frame
            (x forward, y left) [m].
        start_yaw_offset_rad: Its extra turn about the vertical [rad].
        resample_interval_s: The interval [s] at which the controller receives the motion, or ``None`` for
            the motion's own samples.
        time_scale: How many times faster the motion is executed (1: as planned).
        patches: The unmapped boxes of the simulated world, in the scenario's order.
        mass_scale: The factor on every simulated robot body's mass and inertia.
        com_offset_m: The simulated torso's centre-of-mass displacement, base frame [m].
        torque_scale: The factor on every simulated motor's gain and torque limit.
    """

    friction: float = DEFAULT_FRICTION
    box_offsets_m: BoxOffsets = ()
    payload: Payload | None = None
    pushes: tuple[Push, ...] = ()
    sensor_noise: SensorNoise | None = None
    latency_s: float = 0.0
    start_offset_m: tuple[float, float] = (0.0, 0.0)
    start_yaw_offset_rad: float = 0.0
    resample_interval_s: float | None = None
    time_scale: float = 1.0
    patches: tuple[TerrainPatch, ...] = ()
    mass_scale: float = 1.0
    com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_scale: float = 1.0

    def __post_init__(self) -> None:
        friction = self.friction
        if not (isinstance(friction, int | float) and math.isfinite(friction) and friction > 0.0):
            raise ControllerInputError(f"friction: got {friction!r}, expected a positive coefficient")
        object.__setattr__(self, "friction", float(friction))
        latency = self.latency_s
        if not (isinstance(latency, int | float) and math.isfinite(latency) and latency >= 0.0):
            raise ControllerInputError(f"latency_s: got {latency!r}, expected a delay >= 0 s")
        object.__setattr__(self, "latency_s", float(latency))
        pushes = tuple(self.pushes)
        for i, push in enumerate(pushes):
            if not isinstance(push, Push):
                raise ControllerInputError(f"pushes[{i}]: expected a Push, got {type(push).__name__}")
            if not isinstance(push.at, float):
                raise ControllerInputError(
                    f"pushes[{i}]: at {push.at}: a step time is resolved on the executed motion first "
                    "(Push.resolved); the simulator takes seconds"
                )
        object.__setattr__(self, "pushes", pushes)
        if self.payload is not None and not isinstance(self.payload, Payload):
            raise ControllerInputError(f"payload: expected a Payload or None, got {self.payload!r}")
        if self.sensor_noise is not None and not isinstance(self.sensor_noise, SensorNoise):
            raise ControllerInputError(
                f"sensor_noise: expected a SensorNoise or None, got {self.sensor_noise!r}"
            )
        indices = [index for index, _ in self.box_offsets_m]
        if indices != sorted(set(indices)):
            raise ControllerInputError(f"box_offsets_m: expected one entry per box, by index, got {indices}")
        self._check_gap_fields()

    def _check_gap_fields(self) -> None:
        """Checks (and normalises) the fields of the offline-online gap kinds."""
        for name, shape in (("start_offset_m", (2,)), ("com_offset_m", (3,))):
            array = np.asarray(getattr(self, name), dtype=float)
            if array.shape != shape or not np.all(np.isfinite(array)):
                raise ControllerInputError(f"{name}: expected {shape[0]} finite numbers [m], got {array!r}")
            object.__setattr__(self, name, tuple(float(x) for x in array))
        for name in ("start_yaw_offset_rad",):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ControllerInputError(f"{name}: got {value!r}, expected a finite angle")
            object.__setattr__(self, name, float(value))
        for name in ("time_scale", "mass_scale", "torque_scale"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ControllerInputError(f"{name}: got {value!r}, expected a positive factor")
            object.__setattr__(self, name, float(value))
        interval = self.resample_interval_s
        if interval is not None:
            if not (isinstance(interval, int | float) and math.isfinite(interval) and interval > 0.0):
                raise ControllerInputError(f"resample_interval_s: got {interval!r}, expected None or > 0 s")
            object.__setattr__(self, "resample_interval_s", float(interval))
        patches = tuple(self.patches)
        for i, patch in enumerate(patches):
            if not isinstance(patch, TerrainPatch):
                raise ControllerInputError(
                    f"patches[{i}]: expected a TerrainPatch, got {type(patch).__name__}"
                )
        object.__setattr__(self, "patches", patches)

    @property
    def has_start_offset(self) -> bool:
        """Whether the simulated robot starts away from the motion's first pose."""
        return self.start_offset_m != (0.0, 0.0) or self.start_yaw_offset_rad != 0.0

    @property
    def has_model_error(self) -> bool:
        """Whether the simulated robot's masses, centre of mass or motors differ from the model's."""
        return self.mass_scale != 1.0 or self.com_offset_m != (0.0, 0.0, 0.0) or self.torque_scale != 1.0

    def start_pose(
        self, base_position: np.ndarray, base_quaternion_xyzw: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The simulated torso's start pose: the motion's first pose moved by the start offset.

        The displacement is along the first pose's heading (x forward, y left, horizontal); the turn is
        about the world vertical through the torso. The joints are unchanged, so the feet follow the torso
        as one rigid body.

        Args:
            base_position: The motion's first torso position, world frame [m], shape (3,).
            base_quaternion_xyzw: Its orientation, unit quaternion ``x, y, z, w``, shape (4,).

        Returns:
            The position (3,) and the quaternion (4,); the arguments themselves without a start offset.
        """
        if not self.has_start_offset:
            return base_position, base_quaternion_xyzw
        position = np.array(base_position, dtype=float)
        x, y, z, w = np.asarray(base_quaternion_xyzw, dtype=float) / np.linalg.norm(base_quaternion_xyzw)
        heading = yaw_of(base_quaternion_xyzw)
        c, s = math.cos(heading), math.sin(heading)
        dx, dy = self.start_offset_m
        position[0] += c * dx - s * dy
        position[1] += s * dx + c * dy
        half = 0.5 * self.start_yaw_offset_rad
        qz, qw = math.sin(half), math.cos(half)  # the turn (0, 0, qz, qw), applied on the world side
        quaternion = np.array([qw * x - qz * y, qw * y + qz * x, qw * z + qz * w, qw * w - qz * z])
        return position, quaternion / np.linalg.norm(quaternion)

    @classmethod
    def resolve(
        cls,
        scenario: Scenario,
        *,
        friction: float | None = None,
        box_offsets: Mapping[int, np.ndarray | tuple[float, float, float]] | None = None,
        payload: Payload | tuple[float, np.ndarray | tuple[float, float, float]] | None = None,
        use_disturbances: bool = True,
    ) -> ResolvedDisturbances:
        """Resolves a scenario's disturbances, with overrides.

        Args:
            scenario: The scenario (its terrain gives the number of boxes).
            friction: Overrides the ``friction`` disturbances (> 0).
            box_offsets: Box index -> displacement [m], world frame; overrides the ``box_offset`` ones.
            payload: ``(mass [kg], offset [m] base frame)`` or a ``Payload``; overrides the ``payload`` ones.
            use_disturbances: ``False`` ignores the scenario's disturbances (the overrides still apply).

        Returns:
            The resolved disturbances.

        Raises:
            ControllerInputError: On a bad override (friction, box index or offset, payload).
        """
        disturbances = tuple(scenario.disturbances) if use_disturbances else ()
        return cls(
            friction=_resolve_friction(friction, disturbances),
            box_offsets_m=_resolve_box_offsets(box_offsets, disturbances, len(scenario.terrain.boxes)),
            payload=_resolve_payload(payload, disturbances),
            pushes=tuple(d for d in disturbances if isinstance(d, Push)),
            sensor_noise=combined_sensor_noise(tuple(d for d in disturbances if isinstance(d, SensorNoise))),
            latency_s=float(sum(d.delay for d in disturbances if isinstance(d, Latency))),
            **_resolve_gap(disturbances),
        )

    @classmethod
    def of_sensing(cls, disturbances: tuple) -> ResolvedDisturbances:
        """Only the sensor's part (``sensor_noise``, ``latency``) of a list of disturbances, the rest default.

        Args:
            disturbances: Disturbances of any kinds (the others are ignored).
        """
        return cls(
            sensor_noise=combined_sensor_noise(tuple(d for d in disturbances if isinstance(d, SensorNoise))),
            latency_s=float(sum(d.delay for d in disturbances if isinstance(d, Latency))),
        )


def _resolve_friction(friction: float | None, disturbances: tuple) -> float:
    if friction is None:
        values = [d.value for d in disturbances if isinstance(d, Friction)]
        friction = values[-1] if values else DEFAULT_FRICTION
    if not (isinstance(friction, int | float) and math.isfinite(friction) and friction > 0.0):
        raise ControllerInputError(f"friction: got {friction!r}, expected a positive coefficient")
    return float(friction)


def _resolve_box_offsets(
    box_offsets: Mapping[int, np.ndarray | tuple[float, float, float]] | None,
    disturbances: tuple,
    nboxes: int,
) -> BoxOffsets:
    if box_offsets is None:
        summed: dict[int, np.ndarray] = {}
        for d in disturbances:
            if isinstance(d, BoxOffset):
                summed[d.box] = summed.get(d.box, np.zeros(3)) + np.array(d.offset)
        box_offsets = summed
    result = []
    for index, offset in sorted(box_offsets.items()):
        if not isinstance(index, int | np.integer) or not 0 <= index < nboxes:
            raise ControllerInputError(
                f"box_offsets: box {index!r} does not exist, the terrain has {nboxes} boxes"
            )
        array = np.asarray(offset, dtype=float)
        if array.shape != (3,) or not np.all(np.isfinite(array)):
            raise ControllerInputError(f"box_offsets[{index}]: expected 3 finite numbers [m], got {offset!r}")
        result.append((int(index), (float(array[0]), float(array[1]), float(array[2]))))
    return tuple(result)


def _resolve_payload(
    payload: Payload | tuple[float, np.ndarray | tuple[float, float, float]] | None, disturbances: tuple
) -> Payload | None:
    if payload is None:
        payloads = [d for d in disturbances if isinstance(d, Payload)]
        if not payloads:
            return None
        mass = sum(p.mass for p in payloads)
        offset = sum(p.mass * np.array(p.offset) for p in payloads) / mass
        return Payload(mass=mass, offset=tuple(float(x) for x in offset))
    if isinstance(payload, Payload):
        return payload
    try:
        mass, offset = payload
        return Payload(mass=float(mass), offset=tuple(float(x) for x in np.asarray(offset, dtype=float)))
    except (TypeError, ValueError, ScenarioError) as error:
        raise ControllerInputError(
            f"payload: got {payload!r}, expected (mass [kg] > 0, offset [m] base frame, 3 numbers)"
        ) from error


def _resolve_gap(disturbances: tuple) -> dict[str, object]:
    """The fields of the offline-online gap kinds, combined as the module's docstring says."""
    offsets = [d for d in disturbances if isinstance(d, StartOffset)]
    resamples = [d for d in disturbances if isinstance(d, Resample)]
    errors = [d for d in disturbances if isinstance(d, ModelError)]
    return {
        "start_offset_m": (
            float(sum(d.position[0] for d in offsets)),
            float(sum(d.position[1] for d in offsets)),
        ),
        "start_yaw_offset_rad": float(sum(d.yaw for d in offsets)),
        "resample_interval_s": resamples[-1].interval if resamples else None,
        "time_scale": time_scale_of(disturbances),
        "patches": tuple(d for d in disturbances if isinstance(d, TerrainPatch)),
        "mass_scale": float(math.prod(d.mass_scale for d in errors)),
        "com_offset_m": tuple(float(sum(d.com_offset[k] for d in errors)) for k in range(3)),
        "torque_scale": float(math.prod(d.torque_scale for d in errors)),
    }
