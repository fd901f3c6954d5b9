"""A motion as a reference signal."""

import numpy as np
import pytest

from controller.control.reference import MotionReference
from planner.pipeline import effective_settings, plan

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def reference(robot, flat_scenario):
    motion = plan(flat_scenario, effective_settings(flat_scenario)).motion
    return MotionReference(motion, robot), motion


def test_samples_are_reproduced_at_their_times(reference):
    ref, motion = reference
    for i in (0, 10, len(motion.t) - 1):
        state = ref.at(motion.t[i])
        np.testing.assert_allclose(state.base_position, motion.base_position[i], atol=1e-12)
        np.testing.assert_array_equal(state.contact, motion.contact[i])


def test_velocities_match_finite_differences(reference):
    ref, _ = reference
    t = 5.0
    dt = 1e-4
    numeric = (ref.at(t + dt).base_position - ref.at(t - dt).base_position) / (2 * dt)
    np.testing.assert_allclose(ref.at(t).base_linear_velocity, numeric, atol=0.02)
    assert ref.at(-1.0).time_s == 0.0 and ref.at(1e6).time_s == pytest.approx(ref.duration)


def test_contact_at_is_the_contact_of_the_sample_at_or_before(reference):
    ref, _ = reference
    times = np.concatenate([ref.t, np.random.default_rng(0).uniform(-1.0, ref.duration + 1.0, 500)])
    for t in times:
        np.testing.assert_array_equal(ref.contact_at(t), ref.at(t).contact)
