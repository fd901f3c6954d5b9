"""``cairn control``: a long-lived controller process: the robot stands, and executes compositions sent to it.

The robot stands at the scenario's start (:func:`standing_stance`: the torso at the start pose, each foot on
the terrain under its standing position) in MuJoCo, with the scenario's terrain and disturbances, and the
simulation never stops: between commands the controller (the MPC or the tracker, the classes
:func:`~controller.harness.run.run_motion` uses, with the same inverse dynamics, touchdown handling and
failure checks: :class:`~controller.harness.run._Loop`'s tick) tracks a held standing pose
(:func:`~controller.compose.pieces.hold`; the reference clamps past its end, so a short hold stands forever).

Zenoh key expressions (``<id>``: ``--id``, else a random 12-hex id):

* liveliness token ``cairn/controller/<id>`` while the process runs;
* ``cairn/controller/<id>/execute``: the payload is a composition's TOML text (``cairn.composition/1``, its
  ``scenario`` line optional; naming another scenario is refused). The reply is JSON: ``accepted``, ``id``,
  ``name``, ``motions``, ``junctions`` (each junction's ``to_dict()``), ``duration_s``, ``starts_at_s`` (the
  predicted simulated time it starts), ``goal`` and ``queue`` (what waits, this one included). A refusal is
  a ``reply_err`` with JSON ``{"error": CODE, "message": TEXT}``: ``bad_request`` (not UTF-8, over 1 MB,
  not TOML, not a composition, a selector parameter), ``unknown_motion``, ``refused`` (a
  :class:`~controller.compose.composer.CompositionRefusedError`, an unchecked motion, another scenario),
  ``busy`` (:data:`MAX_QUEUED` compositions wait), ``cancelled`` (the composition it was composed onto
  failed meanwhile), ``shutting_down``, ``internal``;
* ``cairn/controller/<id>/status``: JSON ``state`` (``idle`` or ``executing``), ``time_s`` (simulated),
  ``executing``, ``queue``, ``last_report`` (the ``cairn.run/1`` report of the last finished composition,
  with its ``composition``), ``fault`` (a failure seen while standing, else ``null``); with ``?id=N`` also
  ``composition``: ``{"id", "state": queued|executing|finished|cancelled|unknown, "report", "reason"}``;
* ``cairn/controller/<id>/state``: the robot's state at 50 Hz (:mod:`controller.harness.state_publisher`).

An accepted composition is composed onto where the robot stands now (the measured configuration and the
simulated feet), or, when another one executes or waits, onto the end of the last one waiting; it starts
when that one has ended. Each runs for its duration and ``SETTLE_TIME`` (1 s) more, and is then judged as
``cairn run --composition`` judges it: against the composed end pose (10 cm, 0.2 rad). Then the robot
stands in the composition's final stance (a new hold), or the next one starts. A composition that fails
cancels those composed onto it, and the robot holds where it is.

Threads: zenoh's callbacks only enqueue. One composer thread parses, fetches the motions (from the library
file, :func:`~controller.harness.composing.fetch_motions`), composes (seconds: MPC iterations, maybe a
repositioning gait from the planner) and builds the controller of each composition; a status thread
answers status queries; the simulation thread ticks, and takes a composed motion from the schedule (a
queue under a lock) only between ticks, so the robot keeps standing while a command is composed. The
controllers read their reference at the time since the composition was switched in
(:class:`ShiftedController`), and the failure checks and the tracking errors use the same reference
(:class:`ShiftedTrack`). The session is opened in :meth:`ControlService.start` (no process is forked after
it) and closed in :meth:`ControlService.stop`.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import json
import math
import queue
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from cairn.errors import CairnError, InputError
from controller.compose.composer import ComposedMotion, CompositionRefusedError, Stance
from controller.compose.pieces import HOLD_SAMPLE_DT_S, hold
from controller.control.external_wrench import ExternalWrench
from controller.control.mpc import MpcController, MpcStats
from controller.control.mpc_problem import MpcSettings
from controller.control.reference import MotionReference
from controller.control.targets import Targets
from controller.control.touchdown import TouchdownStats
from controller.control.tracking import Controller, TrackingController
from controller.errors import ControllerError, ControllerInputError
from controller.harness.composing import compose_file, fetch_motions
from controller.harness.control_names import KEY_CONTROLLER_PREFIX, MAX_QUEUED, check_controller_id
from controller.harness.failures import Failure, FailureKind
from controller.harness.report import (
    REALTIME_LAG_TOLERANCE_S,
    RealtimePacing,
)
from controller.harness.run import (
    SETTLE_TIME,
    _Clock,
    _Loop,
    _Recorder,
    _ReferenceTrack,
    loop_report,
)
from controller.harness.state_publisher import StatePublisher
from controller.options import CONTROLLERS
from controller.state import RobotState
from library.errors import LibraryNotFoundError, MotionNotFoundError
from library.motion import Motion
from library.service import JSON, RequestError, selector_parameters, zenoh_config
from robots.inverse_kinematics import LegIK
from robots.model import RobotModel, load_robot
from robots.rotations import yaw_quaternion_xyzw
from scenarios.composition import Composition, parse_composition
from scenarios.limits import MAX_SCENARIO_BYTES
from scenarios.model import Scenario

__all__ = [
    "KEY_CONTROLLER_PREFIX",
    "MAX_COMPOSITION_BYTES",
    "MAX_QUEUED",
    "ControlConfig",
    "ControlService",
    "ShiftedController",
    "ShiftedTrack",
    "check_controller_id",
    "hold_motion",
    "standing_stance",
]

MAX_COMPOSITION_BYTES = MAX_SCENARIO_BYTES
"""The largest execute payload [bytes] (1 MB)."""
MAX_WAITING_QUERIES = 64
"""Queries received but not yet taken by their thread; more are answered ``busy`` at once."""
OUTCOMES_KEPT = 64
"""Finished or cancelled compositions whose outcome ``status?id=N`` still answers."""
IDLE_HOLD_S = 1.0
"""The duration of a held standing pose [s] (the reference clamps at its end, so it holds forever)."""
STANCE_EVERY_TICKS = 20
"""How often the simulation thread keeps the stance a command is composed onto [control ticks] (50 ms)."""
IDLE_RECORD_TICKS = 4000
"""While standing, the per-tick record and the MPC's statistics are dropped this often [ticks] (10 s)."""
CONTROLLER_ERRORS_FATAL = 3
"""Consecutive ticks the controller cannot be solved, holding afresh each time, before the process stops."""
_JOIN_S = 0.5  # the longest stop() waits for one thread [s]
_IK_ITERATIONS = 50
_IK_TOLERANCE_M = 1e-6

