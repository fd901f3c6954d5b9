"""The closed loop: a controller and the whole-body inverse dynamics walking a motion in MuJoCo.

Physics runs at 2 kHz; every 2.5 ms (400 Hz) the controller maps (time, state) to targets and the
inverse dynamics turns them into joint torques, held until the next tick. The loop is lockstep
(deterministic) unless ``realtime``, which paces it to wall time: after each tick it sleeps until the wall
clock reaches the simulated time; a tick that ends behind the clock does not sleep (the loop never skips
ticks to catch up) and is counted in the report's ``timing.realtime``.

The failures (:mod:`controller.harness.failures`, ``cairn.run/1``) are checked every tick; contacts of
other leg links with the terrain are counted (``leg_contacts``), not failures. The disturbances are
resolved once (:class:`~controller.sim.disturbances.ResolvedDisturbances`) for the world, the simulator and
the sensor. The report is a :class:`~controller.harness.report.RunReport`.

The offline-online gap disturbances act here. ``time_scale``: the motion is executed faster
(:func:`library.motion.time_scaled`), for the controller and the checks alike, and the run's end (the
motion's duration and the settling time) follows. ``resample``: the controller alone is given the executed
motion resampled (:meth:`MotionReference.resampled`); the failure checks and the report's tracking errors
keep the executed motion. ``start_offset``: the simulated robot is reset at
:meth:`ResolvedDisturbances.start_pose` of the motion's first pose, its lowest foot
``START_OFFSET_CLEARANCE`` above the terrain; the motion is not moved.

The loop's steps: ``_Loop.__init__`` sets up the controller, the world and the simulator; ``_Loop.tick``
runs one control tick and ``_Loop._checks`` its failure checks; ``_report`` assembles the report from what
the loop recorded. Per tick the loop allocates little: the record is preallocated arrays, the motion's
reference positions are interpolated for all ticks at once after the run, and the contacts are classified
in full only to describe a failure (:meth:`~controller.sim.simulator.Simulator.contact_summary`).
"""

from __future__ import annotations

import bisect
import dataclasses
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from controller.control.inverse_dynamics import Gains, WholeBodyController
from controller.control.mpc import MpcController
from controller.control.mpc_problem import MpcSettings
from controller.control.reference import MotionReference
from controller.control.reference_clock import ClockSettings, ReferenceClock, torso_error
from controller.control.touchdown import TouchdownHandler, TouchdownSettings
from controller.control.tracking import Controller, TrackingController
from controller.errors import ControllerError, ControllerInputError
from controller.harness.failures import (
    OFF_TERRAIN_TICKS,
    Failure,
    FailureKind,
    FallCheck,
    OffTerrainCounter,
    SteppableTops,
    contact_failure,
    fall_height_m,
    goal_failure,
)
from controller.harness.report import (
    REALTIME_LAG_TOLERANCE_S,
    AsyncMpcTiming,
    GoalError,
    InverseDynamicsTiming,
    LateTouchdowns,
    MpcTiming,
    PhysicsSettings,
    RealtimePacing,
    ReferenceClockSummary,
    RunReport,
    Timing,
    TimingStats,
    TrackingErrors,
    WallTimeShares,
)
from controller.options import CONTROLLERS
from controller.sim.disturbances import ResolvedDisturbances
from controller.sim.simulator import Simulator
from controller.sim.world import build_world
from controller.state import frozen_array
from library.errors import MotionMismatchError
from library.motion import Motion, time_scaled
from robots.model import RobotModel, load_robot
from robots.rotations import angle_distance, yaw_of
from scenarios.disturbances import time_scale_of, with_push_times
from scenarios.errors import ScenarioError
from scenarios.model import Goal, Scenario
from scenarios.step_time import lift_off_times_s

__all__ = [
    "CONTROLLERS",
    "CONTROL_SUBSTEPS",
    "OFF_TERRAIN_TICKS",
    "PHYSICS_DT",
    "SETTLE_TIME",
    "RunRecord",
    "RunResult",
    "check_motion_fits",
    "run_motion",
]

