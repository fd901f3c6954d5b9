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


def test_at_interpolates_every_field_of_the_sample_interval_bit_for_bit(reference):
    ref, _ = reference
    rng = np.random.default_rng(1)
    times = np.concatenate(
        [[-1.0, 0.0, ref.t[7], ref.duration, ref.duration + 1.0], rng.uniform(0, ref.duration, 200)]
    )
    fields = (
        "base_position",
        "base_linear_velocity",
        "base_angular_velocity",
        "joint_positions",
        "joint_velocities",
        "foot_positions",
        "foot_velocities",
    )
    for time_s in times:
        state = ref.at(float(time_s))
        clamped = float(np.clip(time_s, ref.t[0], ref.t[-1]))
        i = int(np.clip(np.searchsorted(ref.t, clamped, side="right") - 1, 0, len(ref.t) - 2))
        alpha = (clamped - ref.t[i]) / (ref.t[i + 1] - ref.t[i])
        assert state.time_s == clamped
        for name in fields:
            values = getattr(ref, name)
            expected = (1 - alpha) * values[i] + alpha * values[i + 1]
            np.testing.assert_array_equal(getattr(state, name), expected, err_msg=name)
        np.testing.assert_array_equal(state.contact, ref.contact[i + 1 if alpha >= 1.0 else i])
    first, second = ref.at(1.0), ref.at(1.0)
    first.foot_velocities[0, 0] += 1.0  # each call's arrays are its own
    assert second.foot_velocities[0, 0] != first.foot_velocities[0, 0]
    assert first.base_position.tolist() == second.base_position.tolist()
