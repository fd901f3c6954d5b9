"""Centring the pose path over the steppable surfaces."""

import time

import numpy as np
import pytest

from planner.budget import WallClock
from planner.centering import center_path, lateral_corrections
from planner.errors import PlanningError
from planner.sampler import PoseValidity
from planner.settings import PlannerSettings


def test_a_path_off_centre_between_the_stone_rows_is_moved_back(robot, reference_scenario):
    validity = PoseValidity(robot, reference_scenario, PlannerSettings.for_robot("anymal_c"))
    pose = np.array([1.6, 0.06, 0.5, 0.0])  # 6 cm left of the middle of the two rows of stones
    shift, turn = lateral_corrections(pose, validity)
    # The left feet stand on their stones already; the right feet are inside their stones' inner edge
    # (stones from |y| = 0.2 m, usable from 0.2 m + the edge margin): the mean moves right by half that.
    feet_y = robot.standing_foot_positions_base[:, 1]
    right_gap = -(0.2 + PlannerSettings.for_robot("anymal_c").edge_margin) - (0.06 + feet_y[1])
    assert shift == pytest.approx(right_gap / 2, abs=1e-6) and abs(turn) < 0.05
    line = np.linspace(0.0, 1.0, 166)[:, None]
    poses = np.array([0.0, 0.0, 0.5, 0.0]) + line * np.array([3.3, 0.0, 0.0, 0.0])
    poses[1:-1, 1] += 0.06 * np.sin(np.pi * line[1:-1, 0])
    centred = center_path(poses, validity, 0.02)
    middle = np.abs(centred[:, 0] - 1.6) < 0.5
    assert np.abs(centred[middle, 1]).max() < np.abs(poses[np.abs(poses[:, 0] - 1.6) < 0.5, 1]).max()
    np.testing.assert_allclose(centred[0], poses[0])
    np.testing.assert_allclose(centred[-1], poses[-1])
    assert all(validity(p) for p in centred)


def test_a_spent_wall_clock_cuts_the_centring_short_and_says_so(robot, reference_scenario):
    validity = PoseValidity(robot, reference_scenario, PlannerSettings.for_robot("anymal_c"))
    poses = np.array([0.0, 0.0, 0.5, 0.0]) + np.linspace(0.0, 1.0, 50)[:, None] * [3.3, 0.0, 0.0, 0.0]
    with pytest.raises(PlanningError, match="wall-clock cap") as error:
        center_path(poses, validity, 0.02, WallClock(1e-6, time.monotonic() - 1.0))
    assert error.value.cut_short and error.value.stage == "pose_path"