PHYSICS_DT = 0.0005  # [s]: 2 kHz
CONTROL_SUBSTEPS = 5  # physics steps per inverse-dynamics tick: 400 Hz
SETTLE_TIME = 1.0  # [s] after the motion's end before the goal is judged
CONTROLLER_READY_TIMEOUT_S = 60.0
"""How long [s] a paced run waits for its controller to be ready before its first tick (then it starts
anyway, and the MPC solves in the loop until its child is ready)."""
START_POSITION_TOLERANCE = 0.05  # [m]
START_YAW_TOLERANCE = 0.1  # [rad]
START_OFFSET_CLEARANCE = 0.01
"""How high above the terrain [m] the lowest foot starts under a ``start_offset`` (the feet then land)."""

_SteppableTops = SteppableTops  # the name the tests knew


@dataclass(frozen=True, eq=False)
class RunRecord:
    """What a run recorded, one row per control tick (times [s], world frame [m]).

    Attributes:
        t: The tick's simulated time after its physics steps, shape (N,).
        base_position: The torso position, shape (N, 3).
        reference_base_position: The motion's torso position at the reference time, shape (N, 3).
        foot_positions: The soles (``robot.foot_names`` order), shape (N, 4, 3).
        reference_foot_positions: The motion's soles at the reference time, shape (N, 4, 3).
        solve_ms: The inverse dynamics' solve time [ms], shape (N,).
        leg_contact_ticks: The ticks with a leg (not foot) contact.
        torque_limits_relaxed: The ticks the inverse dynamics relaxed the torque limits.
        reference_time: The reference clock's time at ``t`` (:mod:`controller.control.reference_clock`),
            shape (N,); ``t`` itself when ``None`` is given.
    """

    t: np.ndarray
    base_position: np.ndarray
    reference_base_position: np.ndarray
    foot_positions: np.ndarray
    reference_foot_positions: np.ndarray
    solve_ms: np.ndarray
    leg_contact_ticks: int = 0
    torque_limits_relaxed: int = 0
    reference_time: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = int(np.shape(self.t)[0]) if np.ndim(self.t) == 1 else -1
        if n < 0:
            raise ValueError(f"t: expected shape (N,), got {np.shape(self.t)}")
        if self.reference_time is None:
            object.__setattr__(self, "reference_time", self.t)
        shapes = {
            "t": (n,),
            "base_position": (n, 3),
            "reference_base_position": (n, 3),
            "foot_positions": (n, 4, 3),
            "reference_foot_positions": (n, 4, 3),
            "solve_ms": (n,),
            "reference_time": (n,),
        }
        for name, shape in shapes.items():
            object.__setattr__(self, name, frozen_array(getattr(self, name), shape, name))

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class RunResult:
    """The outcome of a run: its ``cairn.run/1`` report, the recorded trajectories and the controller.

    The MPC keeps some of its solutions, for plots.
    """

    report: RunReport
    record: RunRecord
    controller: Any = None


def check_motion_fits(motion: Motion, scenario: Scenario, robot: RobotModel) -> None:
    """Refuses a motion for another robot or model of it, or one not starting at the scenario's start.

    A ``start_offset`` disturbance does not move the scenario's start: the motion must still start there
    (the simulated robot is what starts elsewhere), so it is accepted as without one.

    Raises:
        MotionMismatchError: Naming what does not fit (exit code 2).
    """
    if motion.robot != robot.robot_id:
        raise MotionMismatchError(
            f"the motion is for robot {motion.robot!r}, the scenario's is {robot.robot_id!r}"
        )
    motion.joint_order(robot)  # raises naming joints that are not the model's
    motion.foot_order(robot)  # and feet
    start = scenario.start
    offset = float(np.linalg.norm(motion.base_position[0] - start.position))
    yaw_error = angle_distance(yaw_of(motion.base_orientation[0]), start.yaw)
    if offset > START_POSITION_TOLERANCE or yaw_error > START_YAW_TOLERANCE:
        raise MotionMismatchError(
            f"the motion starts {offset:.3f} m and {yaw_error:.3f} rad from the scenario's start "
            f"(allowed {START_POSITION_TOLERANCE} m, {START_YAW_TOLERANCE} rad): not a motion for this start"
        )


