"""The reference clock: the motion's time, which may run slower than the simulation's or wait.

A motion planned offline says where the robot should be at each instant. Marching on when the robot is not
there (a foot that has not yet touched down, a torso lagging behind its feet, a start away from the plan)
asks the controller for the impossible and turns a delay into a fall. The closed loop instead keeps a
reference time ``tau`` that advances at a rate in ``[0, 1]`` per second of simulated time, set every control
tick by :meth:`ReferenceClock.decide` from what the controller measures:

* **A late foot waits.** While a foot the schedule has in stance has been late for more than
  ``late_grace_s`` (the contact estimate is as late as the measured state, so every touchdown is a little
  late), the clock stops, at most ``late_wait_s`` per touchdown.
* **A torso away from the motion slows it.** The *torso error* is the distance of the measured torso
  from the motion's at ``tau`` [m]. Below ``slow_error_m`` the rate is 1; it falls linearly to 0 at
  ``stop_error_m``. It is the error the controller removes by moving the torso, without a step: a push, a
  fast motion the robot falls behind, a start away from the plan (the torso is pulled over the plan, then
  the steps bring the feet). An error measured against the stance feet instead would never shrink after a
  start offset (the feet only move when the clock does); it stopped the clock until its lag cap.
* **Bounded.** Once the reference lags the simulation by ``max_lag_s`` the rate is 1 again, so a run ends
  at most ``max_lag_s`` later than planned. The rate follows its target with the time constant
  ``rate_time_constant_s``.

Both controllers read the clock: the set-point tracker samples the motion at ``tau`` with its velocities
scaled by the rate; the MPC starts its horizon at ``tau`` of the measured state's time and reads its
solution at ``tau`` of now. :meth:`ReferenceClock.identity` is the clock that always runs at rate 1 (the
composer's evaluations and ``cairn control`` use it).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from controller.errors import ControllerInputError
from controller.scaling import RobotScale
from robots.model import RobotModel

_TIME_EPS = 1e-9
HISTORY_S = 2.0
"""How far back [s] :meth:`ReferenceClock.reference_time` is exact (every latency is shorter)."""


@dataclass(frozen=True)
class ClockSettings:
    """When the reference clock slows down and waits (see the module docstring).

    Attributes:
        slow_error_m: The torso error where slowing begins [m], >= 0.
        stop_error_m: The torso error where the clock stops [m], > ``slow_error_m``.
        late_grace_s: How late a foot may be before the clock waits for it [s], >= 0.
        late_wait_s: The longest the clock waits for one late touchdown [s], >= 0.
        max_lag_s: The most the reference may lag the simulation [s], >= 0.
        rate_time_constant_s: How fast the rate follows its target [s], > 0.
    """

    slow_error_m: float = 0.04
    stop_error_m: float = 0.10
    late_grace_s: float = 0.04
    late_wait_s: float = 0.5
    max_lag_s: float = 10.0
    rate_time_constant_s: float = 0.02

    @classmethod
    def for_robot(cls, robot: RobotModel) -> ClockSettings:
        """The settings of a robot: ANYmal C's torso errors scaled by its size."""
        scale, tuned = RobotScale.of(robot), cls()
        return cls(
            slow_error_m=scale.length_m(tuned.slow_error_m), stop_error_m=scale.length_m(tuned.stop_error_m)
        )

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            least_ok = value > 0.0 if name == "rate_time_constant_s" else value >= 0.0
            if not (isinstance(value, int | float) and math.isfinite(value) and least_ok):
                expected = "> 0" if name == "rate_time_constant_s" else ">= 0"
                raise ControllerInputError(
                    f"ClockSettings.{name}: expected a finite number {expected}, got {value!r}"
                )
        if not self.stop_error_m > self.slow_error_m:
            raise ControllerInputError(
                f"ClockSettings.stop_error_m: expected more than slow_error_m ({self.slow_error_m} m), got "
                f"{self.stop_error_m}"
            )


@dataclass(frozen=True)
class ClockDecision:
    """Why the clock runs at its rate this tick.

    Attributes:
        target_rate: The rate it aims at, in [0, 1].
        torso_error_m: The torso error [m].
        waiting_for: The feet it waits for (4,).
        lag_capped: Whether the lag reached ``max_lag_s`` (the rate is then 1).
    """

    target_rate: float
    torso_error_m: float
    waiting_for: np.ndarray
    lag_capped: bool


@dataclass
class ClockStats:
    """What the clock did over a run.

    Attributes:
        slowed_s: Simulated time at a rate below 0.99 [s].
        stopped_s: Simulated time at a rate below 0.01 [s].
        waits: Touchdowns it waited for.
        max_lag_s: The largest lag of the reference behind the simulation [s].
        lag_capped: Whether the lag ever reached the cap.
        max_torso_error_m: The largest torso error seen [m].
        finish_lag_s: The lag when the reference reached the motion's end [s], ``None`` before.
    """

    slowed_s: float = 0.0
    stopped_s: float = 0.0
    waits: int = 0
    max_lag_s: float = 0.0
    lag_capped: bool = False
    max_torso_error_m: float = 0.0
    finish_lag_s: float | None = None


def torso_error(torso_position: np.ndarray, reference_torso_position: np.ndarray) -> float:
    """The distance [m] of the measured torso (3,) from the motion's (3,), world frame."""
    difference = np.asarray(torso_position, dtype=float) - np.asarray(reference_torso_position, dtype=float)
    # np.linalg.norm of a vector is sqrt(x . x): the same number, without its Python-level wrapper.
    return math.sqrt(float(difference.dot(difference)))


