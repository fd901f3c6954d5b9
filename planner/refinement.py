"""The kinematic refinement NLP: CasADi with IPOPT over the torso pose and 12 joints at every knot.

Decision variables per knot ``k``: base position ``p_k`` [m] (world), base roll, pitch, yaw ``r_k`` [rad]
(``R = Rz(yaw) Ry(pitch) Rx(roll)``) and joint positions ``q_k`` [rad]. Constraints:

* stance feet at their footholds (forward kinematics, ``planner.kinematics``);
* swing feet inside a horizontal box about their guess and above the terrain along the step plus the
  swing clearance;
* the whole-body centre of mass inside the support polygon of the contact feet, shrunk by
  ``com_margin``;
* the torso clear of every box near it: the corners of the bounding boxes of the torso's collision
  shapes stay on the free side of the box face that separates them at the initial guess, by
  ``torso_clearance``; when asked (``upper_leg_clearance``), the upper legs' corners below every box over a
  hip (its footprint grown by ``OVERHEAD_REACH`` leg lengths) too;
* the planner's joint ranges (``planner.limits``), roll and pitch within +/- 0.35 rad;
* the start pose (position, yaw; roll and pitch zero) and the goal's horizontal position and yaw;
* optionally (``base_targets``, a pose task's keyframes, ``planner.pose_task``) given torso coordinates at
  given knots, as equal lower and upper variable bounds.

The cost keeps the motion smooth (differences between consecutive knots), near the standing posture,
level, at the guessed height and near the guessed torso and swing-foot positions.

:func:`build_refinement` builds the problem (no solver involved, so it can be tested on its own);
:func:`solve_refinement` solves it with IPOPT.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import coal
import numpy as np
import pinocchio as pin

from planner.budget import WallClock
from planner.errors import PlanningError
from planner.kinematics import kinematics_function_rpy, rotation_rpy
from planner.leg_corners import upper_leg_corners_function, upper_leg_shape_legs
from planner.schedule import KnotSchedule
from planner.settings import PlannerSettings
from robots.dimensions import robot_dimensions
from robots.inverse_kinematics import LegIK
from robots.joint_ranges import planning_joint_limits
from robots.model import RobotModel
from robots.rotations import rpy_to_quaternion_xyzw
from robots.shapes import box_corners_local
from scenarios.model import Scenario

N_VARIABLES = 18  # per knot: position (3), roll-pitch-yaw (3), joints (12)
ROLL_PITCH_LIMIT = 0.35  # [rad]
OVERHEAD_REACH = 0.3
"""How far [leg lengths] around a hip a box's footprint counts as over that leg (``upper_leg_clearance``)."""

# Cost weights (dimensionless, on metres and radians).
W_POSTURE = 0.02
W_HEIGHT = 2.0
W_LEVEL = 2.0
W_BASE_XY = 0.2
W_SMOOTH_POSITION = 20.0
W_SMOOTH_ORIENTATION = 5.0
W_SMOOTH_JOINTS = 0.2
W_SWING = 2.0


@dataclass(frozen=True)
class RefinementProblem:
    """A built refinement NLP, ready for IPOPT.

    Attributes:
        nlp: CasADi's NLP dict (``x``, ``f``, ``g``).
        x0: Initial guess, shape (18 N,), knot-major (``x[18 k : 18 k + 18]`` is knot ``k``).
        lbx: Lower variable bounds, shape (18 N,).
        ubx: Upper variable bounds, shape (18 N,).
        lbg: Lower constraint bounds.
        ubg: Upper constraint bounds.
        constraint_labels: Per constraint row, ``(group, knot)``.
        n_knots: Number of knots.
    """

    nlp: dict
    x0: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    constraint_labels: tuple[tuple[str, int], ...]
    n_knots: int
    _functions: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = self.n_knots * N_VARIABLES
        if any(a.shape != (n,) for a in (self.x0, self.lbx, self.ubx)):
            raise ValueError("RefinementProblem expects x0, lbx and ubx of length 18 N")
        if self.lbg.shape != self.ubg.shape or self.lbg.shape[0] != len(self.constraint_labels):
            raise ValueError("RefinementProblem expects one label and bound pair per constraint")

    def constraint_values(self, x: np.ndarray) -> np.ndarray:
        """The constraint functions ``g(x)``, shape like ``lbg``."""
        if "g" not in self._functions:
            self._functions["g"] = ca.Function("g", [self.nlp["x"]], [self.nlp["g"]])
        return np.array(self._functions["g"](x)).ravel()

    def violations(self, x: np.ndarray) -> np.ndarray:
        """How far each constraint is violated at ``x`` (0 when satisfied)."""
        g = self.constraint_values(x)
        return np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0)


