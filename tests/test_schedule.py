"""The knot schedule of a crawl."""

import numpy as np
import pytest

from planner.polygons import convex_hull_ccw, polygon_margin
from planner.schedule import SWING_FRACTIONS, KnotSchedule, build_schedule, swing_apex_height
from robots.dimensions import robot_dimensions
from robots.model import load_robot
from scenarios.model import Box, Terrain

DIMS = robot_dimensions(load_robot("anymal_c"))


@pytest.fixture(scope="module")
def flat_schedule(flat_crawl, flat_scenario):
    sequence, settings = flat_crawl
    return sequence, build_schedule(sequence, flat_scenario.terrain, settings, DIMS), settings


def test_five_knots_per_step_plus_start_and_goal(flat_schedule):
    sequence, schedule, _ = flat_schedule
    assert schedule.n_knots == 2 + 5 * len(sequence.steps)
    assert schedule.phase[0] == "start" and schedule.phase[-1] == "goal"
    assert schedule.phase[1:6] == ("lift", "swing", "swing", "swing", "touchdown")


def test_times_follow_the_phase_durations(flat_schedule):
    _, schedule, settings = flat_schedule
    assert schedule.times[1] == pytest.approx(settings.shift_duration)
    assert schedule.times[5] - schedule.times[1] == pytest.approx(settings.swing_duration)
    assert schedule.times[-1] - schedule.times[-2] == pytest.approx(settings.final_duration)


def test_exactly_the_stepping_leg_is_in_the_air_during_its_swing(flat_schedule):
    sequence, schedule, _ = flat_schedule
    for k, step in enumerate(sequence.steps):
        swing = slice(2 + 5 * k, 5 + 5 * k)
        assert np.all(~schedule.contact[swing, step.leg])
        assert np.all(schedule.contact[swing].sum(axis=1) == 3)
        assert schedule.contact[1 + 5 * k].all() and schedule.contact[5 + 5 * k].all()


def test_lift_and_touchdown_knots_use_the_triangle_of_the_other_feet(flat_schedule):
    sequence, schedule, settings = flat_schedule
    step = sequence.steps[0]
    others = [leg for leg in range(4) if leg != step.leg]
    hull = convex_hull_ccw(step.footholds_before[others, :2])
    centroid = step.footholds_before[others, :2].mean(axis=0)
    a, b = schedule.support_a[1], schedule.support_b[1]
    used = np.any(a != 0, axis=1)
    assert used.sum() == 3
    assert np.all(a[used] @ centroid <= b[used])
    # a point just inside the triangle but within the margin violates the half-planes
    edge_point = 0.5 * (hull[0] + hull[1])
    inward = centroid - edge_point
    probe = edge_point + inward / np.linalg.norm(inward) * 0.5 * settings.com_margin
    assert polygon_margin(probe, hull) < settings.com_margin
    assert np.any(a[used] @ probe > b[used])


def test_swing_knots_clear_the_terrain(flat_schedule):
    _, schedule, settings = flat_schedule
    swing = np.isfinite(schedule.swing_min_height)
    assert np.all(schedule.swing_min_height[swing] >= settings.swing_clearance - 0.02)


def test_apex_counts_boxes_below_but_not_overhead_bars():
    step = Box((0.5, 0.0, 0.075), (0.2, 1.0, 0.15))
    bar = Box((0.5, 0.0, 0.8), (0.2, 1.0, 0.1), steppable=False)
    terrain = Terrain(-0.6, False, (step, bar))
    apex = swing_apex_height(terrain, np.array([0.2, 0.0, 0.0]), np.array([0.8, 0.0, 0.0]), DIMS)
    assert apex == pytest.approx(0.15)


def test_schedule_checks_shapes():
    with pytest.raises(ValueError):
        KnotSchedule(
            times=np.array([0.0, 1.0]),
            contact=np.ones((2, 4), bool),
            foot_targets=np.zeros((2, 4, 3)),
            swing_min_height=np.zeros((2, 4)),
            swing_box_half=np.zeros((2, 4)),
            base_guess=np.zeros((2, 5)),
            support_a=np.zeros((2, 4, 2)),
            support_b=np.zeros((2, 4)),
            phase=("start", "goal"),
            step_of_knot=np.zeros(2, int),
        )


def test_the_torso_moves_to_its_touchdown_height_during_a_swing(flat_crawl, flat_scenario):
    import dataclasses

    sequence, settings = flat_crawl
    lowered = [
        dataclasses.replace(step, touchdown_height=float(step.torso_pose[2]) - 0.05)
        for step in sequence.steps
    ]
    schedule = build_schedule(
        dataclasses.replace(sequence, steps=tuple(lowered)), flat_scenario.terrain, settings, DIMS
    )
    for k, step in enumerate(lowered):
        knots = np.flatnonzero(schedule.step_of_knot == k)
        z = schedule.base_guess[knots, 2]
        assert z[0] == pytest.approx(step.torso_pose[2])  # lift-off
        assert z[-1] == pytest.approx(step.touchdown_height)  # touchdown
        assert np.all(np.diff(z) <= 1e-12)  # lowered through the swing


def test_the_torso_moves_to_its_touchdown_position_during_a_swing(flat_crawl, flat_scenario):
    import dataclasses

    sequence, settings = flat_crawl
    moved = [
        dataclasses.replace(step, touchdown_xy=step.torso_pose[:2] + np.array([0.08, -0.02]))
        for step in sequence.steps
    ]
    schedule = build_schedule(
        dataclasses.replace(sequence, steps=tuple(moved)), flat_scenario.terrain, settings, DIMS
    )
    for k, step in enumerate(moved):
        knots = np.flatnonzero(schedule.step_of_knot == k)
        xy = schedule.base_guess[knots, :2]
        np.testing.assert_allclose(xy[0], step.torso_pose[:2])  # lift-off
        np.testing.assert_allclose(xy[-1], step.touchdown_xy)  # touchdown
        # the swing knots on the straight line between, at their fractions of the swing
        for fraction, point in zip(SWING_FRACTIONS, xy[1:-1], strict=True):
            np.testing.assert_allclose(
                point, step.torso_pose[:2] + fraction * (step.touchdown_xy - step.torso_pose[:2])
            )
        np.testing.assert_allclose(step.landing_pose[:2], step.touchdown_xy)