# --- the reference, sampled as MotionReference.at samples it ----------------------------------------------


class _ReferenceTrack:
    """The motion's stance per tick, and its torso and soles at many times at once.

    The same numbers as :meth:`MotionReference.at` (time clamped to the motion, the sample interval found by
    a right bisection, linear interpolation, the contact of the sample at or before the time), without
    building a whole reference state every tick.
    """

    def __init__(self, reference: MotionReference) -> None:
        self.reference = reference
        self._t = [float(x) for x in reference.t]
        self._base = reference.base_position.tolist()  # Python floats: three numbers a tick

    def _interval(self, time_s: float) -> tuple[float, int, float]:
        t = self._t
        clamped = min(max(time_s, t[0]), t[-1])
        i = min(max(bisect.bisect_right(t, clamped) - 1, 0), len(t) - 2)
        alpha = (clamped - t[i]) / (t[i + 1] - t[i])
        return clamped, i, alpha

    def stance(self, time_s: float) -> np.ndarray:
        """Which feet the motion has in stance at ``time_s`` [s], (4,) bool (read-only view)."""
        _, i, alpha = self._interval(time_s)
        return self.reference.contact[i + 1 if alpha >= 1.0 else i]

    def base_position(self, time_s: float) -> np.ndarray:
        """The motion's torso at ``time_s`` [s], world (3,) [m] (one time, no arrays of times)."""
        _, i, alpha = self._interval(time_s)
        before, after = self._base[i], self._base[i + 1]
        return np.array([(1 - alpha) * a + alpha * b for a, b in zip(before, after, strict=True)])

    def positions(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The torso (N, 3) and soles (N, 4, 3) at many times [s], world frame [m]."""
        t = self.reference.t
        if len(times_s) == 0:
            return np.zeros((0, 3)), np.zeros((0, 4, 3))
        clamped = np.clip(np.asarray(times_s, dtype=float), t[0], t[-1])
        i = np.clip(np.searchsorted(t, clamped, side="right") - 1, 0, len(t) - 2)
        alpha = (clamped - t[i]) / (t[i + 1] - t[i])
        base, feet = self.reference.base_position, self.reference.foot_positions
        a2 = alpha[:, None]
        a3 = alpha[:, None, None]
        return (1 - a2) * base[i] + a2 * base[i + 1], (1 - a3) * feet[i] + a3 * feet[i + 1]


# --- setup ------------------------------------------------------------------------------------------------


def _make_controller(
    name: str,
    reference: MotionReference,
    robot: RobotModel,
    scenario: Scenario,
    mpc_settings: MpcSettings | None,
    clock: ReferenceClock | None = None,
    asynchronous: bool = False,
) -> Controller:
    if name == "tracking":
        return TrackingController(reference, clock)
    if name == "mpc":
        return MpcController(
            reference, robot, scenario.terrain, mpc_settings, clock=clock, asynchronous=asynchronous
        )
    raise ControllerError(f"unknown controller {name!r} (expected one of {', '.join(CONTROLLERS)})")


class _Recorder:
    """The per-tick record, in arrays allocated once (grown if a run outlasts its estimate)."""

    def __init__(self, capacity: int) -> None:
        self.n = 0
        self.t = np.zeros(capacity)
        self.tau = np.zeros(capacity)
        self.base = np.zeros((capacity, 3))
        self.feet = np.zeros((capacity, 4, 3))
        self.solve_ms = np.zeros(capacity)
        self.leg_contact_ticks = 0
        self.torque_limits_relaxed = 0

    def add(self, time_s: float, tau_s: float, base: np.ndarray, feet: np.ndarray, solve_ms: float) -> None:
        k = self.n
        if k == len(self.t):
            for name in ("t", "tau", "base", "feet", "solve_ms"):
                array = getattr(self, name)
                setattr(self, name, np.concatenate([array, np.zeros_like(array)]))
        self.t[k] = time_s
        self.tau[k] = tau_s
        self.base[k] = base
        self.feet[k] = feet
        self.solve_ms[k] = solve_ms
        self.n = k + 1

    def freeze(self, track: _ReferenceTrack) -> RunRecord:
        n = self.n
        reference_base, reference_feet = track.positions(self.tau[:n])
        return RunRecord(
            t=self.t[:n],
            base_position=self.base[:n],
            reference_base_position=reference_base,
            foot_positions=self.feet[:n],
            reference_foot_positions=reference_feet,
            solve_ms=self.solve_ms[:n],
            leg_contact_ticks=self.leg_contact_ticks,
            torque_limits_relaxed=self.torque_limits_relaxed,
            reference_time=self.tau[:n],
        )


class _Clock:
    """Wall-time bookkeeping of the loop [s]: per part, and the realtime pacing."""

    def __init__(self) -> None:
        self.began = time.perf_counter()
        self.mujoco = self.pinocchio = self.osqp = self.qp_build = self.controller = 0.0
        self.sleep = 0.0
        self.late_ticks = 0
        self.max_lag_s = 0.0

    def elapsed(self) -> float:
        return time.perf_counter() - self.began

    def pace(self, sim_time_s: float) -> None:
        """Sleeps until the wall clock reaches the simulated time; counts a tick that is behind it."""
        ahead = sim_time_s - self.elapsed()
        if ahead > 0:
            slept = time.perf_counter()
            time.sleep(ahead)
            self.sleep += time.perf_counter() - slept
        else:
            self.late_ticks += 1
            self.max_lag_s = max(self.max_lag_s, -ahead)


def _with_push_times(scenario: Scenario, executed: Motion) -> Scenario:
    """The scenario with its pushes' step times resolved on the executed motion [s] (the report's times).

    Raises:
        ControllerInputError: When a push names a step the motion does not have.
    """
    try:
        listed = with_push_times(
            scenario.disturbances, lift_off_times_s(executed.t, executed.contact), executed.duration
        )
    except ScenarioError as error:
        raise ControllerInputError(f"scenario {scenario.name!r}: {error}") from error
    if listed == scenario.disturbances:
        return scenario
    return dataclasses.replace(scenario, disturbances=listed, text=None, content_sha256="")


class _Loop:
    """One run's closed loop: :meth:`tick` until :meth:`run` sees the end or a failure."""

    def __init__(
        self,
        scenario: Scenario,
        motion: Motion,
        controller: str,
        robot: RobotModel,
        gains: Gains | None,
        mpc_settings: MpcSettings | None,
        wrench_observer: bool = True,
        reference_clock: bool | ClockSettings = True,
        asynchronous_mpc: bool = False,
    ) -> None:
        # The motion as executed (time_scale): the controller's and the checks'.
        executed = time_scaled(motion, time_scale_of(scenario.disturbances))
        scenario = _with_push_times(scenario, executed)
        self.scenario, self.motion, self.controller_name, self.robot = scenario, motion, controller, robot
        self.disturbances = disturbances = ResolvedDisturbances.resolve(scenario)
        self.reference = MotionReference(executed, robot)
        # The controller's input: the executed motion, or its coarse resampling (resample).
        interval = disturbances.resample_interval_s
        self.controller_reference = (
            self.reference if interval is None else MotionReference.resampled(executed, robot, interval)
        )
        self.reference_clock = ReferenceClock(
            self.reference.duration,
            reference_clock if isinstance(reference_clock, ClockSettings) else ClockSettings.for_robot(robot),
            enabled=reference_clock is not False,
        )
        self.policy = _make_controller(
            controller,
            self.controller_reference,
            robot,
            scenario,
            mpc_settings,
            self.reference_clock,
            asynchronous=asynchronous_mpc,
        )
        world = build_world(robot, scenario, timestep=PHYSICS_DT, disturbances=disturbances)
        self.sim = Simulator(world)
        first = self.reference.at(0.0)
        if disturbances.has_start_offset:
            position, quaternion = disturbances.start_pose(first.base_position, first.base_quaternion_xyzw)
            self.sim.reset(position, quaternion, first.joint_positions, clearance=START_OFFSET_CLEARANCE)
        else:
            self.sim.reset(first.base_position, first.base_quaternion_xyzw, first.joint_positions)
        self.wbc = WholeBodyController(robot, gains, observer=None if wrench_observer else False)
        self.touchdown = TouchdownHandler(TouchdownSettings.for_robot(robot))
        self.track = _ReferenceTrack(self.reference)
        self.dt = PHYSICS_DT * CONTROL_SUBSTEPS
        self.end_s = self.reference.duration + SETTLE_TIME
        self.recorder = _Recorder(math.ceil(self.end_s / self.dt) + 2)
        self.off_terrain = OffTerrainCounter(world.terrain, robot.foot_names, world.patches)
        self.fall = FallCheck(world.terrain, fall_height_m(robot))
        self.state = self.sim.state()
        self.clock = _Clock()
        self.startup_wait_s = 0.0

    def run(
        self,
        *,
        realtime: bool,
        on_tick: Callable[[Simulator, float], None] | None,
        wall_time_limit: float | None,
    ) -> Failure | None:
        """Ticks until the motion and the settling time are over, or a failure; returns the failure.

        Paced to wall time, it first waits (at most ``CONTROLLER_READY_TIMEOUT_S``) for a controller that
        gets ready beside the loop (the asynchronous MPC's child), as a robot stands until its controller
        runs; the paced clock starts after that.
        """
        self.startup_wait_s = 0.0
        wait = getattr(self.policy, "wait_until_ready", None) if realtime else None
        if wait is not None:
            began = time.perf_counter()
            wait(CONTROLLER_READY_TIMEOUT_S)
            self.startup_wait_s = time.perf_counter() - began
        self.clock = _Clock()
        while self.state.time < self.end_s:
            if wall_time_limit is not None and self.clock.elapsed() > wall_time_limit:
                t = self.state.time
                return Failure(
                    FailureKind.TIMEOUT,
                    f"at t = {t:.3f} s the run exceeded its wall-time limit of {wall_time_limit} s",
                    t,
                )
            failure = self.tick()
            if failure is not None:
                return failure
            if on_tick is not None:
                on_tick(self.sim, self.clock.elapsed())
            if realtime:
                self.clock.pace(self.state.time)
        return None

    def tick(self) -> Failure | None:
        """One control tick: measure, targets, inverse dynamics, physics, record, checks."""
        sim, clock = self.sim, self.clock
        t = self.state.time
        measured = sim.measured_state()
        try:
            began = time.perf_counter()
            targets = self.policy.targets(t, measured, self.wbc.external_wrench)
            clock.controller += time.perf_counter() - began
            targets = self.touchdown.adjust(t, targets, measured)
            solution = self.wbc.solve(
                measured.q,
                measured.v,
                targets,
                measurement_age_s=max(t - measured.time, 0.0),
                measured_time_s=measured.time,
                foot_contact=measured.foot_contact,
            )
        except ControllerError as error:
            return Failure(FailureKind.CONTROLLER_ERROR, f"at t = {t:.3f} s: {error}", t)
        clock.pinocchio += solution.pinocchio_s
        clock.osqp += solution.osqp_s
        clock.qp_build += solution.solve_time_s - solution.pinocchio_s - solution.osqp_s
        began = time.perf_counter()
        after = sim.step(solution.torques, CONTROL_SUBSTEPS)
        clock.mujoco += time.perf_counter() - began
        self.state = after
        tau = self._advance_reference(t, after.time)
        feet = sim.foot_positions()
        recorder = self.recorder
        recorder.add(after.time, tau, after.base_position, feet, solution.solve_time_s * 1e3)
        recorder.torque_limits_relaxed += int(solution.torque_limits_relaxed)
        return self._checks(after.time, after.base_position, feet, tau)

    def _advance_reference(self, time_s: float, next_time_s: float) -> float:
        """Decides the reference clock's rate from the measured state and advances it; ``tau`` then.

        The torso error is the measured torso's (the inverse dynamics' kinematics of the measured state)
        from the motion's at the clock's time; the late feet are the touchdown handler's. A run ends
        ``SETTLE_TIME`` after the reference reached the motion's end.
        """
        reference_clock = self.reference_clock
        if not reference_clock.enabled:
            return reference_clock.advance(next_time_s, None)
        kin = self.wbc.last_kinematics
        tau = reference_clock.tau
        error = torso_error(kin.base_position, self.track.base_position(tau))
        decision = reference_clock.decide(error, self.touchdown.lateness(time_s))
        tau = reference_clock.advance(next_time_s, decision)
        if not reference_clock.finished:
            self.end_s = self.reference.duration + SETTLE_TIME + reference_clock.lag_s
        return tau

    def _checks(
        self, time_s: float, base_position: np.ndarray, feet: np.ndarray, tau_s: float
    ) -> Failure | None:
        """The failures of a tick; the full contact report is classified only to describe one."""
        summary = self.sim.contact_summary()
        if summary.leg_contact:
            self.recorder.leg_contact_ticks += 1
        if summary.torso_contact or summary.foot_violation:
            failure = contact_failure(self.sim.contacts(), self.robot.foot_names)
            if failure is not None:
                return failure
        failure = self.off_terrain.update(time_s, feet, self.track.stance(tau_s))
        if failure is not None:
            return failure
        return self.fall.check(time_s, base_position)


