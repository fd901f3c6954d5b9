"""Torso-pose sampling: an OMPL planner over ``(x, y, z, yaw)`` with coal collision and reach checks.

A pose is valid when the torso's collision shapes keep ``torso_clearance`` from every box and the
ground (coal, ``library.collision``) and each of the four legs reaches a steppable point from it
(``planner.workspace``). The planner (RRT-Connect by default) must find an *exact* solution within the
time limit; the path is then simplified (seeded, so deterministic) and densified.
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
from library.robot import LEG_NAMES, RobotModel
from planner.errors import PlanningError
from planner.settings import PlannerSettings
from planner.workspace import FOOT_FRAME_HEIGHT, LegWorkspace, SteppableRegions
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

    def arc_length(self) -> np.ndarray:
        """Cumulative length along the path [m] (yaw counted as 0.3 m per radian), shape (N,)."""
        steps = np.diff(self.poses, axis=0) * np.array([1.0, 1.0, 1.0, YAW_LENGTH])
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(steps, axis=1))])


YAW_LENGTH = 0.3  # [m per rad]: how a change of heading counts in path lengths
_REGULARIZE_PASSES = 3


def _rotation_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class PoseValidity:
    """The validity test of a torso pose, with the reason a pose is invalid for diagnostics."""

    def __init__(self, robot: RobotModel, scenario: Scenario, settings: PlannerSettings) -> None:
        self.distance = TorsoTerrainDistance(robot, scenario.terrain)
        self.workspace = LegWorkspace.from_settings(robot, settings)
        self.regions = SteppableRegions.from_terrain(scenario.terrain, settings.edge_margin)
        self.clearance = settings.torso_clearance
        self.checks = 0

    def reason_invalid(self, pose: np.ndarray) -> str | None:
        """Why a pose ``(x, y, z, yaw)`` is invalid, or ``None`` when it is valid."""
        self.checks += 1
        for leg in range(4):
            if not self.workspace.leg_can_reach(pose, self.regions, leg):
                return f"leg {LEG_NAMES[leg]} reaches no steppable surface"
        d = self.distance.min_distance(pose[:3], _rotation_z(pose[3]), stop_below=self.clearance)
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


def plan_pose_path(robot: RobotModel, scenario: Scenario, settings: PlannerSettings) -> PosePath:
    """Finds a torso-pose path from the scenario's start to its goal.

    Args:
        robot: The robot model.
        scenario: The scenario.
        settings: Planner settings (planner, seed, time limit, clearances, reach).

    Returns:
        The simplified, densified path.

    Raises:
        PlanningError: Stage ``pose_path``: invalid start or goal pose (with the reason), or no exact
            solution within the time limit.
    """
    validity = PoseValidity(robot, scenario, settings)
    start = np.array([scenario.start.x, scenario.start.y, scenario.start.z, scenario.start.yaw])
    goal_base = scenario.goal.base
    goal = np.array([goal_base.x, goal_base.y, goal_base.z, goal_base.yaw])
    for label, pose in (("start", start), ("goal", goal)):
        reason = validity.reason_invalid(pose)
        if reason is not None:
            raise PlanningError(
                "pose_path", f"the {label} pose {pose.round(3).tolist()} is not valid: {reason}"
            )
    try:
        poses, solve_time = _solve(validity, start, goal, pose_bounds(scenario, settings), settings)
    finally:
        gc.collect()  # frees the OMPL objects' reference cycles through the Python validity callback
    return PosePath(
        poses=poses, planner=settings.planner, solve_time_s=solve_time, validity_checks=validity.checks
    )


def _solve(
    validity: PoseValidity, start: np.ndarray, goal: np.ndarray, bounds: np.ndarray, settings: PlannerSettings
) -> tuple[np.ndarray, float]:
    previous_level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        # OMPL reads seed 0 as "do not reseed": cairn's seed N is OMPL's N + 1, so every seed is
        # deterministic, whatever was planned before in this process.
        ou.RNG.setSeed(settings.seed + 1)
        space = ob.RealVectorStateSpace(4)
        ompl_bounds = ob.RealVectorBounds(4)
        for i, (low, high) in enumerate(bounds):
            ompl_bounds.setLow(i, float(low))
            ompl_bounds.setHigh(i, float(high))
        space.setBounds(ompl_bounds)
        info = ob.SpaceInformation(space)
        info.setStateValidityChecker(
            lambda state: validity(np.array([state[0], state[1], state[2], state[3]]))
        )
        info.setStateValidityCheckingResolution(settings.path_resolution / space.getMaximumExtent())
        info.setup()
        setup = og.SimpleSetup(info)
        start_state, goal_state = space.allocState(), space.allocState()
        for i in range(4):
            start_state[i] = float(start[i])
            goal_state[i] = float(goal[i])
        setup.setStartAndGoalStates(start_state, goal_state, 1e-3)
        setup.setPlanner(_PLANNERS[settings.planner](info))
        began = time.perf_counter()
        try:
            status = setup.solve(settings.time_limit)
        except RuntimeError as error:
            raise PlanningError("pose_path", f"OMPL failed: {error}") from error
        solve_time = time.perf_counter() - began
        # A PlannerStatus is truthy for approximate solutions too: only an exact one will do.
        if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION or not setup.haveExactSolutionPath():
            raise PlanningError(
                "pose_path",
                f"no collision-free torso-pose path within the time limit of {settings.time_limit} s "
                f"({status.asString().lower()}, {validity.checks} poses checked)",
            )
        path = setup.getSolutionPath()
        og.PathSimplifier(info).simplifyMax(path)
        waypoints = np.array([[path.getState(i)[j] for j in range(4)] for i in range(path.getStateCount())])
    finally:
        ou.setLogLevel(previous_level)
    waypoints[0], waypoints[-1] = start, goal
    waypoints = regularize(waypoints, validity, settings)
    return densify_path(waypoints, settings.path_resolution), solve_time


def densify_path(waypoints: np.ndarray, resolution: float) -> np.ndarray:
    """Linear interpolation of waypoints ``(x, y, z, yaw)`` at most ``resolution`` apart, shape (N, 4)."""
    poses = [waypoints[:1]]
    for a, b in itertools.pairwise(waypoints):
        length = float(np.linalg.norm((b - a) * np.array([1.0, 1.0, 1.0, YAW_LENGTH])))
        count = max(1, math.ceil(length / resolution))
        fractions = np.linspace(0.0, 1.0, count + 1)[1:, None]
        poses.append(a + fractions * (b - a))
    return np.vstack(poses)


def _segment_valid(validity: PoseValidity, a: np.ndarray, b: np.ndarray, resolution: float) -> bool:
    return all(validity(pose) for pose in densify_path(np.array([a, b]), resolution))


def regularize(waypoints: np.ndarray, validity: PoseValidity, settings: PlannerSettings) -> np.ndarray:
    """Removes the sampler's arbitrary heading and height from the intermediate waypoints.

    A sampled waypoint's yaw and height are random within the valid set. Each intermediate waypoint
    is moved, where the path stays valid, to the yaw interpolated between start and goal along the
    path and to the preferred height ``base_height`` over the footholds below its standing feet
    (else only one of the two, else it stays).

    Args:
        waypoints: The simplified path's waypoints, shape (M, 4).
        validity: The pose validity test.
        settings: ``base_height`` and ``path_resolution``.

    Returns:
        The waypoints, shape (M, 4).
    """
    out = waypoints.copy()
    if len(out) <= 2:
        return out
    # First all intermediate waypoints at once: heading interpolated along the path, preferred height.
    xy_length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(out[:, :2], axis=0), axis=1))])
    fraction = xy_length / max(xy_length[-1], 1e-9)
    for columns in ((2, 3), (3,), (2,)):
        trial = out.copy()
        trial[1:-1, 3] = out[0, 3] + fraction[1:-1] * (out[-1, 3] - out[0, 3])
        trial[1:-1, 2] = [preferred_height(pose, validity, settings) for pose in trial[1:-1]]
        candidate = out.copy()
        candidate[1:-1, list(columns)] = trial[1:-1, list(columns)]
        if all(validity(pose) for pose in densify_path(candidate, settings.path_resolution)):
            out = candidate
            break
    for _ in range(_REGULARIZE_PASSES):
        xy_length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(out[:, :2], axis=0), axis=1))])
        fraction = xy_length / max(xy_length[-1], 1e-9)
        for i in range(1, len(out) - 1):
            yaw = out[0, 3] + fraction[i] * (out[-1, 3] - out[0, 3])
            height = preferred_height(out[i], validity, settings)
            for alpha in (1.0, 0.5, 0.25):
                new_yaw = out[i, 3] + alpha * (yaw - out[i, 3])
                new_height = out[i, 2] + alpha * (height - out[i, 2])
                candidates = ((new_height, new_yaw), (out[i, 2], new_yaw), (new_height, out[i, 3]))
                moved = False
                for candidate in candidates:
                    trial = out[i].copy()
                    trial[2], trial[3] = candidate
                    if (
                        validity(trial)
                        and _segment_valid(validity, out[i - 1], trial, settings.path_resolution)
                        and _segment_valid(validity, trial, out[i + 1], settings.path_resolution)
                    ):
                        out[i] = trial
                        moved = True
                        break
                if moved:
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


def preferred_height(pose: np.ndarray, validity: PoseValidity, settings: PlannerSettings) -> float:
    """``base_height`` over the mean height of the footholds nearest a pose's standing feet [m]."""
    feet = validity.workspace.nominal_feet_xy(pose)
    heights = []
    for leg in range(4):
        _, region_heights, distances = validity.regions.closest_points(
            feet[leg], pose[3], validity.workspace.reach_xy
        )
        if len(distances):
            heights.append(region_heights[int(np.argmin(distances))])
    if not heights:
        return float(pose[2])
    return float(np.mean(heights) + FOOT_FRAME_HEIGHT + settings.base_height)
