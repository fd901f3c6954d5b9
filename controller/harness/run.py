"""The closed loop: a controller and the whole-body inverse dynamics walking a motion in MuJoCo.

Physics runs at 2 kHz; every 2.5 ms (400 Hz) the controller maps (time, state) to targets and the
inverse dynamics turns them into joint torques, held until the next tick. The loop is lockstep
(deterministic) unless ``realtime``, which paces it to wall time.

Failures, checked every tick (``cairn.run/1``):

* ``body_contact``: a torso collision shape touches the terrain;
* ``off_terrain``: a foot touches the pit floor, a non-steppable box, or a box anywhere but its top; or a
  foot the motion has in stance stays off every steppable top for ``OFF_TERRAIN_TICKS`` ticks (0.1 s);
* ``fell``: the torso is less than ``FALL_HEIGHT`` above the highest terrain under it;
* ``controller_error``: the inverse dynamics cannot be solved;
* ``goal_missed``: after the motion and a settling time, the torso is outside the goal tolerances;
* ``timeout``: the run exceeded its wall-time limit (``wall_time_limit``, ``cairn run --wall-limit``).

Contacts of other leg links with the terrain are counted (``leg_contacts``), not failures.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from controller.control.inverse_dynamics import Gains, WholeBodyController
from controller.control.mpc import MpcController
from controller.control.mpc_problem import MpcSettings
from controller.control.reference import MotionReference
from controller.control.touchdown import TouchdownHandler
from controller.control.tracking import Controller, TrackingController
from controller.errors import ControllerError
from controller.sim.simulator import Simulator
from controller.sim.world import build_world
from library.errors import MotionMismatchError
from library.motion import Motion
from library.robot import RobotModel, load_robot
from scenarios.model import Scenario

PHYSICS_DT = 0.0005  # [s]: 2 kHz
CONTROL_SUBSTEPS = 5  # physics steps per inverse-dynamics tick: 400 Hz
FALL_HEIGHT = 0.25  # [m] of torso above the terrain under it, below which the robot has fallen
SETTLE_TIME = 1.0  # [s] after the motion's end before the goal is judged
OFF_TERRAIN_TICKS = 40  # control ticks (0.1 s) a stance foot may spend off every steppable top
START_POSITION_TOLERANCE = 0.05  # [m]
START_YAW_TOLERANCE = 0.1  # [rad]
CONTROLLERS = ("mpc", "tracking")
"""The controllers ``run_motion`` knows: the online MPC (the default) and the set-point tracker."""


@dataclass
class RunRecord:
    """What a run records as it goes (times [s], world frame)."""

    t: list[float] = field(default_factory=list)
    base_position: list[np.ndarray] = field(default_factory=list)
    reference_base_position: list[np.ndarray] = field(default_factory=list)
    foot_positions: list[np.ndarray] = field(default_factory=list)
    reference_foot_positions: list[np.ndarray] = field(default_factory=list)
    solve_ms: list[float] = field(default_factory=list)
    leg_contact_ticks: int = 0
    torque_limits_relaxed: int = 0
    time_s: dict[str, float] = field(
        default_factory=lambda: {
            "mujoco": 0.0,
            "pinocchio": 0.0,
            "osqp": 0.0,
            "qp_build": 0.0,
            "controller": 0.0,
        }
    )


@dataclass(frozen=True)
class RunResult:
    """The outcome of a run: its ``cairn.run/1`` report, the recorded trajectories and the controller.

    The MPC keeps some of its solutions, for plots.
    """

    report: dict[str, Any]
    record: RunRecord
    controller: Any = None


def yaw_of(quaternion_xyzw: np.ndarray) -> float:
    """The heading [rad] of an orientation."""
    rotation = pin.Quaternion(np.asarray(quaternion_xyzw, dtype=float)).normalized().toRotationMatrix()
    return float(math.atan2(rotation[1, 0], rotation[0, 0]))


def check_motion_fits(motion: Motion, scenario: Scenario, robot: RobotModel) -> None:
    """Refuses a motion for another robot, or one that does not start at the scenario's start.

    Raises:
        MotionMismatchError: Naming what does not fit (exit code 2).
    """
    if motion.robot != robot.robot_id:
        raise MotionMismatchError(
            f"the motion is for robot {motion.robot!r}, the scenario's is {robot.robot_id!r}"
        )
    start = scenario.start
    offset = float(np.linalg.norm(motion.base_position[0] - start.position))
    yaw_error = abs((yaw_of(motion.base_orientation[0]) - start.yaw + math.pi) % (2 * math.pi) - math.pi)
    if offset > START_POSITION_TOLERANCE or yaw_error > START_YAW_TOLERANCE:
        raise MotionMismatchError(
            f"the motion starts {offset:.3f} m and {yaw_error:.3f} rad from the scenario's start "
            f"(allowed {START_POSITION_TOLERANCE} m, {START_YAW_TOLERANCE} rad): not a motion for this start"
        )


class _SteppableTops:
    """The steppable top faces of a terrain, to test four feet against all of them at once."""

    def __init__(self, terrain) -> None:
        self.terrain = terrain
        self.steppable = np.array([box.steppable for box in terrain.boxes], dtype=bool)

    def unsupported(self, feet_world: np.ndarray, stance: np.ndarray) -> np.ndarray:
        """Which feet the motion has in stance stand over no steppable top (nor a steppable ground)."""
        if self.terrain.ground_steppable or not stance.any():
            return np.zeros(4, dtype=bool)
        inside = self.terrain.footprints_contain(feet_world)[:, self.steppable]
        return np.asarray(stance, dtype=bool) & ~inside.any(axis=1)


def _percentiles(values: list[float]) -> dict[str, float]:
    if not values:
        return {"p50": 0.0, "p95": 0.0, "max": 0.0}
    array = np.array(values)
    return {
        "p50": round(float(np.percentile(array, 50)), 4),
        "p95": round(float(np.percentile(array, 95)), 4),
        "max": round(float(array.max()), 4),
    }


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
) -> RunResult:
    """Runs a motion in MuJoCo with a controller and the inverse dynamics.

    Args:
        scenario: The scenario (terrain, goal, disturbances applied by the simulator).
        motion: The motion to execute.
        controller: ``tracking``.
        realtime: Pace the loop to wall time.
        on_tick: Called after every control tick with the simulator and the wall time [s] (video,
            progress, state publishing).
        robot: The robot model; the scenario's when ``None``.
        gains: The inverse dynamics' weights and gains; the documented defaults when ``None``.
        wall_time_limit: End the run as ``timeout`` when it has taken this long [s] of wall time.
        mpc_settings: The MPC's horizon, rate and weights; the documented defaults when ``None``.

    Returns:
        The report and the record.

    Raises:
        MotionMismatchError: When the motion does not fit the scenario.
        ControllerError: For an unknown controller.
    """
    robot = robot or load_robot(scenario.robot)
    check_motion_fits(motion, scenario, robot)
    reference = MotionReference(motion, robot)
    if controller == "tracking":
        policy: Controller = TrackingController(reference)
    elif controller == "mpc":
        policy = MpcController(reference, robot, scenario.terrain, mpc_settings)
    else:
        raise ControllerError(f"unknown controller {controller!r} (expected one of {', '.join(CONTROLLERS)})")
    world = build_world(robot, scenario, timestep=PHYSICS_DT)
    sim = Simulator(world)
    first = reference.at(0.0)
    sim.reset(first.base_position, first.base_quaternion_xyzw, first.joint_positions)
    wbc = WholeBodyController(robot, gains)
    touchdown = TouchdownHandler()
    record = RunRecord()
    failure, detail = None, None
    dt = PHYSICS_DT * CONTROL_SUBSTEPS
    end = reference.duration + SETTLE_TIME
    began = time.perf_counter()
    tick = 0
    off_ticks = np.zeros(4, dtype=int)
    tops = _SteppableTops(world.terrain)
    state = sim.state()
    while True:
        t = state.time
        if t >= end:
            break
        if wall_time_limit is not None and time.perf_counter() - began > wall_time_limit:
            failure, detail = (
                "timeout",
                f"at t = {t:.3f} s the run exceeded its wall-time limit of {wall_time_limit} s",
            )
            break
        measured = sim.measured_state()
        try:
            tick_began = time.perf_counter()
            targets = policy.targets(t, measured)
            record.time_s["controller"] += time.perf_counter() - tick_began
            targets = touchdown.adjust(t, targets, measured)
            solution = wbc.solve(
                measured.q, measured.v, targets, measurement_age_s=max(t - measured.time, 0.0)
            )
        except ControllerError as error:
            failure, detail = "controller_error", f"at t = {t:.3f} s: {error}"
            break
        record.solve_ms.append(solution.solve_time_s * 1e3)
        record.torque_limits_relaxed += int(solution.torque_limits_relaxed)
        record.time_s["pinocchio"] += solution.pinocchio_s
        record.time_s["osqp"] += solution.osqp_s
        record.time_s["qp_build"] += solution.solve_time_s - solution.pinocchio_s - solution.osqp_s
        step_began = time.perf_counter()
        after = sim.step(solution.torques, CONTROL_SUBSTEPS)
        record.time_s["mujoco"] += time.perf_counter() - step_began
        tick += 1
        state = after
        sample = reference.at(after.time)
        record.t.append(after.time)
        record.base_position.append(after.base_position.copy())
        record.reference_base_position.append(sample.base_position)
        record.foot_positions.append(sim.foot_positions().copy())
        record.reference_foot_positions.append(sample.foot_positions)
        contacts = sim.contacts()
        if contacts.leg_contacts:
            record.leg_contact_ticks += 1
        if contacts.torso_contacts:
            c = contacts.torso_contacts[0]
            failure, detail = (
                "body_contact",
                f"at t = {after.time:.3f} s the torso ({c.robot_geom}) touched the {c.surface}",
            )
            break
        if contacts.foot_violations:
            c = contacts.foot_violations[0]
            if c.surface == "ground":
                where = "the pit floor"
            elif not c.steppable:
                where = f"box {c.box}, which is not steppable"
            else:
                where = f"box {c.box} off its top face"
            failure = "off_terrain"
            detail = (
                f"at t = {after.time:.3f} s foot {robot.foot_names[c.foot]} touched {where} "
                f"at {np.round(c.position, 3).tolist()}"
            )
            break
        unsupported = tops.unsupported(sim.foot_positions(), sample.contact)
        off_ticks = np.where(unsupported, off_ticks + 1, 0)
        if np.any(off_ticks >= OFF_TERRAIN_TICKS):
            leg = int(np.argmax(off_ticks))
            position = np.round(sim.foot_positions()[leg], 3).tolist()
            failure = "off_terrain"
            name = robot.foot_names[leg]
            detail = f"at t = {after.time:.3f} s foot {name} is off every steppable top at {position}"
            break
        # Height over the terrain under the torso: a bar the torso passes under is not under it.
        height = after.base_position[2] - world.terrain.heights_below(after.base_position[None, :])[0]
        if height < FALL_HEIGHT:
            failure, detail = (
                "fell",
                f"at t = {after.time:.3f} s the torso is {height:.3f} m above the terrain",
            )
            break
        if on_tick is not None:
            on_tick(sim, time.perf_counter() - began)
        if realtime:
            lag = after.time - (time.perf_counter() - began)
            if lag > 0:
                time.sleep(lag)
    wall = time.perf_counter() - began
    final = sim.state()
    goal = scenario.goal
    position_error = float(np.hypot(*(final.base_position[:2] - goal.base.position[:2])))
    yaw_error = abs((yaw_of(final.base_quaternion_xyzw) - goal.base.yaw + math.pi) % (2 * math.pi) - math.pi)
    if failure is None and (position_error > goal.position_tolerance or yaw_error > goal.yaw_tolerance):
        failure = "goal_missed"
        detail = f"the torso ended {position_error:.3f} m and {yaw_error:.3f} rad from the goal"
    base = np.array(record.base_position) if record.t else np.zeros((1, 3))
    ref_base = np.array(record.reference_base_position) if record.t else np.zeros((1, 3))
    feet = np.array(record.foot_positions) if record.t else np.zeros((1, 4, 3))
    ref_feet = np.array(record.reference_foot_positions) if record.t else np.zeros((1, 4, 3))
    report = {
        "format": "cairn.run/1",
        "scenario": scenario.name,
        "motions": [motion.name],
        "controller": controller,
        "disturbances": [d.to_dict() for d in scenario.disturbances],
        "success": failure is None,
        "failure": failure,
        "failure_detail": detail,
        "sim_time_s": round(final.time, 4),
        "wall_time_s": round(wall, 4),
        "real_time_factor": round(final.time / wall, 3) if wall > 0 else None,
        "goal_error": {"position_m": round(position_error, 4), "yaw_rad": round(yaw_error, 4)},
        "tracking": {
            "base_position_rmse_m": round(float(np.sqrt(np.mean(np.sum((base - ref_base) ** 2, axis=1)))), 5),
            "foot_position_rmse_m": round(float(np.sqrt(np.mean(np.sum((feet - ref_feet) ** 2, axis=2)))), 5),
        },
        "leg_contacts": record.leg_contact_ticks,
        "late_touchdowns": {
            "count": touchdown.stats.late,
            "longest_s": round(float(touchdown.stats.longest_late_s), 4),
            "missed": touchdown.stats.missed,
        },
        "timing": {
            "inverse_dynamics": {
                "rate_hz": round(1.0 / dt),
                "solve_ms": _percentiles(record.solve_ms),
                "torque_limits_relaxed_ticks": record.torque_limits_relaxed,
            },
            "share_of_wall_time": {
                key: round(value / wall, 4) if wall > 0 else None for key, value in record.time_s.items()
            },
        },
        "physics": {"timestep_s": PHYSICS_DT, "fall_height_m": FALL_HEIGHT, "settle_time_s": SETTLE_TIME},
    }
    if isinstance(policy, MpcController):
        report["timing"]["mpc"] = _mpc_timing(policy)
    return RunResult(report, record, policy)


def _mpc_timing(mpc: MpcController) -> dict[str, Any]:
    stats, settings = mpc.stats, mpc.settings
    total = float(np.sum(stats.iteration_s))
    return {
        "rate_hz": settings.rate_hz,
        "horizon_s": settings.horizon_s,
        "intervals": settings.intervals,
        "iterations": len(stats.iteration_s),
        "solve_ms": _percentiles([1e3 * s for s in stats.iteration_s]),
        "linearize_build_ms": _percentiles([1e3 * s for s in stats.linearize_build_s]),
        "osqp_ms": _percentiles([1e3 * s for s in stats.osqp_s]),
        "osqp_share": round(float(np.sum(stats.osqp_s)) / total, 4) if total > 0 else None,
        "osqp_iterations_p50": float(np.median(stats.osqp_iterations)) if stats.osqp_iterations else 0.0,
        "failed_solves": stats.failed,
    }
