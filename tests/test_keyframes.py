"""Coarse keyframes rebuilt for the MPC: swings inferred and re-shaped, feet on footholds, joints by IK."""

import numpy as np
import pytest

from controller.control.keyframes import (
    SwingPhase,
    densify,
    infer_swings,
    swing_path,
)
from controller.control.reference import MotionReference
from planner.pipeline import effective_settings, plan
from robots.dimensions import robot_dimensions
from robots.model import load_robot

SWING_CLEARANCE_M = robot_dimensions(load_robot("anymal_c")).swing_clearance


@pytest.fixture(scope="module")
def step_motion(step_up_down_scenario):
    return plan(step_up_down_scenario, effective_settings(step_up_down_scenario)).motion


def _swings(reference, foot):
    contact = reference.contact[:, foot]
    edges = np.flatnonzero(np.diff(contact.astype(int)))
    return reference.t[edges[::2] + 1], reference.t[edges[1::2] + 1]


def test_two_stance_keyframes_on_different_footholds_make_a_swing():
    times = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    contact = np.ones((5, 4), dtype=bool)
    contact[2, 1] = False  # foot 1 in the air at t = 1.0
    feet = np.zeros((5, 4, 3))
    feet[3:, 1, 0] = 0.2  # and 20 cm further on from t = 1.5
    feet[2, 1] = [0.1, 0.0, 0.1]
    feet[4:, 3, 0] = 0.15  # foot 3 stepped between two stance keyframes (no swing keyframe)
    swings = infer_swings(times, contact, feet)
    assert [(s.foot, s.start_s, s.end_s) for s in swings] == [(1, 0.75, 1.25), (3, 1.5, 2.0)]
    np.testing.assert_allclose(swings[0].land, [0.2, 0.0, 0.0])


def test_overlapping_swings_of_two_feet_are_split():
    times = np.array([0.0, 0.5, 1.0])
    contact = np.ones((3, 4), dtype=bool)
    feet = np.zeros((3, 4, 3))
    contact[1, 0] = False  # foot 0 in the air at 0.5 and on its next foothold at 1.0: [0.25, 0.75]
    feet[2:, 0, 0] = 0.1
    feet[2:, 1, 0] = 0.1  # foot 1 stepped between 0.5 and 1.0: [0.5, 1.0]
    swings = infer_swings(times, contact, feet)
    assert [(s.foot, s.start_s, s.end_s) for s in swings] == [(0, 0.25, 0.625), (1, 0.625, 1.0)]


def test_the_swing_path_clears_the_step_it_crosses(step_up_down_scenario):
    terrain = step_up_down_scenario.terrain
    # From the start platform (top 0) onto the 15 cm step whose front face is at x = 0.7.
    swing = SwingPhase(0, 1.0, 1.5, np.array([0.55, 0.2, 0.0]), np.array([0.85, 0.2, 0.15]))
    times = np.linspace(1.0, 1.5, 101)
    path = swing_path(swing, terrain, times, robot_dimensions(load_robot("anymal_c")))
    np.testing.assert_allclose(path[0], swing.lift, atol=1e-12)
    np.testing.assert_allclose(path[-1], swing.land, atol=1e-12)
    over_face = np.abs(path[:, 0] - 0.7) < 0.05
    assert np.all(path[over_face, 2] >= 0.15 + SWING_CLEARANCE_M - 0.02)


def test_densified_keyframes_restore_the_motions_swings(robot, step_up_down_scenario, step_motion):
    dense = MotionReference(step_motion, robot)
    coarse = MotionReference.resampled(step_motion, robot, 0.5)
    rebuilt = densify(coarse, robot, step_up_down_scenario.terrain)
    assert rebuilt.duration == pytest.approx(dense.duration)
    for foot in range(4):
        planned_start, planned_end = _swings(dense, foot)
        start, end = _swings(rebuilt, foot)
        assert len(start) == len(planned_start), foot
        # Each rebuilt swing overlaps the planned one and starts within an interval of it.
        assert np.all(np.abs(start - planned_start) <= 0.5)
        assert np.all((start < planned_end) & (end > planned_start))
    # At most one foot in the air at a time: a crawl.
    assert np.all((~rebuilt.contact).sum(axis=1) <= 1)
    # Stance feet on the planned footholds; the joints put the feet where the rebuilt reference has them.
    for k in range(0, len(rebuilt.t), 25):
        sample = rebuilt.at(float(rebuilt.t[k]))
        q = robot.configuration(sample.base_position, sample.base_quaternion_xyzw, sample.joint_positions)
        np.testing.assert_allclose(robot.foot_positions(q), sample.foot_positions, atol=2e-3)
    # The rebuilt swings clear the step's edges at least as high as the planned apex rule asks.
    top = np.max(rebuilt.foot_positions[..., 2])
    assert top >= 0.15 + SWING_CLEARANCE_M - 1e-6