# --- the report ---------------------------------------------------------------------------------------------


def _rmse(actual: np.ndarray, reference: np.ndarray, axis: int) -> float:
    return float(np.sqrt(np.mean(np.sum((actual - reference) ** 2, axis=axis))))


def _report(
    loop: _Loop, failure: Failure | None, wall_s: float, realtime: bool
) -> tuple[RunReport, RunRecord]:
    """The run's report and record, from what the loop recorded."""
    clock = loop.clock
    pacing = (
        RealtimePacing(
            kept_up=clock.max_lag_s <= REALTIME_LAG_TOLERANCE_S,
            late_ticks=clock.late_ticks,
            max_lag_s=round(clock.max_lag_s, 4),
            sleep_share=round(clock.sleep / wall_s, 4) if wall_s > 0 else None,
            startup_wait_s=round(loop.startup_wait_s, 3),
        )
        if realtime
        else None
    )
    return loop_report(
        loop,
        failure,
        wall_s,
        goal=loop.scenario.goal,
        started_at_s=0.0,
        policy=loop.policy,
        motions=(loop.motion.name,),
        pacing=pacing,
    )


REJECTIONS_WINDOW_S = 1.0
"""How long before a failure [s] the MPC's rejected solutions are named in the failure's detail."""


def _with_rejections(failure: Failure, rejected_at_s: list[tuple[float, str]]) -> Failure:
    """The failure, its detail naming the MPC's solutions rejected in the second before it, if any.

    Their reasons say whether the MPC's QP had stopped being solvable (the robot had left what the plan
    assumes, e.g. a stance foot off its stone) before the run failed.
    """
    if failure.time_s is None:
        return failure
    recent = [(t, r) for t, r in rejected_at_s if failure.time_s - REJECTIONS_WINDOW_S <= t <= failure.time_s]
    if not recent:
        return failure
    reasons = ", ".join(f"{reason} {n}" for reason, n in sorted(Counter(r for _, r in recent).items()))
    detail = (
        f"{failure.detail}; the MPC rejected {len(recent)} solutions from t = {recent[0][0]:.2f} s, in the "
        f"{REJECTIONS_WINDOW_S:g} s before ({reasons})"
    )
    return dataclasses.replace(failure, detail=detail)