Log = Callable[[str], None]


# --- standing ---------------------------------------------------------------------------------------------


def standing_stance(robot: RobotModel, scenario: Scenario) -> Stance:
    """The robot standing at the scenario's start: the torso level at the start pose, the feet on the terrain.

    Each foot stands on the planned terrain under its standing position (the SRDF's standing posture under
    the start pose, as the planner's nominal stance), its foot frame ``foot_radius - foot_sphere_height``
    above the terrain (the sphere, centred ``foot_sphere_height`` above the frame, touching it). The joints
    come from the leg inverse kinematics (``library.inverse_kinematics``), from the standing posture. This
    is the stance a motion planned from the same start begins in (a pose primitive's first sample, to
    1e-8 rad).

    Raises:
        ControllerInputError: When a foot cannot reach the terrain from the start pose.
    """
    start = scenario.start
    cos, sin = math.cos(start.yaw), math.sin(start.yaw)
    rotation = np.array([[cos, -sin], [sin, cos]])
    xy = np.asarray(start.position[:2]) + robot.standing_foot_positions_base[:, :2] @ rotation.T
    lift = robot.foot_frame_height  # the sphere's bottom is this far below its frame
    targets = np.array([[x, y, scenario.terrain.height_at(np.array([x, y])) + lift] for x, y in xy])
    quaternion = yaw_quaternion_xyzw(start.yaw)
    solved = LegIK(robot).solve(
        np.asarray(start.position, dtype=float),
        quaternion,
        targets,
        robot.standing_joint_positions,
        max_iterations=_IK_ITERATIONS,
        tolerance=_IK_TOLERANCE_M,
    )
    q = robot.configuration(np.asarray(start.position, dtype=float), quaternion, solved.joint_positions)
    data = robot.create_data()
    feet = robot.foot_positions(q, data)
    miss = float(np.max(np.linalg.norm(targets - feet, axis=1)))
    if miss > 1e-4:
        raise ControllerInputError(
            f"the robot cannot stand at the start of scenario {scenario.name!r}: from the torso at "
            f"{np.round(start.position, 3).tolist()} a foot stays {miss:.3f} m from the terrain under it"
        )
    return Stance(q, feet)


def hold_motion(
    stance: Stance, robot: RobotModel, scenario_name: str, duration_s: float = IDLE_HOLD_S
) -> Motion:
    """A world-frame motion holding a stance for ``duration_s`` [s], all four feet in stance."""
    q = stance.configuration
    one = Motion(
        name="stand",
        robot=robot.robot_id,
        scenario=scenario_name,
        joint_names=robot.joint_names,
        feet=robot.foot_names,
        t=np.array([0.0, HOLD_SAMPLE_DT_S]),
        base_position=np.repeat(q[None, :3], 2, axis=0),
        base_orientation=np.repeat(q[None, 3:7] / np.linalg.norm(q[3:7]), 2, axis=0),
        joint_positions=np.repeat(q[None, 7:], 2, axis=0),
        contact=np.ones((2, 4), dtype=bool),
        foot_positions=np.repeat(stance.foot_positions[None], 2, axis=0),
    )
    return hold(one, 0, duration_s, name="stand")


# --- a reference switched in at a simulated time ----------------------------------------------------------


