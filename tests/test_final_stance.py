"""``final_stance``: a travel plan ends in the nominal stance under the goal, or where the crawl left it."""

import json

import numpy as np
import pytest

from library.motion import motion_to_dict
from library.validator import validate_motion
from planner.errors import PlannerSettingsError
from planner.pipeline import effective_settings, plan
from planner.settings import PlannerSettings
from scenarios.reader import parse_scenario

from .conftest import SCENARIOS

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def short_flat():
    """The packaged flat scenario with its goal 0.5 m ahead."""
    text = (SCENARIOS / "flat.toml").read_text()
    shortened = text.replace("base = [2.0, 0.0, 0.5, 0.0]", "base = [0.5, 0.0, 0.5, 0.0]")
    assert shortened != text
    return parse_scenario(shortened, source="flat-0.5m")


@pytest.fixture(scope="module")
def plans(short_flat, robot):
    """The short flat plan without the setting, with ``free`` and with ``nominal``."""
    absent = plan(short_flat, effective_settings(short_flat), robot=robot)
    free = plan(short_flat, effective_settings(short_flat, {"final_stance": "free"}), robot=robot)
    nominal = plan(short_flat, effective_settings(short_flat, {"final_stance": "nominal"}), robot=robot)
    return absent, free, nominal


def _off_nominal(robot, motion, index: int) -> np.ndarray:
    """Per foot, the horizontal distance of a sample's foot from its nominal position under the torso [m]."""
    x, y, z, w = motion.base_orientation[index]
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    rotation = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    nominal = motion.base_position[index, :2] + robot.standing_foot_positions_base[:, :2] @ rotation.T
    return np.linalg.norm(motion.foot_positions[index, :, :2] - nominal, axis=1)


def _bytes(motion) -> bytes:
    document = motion_to_dict(motion)
    for key in ("timings_s", "planning_time_s"):
        document["provenance"].pop(key)
    return json.dumps(document, sort_keys=True).encode()


def test_nominal_ends_with_every_foot_at_its_nominal_foothold_under_the_goal(plans, short_flat, robot):
    _, _, nominal = plans
    motion = nominal.motion
    assert validate_motion(motion, short_flat, robot).valid
    assert _off_nominal(robot, motion, -1).max() <= 0.01
    assert _off_nominal(robot, motion, 0).max() <= 0.01  # the same stance it started in
    np.testing.assert_allclose(motion.foot_positions[-1, :, 2], 0.0075, atol=1e-6)
    assert motion.contact[-1].all()
    np.testing.assert_allclose(motion.base_position[-1, :2], [0.5, 0.0], atol=1e-6)


def test_nominal_squares_up_one_foot_at_a_time_after_the_crawl(plans):
    _, free, nominal = plans
    crawl = free.sequence.steps
    steps = nominal.sequence.steps
    assert len(crawl) < len(steps) <= len(crawl) + 4
    for before, after in zip(crawl, steps[: len(crawl)], strict=True):  # the same crawl first
        assert before.leg == after.leg
        np.testing.assert_array_equal(before.foothold, after.foothold)
    square_up = steps[len(crawl) :]
    assert len({step.leg for step in square_up}) == len(square_up)  # each foot at most once
    assert nominal.motion.contact.sum(axis=1).min() == 3  # one swing at a time


def test_free_is_todays_plan_and_does_not_end_nominal_here(plans, robot):
    absent, free, _ = plans
    assert _bytes(free.motion) == _bytes(absent.motion)
    assert absent.motion.provenance["settings"]["final_stance"] == "free"
    assert _off_nominal(robot, absent.motion, -1).max() > 0.05  # the crawl's goal stance is on its grid


def test_final_stance_takes_only_free_or_nominal():
    assert PlannerSettings.for_robot("anymal_c").final_stance == "free"
    with pytest.raises(
        PlannerSettingsError, match="final_stance: expected one of free, nominal, got 'square'"
    ):
        PlannerSettings.for_robot("anymal_c").replace({"final_stance": "square"})
    with pytest.raises(PlannerSettingsError, match="final_stance: expected a string"):
        PlannerSettings.for_robot("anymal_c").replace({"final_stance": 1})
