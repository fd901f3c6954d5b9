"""The legs' reachability model: every point of it is reached by inverse kinematics."""

import numpy as np
import pytest

from planner.errors import PlannerSettingsError
from planner.settings import PlannerSettings
from planner.workspace import (
    LegWorkspace,
    SteppableRegions,
    _closest_polygon_points_to_origin,
)
from robots.dimensions import robot_dimensions
from robots.inverse_kinematics import LegIK
from robots.joint_ranges import planning_joint_limits
from robots.model import load_robot

from .conftest import make_scenario

ROBOTS = ["anymal_c", "anymal_b", "go2"]
FRACTIONS = [0.0, 0.3, 0.7, 1.0]  # of a height range


def _ik_misses(robot, semi_axes, height) -> list:
    """The (angle, scale) points of an ellipse about the standing feet the IK does not reach."""
    workspace = LegWorkspace.from_settings(robot, PlannerSettings.for_robot(robot))
    ik = LegIK(robot, planning_joint_limits(robot))
    missed = []
    for angle in np.linspace(0, 2 * np.pi, 24, endpoint=False):
        for scale in (1.0, 0.6, 0.2):
            targets = np.zeros((4, 3))
            targets[:, :2] = workspace.standing_feet_base_xy + scale * semi_axes * [
                np.cos(angle),
                np.sin(angle),
            ]
            targets[:, 2] = -height
            result = ik.solve(np.zeros(3), np.array([0, 0, 0, 1.0]), targets, robot.standing_joint_positions)
            if not result.converged(1e-4):
                missed.append((angle, scale))
    return missed


@pytest.mark.parametrize("fraction", FRACTIONS)
@pytest.mark.parametrize("robot_id", ROBOTS)
def test_every_point_of_the_reach_ellipse_is_reachable(robot_id, fraction):
    robot = load_robot(robot_id)
    settings = PlannerSettings.for_robot(robot)
    height = settings.leg_height_min + fraction * (settings.leg_height_max - settings.leg_height_min)
    workspace = LegWorkspace.from_settings(robot, settings)
    assert _ik_misses(robot, workspace.reach_xy, height) == []


@pytest.mark.parametrize("fraction", FRACTIONS)
@pytest.mark.parametrize("robot_id", ROBOTS)
def test_every_point_of_the_swing_reach_ellipse_is_reachable_up_to_its_height(robot_id, fraction):
    robot = load_robot(robot_id)
    settings = PlannerSettings.for_robot(robot)
    workspace = LegWorkspace.from_settings(robot, settings)
    height = settings.leg_height_min + fraction * (workspace.swing_height_max - settings.leg_height_min)
    assert _ik_misses(robot, workspace.swing_reach_xy, height) == []


def test_the_swing_reach_is_out_of_reach_at_the_top_of_the_height_range(robot):
    # why ANYmal C's swing reach stops at swing_reach_height_max: at leg_height_max the IK misses it
    settings = PlannerSettings.for_robot(robot)
    workspace = LegWorkspace.from_settings(robot, settings)
    assert _ik_misses(robot, workspace.swing_reach_xy, settings.leg_height_max)


@pytest.mark.parametrize("fraction", [0.2, 0.5, 0.8, 1.0])
@pytest.mark.parametrize("robot_id", ROBOTS)
def test_every_point_of_a_crouched_legs_shrunk_ellipse_is_reachable(robot_id, fraction):
    robot = load_robot(robot_id)
    dims = robot_dimensions(robot)
    settings = PlannerSettings.for_robot(robot)
    depth = fraction * dims.crouch_depths[-1]
    scale = 1.0 - (1.0 - dims.reach.crouch_reach_scale) * fraction
    workspace = LegWorkspace.from_settings(robot, settings)
    assert _ik_misses(robot, scale * workspace.reach_xy, settings.leg_height_min - depth) == []


def test_a_swing_reach_below_the_standing_reach_is_refused():
    with pytest.raises(PlannerSettingsError, match="swing_reach_forward: expected at least reach_forward"):
        PlannerSettings.for_robot("anymal_c", swing_reach_forward=0.2)


def test_reaches_matches_the_documented_model(robot):
    workspace = LegWorkspace.from_settings(robot, PlannerSettings.for_robot("anymal_c"))
    pose = np.array([1.0, 2.0, 0.5, 0.3])
    feet = np.column_stack([workspace.nominal_feet_xy(pose), np.zeros(4)])
    assert workspace.reaches(pose, feet)
    heading = np.array([np.cos(0.3), np.sin(0.3)])
    ahead = feet.copy()
    ahead[0, :2] += 0.99 * workspace.reach_xy[0] * heading
    assert workspace.reaches(pose, ahead)
    ahead[0, :2] += 0.02 * heading
    assert not workspace.reaches(pose, ahead)
    low = feet.copy()
    low[:, 2] = 0.5 - workspace.height_max - 0.01
    assert not workspace.reaches(pose, low)


def test_closest_polygon_points_match_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(50):
        center = rng.uniform(-1, 1, 2)
        half = rng.uniform(0.05, 0.5, 2)
        yaw = rng.uniform(-np.pi, np.pi)
        rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        corners = center + (np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half) @ rot.T
        points, distances = _closest_polygon_points_to_origin(corners[None])
        grid = np.stack(np.meshgrid(np.linspace(-1, 1, 201), np.linspace(-1, 1, 201)), -1).reshape(-1, 2)
        inside = center + (grid * half) @ rot.T
        brute = np.min(np.linalg.norm(inside, axis=1))
        assert distances[0] <= brute + 1e-9
        assert distances[0] >= brute - 0.01
        assert np.isclose(np.linalg.norm(points[0]), distances[0])


def test_steppable_regions_skip_obstacles_and_add_the_steppable_ground():
    scenario = make_scenario(
        boxes="""
[[terrain.boxes]]
center = [0.5, 0.0, -0.15]
size = [3.0, 1.2, 0.3]

[[terrain.boxes]]
center = [0.5, 1.5, 0.2]
size = [0.2, 0.2, 0.4]
steppable = false
""",
        ground="ground_height = -0.6\nground_steppable = true",
    )
    regions = SteppableRegions.from_terrain(scenario.terrain, 0.03)
    assert list(regions.box_indices) == [0]
    assert regions.ground_height == -0.6
    points, heights, distances = regions.closest_points(np.array([0.5, 3.0]), 0.0, np.array([0.2, 0.1]))
    assert heights[-1] == -0.6 and distances[-1] == 0.0
    assert np.isclose(points[0, 1], 0.6 - 0.03)


def test_leg_can_reach_needs_a_steppable_surface(robot):
    scenario = make_scenario(
        boxes="""
[[terrain.boxes]]
center = [0.0, 0.0, -0.15]
size = [1.4, 1.2, 0.3]
"""
    )
    settings = PlannerSettings.for_robot("anymal_c")
    workspace = LegWorkspace.from_settings(robot, settings)
    regions = SteppableRegions.from_terrain(scenario.terrain, settings.edge_margin)
    height = 0.5
    assert all(workspace.leg_can_reach(np.array([0, 0, height, 0.0]), regions, leg) for leg in range(4))
    far = np.array([2.0, 0, height, 0.0])  # nothing steppable under the front legs
    assert not workspace.leg_can_reach(far, regions, 0)
    assert workspace.foot_frame_height == robot.foot_frame_height > 0
