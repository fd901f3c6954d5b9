"""Late touchdowns: a foot the schedule has in stance that has not touched the terrain keeps stepping down.

The motion's contact schedule says when each foot lands. On the robot a foot can be late: it swung a little
high, the stone is lower than the map has it, the state it was placed by was noisy or old. Taking the
schedule at its word then asks the inverse dynamics for a contact force on a foot in the air; the torque
that would have been the ground's reaction instead throws the light leg sideways, and it lands centimetres
from its foothold, often off a stone's edge.

:class:`TouchdownHandler` sits between a controller and the inverse dynamics. It latches, per foot and per
stance phase, whether the foot has pressed on the terrain since the schedule put it in stance
(``RobotState.foot_contact``, the contact estimator's output, as late as the rest of the measured state).
Until
then the foot stays a swing foot of the inverse dynamics: no force, its horizontal target kept, and its
target moving down at ``search_velocity`` from ``search_depth`` below the controller's target, until it
touches. A foot in stance at the start counts as landed. Early touchdowns are left to the controller (the
swing task presses the foot on what it hit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from controller.control.targets import Targets
from controller.errors import ControllerInputError
from controller.scaling import RobotScale
from controller.state import RobotState
from robots.model import RobotModel


@dataclass(frozen=True)
class TouchdownSettings:
    """How a late foot looks for the terrain.

    Attributes:
        search_velocity: The downward speed of its target [m/s], > 0.
        search_depth: How far below the controller's target its target starts [m], >= 0.
    """

    search_velocity: float = 0.3
    search_depth: float = 0.02

    @classmethod
    def for_robot(cls, robot: RobotModel) -> TouchdownSettings:
        """The settings of a robot: ANYmal C's, scaled (``controller/scaling.py``)."""
        scale, tuned = RobotScale.of(robot), cls()
        return cls(
            search_velocity=scale.velocity_mps(tuned.search_velocity),
            search_depth=scale.length_m(tuned.search_depth),
        )

    def __post_init__(self) -> None:
        if not (math.isfinite(self.search_velocity) and self.search_velocity > 0.0):
            raise ControllerInputError(f"search_velocity: expected > 0 m/s, got {self.search_velocity}")
        if not (math.isfinite(self.search_depth) and self.search_depth >= 0.0):
            raise ControllerInputError(f"search_depth: expected >= 0 m, got {self.search_depth}")


@dataclass
class TouchdownStats:
    """What the handler saw over a run.

    The contact estimate is as old as the measured state, so every touchdown is late by at least the
    measurement's age, and a foot that reaches the planned contact height on time presses with 10 N a few
    milliseconds later: ``late`` counts those too.

    Attributes:
        late: How many stance phases began before the contact estimate had the foot down.
        longest_late_s: The longest a late foot took to touch down after its scheduled touchdown [s].
        missed: How many stance phases ended with the foot never down.
    """

    late: int = 0
    longest_late_s: float = 0.0
    missed: int = 0


@dataclass
class TouchdownHandler:
    """Turns scheduled-stance feet that have not touched down into swing feet that step down."""

    settings: TouchdownSettings = field(default_factory=TouchdownSettings)
    stats: TouchdownStats = field(default_factory=TouchdownStats)
    # Per foot, as Python lists (four values a tick): the last schedule, whether the foot touched down in
    # its current stance phase, since when it has been late [s] (``None``: not waiting for it) and whether
    # it is late now.
    _schedule: list[bool] | None = field(default=None, init=False, repr=False)
    _landed: list[bool] = field(default_factory=lambda: [False] * 4, init=False, repr=False)
    _late_since: list[float | None] = field(default_factory=lambda: [None] * 4, init=False, repr=False)
    _late: list[bool] = field(default_factory=lambda: [False] * 4, init=False, repr=False)

    def lateness(self, time_s: float) -> np.ndarray:
        """Per foot, how long it has been late at ``time_s`` [s] (0 for a foot that is not late), (4,).

        As of the last :meth:`adjust`; the reference clock waits on it.
        """
        return np.array(
            [
                max(time_s - since, 0.0) if late and since is not None else 0.0
                for late, since in zip(self._late, self._late_since, strict=True)
            ]
        )

    def adjust(self, time_s: float, targets: Targets, measured: RobotState) -> Targets:
        """The targets with every late foot made a swing foot that steps down.

        Args:
            time_s: The current time [s].
            targets: The controller's targets (``contact`` is the schedule).
            measured: The measured state; without ``foot_contact`` the targets are returned unchanged.

        Returns:
            The targets for the inverse dynamics.
        """
        sensed_array = measured.foot_contact
        if sensed_array is None:
            return targets
        schedule = np.asarray(targets.contact, dtype=bool).tolist()
        sensed = np.asarray(sensed_array, dtype=bool).tolist()
        self._track(time_s, schedule, sensed)
        late = [stance and not landed for stance, landed in zip(schedule, self._landed, strict=True)]
        self._late = late
        if not any(late):
            return targets
        return self._step_down(time_s, targets, schedule, late)

    def _track(self, time_s: float, schedule: list[bool], sensed: list[bool]) -> None:
        """Latches the touchdowns of a tick and counts the late and the missed ones (per foot)."""
        stats, since = self.stats, self._late_since
        if self._schedule is None:
            # The first stance is the robot standing where it was put.
            self._landed = list(schedule)
        else:
            for foot in range(4):
                began = schedule[foot] and not self._schedule[foot]
                landed = sensed[foot] if began else self._landed[foot] or sensed[foot]
                self._landed[foot] = landed and schedule[foot]
                if began and not sensed[foot]:
                    stats.late += 1
                    since[foot] = time_s
        self._schedule = list(schedule)
        for foot in range(4):
            if since[foot] is None:
                continue
            if self._landed[foot]:
                stats.longest_late_s = max(stats.longest_late_s, float(time_s - since[foot]))
                since[foot] = None
            elif not schedule[foot]:
                stats.missed += 1
                since[foot] = None

    def _step_down(self, time_s: float, targets: Targets, schedule: list[bool], late: list[bool]) -> Targets:
        """The targets with the late feet swing feet whose targets move down."""
        s = self.settings
        waited = np.array([0.0 if since is None else time_s - since for since in self._late_since])
        late_mask = np.array(late, dtype=bool)
        positions = np.array(targets.foot_positions)
        velocities = np.array(targets.foot_velocities)
        accelerations = np.array(targets.foot_accelerations)
        positions[late_mask, 2] -= s.search_depth + s.search_velocity * waited[late_mask]
        velocities[late_mask] = 0.0
        velocities[late_mask, 2] = -s.search_velocity
        accelerations[late_mask] = 0.0
        forces = None
        if targets.contact_forces is not None:
            forces = np.array(targets.contact_forces)
            forces[late_mask] = 0.0
        return replace(
            targets,
            foot_positions=positions,
            foot_velocities=velocities,
            foot_accelerations=accelerations,
            contact=np.array(schedule, dtype=bool) & ~late_mask,
            contact_forces=forces,
        )
