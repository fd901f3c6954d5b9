"""``scenarios.scaling`` and a suite's ``reference_robot``: one scenario and one suite serve every robot."""

from __future__ import annotations

import numpy as np
import pytest

from robots.dimensions import robot_dimensions
from robots.model import load_robot
from scenarios.errors import ScenarioError
from scenarios.profiles import apply_profile, load_suite, packaged_suite_path, parse_suite
from scenarios.reader import resolve_scenario
from scenarios.scaling import nominal_torso_height, scaled_for_robot

GO2 = robot_dimensions(load_robot("go2"))
ANYMAL = robot_dimensions(load_robot("anymal_c"))
RATIO = GO2.length_scale / ANYMAL.length_scale


def test_scaling_to_its_own_robot_changes_nothing(reference_scenario):
    assert scaled_for_robot(reference_scenario, "anymal_c") is reference_scenario


def test_the_terrain_scales_by_leg_length_and_the_torso_stands_at_the_robots_height(reference_scenario):
    scaled = scaled_for_robot(reference_scenario, "go2")
    assert scaled.robot == "go2" and scaled.name == reference_scenario.name and "go2" in scaled.description
    for box, original in zip(scaled.terrain.boxes, reference_scenario.terrain.boxes, strict=True):
        np.testing.assert_allclose(box.size, np.array(original.size) * RATIO, atol=1e-4)
        np.testing.assert_allclose(box.center, np.array(original.center) * RATIO, atol=1e-4)
        assert box.steppable == original.steppable and box.yaw == original.yaw
    assert scaled.goal.base.x == pytest.approx(reference_scenario.goal.base.x * RATIO, abs=1e-4)
    deviation = reference_scenario.start.z - nominal_torso_height(ANYMAL)  # the start stands on z = 0
    assert scaled.start.z == pytest.approx(nominal_torso_height(GO2) + RATIO * deviation, abs=1e-4)
    assert scaled.goal.yaw_tolerance == reference_scenario.goal.yaw_tolerance
    assert scaled.text is not None  # read back from its own TOML


def test_a_pose_tasks_offsets_scale_and_robot_dimension_overrides_are_dropped():
    from scenarios.primitive_set import load_primitive

    crouch = load_primitive("crouch")
    scaled = scaled_for_robot(crouch, "go2")
    for a, b in zip(scaled.task.keyframes, crouch.task.keyframes, strict=True):
        np.testing.assert_allclose(a.offset[:3], np.array(b.offset[:3]) * RATIO, atol=1e-4)
        assert a.offset[3:] == b.offset[3:] and a.t == b.t
    walk = resolve_scenario("flat")
    overridden = walk.__class__(**{**walk.__dict__, "planner": {"reach_forward": 0.3, "seed": 4}})
    assert dict(scaled_for_robot(overridden, "go2").planner) == {"seed": 4}


def test_an_unknown_robot_is_refused(reference_scenario):
    from robots.errors import RobotModelError

    with pytest.raises(RobotModelError, match="unknown robot 'spot'"):
        scaled_for_robot(reference_scenario, "spot")


def test_a_suite_with_a_reference_robot_scales_forces_payloads_and_offsets(reference_scenario):
    suite = load_suite(packaged_suite_path())
    go2 = scaled_for_robot(reference_scenario, "go2")
    mass = GO2.mass_scale / ANYMAL.mass_scale
    for name in ("push_lateral_strong", "payload", "stone_misplaced_4cm"):
        profile = suite.get(name)
        assert profile.reference_robot == "anymal_c"
        written = apply_profile(reference_scenario, profile, 3, 40.0).disturbances
        applied = apply_profile(go2, profile, 3, 40.0).disturbances
        for a, w in zip(applied, written, strict=True):
            if a.kind == "push":
                np.testing.assert_allclose(a.force, np.array(w.force) * mass)
                assert (a.at, a.duration) == (w.at, w.duration)  # the same velocity change, at the same time
            elif a.kind == "payload":
                assert a.mass == pytest.approx(w.mass * mass)
                np.testing.assert_allclose(a.offset, np.array(w.offset) * RATIO)
            elif a.kind == "box_offset":
                np.testing.assert_allclose(a.offset, np.array(w.offset) * RATIO)


def test_the_reference_robots_own_draws_are_unchanged(reference_scenario):
    text = (packaged_suite_path()).read_text()
    without = parse_suite(text.replace('reference_robot = "anymal_c"', ""), "<no reference>")
    with_reference = load_suite(packaged_suite_path())
    for name in with_reference.names:
        a = apply_profile(reference_scenario, with_reference.get(name), 1, 40.0).disturbances
        b = apply_profile(reference_scenario, without.get(name), 1, 40.0).disturbances
        assert a == b


def test_an_unknown_reference_robot_is_refused():
    text = 'format = "cairn.disturbances/1"\nreference_robot = "spot"\n[[profiles]]\nname = "n"\n'
    with pytest.raises(ScenarioError, match=r"reference_robot.*unknown robot 'spot'"):
        parse_suite(text, "s.toml")
