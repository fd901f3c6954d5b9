"""The trajectory composer: alignment onto the previous motion, the terrain check, the junction costs and
the strategies, refusals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controller.compose.alignment import PlanarTransform, align_motion, torso_pose
from controller.compose.composer import CompositionRefusedError, Stance, compose
from controller.compose.pieces import hold
from scenarios.composition import Composition, CompositionStep

from .conftest import make_scenario

FLAT = "ground_height = 0.0\nground_steppable = true"


@pytest.fixture(scope="module")
def flat():
    return make_scenario(ground=FLAT)


@pytest.fixture(scope="module")
def walk(robot):
    """A relative motion planned by the planner: 0.5 m forward on flat ground."""
    from planner.pipeline import effective_settings, plan

    scenario = make_scenario(ground=FLAT, goal="[0.5, 0, 0.5, 0]")
    motion = plan(scenario, effective_settings(scenario), name="walk", robot=robot).motion
    return dataclasses.replace(motion, frame="relative")


@pytest.fixture(scope="module")
def step(walk):
    """A relative motion: standing 1 s in the walk's first stance."""
    return dataclasses.replace(hold(walk, 0, 1.0, name="stand"), frame="relative")


def _composition(*steps: CompositionStep) -> Composition:
    return Composition("test", "flat", steps)


def test_two_motions_joined_without_a_gap_take_none(robot, step, walk, flat):
    moved = align_motion(walk, PlanarTransform(0.4, 0.1, 0.0, 0.5))  # planned elsewhere: aligned back
    composed = compose(
        _composition(CompositionStep("a"), CompositionStep("b", transition="auto")),
        [step, moved],
        flat,
        robot,
    )
    assert [j.strategy for j in composed.junctions] == ["none", "none"]
    second = composed.junctions[1]
    assert second.torso_gap_m < 1e-9 and second.foot_gap_m < 1e-9
    assert second.cost.cost == pytest.approx(second.baseline.cost, rel=1e-6)
    assert [c.strategy for c in second.candidates] == ["none"]  # auto stops at the first that passes
    # The second motion starts where the first ended, and the composed motion ends where it predicts.
    start = composed.parts[1].start_s
    index = int(np.searchsorted(composed.motion.t, start))
    np.testing.assert_allclose(composed.motion.base_position[index], step.base_position[-1], atol=1e-12)
    assert composed.motion.duration == pytest.approx(step.duration + walk.duration + (walk.t[1] - walk.t[0]))
    np.testing.assert_allclose(composed.goal.position, walk.base_position[-1], atol=1e-12)


def test_a_stance_mismatch_costs_more_than_a_continuous_junction(robot, step, walk, flat):
    """The walk ends off its first stance: standing after it in that stance is a junction of the feet."""
    composed_or_error = None
    try:
        composed_or_error = compose(
            _composition(CompositionStep("walk"), CompositionStep("stand", transition="none")),
            [walk, step],
            flat,
            robot,
        )
    except CompositionRefusedError as error:
        composed_or_error = error
    gap = np.max(np.linalg.norm(walk.foot_positions[-1] - walk.foot_positions[0] - [0.5, 0, 0], axis=1))
    if gap > 0.05:  # the planner ended the walk in another stance: none must be refused
        assert isinstance(composed_or_error, CompositionRefusedError), gap
        assert "junction 1 into motions[1] (stand)" in str(composed_or_error)


def test_a_time_transition_holds_the_last_state(robot, step, flat):
    composed = compose(
        _composition(CompositionStep("a"), CompositionStep("b", transition="time", transition_time=0.6)),
        [step, step],
        flat,
        robot,
    )
    assert [p.kind for p in composed.parts] == ["motion", "hold", "motion"]
    hold = composed.parts[1]
    assert hold.end_s - hold.start_s == pytest.approx(0.6)
    inside = (composed.motion.t >= hold.start_s) & (composed.motion.t <= hold.end_s)
    assert np.allclose(composed.motion.base_position[inside], step.base_position[-1], atol=1e-12)
    assert composed.junctions[1].strategy == "time"


def test_a_ten_centimetre_jump_costs_more_than_the_threshold_and_is_refused_without_a_planner(
    robot, step, flat
):
    elsewhere = dataclasses.replace(align_motion(step, PlanarTransform(0.10, 0.0, 0.0, 0.0)), frame="world")
    with pytest.raises(CompositionRefusedError) as refused:
        compose(
            _composition(CompositionStep("a"), CompositionStep("b", transition="none", align="world")),
            [step, elsewhere],
            flat,
            robot,
        )
    message = str(refused.value)
    assert "junction 1 into motions[1] (b)" in message
    assert "0.100 m" in message and "threshold" in message and "none: cost" in message


def test_a_world_motion_cannot_be_aligned(robot, step, flat):
    world = dataclasses.replace(step, frame="world")
    with pytest.raises(CompositionRefusedError, match=r"motions\[1\] \(b\) was planned in the world frame"):
        compose(_composition(CompositionStep("a"), CompositionStep("b")), [step, world], flat, robot)


def test_a_composition_whose_footholds_miss_the_terrain_is_refused(robot, step):
    # A 1.2 m platform over a pit: the third motion, placed 0.9 m on, would stand over the pit.
    platform = make_scenario(boxes="[[terrain.boxes]]\ncenter = [0.0, 0.0, -0.15]\nsize = [1.2, 1.2, 0.3]\n")
    shifted = dataclasses.replace(align_motion(step, PlanarTransform(0.9, 0.0, 0.0, 0.0)), frame="world")
    with pytest.raises(CompositionRefusedError, match=r"motions\[1\] \(far\), placed where it would run"):
        compose(
            _composition(CompositionStep("a"), CompositionStep("far", align="world")),
            [step, shifted],
            platform,
            robot,
        )


def test_the_first_motion_is_aligned_onto_where_the_robot_stands(robot, step, flat):
    here = Stance.of(align_motion(step, PlanarTransform(1.0, 2.0, 0.0, 1.2)), 0, robot)
    composed = compose(_composition(CompositionStep("a")), [step], flat, robot, initial=here)
    first = torso_pose(composed.motion, 0)
    assert first.distance_to(here.torso)[0] < 1e-9 and first.distance_to(here.torso)[1] < 1e-9
    assert composed.junctions[0].strategy == "none"


def test_auto_tries_every_strategy_before_refusing(robot, step, flat):
    elsewhere = dataclasses.replace(align_motion(step, PlanarTransform(0.10, 0.0, 0.0, 0.0)), frame="world")
    with pytest.raises(CompositionRefusedError) as refused:
        compose(
            _composition(CompositionStep("a"), CompositionStep("b", transition="auto", align="world")),
            [step, elsewhere],
            flat,
            robot,
        )
    message = str(refused.value)
    assert "none: cost" in message and "time: cost" in message
    assert "reposition: no planner to plan a repositioning gait" in message
