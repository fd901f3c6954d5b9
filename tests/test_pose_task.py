"""Pose motions (``kind = "pose"``): four feet fixed, the torso through keyframes (``planner.pose_task``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from library.motion import motion_from_json, motion_to_json
from library.provenance import PlanProvenance
from library.validator import validate_motion
from planner.errors import PlanningError
from planner.pipeline import STAGES, PlanResult, effective_settings, plan
from planner.pose_task import (
    KNOT_SPACING_S,
    PLANNER_NAME,
    build_pose_schedule,
    keyframe_world_poses,
)
from planner.refinement import ROLL_PITCH_LIMIT, build_refinement
from robots.rotations import quaternion_xyzw_to_rpy
from scenarios.model import BasePose
from scenarios.reader import parse_scenario
from scenarios.task import PoseKeyframe
from scenarios.writer import scenario_to_toml
from tests.conftest import scenario_text

CROUCH = """
[task]
kind = "pose"
frame = "relative"

[[task.keyframes]]
t = 1.0
offset = [0.0, 0.0, -0.12, 0.0, 0.0, 0.0]

[[task.keyframes]]
t = 1.5
offset = [0.02, 0.0, -0.12, 0.0, 0.1, 0.0]

[[task.keyframes]]
t = 2.5
offset = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
"""


def pose_scenario(keyframes: str, start: str = "[0.0, 0.0, 0.5, 0.0]", name: str = "pose"):
    text = scenario_text(
        start=start,
        goal=start,
        ground="ground_height = 0.0\nground_steppable = true",
        name=name,
        extra=keyframes,
    )
    return parse_scenario(text, source=f"<{name}>")


def keyframe_table(t: float, offset: list[float]) -> str:
    return f'[task]\nkind = "pose"\nframe = "relative"\n\n[[task.keyframes]]\nt = {t}\noffset = {offset}\n'


@pytest.fixture(scope="module")
def crouch():
    scenario = pose_scenario(CROUCH, name="crouch")
    return scenario, plan(scenario, effective_settings(scenario))


def sample_at(motion, t: float) -> int:
    index = int(np.argmin(np.abs(motion.t - t)))
    assert abs(motion.t[index] - t) < 1e-9, f"no sample at the keyframe time {t}"
    return index


def test_a_crouch_plans_and_passes_the_validator(crouch, robot):
    scenario, result = crouch
    assert isinstance(result, PlanResult)
    assert result.report.valid
    assert validate_motion(result.motion, scenario, robot).valid  # the validator again, independently
    provenance = PlanProvenance.from_dict(result.motion.provenance)
    assert provenance.planner == PLANNER_NAME
    assert provenance.steps == 0 and provenance.stances.expansions == 0
    assert provenance.knots >= 2 + len(scenario.task.keyframes)
    assert provenance.nlp.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert provenance.nlp.variables == 18 * provenance.knots
    assert [attempt.outcome for attempt in provenance.attempts] == ["valid"]
    assert set(provenance.timings_s) == set(STAGES)
    assert provenance.validation.valid and provenance.validation.min_com_margin_m >= 0.02
    assert provenance.scenario_sha256 == scenario.content_sha256
    assert result.sequence.steps == ()


def test_the_torso_passes_every_keyframe_within_a_millimetre_and_a_milliradian(crouch):
    scenario, result = crouch
    motion = result.motion
    targets = keyframe_world_poses(scenario.start, scenario.task.keyframes)
    for keyframe, target in zip(scenario.task.keyframes, targets, strict=True):
        i = sample_at(motion, keyframe.t)
        assert np.linalg.norm(motion.base_position[i] - target[:3]) < 1e-3
        rpy = quaternion_xyzw_to_rpy(motion.base_orientation[i])
        error = np.angle(np.exp(1j * (rpy - target[3:])))
        assert np.max(np.abs(error)) < 1e-3


def test_all_four_feet_never_move_and_stand_at_the_nominal_footholds(crouch, robot):
    scenario, result = crouch
    motion = result.motion
    assert motion.contact.all()
    assert np.max(np.abs(motion.foot_positions - motion.foot_positions[0])) < 1e-5
    nominal = robot.standing_foot_positions_base[:, :2] + [scenario.start.x, scenario.start.y]
    assert np.allclose(motion.foot_positions[0, :, :2], nominal, atol=1e-4)
    assert np.allclose(motion.foot_positions[0, :, 2], robot.foot_frame_height, atol=1e-6)
    assert np.allclose(result.sequence.start_footholds, motion.foot_positions[0], atol=1e-5)


def test_the_motion_returns_to_the_start_and_holds_it_for_the_final_duration(crouch):
    scenario, result = crouch
    motion, settings = result.motion, effective_settings(scenario)
    last = scenario.task.keyframes[-1].t
    assert motion.duration == pytest.approx(last + settings.final_duration)
    hold = motion.t >= last - 1e-9
    assert hold.sum() > 5
    assert np.max(np.abs(motion.base_position[hold] - scenario.start.position)) < 1e-9
    rpy = np.array([quaternion_xyzw_to_rpy(q) for q in motion.base_orientation[hold]])
    assert np.max(np.abs(rpy)) < 1e-9


def test_the_torso_moves_smoothly_between_keyframes(crouch):
    _, result = crouch
    motion = result.motion
    z = motion.base_position[:, 2]
    down = motion.t <= 1.0 + 1e-9
    assert np.all(np.diff(z[down]) <= 1e-9)  # monotone on the way down: no overshoot between knots
    up = (motion.t >= 1.5 - 1e-9) & (motion.t <= 2.5 + 1e-9)
    assert np.all(np.diff(z[up]) >= -1e-9)
    speed = np.abs(np.diff(motion.base_position, axis=0)) / np.diff(motion.t)[:, None]
    assert speed.max() < 0.5  # [m/s]: 12 cm in a second, no jump


def test_the_motion_records_the_tasks_frame(crouch):
    _, result = crouch
    assert result.motion.frame == "relative"
    assert motion_from_json(motion_to_json(result.motion)).frame == "relative"
    world = pose_scenario(CROUCH.replace('frame = "relative"', 'frame = "world"'), name="world")
    assert plan(world, effective_settings(world)).motion.frame == "world"


@pytest.mark.parametrize("axis", [3, 4])
def test_a_keyframe_beyond_the_roll_and_pitch_limit_is_refused(axis):
    offset = [0.0] * 6
    offset[axis] = ROLL_PITCH_LIMIT + 0.05
    scenario = pose_scenario(keyframe_table(1.0, offset))
    with pytest.raises(PlanningError) as raised:
        plan(scenario, effective_settings(scenario))
    assert raised.value.stage == "pose_path"
    assert "roll and pitch limit" in raised.value.reason
    assert ("roll", "pitch")[axis - 3] in raised.value.reason
    assert "keyframe 0 (t = 1 s)" in raised.value.reason


def test_a_keyframe_the_fixed_feet_cannot_hold_is_refused_naming_it():
    scenario = pose_scenario(keyframe_table(1.0, [0.45, 0.0, 0.0, 0.0, 0.0, 0.0]))
    with pytest.raises(PlanningError) as raised:
        plan(scenario, effective_settings(scenario))
    assert raised.value.stage == "stances"
    assert "keyframe 0" in raised.value.reason
    assert "cannot reach" in raised.value.reason or "centre of mass" in raised.value.reason


def test_a_keyframe_into_the_ground_is_refused():
    scenario = pose_scenario(keyframe_table(1.0, [0.0, 0.0, -0.45, 0.0, 0.0, 0.0]))
    with pytest.raises(PlanningError, match="from the terrain"):
        plan(scenario, effective_settings(scenario))


def test_keyframe_offsets_are_in_the_start_heading_frame():
    start = BasePose(1.0, 2.0, 0.5, math.pi / 2)
    poses = keyframe_world_poses(start, [PoseKeyframe(1.0, (0.1, 0.0, -0.1, 0.2, -0.1, 0.3))])
    assert np.allclose(poses[0], [1.0, 2.1, 0.4, 0.2, -0.1, math.pi / 2 + 0.3])


def test_the_pose_schedule_has_knots_at_the_keyframes_and_between_them(robot):
    scenario = pose_scenario(CROUCH)
    settings = effective_settings(scenario)
    start6 = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    footholds = np.array(
        [[0.36, 0.25, 0.0075], [0.36, -0.25, 0.0075], [-0.36, 0.25, 0.0075], [-0.36, -0.25, 0.0075]]
    )
    times = np.array([k.t for k in scenario.task.keyframes])
    poses = keyframe_world_poses(scenario.start, scenario.task.keyframes)
    schedule, targets = build_pose_schedule(start6, footholds, times, poses, settings)
    assert schedule.phase[0] == "start" and schedule.phase[-1] == "goal"
    assert set(schedule.phase[1:-1]) == {"pose"}
    assert schedule.contact.all() and (schedule.step_of_knot == -1).all()
    assert np.max(np.diff(schedule.times)) <= KNOT_SPACING_S + 1e-9
    for t, pose in zip(times, poses, strict=True):
        (k,) = np.flatnonzero(np.isclose(schedule.times, t))
        assert np.array_equal(targets[k], pose)
    assert schedule.times[-1] == pytest.approx(times[-1] + settings.final_duration)
    assert np.all(np.isfinite(targets[schedule.times >= times[-1] - 1e-9]))  # the hold is pinned
    free = ~np.all(np.isfinite(targets), axis=1)
    assert free.any() and np.all(np.isnan(targets[free]))
    # Every knot's support polygon is the four feet's rectangle shrunk by the COM margin: 4 half-planes.
    assert np.all(np.any(schedule.support_a != 0.0, axis=2).sum(axis=1) == 4)
    half_widths = np.sort(np.abs(footholds[0, :2]))  # the rectangle is centred on the origin
    expected = np.repeat(half_widths - settings.com_margin, 2)
    assert np.allclose(np.sort(schedule.support_b, axis=1), expected)


def test_a_last_keyframe_off_the_start_pose_returns_in_the_last_interval():
    scenario = pose_scenario(keyframe_table(0.8, [0.0, 0.0, -0.05, 0.0, 0.0, 0.0]))
    settings = effective_settings(scenario)
    poses = keyframe_world_poses(scenario.start, scenario.task.keyframes)
    footholds = np.array([[0.36, 0.25, 0.0], [0.36, -0.25, 0.0], [-0.36, 0.25, 0.0], [-0.36, -0.25, 0.0]])
    schedule, targets = build_pose_schedule(
        np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0]), footholds, np.array([0.8]), poses, settings
    )
    assert schedule.times[-1] == pytest.approx(0.8 + 0.8 + settings.final_duration)
    (back,) = np.flatnonzero(np.isclose(schedule.times, 1.6))
    assert np.array_equal(targets[back], [0.0, 0.0, 0.5, 0.0, 0.0, 0.0])


def test_base_targets_pin_the_bounds_and_are_checked(robot):
    scenario = pose_scenario(CROUCH)
    settings = effective_settings(scenario)
    footholds = np.array(
        [[0.36, 0.25, 0.0075], [0.36, -0.25, 0.0075], [-0.36, 0.25, 0.0075], [-0.36, -0.25, 0.0075]]
    )
    poses = keyframe_world_poses(scenario.start, scenario.task.keyframes)
    times = np.array([k.t for k in scenario.task.keyframes])
    schedule, targets = build_pose_schedule(
        np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0]), footholds, times, poses, settings
    )
    free = build_refinement(robot, scenario, schedule, settings)
    pinned = build_refinement(robot, scenario, schedule, settings, base_targets=targets)
    n = schedule.n_knots
    lower, upper = pinned.lbx.reshape(n, 18)[:, :6], pinned.ubx.reshape(n, 18)[:, :6]
    fixed = np.isfinite(targets)
    assert np.array_equal(lower[fixed], targets[fixed]) and np.array_equal(upper[fixed], targets[fixed])
    assert np.array_equal(pinned.lbx.reshape(n, 18)[:, :6][~fixed], free.lbx.reshape(n, 18)[:, :6][~fixed])
    assert np.array_equal(pinned.x0.reshape(n, 18)[:, :6][fixed], targets[fixed])
    tilted = targets.copy()
    tilted[1, 3] = ROLL_PITCH_LIMIT + 0.01
    with pytest.raises(PlanningError, match="roll target"):
        build_refinement(robot, scenario, schedule, settings, base_targets=tilted)
    with pytest.raises(PlanningError, match="shape"):
        build_refinement(robot, scenario, schedule, settings, base_targets=targets[:-1])


def test_a_pose_task_scenario_round_trips_through_the_writer():
    scenario = pose_scenario(CROUCH, start="[0.5, -0.2, 0.5, 0.3]", name="round-trip")
    text = scenario_to_toml(scenario)
    again = parse_scenario(text, source="<written>")
    assert again == scenario
    assert again.task.kind == "pose" and again.task.frame == "relative"
    assert again.task.keyframes == scenario.task.keyframes
    assert [k.offset for k in again.task.keyframes][1] == (0.02, 0.0, -0.12, 0.0, 0.1, 0.0)
