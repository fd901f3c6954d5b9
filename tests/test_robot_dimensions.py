"""``robots.dimensions``: the reference constants are ANYmal C's; fitted regions are sound and cached."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from robots.dimensions import (
    REFERENCE_LEG_LENGTH_M,
    REFERENCE_MASS_KG,
    REFERENCE_SHANK_LEAN,
    REFERENCE_SHANK_WIDTH_M,
    RULE_VERSION,
    ReachRegion,
    _cache_path,
    fit_reach_region,
    lower_shank_width,
    robot_dimensions,
    shank_lean,
)
from robots.model import load_robot
from robots.reach import LegChains, reach_table


def test_the_reference_constants_are_anymal_cs_to_the_bit():
    robot = load_robot("anymal_c")
    assert robot.leg_length == REFERENCE_LEG_LENGTH_M and robot.mass == REFERENCE_MASS_KG
    assert shank_lean(robot) == REFERENCE_SHANK_LEAN and lower_shank_width(robot) == REFERENCE_SHANK_WIDTH_M
    dims = robot_dimensions(robot)
    assert dims.length_scale == 1.0 and dims.mass_scale == 1.0
    assert dims.reach_source == "description"
    assert (dims.swing_clearance, dims.edge_margin, dims.riser_margin) == (0.08, 0.05, 0.12)


@pytest.mark.parametrize("robot_id", ["anymal_b", "go2"])
def test_a_robot_without_a_stated_region_gets_a_fitted_one_scaled_by_its_size(robot_id):
    robot = load_robot(robot_id)
    dims = robot_dimensions(robot)
    assert dims.reach_source == "fitted"
    assert dims.length_scale == pytest.approx(robot.leg_length / REFERENCE_LEG_LENGTH_M)
    assert dims.mass_scale == pytest.approx(robot.mass / REFERENCE_MASS_KG)
    assert dims.swing_clearance == pytest.approx(0.08 * dims.length_scale)
    reach = dims.reach
    assert reach.leg_height_min < reach.base_height < reach.leg_height_max < robot.leg_length
    assert reach.reach_lateral <= reach.reach_forward <= reach.swing_reach_forward


def test_the_closed_form_legs_are_pinocchios():
    robot = load_robot("go2")
    chains = LegChains.of(robot)
    rng = np.random.default_rng(0)
    q = robot.standing_joint_positions + rng.uniform(-0.3, 0.3, (5, 12))
    for k in range(5):
        configuration = robot.configuration(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), q[k])
        expected = robot.foot_positions(configuration)
        legs = np.array([q[k, list(indices)] for indices in robot.leg_joint_indices])[:, None, :]
        feet, _, _ = chains.forward(legs)
        np.testing.assert_allclose(feet[:, 0, :], expected, atol=1e-12)


def test_the_fit_refits_anymal_c_near_its_hand_measured_region():
    # The rule on ANYmal C's own reach: the hand-measured region (its description) is within its bounds.
    robot = load_robot("anymal_c")
    dims = robot_dimensions(robot)
    fitted = fit_reach_region(reach_table(robot), dims.crouch_depths[-1], 0.03)
    stated = dims.reach
    assert abs(fitted.leg_height_min - stated.leg_height_min) < 0.03
    assert abs(fitted.leg_height_max - stated.leg_height_max) < 0.03
    assert abs(fitted.reach_lateral - stated.reach_lateral) < 0.03
    assert fitted.reach_forward >= stated.reach_forward  # the hand's forward reach kept a larger margin


def test_a_fitted_region_is_cached_by_the_models_hash(tmp_path, monkeypatch):
    monkeypatch.setenv("CAIRN_CACHE_DIR", str(tmp_path))
    robot = load_robot("go2")
    path = _cache_path(robot)
    assert path.parent.parent == tmp_path and robot.model_sha256[:16] in path.name
    robot_dimensions.cache_clear()
    try:
        first = robot_dimensions(robot)
        document = json.loads(path.read_text())
        assert document["key"]["rule"] == RULE_VERSION and ReachRegion(**document["reach"]) == first.reach
        # A cache of another model is not taken: the region is fitted again, the same.
        document["key"]["model_sha256"] = "0" * 64
        document["reach"] = dataclasses.asdict(dataclasses.replace(first.reach, reach_forward=0.21))
        path.write_text(json.dumps(document))
        robot_dimensions.cache_clear()
        assert robot_dimensions(robot).reach == first.reach
    finally:
        robot_dimensions.cache_clear()


def test_a_region_is_refused_when_inconsistent():
    with pytest.raises(ValueError, match="leg_height_min < base_height"):
        ReachRegion(0.3, 0.4, 0.5, 0.2, 0.1, 0.2, 0.38, 0.5, 0.3)
    with pytest.raises(ValueError, match="in \\(0, 2\\]"):
        ReachRegion(0.3, 0.4, 0.35, -0.2, 0.1, 0.2, 0.38, 0.5, 0.3)
