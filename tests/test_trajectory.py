"""Densifying refined knots into a motion."""

import time

import numpy as np
import pytest

from library.motion import MAX_MOTION_SAMPLES
from planner.errors import PlanningError
from planner.trajectory import REACH_REPAIR_M, _reach_by_moving_the_torso, sample_times
from robots.inverse_kinematics import LegIK
from robots.joint_ranges import planning_joint_limits
from robots.model import load_robot


def _by_matrix(knot_times: np.ndarray, dt: float) -> np.ndarray:
    """The grid as it was computed before bisection: each grid point's distance to every knot."""
    grid = np.arange(0.0, float(knot_times[-1]), dt)
    keep = np.min(np.abs(grid[:, None] - knot_times[None, :]), axis=1) > 0.2 * dt
    return np.unique(np.concatenate([grid[keep], knot_times]))


def test_sample_times_contain_every_knot_and_no_gap_over_1_2_dt():
    knots = np.array([0.0, 0.6, 0.75, 0.9, 1.05, 1.2, 1.81, 2.6])
    t = sample_times(knots, 0.04)
    assert set(knots) <= set(t)
    assert t[0] == 0.0 and t[-1] == knots[-1]
    gaps = np.diff(t)
    assert np.all(gaps > 0) and gaps.max() <= 1.2 * 0.04 + 1e-12


@pytest.mark.parametrize("seed", range(20))
def test_sample_times_are_those_of_the_full_distance_matrix(seed):
    rng = np.random.default_rng(seed)
    knots = np.concatenate([[0.0], np.cumsum(rng.uniform(0.001, 0.7, rng.integers(1, 200)))])
    dt = float(rng.choice([0.005, 0.01, 0.04, 0.05]))
    assert np.array_equal(sample_times(knots, dt), _by_matrix(knots, dt))


def test_a_single_knot_gives_a_single_sample():
    assert sample_times(np.array([0.0]), 0.04).tolist() == [0.0]


def test_the_number_of_samples_is_bounded_before_anything_is_allocated():
    knots = np.array([0.0, 1.0, 44.0])
    began = time.perf_counter()
    with pytest.raises(
        PlanningError, match=r"would have about 44000000003 samples, more than 200000"
    ) as error:
        sample_times(knots, 1e-9)
    assert time.perf_counter() - began < 1.0
    assert error.value.stage == "refinement" and error.value.exit_code == 3
    assert "raise sample_dt" in str(error.value)


def test_the_sample_limit_is_the_motion_formats():
    knots = np.array([0.0, 10.0])
    assert len(sample_times(knots, 0.1, max_samples=102)) == 101
    with pytest.raises(PlanningError, match="more than 101"):
        sample_times(knots, 0.1, max_samples=101)
    longest = (MAX_MOTION_SAMPLES - 10) * 0.05  # the estimate counts the grid and the knots
    assert len(sample_times(np.array([0.0, longest]), 0.05)) <= MAX_MOTION_SAMPLES
    with pytest.raises(PlanningError, match=f"more than {MAX_MOTION_SAMPLES}"):
        sample_times(np.array([0.0, longest]), 0.005)


def _furthest_forward_reach(robot, ik, feet, quaternion, leg):
    low, high = 0.0, robot.leg_length
    for _ in range(40):
        middle = 0.5 * (low + high)
        targets = feet.copy()
        targets[leg, 0] += middle
        solved = ik.solve(np.zeros(3), quaternion, targets, robot.standing_joint_positions)
        low, high = (middle, high) if solved.converged(1e-5) else (low, middle)
    return low


@pytest.mark.parametrize("robot_id", ["anymal_c", "go2"])
def test_a_foot_just_out_of_reach_is_reached_by_moving_the_torso_a_little(robot_id):
    robot = load_robot(robot_id)
    ik = LegIK(robot, planning_joint_limits(robot))
    level = np.array([0.0, 0.0, 0.0, 1.0])
    feet = robot.standing_foot_positions_base.copy()  # base at the origin, level
    furthest = _furthest_forward_reach(robot, ik, feet, level, leg=0)
    for over, reached in ((0.002, True), (0.02, False)):
        targets = feet.copy()
        targets[0, 0] += furthest + over  # the left front foot a little beyond its reach, the others easy
        solved = ik.solve(np.zeros(3), level, targets, robot.standing_joint_positions, tolerance=1e-9)
        assert not solved.converged(1e-5)
        solved, shift = _reach_by_moving_the_torso(ik, robot, np.zeros(3), level, targets, solved)
        assert solved.converged(1e-5) is reached
        if reached:
            assert 0.0 < np.linalg.norm(shift) <= REACH_REPAIR_M
            q = robot.configuration(shift, level, solved.joint_positions)
            assert robot.foot_positions(q) == pytest.approx(targets, abs=1e-5)
        else:
            assert not shift.any()  # beyond the repair: the sample is an error, the torso where it was
