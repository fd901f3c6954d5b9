"""What the controller measures: the simulated state, late (``latency``) and noisy (``sensor_noise``).

The simulator owns one :class:`Sensor` built from the world's resolved disturbances
(:class:`~controller.sim.disturbances.ResolvedDisturbances`: ``latency_s`` and ``sensor_noise``). It keeps
the true states the simulator reached (one per :meth:`Sensor.record`, i.e. per control tick) and answers
with the newest one that is at least ``delay`` old, then adds zero-mean Gaussian noise drawn from its own
seeded generator. The returned state keeps the time at which it was true, so a controller that knows its clock
can tell how old it is (the MPC starts its horizon there). The feet's contact estimate
(``RobotState.foot_contact``) comes with the state it belongs to: as late, and not noisy.

With several ``latency`` disturbances the delays add; with several ``sensor_noise`` disturbances the
variances add and the first one's seed is used.
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from controller.sim.disturbances import ResolvedDisturbances

if TYPE_CHECKING:
    from controller.state import RobotState
    from scenarios.disturbances import SensorNoise

_TIME_EPS = 1e-9


class Sensor:
    """The simulated state estimator: delay and noise on the true state.

    Attributes:
        delay_s: How old a measured state is [s].
        noise: The summed noise standard deviations and the seed, or ``None`` for none.
    """

    def __init__(self, disturbances: ResolvedDisturbances | tuple = ()) -> None:
        """Creates the sensor.

        Args:
            disturbances: The resolved disturbances (their ``latency_s`` and ``sensor_noise``), or a tuple
                of a scenario's disturbances, resolved here (other kinds are ignored).
        """
        if not isinstance(disturbances, ResolvedDisturbances):
            disturbances = ResolvedDisturbances.of_sensing(tuple(disturbances))
        self.delay_s = disturbances.latency_s
        self.noise: SensorNoise | None = disturbances.sensor_noise
        self._seed = 0 if self.noise is None else self.noise.seed
        self._history: deque[RobotState] = deque()
        self._rng = np.random.default_rng(self._seed)
        # Per drawn number, its standard deviation: base position (3), orientation (3), linear and angular
        # velocity (3 each), joint positions (12) and velocities (12), drawn at once in that order (one
        # draw per number, as six draws of these sizes would give them).
        self._scales = (
            None
            if self.noise is None
            else np.repeat(
                [
                    self.noise.base_position_std,
                    self.noise.base_orientation_std,
                    self.noise.base_linear_velocity_std,
                    self.noise.base_angular_velocity_std,
                    self.noise.joint_position_std,
                    self.noise.joint_velocity_std,
                ],
                [3, 3, 3, 3, 12, 12],
            )
        )

    def reset(self, state: RobotState) -> None:
        """Forgets the history and restarts the noise generator; ``state`` is the first true state."""
        self._history.clear()
        self._history.append(state)
        self._rng = np.random.default_rng(self._seed)

    def record(self, state: RobotState) -> None:
        """Keeps a true state (call once per control tick, in time order)."""
        self._history.append(state)
        # Drop what no future measurement can return (keep the newest state older than the delay).
        while len(self._history) > 1 and self._history[1].time <= state.time - self.delay_s + _TIME_EPS:
            self._history.popleft()

    def measure(self) -> RobotState:
        """The measured state: the newest recorded state at least ``delay_s`` old, with noise.

        Raises:
            ValueError: When nothing was recorded (call :meth:`reset` first).
        """
        if not self._history:
            raise ValueError("Sensor.measure: no state recorded; reset the simulator first")
        # record() keeps exactly one state at least delay_s old, first (or the oldest one, early on).
        state = self._history[0]
        if self.noise is None:
            return state
        return self._noisy(state)

    def _noisy(self, state: RobotState) -> RobotState:
        if self._scales is None:  # pragma: no cover - measure() returns the true state then
            return state
        # Generator.normal(0, s) is 0 + s * standard_normal(), number by number: the same draws.
        draws = self._scales * self._rng.standard_normal(len(self._scales)) + 0.0
        q, v = state.q.copy(), state.v.copy()
        rotation = pin.Quaternion(q[3:7]).normalized().toRotationMatrix()
        q[0:3] += draws[0:3]
        noisy_rotation = rotation @ pin.exp3(draws[3:6])
        q[3:7] = pin.Quaternion(noisy_rotation).coeffs()
        # Pinocchio's base velocities are in the base frame; the noise is specified in the world frame.
        v[0:3] += rotation.T @ draws[6:9]
        v[3:6] += rotation.T @ draws[9:12]
        q[7:] += draws[12:24]
        v[6:] += draws[24:36]
        contact = None if state.foot_contact is None else state.foot_contact.copy()
        return type(state).owning(state.time, q, v, contact)