@dataclass(frozen=True)
class ShiftedController:
    """A controller whose motion starts at ``offset_s`` of the loop's simulated time.

    It asks the wrapped controller for targets at ``time_s - offset_s``, with the measured state's time
    shifted alike (the MPC's horizon starts at the measurement's time).
    """

    inner: Controller
    offset_s: float

    @property
    def name(self) -> str:
        """The wrapped controller's name."""
        return self.inner.name

    def targets(
        self, time_s: float, measured: RobotState, external_wrench: ExternalWrench | None = None
    ) -> Targets:
        """The wrapped controller's targets at the motion's own time."""
        local = dataclasses.replace(measured, time=measured.time - self.offset_s)
        return self.inner.targets(time_s - self.offset_s, local, external_wrench)


@dataclass(frozen=True)
class ShiftedTrack:
    """A motion's stance and positions (``run._ReferenceTrack``) for a motion that starts at ``offset_s``."""

    track: _ReferenceTrack
    offset_s: float

    def stance(self, time_s: float) -> np.ndarray:
        """Which feet the motion has in stance at the loop's time ``time_s`` [s]."""
        return self.track.stance(time_s - self.offset_s)

    def positions(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The torso (N, 3) and soles (N, 4, 3) at the loop's times [s]."""
        return self.track.positions(np.asarray(times_s, dtype=float) - self.offset_s)


@dataclass(frozen=True)
class _Driver:
    """A controller for one motion and the motion's track, ready to be switched in."""

    policy: Controller
    track: _ReferenceTrack


def _driver(
    kind: str,
    motion: Motion,
    robot: RobotModel,
    scenario: Scenario,
    settings: MpcSettings,
    keep: float | None,
) -> _Driver:
    """The controller of a motion (``mpc`` keeps a solution every ``keep`` s, ``None``: none)."""
    reference = MotionReference(motion, robot)
    if kind == "tracking":
        policy: Controller = TrackingController(reference)
    elif kind == "mpc":
        policy = MpcController(reference, robot, scenario.terrain, settings, keep_solutions_every_s=keep)
    else:
        raise ControllerInputError(f"unknown controller {kind!r} (expected one of {', '.join(CONTROLLERS)})")
    return _Driver(policy, _ReferenceTrack(reference))


# --- what is executed, and what waits ---------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Execution:
    """An accepted composition: composed, its controller built, waiting or executing.

    Attributes:
        id: Its number in this controller (from 1).
        composed: The composed motion (on the run's terrain, world frame).
        driver: Its controller and track (used once).
        after: The hold of its final stance, switched in when it ends and nothing waits.
        end_stance: Its final stance, what a composition queued after it is composed onto.
        starts_at_s: The simulated time it was predicted to start when accepted [s].
    """

    id: int
    composed: ComposedMotion
    driver: _Driver
    after: _Driver
    end_stance: Stance
    starts_at_s: float

    @property
    def duration_s(self) -> float:
        """How long it runs before it is judged [s]: the composed motion and ``SETTLE_TIME``."""
        return self.composed.motion.duration + SETTLE_TIME

    def summary(self, starts_at_s: float | None = None) -> dict[str, Any]:
        """JSON-able: id, name, motions, duration, start and goal."""
        goal = self.composed.goal
        return {
            "id": self.id,
            "name": self.composed.name,
            "motions": list(self.composed.motion_references),
            "duration_s": round(self.composed.motion.duration, 4),
            "starts_at_s": round(self.starts_at_s if starts_at_s is None else starts_at_s, 4),
            "goal": {"position": [round(float(v), 6) for v in goal.position], "yaw": round(goal.yaw, 6)},
        }


class _Schedule:
    """The executing composition, those waiting and the outcomes, shared by the threads under one lock."""

    def __init__(self, capacity: int = MAX_QUEUED) -> None:
        self.lock = threading.Lock()
        self.capacity = capacity
        self.pending: collections.deque[Execution] = collections.deque()
        self.executing: Execution | None = None
        self.started_at_s = 0.0
        self.outcomes: collections.OrderedDict[int, dict[str, Any]] = collections.OrderedDict()
        self.last_report: dict[str, Any] | None = None
        self.fault: dict[str, Any] | None = None
        self._next_id = 1

    def full(self) -> bool:
        with self.lock:
            return len(self.pending) >= self.capacity

    def last(self) -> Execution | None:
        """The composition the next one is composed onto: the last waiting, else the executing one."""
        with self.lock:
            return self.pending[-1] if self.pending else self.executing

    def add(self, build: Callable[[int, float], Execution], base_id: int | None, now_s: float) -> Execution:
        """Queues a composition built with its id and predicted start.

        Raises:
            RequestError: ``busy`` when the queue is full; ``cancelled`` when the composition it was composed
                onto failed or was cancelled meanwhile, or another was queued since it was composed.
        """
        with self.lock:
            if len(self.pending) >= self.capacity:
                raise RequestError("busy", f"{self.capacity} compositions are waiting; try again later")
            last = self.pending[-1] if self.pending else self.executing
            if (last.id if last is not None else None) != base_id and not self._ended_well(base_id, last):
                outcome = self.outcomes.get(base_id, {}) if base_id is not None else {}
                why = outcome.get("reason") or "it is no longer where this one was composed"
                raise RequestError(
                    "cancelled",
                    f"composition {base_id}, which this one was composed onto, did not end as composed "
                    f"({why}); nothing was queued: send it again",
                )
            item = build(self._next_id, now_s if last is None else self._chain()[1])
            self._next_id += 1
            self.pending.append(item)
            return item

    def _ended_well(self, base_id: int | None, last: Execution | None) -> bool:
        """Whether the composition ``base_id`` finished as composed and nothing else came since."""
        if last is not None or base_id is None:
            return False
        report = self.outcomes.get(base_id, {}).get("report")
        return report is not None and bool(report.get("success"))

    def _chain(self) -> tuple[list[float], float | None]:
        """The predicted start of each waiting composition [s], and when the last one ends (or ``None``).

        The predictions start from the executing composition's actual start.
        """
        starts: list[float] = []
        end = None if self.executing is None else self.started_at_s + self.executing.duration_s
        for item in self.pending:
            begins = item.starts_at_s if end is None else end
            starts.append(begins)
            end = begins + item.duration_s
        return starts, end

    def take(self, now_s: float) -> Execution | None:
        """The next waiting composition, now executing (the simulation thread, between ticks)."""
        with self.lock:
            if self.executing is not None or not self.pending:
                return None
            self.executing = self.pending.popleft()
            self.started_at_s = now_s
            self.fault = None
            return self.executing

    def finish(self, item: Execution, report: dict[str, Any]) -> list[int]:
        """Records a composition's report; when it failed, cancels those waiting. Returns their ids."""
        with self.lock:
            self.executing = None
            self.last_report = report
            self._keep(
                item.id, {"state": "finished", "report": report, "reason": report.get("failure_detail")}
            )
            if report.get("success"):
                return []
            cancelled = [waiting.id for waiting in self.pending]
            for waiting in self.pending:
                reason = f"composition {item.id}, which it was composed onto, failed"
                self._keep(waiting.id, {"state": "cancelled", "report": None, "reason": reason})
            self.pending.clear()
            return cancelled

    def cancel_all(self, reason: str) -> None:
        with self.lock:
            for waiting in self.pending:
                self._keep(waiting.id, {"state": "cancelled", "report": None, "reason": reason})
            self.pending.clear()

    def _keep(self, item_id: int, outcome: dict[str, Any]) -> None:
        self.outcomes[item_id] = outcome
        while len(self.outcomes) > OUTCOMES_KEPT:
            self.outcomes.popitem(last=False)

    def queue_summaries(self) -> list[dict[str, Any]]:
        """What waits, each with its start predicted from the executing one's actual start."""
        with self.lock:
            return self._queue_summaries()

    def _queue_summaries(self) -> list[dict[str, Any]]:
        starts, _ = self._chain()
        return [item.summary(begins) for item, begins in zip(self.pending, starts, strict=True)]

    def document(self, time_s: float, composition_id: int | None = None) -> dict[str, Any]:
        """The status document."""
        with self.lock:
            executing = None
            if self.executing is not None:
                executing = {
                    **self.executing.summary(self.started_at_s),
                    "elapsed_s": round(max(time_s - self.started_at_s, 0.0), 4),
                }
            document: dict[str, Any] = {
                "state": "executing" if self.executing is not None else "idle",
                "time_s": round(time_s, 4),
                "executing": executing,
                "queue": self._queue_summaries(),
                "last_report": self.last_report,
                "fault": self.fault,
            }
            if composition_id is not None:
                document["composition"] = self._composition(composition_id)
            return document

    def _composition(self, composition_id: int) -> dict[str, Any]:
        entry: dict[str, Any] = {"id": composition_id, "state": "unknown", "report": None, "reason": None}
        if self.executing is not None and self.executing.id == composition_id:
            entry["state"] = "executing"
        elif any(item.id == composition_id for item in self.pending):
            entry["state"] = "queued"
        elif composition_id in self.outcomes:
            entry.update(self.outcomes[composition_id])
        return entry


# --- the simulation thread --------------------------------------------------------------------------------


class _Running:
    """The executing composition as the simulation thread sees it: when it began and what it recorded."""

    def __init__(self, item: Execution, started_at_s: float, late_ticks_before: int) -> None:
        self.item = item
        self.started_at_s = started_at_s
        self.wall_began = time.perf_counter()
        self.late_ticks_before = late_ticks_before


class _Pacer:
    """Paces the loop to wall time (``--realtime``): sleeps until the wall clock reaches the sim time."""

    def __init__(self) -> None:
        self.wall0 = time.perf_counter()
        self.late_ticks = 0
        self.max_lag_s = 0.0
        self.sleep_s = 0.0

    def pace(self, sim_time_s: float, stop: threading.Event) -> float:
        """Waits (or counts a late tick); returns the time slept [s]."""
        ahead = sim_time_s - (time.perf_counter() - self.wall0)
        if ahead <= 0:
            self.late_ticks += 1
            self.max_lag_s = max(self.max_lag_s, -ahead)
            return 0.0
        began = time.perf_counter()
        stop.wait(ahead)
        slept = time.perf_counter() - began
        self.sleep_s += slept
        return slept


class ControlLoop:
    """The simulation thread's loop: the robot standing, compositions switched in and judged."""

    def __init__(
        self,
        scenario: Scenario,
        robot: RobotModel,
        controller: str,
        settings: MpcSettings,
        schedule: _Schedule,
        *,
        controller_id: str,
        realtime: bool = False,
        log: Log = lambda line: None,
    ) -> None:
        self.scenario, self.robot, self.kind, self.settings = scenario, robot, controller, settings
        self.schedule, self.controller_id, self.realtime, self.log = schedule, controller_id, realtime, log
        stand = hold_motion(standing_stance(robot, scenario), robot, scenario.name)
        # The world, the simulator (the robot placed on the terrain), the inverse dynamics and the checks.
        self.loop = _Loop(scenario, stand, controller, robot, None, settings, reference_clock=False)
        self.pacer = _Pacer()
        self.publisher: StatePublisher | None = None
        self.running: _Running | None = None
        self._idle_policy: Controller | None = None
        self._ticks = 0
        self._controller_errors = 0
        self.stance = Stance(self.loop.state.q, self.loop.sim.foot_positions())
        self._stand(self.hold(self.stance))

    @property
    def time_s(self) -> float:
        """The simulated time [s]."""
        return float(self.loop.state.time)

    def hold(self, stance: Stance) -> _Driver:
        """A controller standing in a stance (keeps no MPC solutions)."""
        return _driver(
            self.kind,
            hold_motion(stance, self.robot, self.scenario.name),
            self.robot,
            self.scenario,
            self.settings,
            None,
        )

    def prepare(self, composed: ComposedMotion) -> tuple[_Driver, _Driver, Stance]:
        """A composition's controller, the hold of its end and its final stance (built off the sim thread)."""
        driver = _driver(self.kind, composed.motion, self.robot, self.scenario, self.settings, 0.5)
        end = Stance.of(composed.motion, -1, self.robot)
        return driver, self.hold(end), end

    # -- switching (between ticks) --------------------------------------------------------------------------

    def _switch(self, driver: _Driver, capacity_ticks: int) -> None:
        loop, now = self.loop, self.time_s
        loop.policy = ShiftedController(driver.policy, now)
        loop.track = ShiftedTrack(driver.track, now)
        loop.recorder = _Recorder(capacity_ticks)
        loop.clock = _Clock()
        loop.touchdown.stats = TouchdownStats()

    def _stand(self, driver: _Driver) -> None:
        self._switch(driver, IDLE_RECORD_TICKS)
        self._idle_policy = driver.policy

    def _start(self, item: Execution) -> None:
        self._switch(item.driver, math.ceil(item.duration_s / self.loop.dt) + 2)
        self._idle_policy = None
        self.pacer.max_lag_s = 0.0  # the execution's own
        self.running = _Running(item, self.time_s, self.pacer.late_ticks)
        self.log(f"composition {item.id} ({item.composed.name}) started at t = {self.time_s:.3f} s")

    # -- the loop -------------------------------------------------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        """Ticks until ``stop`` is set.

        Raises:
            ControllerError: When the controller cannot be solved for ``CONTROLLER_ERRORS_FATAL`` ticks in a
                row (the robot cannot be held), or the physics fails.
        """
        self.pacer = _Pacer()
        self.pacer.wall0 -= self.time_s
        while not stop.is_set():
            self.step()
            if self.realtime:
                self.loop.clock.sleep += self.pacer.pace(self.time_s, stop)

    def step(self) -> None:
        """One control tick and the schedule's work around it."""
        self._advance()
        failure = self.loop.tick()
        if failure is not None:
            self._failed(failure)
        else:
            self._controller_errors = 0
        self._ticks += 1
        if self._ticks % STANCE_EVERY_TICKS == 0:
            self.stance = Stance(self.loop.sim.measured_state().q, self.loop.sim.foot_positions())
        if self.publisher is not None:
            self.publisher.maybe_publish(self.loop.sim)
        if self._idle_policy is not None and self.loop.recorder.n >= IDLE_RECORD_TICKS:
            self.loop.recorder = _Recorder(IDLE_RECORD_TICKS)
            if isinstance(self._idle_policy, MpcController):
                self._idle_policy.stats = MpcStats()

    def _advance(self) -> None:
        running = self.running
        if running is not None and self.time_s - running.started_at_s >= running.item.duration_s - 1e-9:
            self._finish(running, None)
        if self.running is None and self.schedule.pending:
            item = self.schedule.take(self.time_s)
            if item is not None:
                self._start(item)

    def _finish(self, running: _Running, failure: Failure | None) -> None:
        item = running.item
        report = self._report(running, failure)
        cancelled = self.schedule.finish(item, report)
        self.running = None
        outcome = (
            "succeeded" if report["success"] else f"FAILED ({report['failure']}: {report['failure_detail']})"
        )
        self.log(f"composition {item.id} ({item.composed.name}) {outcome} at t = {self.time_s:.3f} s")
        if cancelled:
            self.log(f"cancelled compositions {cancelled}: they were composed onto composition {item.id}")
        if failure is None:
            self._stand(item.after)  # replaced at once when another waits
        else:
            self._stand(self.hold(self.stance_now()))

    def stance_snapshot(self) -> Stance:
        """Where the robot stood at most ``STANCE_EVERY_TICKS`` ticks ago (for the other threads)."""
        return self.stance

    def stance_now(self) -> Stance:
        """Where the robot stands now: the measured configuration and the simulated feet (sim thread)."""
        return Stance(self.loop.sim.measured_state().q, self.loop.sim.foot_positions())

    def _failed(self, failure: Failure) -> None:
        if failure.kind is FailureKind.CONTROLLER_ERROR:
            self._controller_errors += 1
            if self._controller_errors >= CONTROLLER_ERRORS_FATAL:
                raise ControllerError(
                    f"the controller cannot hold the robot ({self._controller_errors} ticks in a row): "
                    f"{failure.detail}"
                )
        if self.running is not None:
            self._finish(self.running, failure)
            return
        fault = {"failure": failure.kind.value, "detail": failure.detail, "time_s": failure.time_s}
        with self.schedule.lock:
            previous = self.schedule.fault
            self.schedule.fault = fault
        if previous is None or previous["failure"] != fault["failure"]:
            self.log(f"while standing: {failure.kind.value}: {failure.detail}")
        if failure.kind is FailureKind.CONTROLLER_ERROR:
            self._stand(self.hold(self.stance_now()))

    # -- the report -----------------------------------------------------------------------------------------

    def _report(self, running: _Running, failure: Failure | None) -> dict[str, Any]:
        """The ``cairn.run/1`` report of an execution, with its composition."""
        item, pacer = running.item, self.pacer
        wall_s = time.perf_counter() - running.wall_began
        pacing = (
            RealtimePacing(
                kept_up=pacer.max_lag_s <= REALTIME_LAG_TOLERANCE_S,
                late_ticks=pacer.late_ticks - running.late_ticks_before,
                max_lag_s=round(pacer.max_lag_s, 4),
                sleep_share=round(self.loop.clock.sleep / wall_s, 4) if wall_s > 0 else None,
            )
            if self.realtime
            else None
        )
        motions = tuple(item.composed.motion_references)
        report, _ = loop_report(
            self.loop,
            failure,
            wall_s,
            goal=item.composed.goal_scenario(self.scenario).goal,
            started_at_s=running.started_at_s,
            policy=item.driver.policy,
            motions=motions,
            pacing=pacing,
        )
        report = report.with_run_id(f"{self.controller_id}-{item.id}")
        return report.with_composition(item.composed.to_dict(), list(motions)).to_dict()


# --- the process: zenoh, the threads ----------------------------------------------------------------------


@dataclass(frozen=True)
class ControlConfig:
    """How ``cairn control`` runs.

    Attributes:
        scenario: The scenario the robot stands in.
        scenario_reference: The scenario as given on the command line (a name or a path).
        controller_id: The id in the key expressions.
        library_path: The library file the motions come from; ``None``: CAIRN_LIBRARY or the per-user one.
        listen: Zenoh endpoints to listen on.
        connect: Zenoh endpoints to connect to.
        controller: ``mpc`` or ``tracking``.
        realtime: Pace the simulation to wall time.
        mpc_settings: The MPC's settings (also of the junction costs); the robot's when ``None``.
        zenoh_config_path: A zenoh configuration file to start from, or ``None``.
    """

    scenario: Scenario
    scenario_reference: str
    controller_id: str
    library_path: str | Path | None = None
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    controller: str = "mpc"
    realtime: bool = False
    mpc_settings: MpcSettings | None = None
    zenoh_config_path: str | Path | None = None

    def __post_init__(self) -> None:
        check_controller_id(self.controller_id)
        if self.controller not in CONTROLLERS:
            raise ControllerInputError(
                f"unknown controller {self.controller!r} (expected one of {', '.join(CONTROLLERS)})"
            )


class ControlService:
    """The running controller: the simulation thread, the composer and status threads, the zenoh session."""

    def __init__(self, config: ControlConfig, log: Log = lambda line: None) -> None:
        self.config = config
        self.log = log
        self.robot = load_robot(config.scenario.robot)
        self.mpc_settings = config.mpc_settings or MpcSettings.for_robot(self.robot)
        self.schedule = _Schedule()
        self.loop = ControlLoop(
            config.scenario,
            self.robot,
            config.controller,
            self.mpc_settings,
            self.schedule,
            controller_id=config.controller_id,
            realtime=config.realtime,
            log=log,
        )
        self.key = f"{KEY_CONTROLLER_PREFIX}/{config.controller_id}"
        self.error: BaseException | None = None
        """What stopped the simulation thread, when it stopped by itself."""
        self.dead = threading.Event()
        """Set when the simulation thread stopped by itself (``error`` says why)."""
        self._stop = threading.Event()
        self._accepting = threading.Event()
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []
        self._executes: queue.Queue = queue.Queue(maxsize=MAX_WAITING_QUERIES)
        self._statuses: queue.Queue = queue.Queue(maxsize=MAX_WAITING_QUERIES)
        self._threads: list[threading.Thread] = []
        self._sim_thread: threading.Thread | None = None
        self._working_lock = threading.Lock()
        self._working: dict[str, zenoh.Query] = {}  # per worker thread, the query it is answering

    # -- life cycle -----------------------------------------------------------------------------------------

    def start(self) -> None:
        """Opens the session, declares the queryables and the token, starts the threads.

        Raises:
            ControllerError: When zenoh cannot open the session.
        """
        config = self.config
        try:
            self._session = zenoh.open(
                zenoh_config(config.listen, config.connect, False, base_path=config.zenoh_config_path)
            )
        except zenoh.ZError as error:
            raise ControllerError(f"cannot open a zenoh session: {error}") from error
        session = self._session
        self.loop.publisher = StatePublisher(session, config.controller_id)
        self._accepting.set()
        self._sim_thread = self._spawn("cairn-control-sim", self._simulate)
        self._spawn("cairn-control-composer", lambda: self._serve(self._executes, self._execute))
        self._spawn("cairn-control-status", lambda: self._serve(self._statuses, self._status))
        self._declared = [
            session.declare_queryable(f"{self.key}/execute", lambda q: self._enqueue(self._executes, q)),
            session.declare_queryable(f"{self.key}/status", lambda q: self._enqueue(self._statuses, q)),
            session.liveliness().declare_token(self.key),
        ]

    def stop(self, timeout_s: float = 1.0) -> None:
        """Stops within about ``timeout_s``: the queryables and token withdrawn, the threads ended, closed.

        A composition being composed is abandoned: its querier and the queries still waiting are answered
        ``shutting_down``, and the composer thread (a daemon) is not waited for; the simulation thread ends
        after its tick.
        """
        deadline = time.monotonic() + timeout_s
        self._accepting.clear()
        for declared in reversed(self._declared):
            with contextlib.suppress(zenoh.ZError):
                declared.undeclare()
        self._declared = []
        self._stop.set()
        for waiting in (self._executes, self._statuses):
            with contextlib.suppress(queue.Full):
                waiting.put_nowait(None)
        with self._working_lock:
            abandoned = list(self._working.values())
            self._working.clear()
        for query in abandoned:
            self._finish(query, RequestError("shutting_down", "the controller stopped before answering"))
        for thread in self._threads:
            thread.join(max(0.0, min(deadline - time.monotonic(), _JOIN_S)))
        for waiting in (self._executes, self._statuses):
            self._reject_waiting(waiting)
        self.schedule.cancel_all("the controller stopped")
        publisher = self.loop.publisher
        if publisher is not None and not (self._sim_thread is not None and self._sim_thread.is_alive()):
            with contextlib.suppress(zenoh.ZError):
                publisher.close()
        if self._session is not None:
            self._session.close()
            self._session = None

    def _spawn(self, name: str, target: Callable[[], None]) -> threading.Thread:
        thread = threading.Thread(target=target, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)
        return thread

    def _simulate(self) -> None:
        try:
            self.loop.run(self._stop)
        except Exception as error:  # the robot cannot be simulated or held: the process must stop
            self.error = error
            self.log(f"the simulation stopped: {type(error).__name__}: {error}")
            if not isinstance(error, CairnError):
                self.log(traceback.format_exc())
            self.dead.set()

    # -- zenoh callbacks: never block -----------------------------------------------------------------------

    def _enqueue(self, waiting: queue.Queue, query: zenoh.Query) -> None:
        try:
            waiting.put_nowait(query)
        except queue.Full:
            self._finish(query, RequestError("busy", f"{MAX_WAITING_QUERIES} queries wait already"))

    # -- worker threads -------------------------------------------------------------------------------------

    def _serve(self, waiting: queue.Queue, work: Callable[[zenoh.Query], dict[str, Any]]) -> None:
        while True:
            query = waiting.get()
            if query is None:
                return
            if not self._accepting.is_set():
                self._finish(query, RequestError("shutting_down", "the controller is stopping"))
                continue
            name = threading.current_thread().name
            with self._working_lock:
                self._working[name] = query
            try:
                answer: dict[str, Any] | RequestError = work(query)
            except Exception as error:  # every query is answered, and the process survives it
                answer = _request_error(error)
            with self._working_lock:
                mine = self._working.pop(name, None) is query
            if mine:  # else stop() answered it
                self._finish(query, answer)

    def _reject_waiting(self, waiting: queue.Queue) -> None:
        while True:
            try:
                query = waiting.get_nowait()
            except queue.Empty:
                return
            if query is not None:
                self._finish(query, RequestError("shutting_down", "the controller is stopping"))

    def _finish(self, query: zenoh.Query, answer: dict[str, Any] | RequestError) -> None:
        """Replies (an error as ``reply_err``) and drops the query; a gone querier is not an error."""
        try:
            with contextlib.suppress(zenoh.ZError):
                if isinstance(answer, RequestError):
                    query.reply_err(json.dumps(answer.document()), encoding=JSON)
                    self.log(f"{str(query.key_expr).rsplit('/', 1)[-1]}: {answer.code}: {str(answer)[:300]}")
                else:
                    query.reply(query.key_expr, json.dumps(answer), encoding=JSON)
        finally:
            with contextlib.suppress(zenoh.ZError):
                query.drop()

    # -- answers --------------------------------------------------------------------------------------------

    def _status(self, query: zenoh.Query) -> dict[str, Any]:
        parameters = selector_parameters(query)
        unknown = sorted(set(parameters) - {"id"})
        if unknown:
            raise RequestError("bad_request", f"unknown parameters {unknown[:10]} (expected only id=N)")
        composition_id = None
        if "id" in parameters:
            text = parameters["id"]
            if not (text.isascii() and text.isdigit()) or len(text) > 12:
                raise RequestError("bad_request", f"id must be a composition number, got {text[:40]!r}")
            composition_id = int(text)
        return self.schedule.document(self.loop.time_s, composition_id)

    def _execute(self, query: zenoh.Query) -> dict[str, Any]:
        began = time.perf_counter()
        if any(True for _ in query.parameters):
            raise RequestError("bad_request", "execute takes no parameters: the composition is the payload")
        composition = _composition_of(query)
        self._check_scenario(composition)
        if self.schedule.full():
            raise RequestError("busy", f"{MAX_QUEUED} compositions are waiting; try again later")
        try:
            references = [step.motion for step in composition.steps]
            motions = fetch_motions(references, self.robot.robot_id, library=self.config.library_path)
        except ControllerInputError as error:  # an unchecked motion (not found valid when stored)
            raise RequestError("refused", str(error)) from error
        self._check_running()
        base = self.schedule.last()
        initial = self.loop.stance_snapshot() if base is None else base.end_stance
        composed = compose_file(
            composition,
            self.config.scenario,
            motions,
            robot=self.robot,
            initial=initial,
            settings=self.mpc_settings,
            progress=lambda line: self._composing(composition.name, line),
        )
        driver, after, end = self.loop.prepare(composed)

        def build(item_id: int, starts_at_s: float) -> Execution:
            return Execution(item_id, composed, driver, after, end, starts_at_s)

        item = self.schedule.add(build, None if base is None else base.id, self.loop.time_s)
        took = time.perf_counter() - began
        self.log(
            f"accepted composition {item.id} ({composition.name}, {composed.motion.duration:.2f} s, "
            f"composed in {took:.2f} s), starts at t = {item.starts_at_s:.2f} s"
        )
        return {
            "accepted": True,
            **item.summary(),
            "junctions": [junction.to_dict() for junction in composed.junctions],
            "queue": self.schedule.queue_summaries(),
        }

    def _composing(self, name: str, line: str) -> None:
        """The composer's progress, a line per junction; stops composing when the controller stops."""
        self.log(f"composing {name}: {line}")
        self._check_running()

    def _check_running(self) -> None:
        if self._stop.is_set():
            raise _AbandonedError("the controller stopped while composing")

    def lingering(self) -> list[str]:
        """The threads still running after :meth:`stop` (a composer in a long step: a repositioning plan)."""
        return [thread.name for thread in self._threads if thread.is_alive()]

    def _check_scenario(self, composition: Composition) -> None:
        named = composition.scenario
        scenario = self.config.scenario
        if named is None or named in (scenario.name, self.config.scenario_reference):
            return
        raise RequestError(
            "refused",
            f"the composition names scenario {named!r}, but this controller stands in scenario "
            f"{scenario.name!r} (started as {self.config.scenario_reference!r}): leave the scenario line out "
            "or name that scenario",
        )


class _AbandonedError(ControllerError):
    """Composing was abandoned: the controller stops."""


def _composition_of(query: zenoh.Query) -> Composition:
    """The composition of an execute query's payload (UTF-8 TOML, at most 1 MB)."""
    payload = query.payload
    data = payload.to_bytes() if payload is not None else b""
    if not data:
        raise RequestError("bad_request", "the payload is empty: expected a composition's TOML text")
    if len(data) > MAX_COMPOSITION_BYTES:
        raise RequestError(
            "bad_request", f"the composition is {len(data)} bytes (at most {MAX_COMPOSITION_BYTES})"
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise RequestError(
            "bad_request",
            f"the payload is not UTF-8 text (byte {error.start}): expected a composition's TOML",
        ) from error
    return parse_composition(text, "<execute payload>", require_scenario=False)


def _request_error(error: BaseException) -> RequestError:
    """The reply of an exception raised while answering."""
    if isinstance(error, RequestError):
        return error
    if isinstance(error, CompositionRefusedError):
        return RequestError("refused", str(error))
    if isinstance(error, MotionNotFoundError) and error.robots:
        # The motion exists, for another robot than the controller's: a request that cannot be, never run.
        return RequestError("bad_request", str(error))
    if isinstance(error, MotionNotFoundError | LibraryNotFoundError):
        return RequestError("unknown_motion", str(error))
    if isinstance(error, InputError):
        return RequestError("bad_request", str(error))
    if isinstance(error, CairnError):
        return RequestError("internal", str(error))
    if isinstance(error, RecursionError | MemoryError | OverflowError | ValueError):
        return RequestError("bad_request", f"the request could not be read: {type(error).__name__}: {error}")
    return RequestError("internal", f"{type(error).__name__}: {error}")
