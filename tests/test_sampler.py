"""Torso-pose sampling with OMPL: exact, valid, deterministic paths, and clear failures."""

import time

import numpy as np
import pytest

from planner.budget import WallClock
from planner.errors import PlanningError
from planner.sampler import Z_SLOPE, PoseValidity, densify_path, plan_pose_path, pose_bounds
from planner.settings import PlannerSettings

from .conftest import PLATFORM, make_scenario


@pytest.fixture(scope="module")
def reference_path(robot, reference_scenario):
    return plan_pose_path(robot, reference_scenario, PlannerSettings.for_robot("anymal_c", seed=0))


def test_path_runs_from_start_to_goal_densely(reference_path, reference_scenario):
    poses = reference_path.poses
    start, goal = reference_scenario.start, reference_scenario.goal.base
    np.testing.assert_allclose(poses[0], [start.x, start.y, start.z, start.yaw])
    np.testing.assert_allclose(poses[-1], [goal.x, goal.y, goal.z, goal.yaw])
    # Spaced at most the resolution apart along the ground; the height follows the terrain, at most
    # Z_SLOPE per metre.
    steps = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    assert steps.max() <= PlannerSettings.for_robot("anymal_c").path_resolution + 1e-9
    assert np.all(np.abs(np.diff(poses[:, 2])) <= Z_SLOPE * np.maximum(steps, 1e-9) + 1e-9)


def test_every_pose_of_the_path_is_valid(robot, reference_scenario, reference_path):
    validity = PoseValidity(robot, reference_scenario, PlannerSettings.for_robot("anymal_c"))
    assert all(validity(pose) for pose in reference_path.poses)


def test_same_seed_same_path_whatever_ran_before(robot, reference_scenario):
    first = plan_pose_path(robot, reference_scenario, PlannerSettings.for_robot("anymal_c", seed=3)).poses
    plan_pose_path(robot, reference_scenario, PlannerSettings.for_robot("anymal_c", seed=4))
    again = plan_pose_path(robot, reference_scenario, PlannerSettings.for_robot("anymal_c", seed=3)).poses
    np.testing.assert_array_equal(first, again)


@pytest.mark.parametrize("planner", ["rrt", "rrtstar", "rrtconnect"])
def test_each_planner_finds_an_exact_path(robot, planner):
    scenario = make_scenario(boxes=PLATFORM, goal="[1.5, 0, 0.5, 0.3]")
    path = plan_pose_path(
        robot, scenario, PlannerSettings.for_robot("anymal_c", planner=planner, time_limit=1.0)
    )
    assert path.planner == planner
    np.testing.assert_allclose(path.poses[-1], [1.5, 0, 0.5, 0.3])


def test_goal_with_nothing_steppable_near_fails_at_once(robot):
    scenario = make_scenario(boxes=PLATFORM, goal="[4.0, 0, 0.5, 0]")
    began = time.perf_counter()
    with pytest.raises(PlanningError, match=r"goal pose .* not valid: leg .* reaches no steppable") as error:
        plan_pose_path(robot, scenario, PlannerSettings.for_robot("anymal_c", time_limit=2.0))
    assert error.value.stage == "pose_path" and error.value.exit_code == 3
    assert time.perf_counter() - began < 2.0


ISLAND = (
    PLATFORM
    + """
[[terrain.boxes]]
center = [4.0, 0.0, -0.15]
size = [1.4, 1.2, 0.3]
"""
)


def test_an_unreachable_island_spends_the_work_budget(robot):
    scenario = make_scenario(boxes=ISLAND, goal="[4.0, 0, 0.5, 0]")
    with pytest.raises(PlanningError, match=r"within the work budget of 500 poses checked") as error:
        plan_pose_path(robot, scenario, PlannerSettings.for_robot("anymal_c", pose_path_checks=500))
    assert not error.value.cut_short


def test_the_wall_clock_cap_cuts_the_search_short_and_says_so(robot):
    scenario = make_scenario(boxes=ISLAND, goal="[4.0, 0, 0.5, 0]")
    spent = WallClock(1e-3, time.monotonic() - 1.0)
    with pytest.raises(PlanningError, match=r"wall-clock cap of 0\.001 s cut the torso-pose search") as error:
        plan_pose_path(robot, scenario, PlannerSettings.for_robot("anymal_c"), spent)
    assert error.value.cut_short


def test_the_same_seed_gives_the_same_path(robot, reference_scenario, reference_path):
    again = plan_pose_path(robot, reference_scenario, PlannerSettings.for_robot("anymal_c"))
    np.testing.assert_array_equal(again.poses, reference_path.poses)
    assert again.validity_checks == reference_path.validity_checks


def test_start_inside_the_reach_of_nothing_is_reported(robot):
    scenario = make_scenario(boxes=PLATFORM, start="[0, 0, 0.9, 0]")
    with pytest.raises(PlanningError, match=r"start pose .* not valid"):
        plan_pose_path(robot, scenario, PlannerSettings.for_robot("anymal_c"))


def test_torso_too_close_to_an_obstacle_is_invalid(robot):
    bar = (
        PLATFORM
        + """
[[terrain.boxes]]
center = [0.0, 0.0, 0.66]
size = [0.3, 1.2, 0.1]
steppable = false
"""
    )
    scenario = make_scenario(boxes=bar)
    validity = PoseValidity(robot, scenario, PlannerSettings.for_robot("anymal_c"))
    assert "torso is" in validity.reason_invalid(np.array([0.0, 0.0, 0.5, 0.0]))
    assert validity(np.array([0.0, 0.0, 0.38, 0.0]))


def test_bounds_cover_start_goal_and_heights(reference_scenario):
    bounds = pose_bounds(reference_scenario, PlannerSettings.for_robot("anymal_c"))
    assert bounds[0, 0] < 0 < 3.3 < bounds[0, 1]
    assert bounds[2, 0] < 0.5 < bounds[2, 1]
    assert bounds[3, 0] < 0 < bounds[3, 1]


def test_densify_path_spacing():
    poses = densify_path(np.array([[0, 0, 0.5, 0], [1, 0, 0.5, 0], [1, 1, 0.5, 1.0]]), 0.1, 0.3)
    assert np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1).max() <= 0.1 + 1e-12
    np.testing.assert_allclose(poses[-1], [1, 1, 0.5, 1.0])
