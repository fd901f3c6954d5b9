"""Stance sequencing: a crawl, one leg at a time, every stance reachable and balanced."""

import dataclasses

import numpy as np
import pytest

from planner.centering import center_path
from planner.errors import PlanningError
from planner.polygons import convex_hull_ccw, polygon_margin
from planner.sampler import PosePath, PoseValidity, plan_pose_path
from planner.settings import PlannerSettings
from planner.stances import CRAWL_ORDER, StanceSequencer, Step

from .conftest import make_scenario


@pytest.fixture(scope="module")
def reference_crawl(robot, reference_scenario):
    settings = PlannerSettings()
    validity = PoseValidity(robot, reference_scenario, settings)
    path = plan_pose_path(robot, reference_scenario, settings)
    path = dataclasses.replace(path, poses=center_path(path.poses, validity, settings.path_resolution))
    sequencer = StanceSequencer(robot, validity, settings)
    return sequencer, sequencer.sequence(path), validity


def test_one_leg_moves_per_step_in_crawl_order(reference_crawl):
    _, sequence, _ = reference_crawl
    footholds = sequence.start_footholds
    previous = None
    for step in sequence.steps:
        np.testing.assert_array_equal(step.footholds_before, footholds)
        moved = np.flatnonzero(np.linalg.norm(step.footholds_after - footholds, axis=1) > 0)
        assert list(moved) == [step.leg]
        if previous is not None:  # legs keep the crawl order, skipping legs that need not step
            assert CRAWL_ORDER.index(step.leg) != CRAWL_ORDER.index(previous) or len(sequence.steps) == 1
        previous = step.leg
        footholds = step.footholds_after


def test_every_swing_pose_reaches_its_footholds_with_the_com_over_the_triangle(reference_crawl):
    sequencer, sequence, validity = reference_crawl
    for step in sequence.steps:
        assert validity.workspace.reaches(step.torso_pose, step.footholds_before, slack=1 + 1e-9)
        assert validity.workspace.reaches(step.torso_pose, step.footholds_after, slack=1 + 1e-9)
        others = [leg for leg in range(4) if leg != step.leg]
        hull = convex_hull_ccw(step.footholds_before[others, :2])
        assert polygon_margin(sequencer.com_xy(step.torso_pose), hull) >= sequencer.com_margin - 1e-6


def test_footholds_lie_on_steppable_tops_away_from_edges(reference_crawl, reference_scenario):
    _, sequence, _ = reference_crawl
    margin = PlannerSettings().edge_margin
    boxes = reference_scenario.terrain.boxes
    for step in sequence.steps:
        box = boxes[int(np.flatnonzero([b.contains_xy(step.foothold[:2], margin - 1e-6) for b in boxes])[0])]
        assert box.steppable
        assert step.foothold[2] == pytest.approx(box.top_z + 0.0075)


def test_the_crawl_ends_at_the_goal(reference_crawl, reference_scenario):
    _, sequence, validity = reference_crawl
    goal = reference_scenario.goal.base
    np.testing.assert_allclose(sequence.goal_pose, [goal.x, goal.y, goal.z, goal.yaw])
    assert validity.workspace.reaches(sequence.goal_pose, sequence.final_footholds)


def test_a_gap_wider_than_a_step_fails_in_the_stances_stage(robot):
    # 0.7 m between two platforms; no leg can step that far with a reach window of 2 x 0.26 m. The
    # sampler finds no pose path here, so the crawl is given a straight one.
    gap = """
[[terrain.boxes]]
center = [0.0, 0.0, -0.15]
size = [1.4, 1.2, 0.3]

[[terrain.boxes]]
center = [2.1, 0.0, -0.15]
size = [1.4, 1.2, 0.3]
"""
    scenario = make_scenario(boxes=gap, goal="[2.1, 0, 0.5, 0]")
    settings = PlannerSettings(time_limit=5.0)
    validity = PoseValidity(robot, scenario, settings)
    line = np.linspace(0.0, 1.0, 106)[:, None]
    path = PosePath(np.array([0, 0, 0.5, 0]) + line * np.array([2.1, 0, 0, 0]), "rrtconnect", 0.0, 0)
    with pytest.raises(PlanningError, match="no crawl found") as error:
        StanceSequencer(robot, validity, settings).sequence(path)
    assert error.value.stage == "stances"


def test_step_checks_its_shapes():
    with pytest.raises(ValueError):
        Step(0, np.zeros(3), np.zeros((4, 3)), np.zeros(3), 0)
    with pytest.raises(ValueError):
        Step(5, np.zeros(4), np.zeros((4, 3)), np.zeros(3), 0)
