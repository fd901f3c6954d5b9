"""Torso-pose sampling: an OMPL planner over ``(x, y, yaw)`` with coal collision and reach checks.

The torso's height is not sampled: it follows the terrain (``PoseValidity.torso_height``:
``base_height`` over the mean height of the steppable points nearest the standing feet) and ducks under
overhead obstacles as far as the legs allow, so that a bar with a few centimetres to spare is no narrow
passage for the sampler. A pose ``(x, y, z, yaw)`` is valid when the torso's collision shapes keep
``torso_clearance`` from every box and the ground (coal, ``library.collision``) and each of the four legs
reaches a steppable point from it (``planner.workspace``; the height range widened by what a torso tilt
of ``max_torso_tilt`` adds at the leg's hip, since the crawl tilts the torso with the terrain).

The planner (RRT-Connect by default) must find an *exact* solution within its work budget,
``pose_path_checks`` poses checked (so a seed gives the same path on any machine), and the plan's
wall-clock cap; the path is then simplified (seeded, so deterministic), regularized and densified.
"""

from __future__ import annotations

import gc
import itertools
import math
import time
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from library.collision import TorsoTerrainDistance
from planner.budget import WallClock
from planner.errors import PlanningError
from planner.settings import PlannerSettings
from planner.workspace import LegWorkspace, SteppableRegions
from robots.description import LEG_NAMES
from robots.dimensions import robot_dimensions
from robots.model import RobotModel
from robots.rotations import planar_rotation, rotation_z
from scenarios.model import Scenario

_PLANNERS = {"rrtconnect": og.RRTConnect, "rrt": og.RRT, "rrtstar": og.RRTstar}


@dataclass(frozen=True)
class PosePath:
    """A collision-free, reachable torso-pose path.

    Attributes:
        poses: Torso poses ``(x, y, z, yaw)`` [m, rad], world frame, shape (N, 4), spaced at most the
            path resolution apart.
        planner: The OMPL planner's name.
        solve_time_s: Time OMPL took to find it [s].
        validity_checks: How many poses were checked.
    """

    poses: np.ndarray
    planner: str
    solve_time_s: float
    validity_checks: int

    def __post_init__(self) -> None:
        if self.poses.ndim != 2 or self.poses.shape[1] != 4 or self.poses.shape[0] < 2:
            raise ValueError("PosePath expects poses of shape (N >= 2, 4)")

    def arc_length(self, yaw_length: float) -> np.ndarray:
        """Cumulative length along the path [m] (yaw counted as ``yaw_length`` [m per rad]), shape (N,)."""
        steps = np.diff(self.poses, axis=0) * np.array([1.0, 1.0, 1.0, yaw_length])
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(steps, axis=1))])


_REGULARIZE_PASSES = 1
Z_SLOPE = 0.3
"""The steepest the torso's height changes along the pose path [m per m]."""
_DUCK_EXTRA = 0.003  # [m] lowered beyond the clearance under an obstacle above