@dataclass(frozen=True)
class RefinementResult:
    """The refined knots.

    Attributes:
        base: Torso ``(x, y, z, roll, pitch, yaw)`` per knot [m, rad], shape (N, 6).
        joints: Joint positions per knot [rad], shape (N, 12).
        status: IPOPT's return status.
        iterations: IPOPT iterations.
        solve_time_s: Wall time of the solve [s].
        max_violation: Largest constraint violation at the solution.
    """

    base: np.ndarray
    joints: np.ndarray
    status: str
    iterations: int
    solve_time_s: float
    max_violation: float

    def __post_init__(self) -> None:
        if self.base.ndim != 2 or self.base.shape[1] != 6 or self.joints.shape != (self.base.shape[0], 12):
            raise ValueError("RefinementResult expects base (N, 6) and joints (N, 12)")

    def base_quaternions(self) -> np.ndarray:
        """Torso orientation per knot as quaternions x, y, z, w, shape (N, 4)."""
        return np.array([rpy_to_quaternion_xyzw(r) for r in self.base[:, 3:]])


def torso_corner_points_base(robot: RobotModel) -> np.ndarray:
    """The corners of each torso collision shape's bounding box, base frame [m], shape (8 S, 3)."""
    return np.array(
        [
            shape.placement_base.act(corner)
            for shape in robot.torso_shapes
            for corner in box_corners_local(shape.geometry)
        ]
    )


def initial_joint_guess(robot: RobotModel, schedule: KnotSchedule) -> np.ndarray:
    """Joint positions per knot by leg inverse kinematics at the guessed torso poses, shape (N, 12)."""
    ik = LegIK(robot, planning_joint_limits(robot))
    joints = np.zeros((schedule.n_knots, 12))
    previous = robot.standing_joint_positions
    for k in range(schedule.n_knots):
        base = schedule.base_guess[k]
        result = ik.solve(base[:3], rpy_to_quaternion_xyzw(base[3:]), schedule.foot_targets[k], previous)
        joints[k] = previous = result.joint_positions
    return joints


def _separating_faces(
    robot: RobotModel, scenario: Scenario, schedule: KnotSchedule
) -> list[tuple[int, np.ndarray, float]]:
    """Per (knot, box) near the torso at the guess: ``(knot, outward normal, plane offset)``."""
    corners = torso_corner_points_base(robot)
    half = 0.5 * (corners.max(axis=0) - corners.min(axis=0))
    center_base = 0.5 * (corners.max(axis=0) + corners.min(axis=0))
    torso_geometry = coal.Box(*(2 * half))
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    neighbourhood = robot_dimensions(robot).box_neighbourhood  # boxes this close get clearance constraints
    faces = []
    boxes = [(coal.Box(*box.size), box) for box in scenario.terrain.boxes]
    for k in range(schedule.n_knots):
        base = schedule.base_guess[k]
        rotation = pin.rpy.rpyToMatrix(base[3:])
        torso_tf = coal.Transform3s(rotation, base[:3] + rotation @ center_base)
        world_corners = base[:3] + corners @ rotation.T
        for geometry, box in boxes:
            box_tf = coal.Transform3s(box.rotation, np.array(box.center, dtype=float))
            result.clear()
            if coal.distance(torso_geometry, torso_tf, geometry, box_tf, request, result) > neighbourhood:
                continue
            local = (world_corners - np.array(box.center)) @ box.rotation
            box_half = 0.5 * np.array(box.size)
            best = None
            for axis in range(3):
                for sign in (1.0, -1.0):
                    score = float(np.min(sign * local[:, axis] - box_half[axis]))
                    if best is None or score > best[0]:
                        best = (score, axis, sign)
            _, axis, sign = best
            normal = sign * box.rotation[:, axis]
            offset = float(normal @ np.array(box.center)) + box_half[axis]
            faces.append((k, normal, offset))
    return faces


