"""A scenario's disturbances resolved once, into the values the world, the simulator and the sensor apply.

:meth:`ResolvedDisturbances.resolve` reads a scenario's ``[[disturbances]]`` (and the optional overrides a
caller passes, e.g. ``build_world(friction=...)``) and combines several of a kind the way the project
documents (``docs/formats.md``):

* ``friction``: the last one wins, else :data:`DEFAULT_FRICTION` (an override replaces both);
* ``box_offset``: summed per box (an override mapping replaces them all);
* ``payload``: lumped into one point mass at their centre of mass (an override replaces them);
* ``push``: kept in order, each applied for its own window (they add up while they overlap);
* ``sensor_noise``: the variances add, the first one's seed is used;
* ``latency``: the delays add.

The world builder reads ``friction``, ``box_offsets_m`` and ``payload``; the simulator schedules ``pushes``;
the sensor applies ``latency_s`` and ``sensor_noise``. ``use_disturbances=False`` resolves a scenario as if it
had none (the overrides still apply).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

from controller.errors import ControllerInputError
from scenarios.disturbances import BoxOffset, Friction, Latency, Payload, Push, SensorNoise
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
    """

    friction: float = DEFAULT_FRICTION
    box_offsets_m: BoxOffsets = ()
    payload: Payload | None = None
    pushes: tuple[Push, ...] = ()
    sensor_noise: SensorNoise | None = None
    latency_s: float = 0.0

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