class ReferenceClock:
    """The reference time ``tau`` of a run, advanced tick by tick (see the module docstring).

    Args:
        duration_s: The motion's duration [s]: ``tau`` stops there.
        settings: When to slow and wait; the defaults when ``None``.
        enabled: ``False`` for the identity clock (``tau`` = the simulation's time, rate 1).
    """

    def __init__(
        self, duration_s: float, settings: ClockSettings | None = None, *, enabled: bool = True
    ) -> None:
        if not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise ControllerInputError(f"ReferenceClock: expected a duration >= 0 s, got {duration_s}")
        self.duration_s = float(duration_s)
        self.settings = settings or ClockSettings()
        self.enabled = enabled
        self.stats = ClockStats()
        self.rate = 1.0
        self._times: list[float] = [0.0]
        self._taus: list[float] = [0.0]
        # Per foot (Python lists: four numbers a tick), how long the clock has waited for its current
        # touchdown [s] and whether it waits for it now.
        self._waited = [0.0, 0.0, 0.0, 0.0]
        self._waiting = [False, False, False, False]

    @classmethod
    def identity(cls) -> ReferenceClock:
        """The clock that is the simulation's (rate 1, no end)."""
        return cls(0.0, enabled=False)

    @property
    def time_s(self) -> float:
        """The simulated time of the last advance [s]."""
        return self._times[-1]

    @property
    def tau(self) -> float:
        """The reference time now [s]."""
        return self._taus[-1]

    @property
    def lag_s(self) -> float:
        """How far the reference lags the simulation [s]."""
        return self.time_s - self.tau

    @property
    def finished(self) -> bool:
        """Whether the reference reached the motion's end."""
        return self.enabled and self.tau >= self.duration_s - _TIME_EPS

    def reference_time(self, time_s: float) -> float:
        """``tau`` at a simulated time [s]: interpolated in the last ``HISTORY_S``, extrapolated at the rate.

        The identity clock returns ``time_s``.
        """
        if not self.enabled:
            return float(time_s)
        times, taus = self._times, self._taus
        if time_s >= times[-1]:
            return min(taus[-1] + self.rate * (time_s - times[-1]), self.duration_s)
        if time_s <= times[0]:
            return taus[0] - (times[0] - time_s)
        i = bisect.bisect_right(times, time_s) - 1
        span = times[i + 1] - times[i]
        alpha = (time_s - times[i]) / span if span > 0 else 0.0
        return taus[i] + alpha * (taus[i + 1] - taus[i])

    def decide(
        self,
        torso_error_m: float,
        late_s: np.ndarray,
    ) -> ClockDecision:
        """The rate the clock aims at for the next tick.

        Args:
            torso_error_m: The torso error now [m] (:func:`torso_error`).
            late_s: Per foot, how long it has been late for its touchdown [s] (0: not late), (4,).
        """
        s = self.settings
        late = [x > s.late_grace_s for x in np.asarray(late_s, dtype=float).tolist()]
        waiting = [
            is_late and waited < s.late_wait_s for is_late, waited in zip(late, self._waited, strict=True)
        ]
        error = float(torso_error_m)
        # np.clip of a scalar, in Python (the same number; a NaN stays a NaN).
        target = min(max((s.stop_error_m - error) / (s.stop_error_m - s.slow_error_m), 0.0), 1.0)
        if any(waiting):
            target = 0.0
        capped = self.lag_s >= s.max_lag_s
        if capped:
            target = 1.0
        self.stats.waits += sum(
            now and not before for now, before in zip(waiting, self._waiting, strict=True)
        )
        self._waiting = waiting
        self._waited = [
            waited if is_late else 0.0 for is_late, waited in zip(late, self._waited, strict=True)
        ]
        self.stats.max_torso_error_m = max(self.stats.max_torso_error_m, error)
        self.stats.lag_capped |= capped
        return ClockDecision(target, error, np.array(waiting, dtype=bool), capped)

    def advance(self, time_s: float, decision: ClockDecision | None) -> float:
        """Advances to the simulated time ``time_s`` [s] at the decided rate; returns ``tau`` there."""
        dt = float(time_s) - self.time_s
        if dt < -_TIME_EPS:
            raise ControllerInputError(
                f"ReferenceClock.advance: time went back from {self.time_s} to {time_s}"
            )
        if not self.enabled:
            self._times[-1], self._taus[-1] = float(time_s), float(time_s)
            return float(time_s)
        target = 1.0 if decision is None else decision.target_rate
        gain = min(dt / self.settings.rate_time_constant_s, 1.0)
        self.rate += gain * (target - self.rate)
        tau = min(self.tau + self.rate * dt, self.duration_s)
        if decision is not None:
            self._waited = [
                waited + (dt if waits else 0.0)
                for waited, waits in zip(
                    self._waited, np.asarray(decision.waiting_for, dtype=bool).tolist(), strict=True
                )
            ]
        stats = self.stats
        running = stats.finish_lag_s is None  # what happens after the motion's end is not counted
        if running and self.rate < 0.99:
            stats.slowed_s += dt
        if running and self.rate < 0.01:
            stats.stopped_s += dt
        self._times.append(float(time_s))
        self._taus.append(tau)
        if self._times[0] < time_s - HISTORY_S and len(self._times) > 2:
            cut = bisect.bisect_left(self._times, time_s - HISTORY_S)
            del self._times[: max(cut - 1, 0)]
            del self._taus[: max(cut - 1, 0)]
        if running:
            stats.max_lag_s = max(stats.max_lag_s, self.lag_s)
            if self.finished:
                stats.finish_lag_s = self.lag_s
        return tau