def loop_report(
    loop: _Loop,
    failure: Failure | None,
    wall_s: float,
    *,
    goal: Goal,
    started_at_s: float,
    policy: Controller,
    motions: tuple[str, ...],
    pacing: RealtimePacing | None,
) -> tuple[RunReport, RunRecord]:
    """A report of what a loop recorded since ``started_at_s``, judged against ``goal``.

    A run is recorded from 0; ``cairn control`` records each composition from when it was switched in.

    Args:
        loop: The loop.
        failure: The run's failure, or ``None`` (a missed goal is then looked for).
        wall_s: Its wall time [s].
        goal: The goal the final torso is judged against.
        started_at_s: The simulated time it began [s].
        policy: The controller (its MPC timing when it is the MPC).
        motions: The motions it ran.
        pacing: How the realtime pacing went, or ``None`` when not paced.
    """
    record = loop.recorder.freeze(loop.track)
    final = loop.sim.state()
    position_error = float(np.hypot(*(final.base_position[:2] - goal.base.position[:2])))
    yaw_error = angle_distance(yaw_of(final.base_quaternion_xyzw), goal.base.yaw)
    if failure is None:
        failure = goal_failure(
            position_error, yaw_error, goal.position_tolerance, goal.yaw_tolerance, final.time
        )
    if failure is not None and isinstance(policy, MpcController):
        failure = _with_rejections(failure, policy.stats.rejected_at_s)
    if len(record):
        base, ref_base = record.base_position, record.reference_base_position
        feet, ref_feet = record.foot_positions, record.reference_foot_positions
    else:
        base = ref_base = np.zeros((1, 3))
        feet = ref_feet = np.zeros((1, 4, 3))
    clock = loop.clock
    parts = {
        "mujoco": clock.mujoco,
        "pinocchio": clock.pinocchio,
        "osqp": clock.osqp,
        "qp_build": clock.qp_build,
        "controller": clock.controller,
    }
    harness = wall_s - sum(parts.values()) - clock.sleep

    def share(seconds: float) -> float | None:
        return round(seconds / wall_s, 4) if wall_s > 0 else None

    stats = loop.touchdown.stats
    timing = Timing(
        inverse_dynamics=InverseDynamicsTiming(
            rate_hz=round(1.0 / loop.dt),
            solve_ms=TimingStats.of_ms(record.solve_ms),
            torque_limits_relaxed_ticks=record.torque_limits_relaxed,
        ),
        share_of_wall_time=WallTimeShares(**{k: share(v) for k, v in parts.items()}, harness=share(harness)),
        mpc=_mpc_timing(policy) if isinstance(policy, MpcController) else None,
        realtime=pacing,
    )
    sim_s = final.time - started_at_s
    report = RunReport(
        scenario=loop.scenario.name,
        motions=motions,
        controller=loop.controller_name,
        disturbances=tuple(loop.scenario.disturbances),
        failure=failure,
        sim_time_s=round(sim_s, 4),
        wall_time_s=round(wall_s, 4),
        real_time_factor=round(sim_s / wall_s, 3) if wall_s > 0 else None,
        goal_error=GoalError(round(position_error, 4), round(yaw_error, 4)),
        tracking=TrackingErrors(round(_rmse(base, ref_base, 1), 5), round(_rmse(feet, ref_feet, 2), 5)),
        leg_contacts=record.leg_contact_ticks,
        late_touchdowns=LateTouchdowns(stats.late, round(float(stats.longest_late_s), 4), stats.missed),
        timing=timing,
        physics=PhysicsSettings(PHYSICS_DT, loop.fall.fall_height, SETTLE_TIME),
        external_wrench=loop.wbc.external_wrench,
        reference_clock=_clock_summary(loop.reference_clock),
    )
    return report, record