def _overhead_boxes(robot: RobotModel, scenario: Scenario, x0: np.ndarray) -> list[tuple[int, int, float]]:
    """Per (knot, leg) with a box over the leg at the guess: ``(knot, leg, the box's bottom height [m])``.

    A box is over a leg when its bottom is above the leg's hip and its footprint, grown by
    :data:`OVERHEAD_REACH` leg lengths, holds the hip (all at the initial guess ``x0``, (N, 18)); the lowest
    such bottom counts.
    """
    terrain = scenario.terrain
    if not terrain.boxes:
        return []
    data = robot.create_data()
    joints = [robot.model.getJointId(robot.joint_names[leg[0]]) for leg in robot.leg_joint_indices]
    hips = np.zeros((len(x0), 4, 3))
    for k, row in enumerate(x0):
        pin.forwardKinematics(
            robot.model, data, robot.configuration(row[:3], rpy_to_quaternion_xyzw(row[3:6]), row[6:])
        )
        hips[k] = [data.oMi[joint].translation for joint in joints]
    points = hips.reshape(-1, 3)
    bottoms = np.array([box.bottom_z for box in terrain.boxes])
    over = terrain.footprints_contain_grown(points, OVERHEAD_REACH * robot.leg_length) & (
        bottoms[None] > points[:, 2:3]
    )
    lowest = np.where(over, bottoms[None], np.inf).min(axis=1)
    return [(row // 4, row % 4, float(lowest[row])) for row in np.flatnonzero(np.isfinite(lowest))]


def build_refinement(
    robot: RobotModel,
    scenario: Scenario,
    schedule: KnotSchedule,
    settings: PlannerSettings,
    base_targets: np.ndarray | None = None,
    upper_leg_clearance: float | None = None,
) -> RefinementProblem:
    """Builds the refinement NLP of a knot schedule (see the module docstring).

    Args:
        robot: The robot model.
        scenario: The scenario (start, goal, boxes).
        schedule: The knots.
        settings: Margins and clearances.
        base_targets: Torso ``(x, y, z, roll, pitch, yaw)`` the solution must take at some knots [m, rad],
            shape (N, 6), NaN where a coordinate is free: each finite entry pins its variable (equal lower
            and upper bounds, so IPOPT treats it as fixed). ``None`` (a travel plan) pins none but the start
            and goal. A finite target overrides the start's and goal's bounds at its entry.
        upper_leg_clearance: When given [m], the upper legs' corners (``planner.leg_corners``) keep this
            far below every box over the leg (:func:`_overhead_boxes`), group ``upper_leg_clearance``;
            ``None`` (the default) leaves the legs to the validator.

    Returns:
        The problem with its initial guess and bounds.

    Raises:
        PlanningError: Stage ``refinement`` when ``base_targets`` has the wrong shape, an infinite entry, or
            a roll or pitch beyond :data:`ROLL_PITCH_LIMIT`.
    """
    n = schedule.n_knots
    x = ca.MX.sym("x", N_VARIABLES, n)
    p, rpy, q = x[0:3, :], x[3:6, :], x[6:18, :]
    fk = kinematics_function_rpy(robot).map(n)
    feet, com = fk(p, rpy, q)  # (3, 4 n) with column 4 k + l; (3, n)
    groups: list[tuple[str, ca.MX, np.ndarray, np.ndarray, list[int]]] = []

    stance = [(k, leg) for k in range(n) for leg in range(4) if schedule.contact[k, leg]]
    columns = [4 * k + leg for k, leg in stance]
    targets = np.array([schedule.foot_targets[k, leg] for k, leg in stance]).T
    groups.append(
        (
            "stance_foot",
            ca.vec(feet[:, columns]),
            targets.T.ravel(),
            targets.T.ravel(),
            [k for k, _ in stance for _ in range(3)],
        )
    )

    swing = [(k, leg) for k in range(n) for leg in range(4) if not schedule.contact[k, leg]]
    if swing:
        columns = [4 * k + leg for k, leg in swing]
        guess = np.array([schedule.foot_targets[k, leg] for k, leg in swing])
        half = np.array([schedule.swing_box_half[k, leg] for k, leg in swing])
        low_z = np.array([schedule.swing_min_height[k, leg] for k, leg in swing])
        knots = [k for k, _ in swing]
        groups.append(("swing_box_x", feet[0, columns].T, guess[:, 0] - half, guess[:, 0] + half, knots))
        groups.append(("swing_box_y", feet[1, columns].T, guess[:, 1] - half, guess[:, 1] + half, knots))
        groups.append(("swing_height", feet[2, columns].T, low_z, np.full(len(swing), np.inf), knots))

    rows = [(k, i) for k in range(n) for i in range(4) if np.any(schedule.support_a[k, i] != 0.0)]
    ax = np.array([schedule.support_a[k, i, 0] for k, i in rows])
    ay = np.array([schedule.support_a[k, i, 1] for k, i in rows])
    knots_of_rows = [k for k, _ in rows]
    com_rows = ax * com[0, knots_of_rows].T + ay * com[1, knots_of_rows].T
    bound = np.array([schedule.support_b[k, i] for k, i in rows])
    groups.append(("com_support", com_rows, np.full(len(rows), -np.inf), bound, knots_of_rows))

    faces = _separating_faces(robot, scenario, schedule)
    if faces:
        corners = torso_corner_points_base(robot)
        exprs, knots = [], []
        for k, normal, offset in faces:
            world = p[:, k] + rotation_rpy(rpy[:, k]) @ ca.DM(corners.T)  # (3, 8 S)
            exprs.append((ca.DM(normal).T @ world).T - offset)
            knots += [k] * corners.shape[0]
        groups.append(
            (
                "torso_clearance",
                ca.vertcat(*exprs),
                np.full(len(knots), settings.torso_clearance),
                np.full(len(knots), np.inf),
                knots,
            )
        )

    x0 = np.hstack([schedule.base_guess, initial_joint_guess(robot, schedule)])
    if upper_leg_clearance is not None and not (
        math.isfinite(upper_leg_clearance) and upper_leg_clearance >= 0
    ):
        raise PlanningError(
            "refinement", f"upper_leg_clearance: expected a finite distance >= 0 m, got {upper_leg_clearance}"
        )
    overhead = [] if upper_leg_clearance is None else _overhead_boxes(robot, scenario, x0)
    if overhead:
        owners = upper_leg_shape_legs(robot)
        columns_of_leg = [
            [8 * s + i for s, owner in enumerate(owners) if owner == leg for i in range(8)]
            for leg in range(4)
        ]
        overhead = [(k, leg, bottom) for k, leg, bottom in overhead if columns_of_leg[leg]]
    if overhead:
        corners = upper_leg_corners_function(robot)
        # One call per (knot, leg), as the plans measured were built (one per knot differs by round-off).
        rows = [
            bottom - corners(p[:, k], rpy[:, k], q[:, k])[2, columns_of_leg[leg]].T
            for k, leg, bottom in overhead
        ]
        knots = [k for k, leg, _ in overhead for _ in columns_of_leg[leg]]
        groups.append(
            (
                "upper_leg_clearance",
                ca.vertcat(*rows),
                np.full(len(knots), upper_leg_clearance),
                np.full(len(knots), np.inf),
                knots,
            )
        )

    cost = _cost(robot, schedule, p, rpy, q, feet, swing)
    lbx, ubx = _variable_bounds(robot, scenario, n)
    if base_targets is not None:
        lbx, ubx = _pin_base(lbx, ubx, base_targets, n)
    x0 = np.clip(x0, lbx.reshape(n, N_VARIABLES), ubx.reshape(n, N_VARIABLES)).ravel()
    labels = tuple((name, k) for name, _, _, _, ks in groups for k in ks)
    return RefinementProblem(
        nlp={"x": ca.vec(x), "f": cost, "g": ca.vertcat(*[g for _, g, _, _, _ in groups])},
        x0=x0,
        lbx=lbx,
        ubx=ubx,
        lbg=np.concatenate([lo for _, _, lo, _, _ in groups]),
        ubg=np.concatenate([hi for _, _, _, hi, _ in groups]),
        constraint_labels=labels,
        n_knots=n,
    )


def _cost(robot, schedule, p, rpy, q, feet, swing) -> ca.MX:
    standing = ca.DM(robot.standing_joint_positions)
    guess = schedule.base_guess.T
    cost = W_POSTURE * ca.sumsqr(q - ca.repmat(standing, 1, schedule.n_knots))
    cost += W_HEIGHT * ca.sumsqr(p[2, :] - ca.DM(guess[2:3, :]))
    cost += W_LEVEL * ca.sumsqr(rpy[0:2, :])
    cost += W_BASE_XY * ca.sumsqr(p[0:2, :] - ca.DM(guess[0:2, :]))
    cost += W_SMOOTH_POSITION * ca.sumsqr(ca.diff(p, 1, 1))
    cost += W_SMOOTH_ORIENTATION * ca.sumsqr(ca.diff(rpy, 1, 1))
    cost += W_SMOOTH_JOINTS * ca.sumsqr(ca.diff(q, 1, 1))
    if swing:
        columns = [4 * k + leg for k, leg in swing]
        target = np.array([schedule.foot_targets[k, leg, :2] for k, leg in swing]).T
        cost += W_SWING * ca.sumsqr(feet[0:2, columns] - ca.DM(target))
    return cost


def _variable_bounds(robot: RobotModel, scenario: Scenario, n: int) -> tuple[np.ndarray, np.ndarray]:
    lower_q, upper_q = planning_joint_limits(robot)
    lower = np.tile(np.concatenate([[-np.inf] * 3, [-ROLL_PITCH_LIMIT] * 2, [-np.inf], lower_q]), (n, 1))
    upper = np.tile(np.concatenate([[np.inf] * 3, [ROLL_PITCH_LIMIT] * 2, [np.inf], upper_q]), (n, 1))
    start = scenario.start
    lower[0, [0, 1, 2, 3, 4, 5]] = upper[0, [0, 1, 2, 3, 4, 5]] = [
        start.x,
        start.y,
        start.z,
        0.0,
        0.0,
        start.yaw,
    ]
    goal = scenario.goal.base
    lower[-1, [0, 1, 3, 4, 5]] = upper[-1, [0, 1, 3, 4, 5]] = [goal.x, goal.y, 0.0, 0.0, goal.yaw]
    return lower.ravel(), upper.ravel()


def _pin_base(
    lbx: np.ndarray, ubx: np.ndarray, base_targets: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """The variable bounds with each finite ``base_targets`` entry pinned (lower = upper = target)."""
    targets = np.asarray(base_targets, dtype=float)
    if targets.shape != (n, 6):
        raise PlanningError("refinement", f"base_targets: expected shape {(n, 6)}, got {targets.shape}")
    if np.any(np.isinf(targets)):
        raise PlanningError("refinement", "base_targets: expected finite targets or NaN (free), got inf")
    tilt = np.abs(targets[:, 3:5])
    if np.any(tilt > ROLL_PITCH_LIMIT):
        knot, axis = np.unravel_index(int(np.nanargmax(tilt)), tilt.shape)
        raise PlanningError(
            "refinement",
            f"base_targets: the {('roll', 'pitch')[axis]} target {targets[knot, 3 + axis]:.4f} rad at knot "
            f"{knot} is beyond the NLP's roll and pitch limit of +-{ROLL_PITCH_LIMIT} rad",
        )
    lower, upper = lbx.reshape(n, N_VARIABLES).copy(), ubx.reshape(n, N_VARIABLES).copy()
    pinned = np.isfinite(targets)
    lower[:, :6][pinned] = targets[pinned]
    upper[:, :6][pinned] = targets[pinned]
    return lower.ravel(), upper.ravel()


def solve_refinement(
    problem: RefinementProblem, settings: PlannerSettings, clock: WallClock | None = None
) -> RefinementResult:
    """Solves a refinement NLP with IPOPT.

    Args:
        problem: The problem from :func:`build_refinement`.
        settings: IPOPT's iteration limit (the work budget) and tolerance.
        clock: The plan's wall-clock cap, passed to IPOPT as ``max_wall_time`` (none when ``None``).

    Returns:
        The refined knots.

    Raises:
        PlanningError: Stage ``refinement`` when IPOPT fails or ends infeasible, naming the most
            violated constraint group and knot.
    """
    options = {
        "ipopt.print_level": 0,
        "ipopt.max_iter": settings.nlp_max_iterations,
        "ipopt.tol": settings.nlp_tolerance,
        "ipopt.constr_viol_tol": 1e-6,
        "ipopt.linear_solver": "mumps",
        "ipopt.mu_strategy": "adaptive",
        "ipopt.sb": "yes",
        "print_time": False,
    }
    if clock is not None and math.isfinite(clock.limit_s):
        options["ipopt.max_wall_time"] = max(clock.remaining_s(), 1e-3)
    began = time.perf_counter()
    try:
        solver = ca.nlpsol("refinement", "ipopt", problem.nlp, options)
        solution = solver(x0=problem.x0, lbx=problem.lbx, ubx=problem.ubx, lbg=problem.lbg, ubg=problem.ubg)
    except RuntimeError as error:
        raise PlanningError("refinement", f"CasADi/IPOPT failed: {error}") from error
    elapsed = time.perf_counter() - began
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    x = np.array(solution["x"]).ravel()
    violations = problem.violations(x)
    worst = int(np.argmax(violations)) if violations.size else 0
    max_violation = float(violations[worst]) if violations.size else 0.0
    if status == "Maximum_WallTime_Exceeded":
        raise PlanningError(
            "refinement",
            f"the wall-clock cap cut the NLP short after {stats.get('iter_count', 0)} IPOPT iterations",
            cut_short=True,
        )
    if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level") or max_violation > 1e-5:
        group, knot = problem.constraint_labels[worst] if violations.size else ("none", -1)
        raise PlanningError(
            "refinement",
            f"the NLP is infeasible or unsolved (IPOPT: {status}, {stats.get('iter_count', 0)} iterations); "
            f"largest violation {max_violation:.4f} in {group} at knot {knot}",
        )
    knots = x.reshape(problem.n_knots, N_VARIABLES)
    return RefinementResult(
        base=knots[:, :6].copy(),
        joints=knots[:, 6:].copy(),
        status=status,
        iterations=int(stats.get("iter_count", 0)),
        solve_time_s=elapsed,
        max_violation=max_violation,
    )