class PoseValidity:
    """The validity test of a torso pose, with the reason a pose is invalid for diagnostics."""

    def __init__(self, robot: RobotModel, scenario: Scenario, settings: PlannerSettings) -> None:
        self.terrain = scenario.terrain
        self.distance = TorsoTerrainDistance(robot, scenario.terrain)
        self.workspace = LegWorkspace.from_settings(robot, settings)
        self.regions = SteppableRegions.from_terrain(scenario.terrain, settings.edge_margin)
        self.clearance = settings.torso_clearance
        self.edge_margin = settings.edge_margin
        self.base_height = settings.base_height
        self.dims = robot_dimensions(robot)
        self.yaw_length = self.dims.yaw_length
        self.height_slack = np.abs(self.workspace.standing_feet_base_xy[:, 0]) * math.sin(
            settings.max_torso_tilt
        )
        # Points on the top faces of the torso shapes' bounding boxes, base frame, and the torso's bottom.
        tops, bottom = [], 0.0
        for shape in robot.torso_shapes:
            shape.geometry.computeLocalAABB()
            aabb = shape.geometry.aabb_local
            low, high = np.array(aabb.min_), np.array(aabb.max_)
            gx, gy = np.meshgrid(np.linspace(low[0], high[0], 5), np.linspace(low[1], high[1], 3))
            for corner in np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, high[2])]):
                tops.append(shape.placement_base.act(corner))
            bottom = min(bottom, float(shape.placement_base.act(low)[2]))
        self._top_points_base = np.array(tops)
        self._torso_bottom_base = bottom
        self._box_bottoms = np.array([box.bottom_z for box in scenario.terrain.boxes])
        self._distance_cache: tuple | None = None
        self.checks = 0

    def torso_height(self, pose: np.ndarray) -> float:
        """The torso height at ``(x, y, ., yaw)``: over the terrain, ducking under obstacles above [m].

        ``base_height`` over the mean height of the steppable points nearest the standing feet; lowered
        where the top of the torso (points on its shapes' bounding boxes) would come closer than
        ``torso_clearance`` to the bottom of a box above it, but never below the lowest height at which
        the legs still reach those points.
        """
        tops = self.workspace.nearest_top_heights(pose, self.regions, self._distances(pose))
        if tops is None:
            return float(pose[2])
        lift = self.workspace.foot_frame_height
        z = float(np.mean(tops) + lift + self.base_height)
        floor = float(max(tops) + lift + self.workspace.height_min - self.height_slack.max())
        return float(max(floor, min(z, self._ceiling(pose, z))))

    def _ceiling(self, pose: np.ndarray, z: float) -> float:
        """The highest base height at which the torso's top keeps the clearance from boxes above it [m]."""
        if not len(self._box_bottoms):
            return math.inf
        above = self._box_bottoms > z + self._torso_bottom_base  # boxes above the torso's bottom
        if not np.any(above):
            return math.inf
        rotation = planar_rotation(pose[3])
        points = pose[:2] + self._top_points_base[:, :2] @ rotation.T  # (P, 2)
        inside = self.terrain.footprints_contain_grown(points, self.clearance) & above[None, :]  # (P, B)
        if not np.any(inside):
            return math.inf
        heights = np.where(inside, self._box_bottoms[None, :] - self._top_points_base[:, 2:3], np.inf)
        return float(heights.min() - self.clearance - _DUCK_EXTRA)

    def _distances(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The legs' distances to the steppable tops at a pose, cached for the last ``(x, y, yaw)``."""
        key = (float(pose[0]), float(pose[1]), float(pose[3]))
        if self._distance_cache is None or self._distance_cache[0] != key:
            self._distance_cache = (key, self.workspace.region_distances(pose, self.regions))
        return self._distance_cache[1]

    def lift(self, poses: np.ndarray) -> np.ndarray:
        """Poses ``(x, y, ., yaw)`` with their height set by :meth:`torso_height`, shape (N, 4)."""
        out = np.array(poses, dtype=float, copy=True).reshape(-1, 4)
        for pose in out:
            pose[2] = self.torso_height(pose)
        return out

    def reason_invalid(self, pose: np.ndarray) -> str | None:
        """Why a pose ``(x, y, z, yaw)`` is invalid, or ``None`` when it is valid."""
        self.checks += 1
        reach = self.workspace.legs_can_reach(pose, self.regions, self.height_slack, self._distances(pose))
        if not np.all(reach):
            return f"leg {LEG_NAMES[int(np.argmin(reach))]} reaches no steppable surface"
        d = self.distance.min_distance(pose[:3], rotation_z(pose[3]), stop_below=self.clearance)
        if d < self.clearance:
            return f"the torso is {d:.3f} m from the terrain (clearance {self.clearance} m)"
        return None

    def __call__(self, pose: np.ndarray) -> bool:
        """Whether a pose ``(x, y, z, yaw)`` is valid."""
        return self.reason_invalid(pose) is None


def pose_bounds(scenario: Scenario, settings: PlannerSettings) -> np.ndarray:
    """The sampling bounds of ``(x, y, z, yaw)``, shape (4, 2): from the terrain, start and goal.

    x and y span the steppable boxes (and start and goal) grown by 0.5 m; z spans the steppable heights
    plus the legs' height range; yaw spans start and goal yaw +/- pi / 2.
    """
    start, goal = scenario.start, scenario.goal.base
    xs, ys = [start.x, goal.x], [start.y, goal.y]
    tops = []
    for _, box in scenario.terrain.steppable_boxes():
        corners = box.corners_xy()
        xs += list(corners[:, 0])
        ys += list(corners[:, 1])
        tops.append(box.top_z)
    if scenario.terrain.ground_steppable or not tops:
        tops.append(scenario.terrain.ground_height)
    grow = 0.5
    z_low = min(tops) + settings.leg_height_min
    z_high = max(tops) + settings.leg_height_max
    z_low, z_high = min(z_low, start.z, goal.z), max(z_high, start.z, goal.z)
    return np.array(
        [
            [min(xs) - grow, max(xs) + grow],
            [min(ys) - grow, max(ys) + grow],
            [z_low, z_high],
            [min(start.yaw, goal.yaw) - 0.5 * math.pi, max(start.yaw, goal.yaw) + 0.5 * math.pi],
        ]
    )


def valid_endpoints(validity: PoseValidity, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The scenario's start and goal torso poses ``(x, y, z, yaw)``, each checked for validity.

    Raises:
        PlanningError: Stage ``pose_path``, naming the pose and why it is invalid.
    """
    start = np.array([scenario.start.x, scenario.start.y, scenario.start.z, scenario.start.yaw])
    goal_base = scenario.goal.base
    goal = np.array([goal_base.x, goal_base.y, goal_base.z, goal_base.yaw])
    for label, pose in (("start", start), ("goal", goal)):
        reason = validity.reason_invalid(pose)
        if reason is not None:
            raise PlanningError(
                "pose_path", f"the {label} pose {pose.round(3).tolist()} is not valid: {reason}"
            )
    return start, goal


def plan_pose_path(
    robot: RobotModel, scenario: Scenario, settings: PlannerSettings, clock: WallClock | None = None
) -> PosePath:
    """Finds a torso-pose path from the scenario's start to its goal.

    Args:
        robot: The robot model.
        scenario: The scenario.
        settings: Planner settings (planner, seed, work budget, clearances, reach).
        clock: The plan's wall-clock cap (none when ``None``).

    Returns:
        The simplified, densified path.

    Raises:
        PlanningError: Stage ``pose_path``: invalid start or goal pose (with the reason), or no exact
            solution within the time limit.
    """
    validity = PoseValidity(robot, scenario, settings)
    start, goal = valid_endpoints(validity, scenario)
    try:
        poses, solve_time = _solve(
            validity,
            start,
            goal,
            pose_bounds(scenario, settings)[[0, 1, 3]],
            settings,
            clock or WallClock.unlimited(),
        )
    finally:
        gc.collect()  # frees the OMPL objects' reference cycles through the Python validity callback
    return PosePath(
        poses=poses, planner=settings.planner, solve_time_s=solve_time, validity_checks=validity.checks
    )


def _solve(
    validity: PoseValidity,
    start: np.ndarray,
    goal: np.ndarray,
    bounds: np.ndarray,
    settings: PlannerSettings,
    clock: WallClock,
) -> tuple[np.ndarray, float]:
    previous_level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        # OMPL reads seed 0 as "do not reseed": cairn's seed N is OMPL's N + 1, so every seed is
        # deterministic, whatever was planned before in this process.
        ou.RNG.setSeed(settings.seed + 1)
        space = ob.RealVectorStateSpace(3)  # x, y, yaw; the height follows (torso_height)
        ompl_bounds = ob.RealVectorBounds(3)
        for i, (low, high) in enumerate(bounds):
            ompl_bounds.setLow(i, float(low))
            ompl_bounds.setHigh(i, float(high))
        space.setBounds(ompl_bounds)
        info = ob.SpaceInformation(space)
        info.setStateValidityChecker(
            lambda state: validity(validity.lift([state[0], state[1], 0.0, state[2]])[0])
        )
        info.setStateValidityCheckingResolution(settings.path_resolution / space.getMaximumExtent())
        info.setup()
        setup = og.SimpleSetup(info)
        start_state, goal_state = space.allocState(), space.allocState()
        for i, j in enumerate((0, 1, 3)):
            start_state[i] = float(start[j])
            goal_state[i] = float(goal[j])
        setup.setStartAndGoalStates(start_state, goal_state, 1e-3)
        setup.setPlanner(_PLANNERS[settings.planner](info))
        budget = validity.checks + settings.pose_path_checks
        # Evaluated by the planner between its iterations, in this thread: the work budget decides, the
        # wall clock only caps.
        termination = ob.PlannerTerminationCondition(lambda: validity.checks >= budget or clock.expired())
        began = time.perf_counter()
        try:
            status = setup.solve(termination)
        except RuntimeError as error:
            raise PlanningError("pose_path", f"OMPL failed: {error}") from error
        solve_time = time.perf_counter() - began
        # A PlannerStatus is truthy for approximate solutions too: only an exact one will do.
        if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION or not setup.haveExactSolutionPath():
            if validity.checks < budget and clock.expired():
                raise PlanningError(
                    "pose_path",
                    f"the wall-clock cap of {clock.limit_s:g} s cut the torso-pose search short "
                    f"({validity.checks} poses checked)",
                    cut_short=True,
                )
            raise PlanningError(
                "pose_path",
                f"no collision-free torso-pose path within the work budget of {settings.pose_path_checks} "
                f"poses checked ({status.asString().lower()})",
            )
        path = setup.getSolutionPath()
        og.PathSimplifier(info).simplifyMax(path)
        if clock.expired():
            raise PlanningError(
                "pose_path",
                f"the wall-clock cap of {clock.limit_s:g} s passed while the torso-pose path was simplified",
                cut_short=True,
            )
        states = [path.getState(i) for i in range(path.getStateCount())]
        waypoints = validity.lift([[state[0], state[1], 0.0, state[2]] for state in states])
    finally:
        ou.setLogLevel(previous_level)
    waypoints[0], waypoints[-1] = start, goal
    waypoints = regularize(waypoints, validity, settings)
    return lifted_path(waypoints, validity, settings.path_resolution), solve_time


def lifted_path(waypoints: np.ndarray, validity: PoseValidity, resolution: float) -> np.ndarray:
    """:func:`densify_path` with the poses between the ends at :meth:`PoseValidity.torso_height`.

    The heights are then lowered where needed so that they change by at most ``Z_SLOPE`` per metre
    along the path: the torso ducks ahead of a bar and lowers ahead of a step down, instead of jumping.
    """
    poses = densify_path(waypoints, resolution, validity.yaw_length)
    if len(poses) > 2:
        poses[1:-1] = validity.lift(poses[1:-1])
        steps = np.linalg.norm(
            np.diff(poses, axis=0) * np.array([1.0, 1.0, 0.0, validity.yaw_length]), axis=1
        )
        z = poses[:, 2]
        for i in range(1, len(z)):  # no faster rise than the slope, going forwards ...
            z[i] = min(z[i], z[i - 1] + Z_SLOPE * steps[i - 1])
        for i in range(len(z) - 2, -1, -1):  # ... nor backwards
            z[i] = min(z[i], z[i + 1] + Z_SLOPE * steps[i])
    return poses


def densify_path(waypoints: np.ndarray, resolution: float, yaw_length: float) -> np.ndarray:
    """Linear interpolation of waypoints ``(x, y, z, yaw)`` at most ``resolution`` apart, shape (N, 4).

    A change of heading counts ``yaw_length`` [m per rad] in the distance.
    """
    poses = [waypoints[:1]]
    for a, b in itertools.pairwise(waypoints):
        length = float(np.linalg.norm((b - a) * np.array([1.0, 1.0, 1.0, yaw_length])))
        count = max(1, math.ceil(length / resolution))
        fractions = np.linspace(0.0, 1.0, count + 1)[1:, None]
        poses.append(a + fractions * (b - a))
    return np.vstack(poses)


def _segment_valid(validity: PoseValidity, a: np.ndarray, b: np.ndarray, resolution: float) -> bool:
    return all(validity(pose) for pose in lifted_path(np.array([a, b]), validity, resolution))


def regularize(waypoints: np.ndarray, validity: PoseValidity, settings: PlannerSettings) -> np.ndarray:
    """Removes the sampler's arbitrary heading from the intermediate waypoints.

    A sampled waypoint's yaw is random within the valid set. Each intermediate waypoint is turned, where
    the path stays valid, to the yaw interpolated between start and goal along the path (all at once
    first, then one by one, fully or part of the way); its height follows (``torso_height``).

    Args:
        waypoints: The simplified path's waypoints, shape (M, 4).
        validity: The pose validity test.
        settings: ``path_resolution``.

    Returns:
        The waypoints, shape (M, 4).
    """
    out = waypoints.copy()
    if len(out) <= 2:
        return out

    def interpolated_yaw(poses: np.ndarray) -> np.ndarray:
        length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1))])
        return poses[0, 3] + length / max(length[-1], 1e-9) * (poses[-1, 3] - poses[0, 3])

    trial = out.copy()
    trial[1:-1, 3] = interpolated_yaw(out)[1:-1]
    trial[1:-1] = validity.lift(trial[1:-1])
    if all(validity(pose) for pose in lifted_path(trial, validity, settings.path_resolution)):
        out = trial
    for _ in range(_REGULARIZE_PASSES):
        target = interpolated_yaw(out)
        for i in range(1, len(out) - 1):
            for alpha in (1.0, 0.5, 0.25):
                candidate = out[i].copy()
                candidate[3] += alpha * (target[i] - out[i, 3])
                candidate = validity.lift(candidate)[0]
                if (
                    validity(candidate)
                    and _segment_valid(validity, out[i - 1], candidate, settings.path_resolution)
                    and _segment_valid(validity, candidate, out[i + 1], settings.path_resolution)
                ):
                    out[i] = candidate
                    break
        out = shortcut(out, validity, settings.path_resolution)
    return out


def shortcut(waypoints: np.ndarray, validity: PoseValidity, resolution: float) -> np.ndarray:
    """Drops every intermediate waypoint whose neighbours connect by a valid straight segment."""
    kept = [waypoints[0]]
    i = 0
    while i < len(waypoints) - 1:
        j = len(waypoints) - 1
        while j > i + 1 and not _segment_valid(validity, waypoints[i], waypoints[j], resolution):
            j -= 1
        kept.append(waypoints[j])
        i = j
    return np.array(kept)