def _clock_summary(clock: ReferenceClock) -> ReferenceClockSummary | None:
    if not clock.enabled:
        return None
    stats = clock.stats
    return ReferenceClockSummary(
        final_lag_s=round(clock.lag_s if stats.finish_lag_s is None else stats.finish_lag_s, 4),
        max_lag_s=round(stats.max_lag_s, 4),
        slowed_s=round(stats.slowed_s, 4),
        stopped_s=round(stats.stopped_s, 4),
        waits=stats.waits,
        lag_capped=stats.lag_capped,
        max_torso_error_m=round(stats.max_torso_error_m, 4),
    )


def _mpc_timing(mpc: MpcController) -> MpcTiming:
    stats, settings = mpc.stats, mpc.settings
    total = float(np.sum(stats.iteration_s))
    return MpcTiming(
        rate_hz=settings.rate_hz,
        horizon_s=settings.horizon_s,
        intervals=settings.intervals,
        iterations=len(stats.iteration_s),
        solve_ms=TimingStats.of_ms([1e3 * s for s in stats.iteration_s]),
        linearize_build_ms=TimingStats.of_ms([1e3 * s for s in stats.linearize_build_s]),
        osqp_ms=TimingStats.of_ms([1e3 * s for s in stats.osqp_s]),
        osqp_share=round(float(np.sum(stats.osqp_s)) / total, 4) if total > 0 else None,
        osqp_iterations_p50=float(np.median(stats.osqp_iterations)) if stats.osqp_iterations else 0.0,
        failed_solves=stats.failed,
        rejected_solves=tuple(stats.rejected.items()),
        asynchronous=(
            AsyncMpcTiming(stats.skipped, TimingStats.of_ms([1e3 * s for s in stats.handover_s]))
            if mpc.asynchronous
            else None
        ),
    )


