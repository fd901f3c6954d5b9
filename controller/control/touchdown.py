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
from controller.state import RobotState


@dataclass(frozen=True)
class TouchdownSettings:
    """How a late foot looks for the terrain.

    Attributes:
        search_velocity: The downward speed of its target [m/s], > 0.
        search_depth: How far below the controller's target its target starts [m], >= 0.
    """

    search_velocity: float = 0.3
    search_depth: float = 0.02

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
    _schedule: np.ndarray | None = field(default=None, init=False, repr=False)
    _landed: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=bool), init=False, repr=False)
    _late_since: np.ndarray = field(default_factory=lambda: np.full(4, np.nan), init=False, repr=False)
    _late: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=bool), init=False, repr=False)

    def lateness(self, time_s: float) -> np.ndarray:
        """Per foot, how long it has been late at ``time_s`` [s] (0 for a foot that is not late), (4,).

        As of the last :meth:`adjust`; the reference clock waits on it.
        """
        waited = np.nan_to_num(time_s - self._late_since, nan=0.0)
        return np.where(self._late, np.maximum(waited, 0.0), 0.0)

    def adjust(self, time_s: float, targets: Targets, measured: RobotState) -> Targets:
        """The targets with every late foot made a swing foot that steps down.

        Args:
            time_s: The current time [s].
            targets: The controller's targets (``contact`` is the schedule).
            measured: The measured state; without ``foot_contact`` the targets are returned unchanged.

        Returns:
            The targets for the inverse dynamics.
        """
        schedule = np.asarray(targets.contact, dtype=bool)
        sensed = measured.foot_contact
        if sensed is None:
            return targets
        if self._schedule is None:
            # The first stance is the robot standing where it was put.
            self._landed = schedule.copy()
        else:
            began = schedule & ~self._schedule
            self._landed = np.where(began, sensed, self._landed | sensed) & schedule
            self.stats.late += int(np.count_nonzero(began & ~sensed))
            self._late_since[began & ~sensed] = time_s
        self._schedule = schedule.copy()
        waiting = ~np.isnan(self._late_since)
        landed = waiting & self._landed
        for i in np.flatnonzero(landed):
            self.stats.longest_late_s = max(self.stats.longest_late_s, float(time_s - self._late_since[i]))
        missed = waiting & ~schedule
        self.stats.missed += int(np.count_nonzero(missed))
        self._late_since[landed | missed] = np.nan
        late = schedule & ~self._landed
        self._late = late
        if not late.any():
            return targets
        s = self.settings
        waited = np.nan_to_num(time_s - self._late_since, nan=0.0)
        positions = np.array(targets.foot_positions)
        velocities = np.array(targets.foot_velocities)
        accelerations = np.array(targets.foot_accelerations)
        positions[late, 2] -= s.search_depth + s.search_velocity * waited[late]
        velocities[late] = 0.0
        velocities[late, 2] = -s.search_velocity
        accelerations[late] = 0.0
        forces = None
        if targets.contact_forces is not None:
            forces = np.array(targets.contact_forces)
            forces[late] = 0.0
        return replace(
            targets,
            foot_positions=positions,
            foot_velocities=velocities,
            foot_accelerations=accelerations,
            contact=schedule & ~late,
            contact_forces=forces,
        )