def run_motion(
    scenario: Scenario,
    motion: Motion,
    controller: str = "mpc",
    *,
    realtime: bool = False,
    on_tick: Callable[[Simulator, float], None] | None = None,
    robot: RobotModel | None = None,
    gains: Gains | None = None,
    wall_time_limit: float | None = None,
    mpc_settings: MpcSettings | None = None,
    wrench_observer: bool = True,
    reference_clock: bool | ClockSettings = True,
) -> RunResult:
    """Runs a motion in MuJoCo with a controller and the inverse dynamics.

    Args:
        scenario: The scenario (terrain, goal, disturbances applied by the simulator).
        motion: The motion to execute.
        controller: ``mpc`` (the default) or ``tracking``.
        realtime: Pace the loop to wall time (``timing.realtime`` says whether it kept up). The MPC then
            solves beside the loop, in a spawned child process (``MpcController(asynchronous=True)``),
            so a script that calls this must guard its entry point (``if __name__ == "__main__":``).
        on_tick: Called after every control tick with the simulator and the wall time [s] (video,
            progress, state publishing).
        robot: The robot model; the scenario's when ``None``.
        gains: The inverse dynamics' weights and gains; the robot's (:meth:`Gains.for_robot`) when ``None``.
        wall_time_limit: End the run as ``timeout`` when it has taken this long [s] of wall time.
        mpc_settings: The MPC's horizon, rate and weights; the robot's (:meth:`MpcSettings.for_robot`) when
            ``None``.
        wrench_observer: Estimate the unmodelled wrench on the torso (the inverse dynamics counts on it,
            the MPC's model carries it); ``False`` for neither (an ablation).
        reference_clock: The reference clock's settings (``True``: the robot's); ``False`` for the
            clock that marches on with the simulation (an ablation).

    Returns:
        The report and the record.

    Raises:
        MotionMismatchError: When the motion does not fit the scenario.
        ControllerError: For an unknown controller.
    """
    robot = robot or load_robot(scenario.robot)
    check_motion_fits(motion, scenario, robot)
    # Paced to wall time, the MPC solves beside the loop (a child process), as on a robot; lockstep, in it.
    loop = _Loop(
        scenario, motion, controller, robot, gains, mpc_settings, wrench_observer, reference_clock, realtime
    )
    try:
        failure = loop.run(realtime=realtime, on_tick=on_tick, wall_time_limit=wall_time_limit)
        wall = loop.clock.elapsed()  # the loop's: not the asynchronous MPC's child stopping
    finally:
        close = getattr(loop.policy, "close", None)
        if close is not None:
            close()
    report, record = _report(loop, failure, wall, realtime)
    return RunResult(report, record, loop.policy)
