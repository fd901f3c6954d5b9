"""The simulated state estimator: latency returns old states, noise is seeded and of the given size."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controller.sim.sensing import Sensor
from controller.state import RobotState
from scenarios.disturbances import Latency, Push, SensorNoise


def _state(time_s: float) -> RobotState:
    q = np.zeros(19)
    q[6] = 1.0
    q[0] = time_s  # the state tells its time
    return RobotState(time=time_s, q=q, v=np.full(18, time_s))


def _feed(sensor: Sensor, until_s: float, dt: float = 0.0025) -> None:
    sensor.reset(_state(0.0))
    for k in range(1, round(until_s / dt) + 1):
        sensor.record(_state(k * dt))


def test_without_disturbances_the_measurement_is_the_true_state():
    sensor = Sensor((Push(at=1.0, duration=0.1, force=(1.0, 0.0, 0.0)),))
    _feed(sensor, 0.1)
    state = sensor.measure()
    assert state.time == pytest.approx(0.1) and state.q[0] == pytest.approx(0.1)


@pytest.mark.parametrize("delay", [0.01, 0.02, 0.03])
def test_latency_returns_the_state_delay_seconds_old(delay):
    sensor = Sensor((Latency(delay=delay),))
    _feed(sensor, 0.2)
    state = sensor.measure()
    assert state.time == pytest.approx(0.2 - delay)
    assert state.q[0] == pytest.approx(0.2 - delay)


def test_latencies_add_and_early_measurements_hold_the_first_state():
    sensor = Sensor((Latency(delay=0.01), Latency(delay=0.02)))
    _feed(sensor, 0.01)
    assert sensor.measure().time == 0.0
    _feed(sensor, 0.1)
    assert sensor.measure().time == pytest.approx(0.07)


def test_noise_has_the_given_standard_deviations_and_repeats_with_its_seed():
    noise = SensorNoise(base_position_std=0.01, joint_velocity_std=0.2, seed=3)
    samples = []
    for _ in range(2):
        sensor = Sensor((noise,))
        sensor.reset(_state(0.0))
        samples.append(
            np.array([np.concatenate([sensor.measure().q, sensor.measure().v]) for _ in range(4000)])
        )
    np.testing.assert_array_equal(samples[0], samples[1])
    q, v = samples[0][:, :19], samples[0][:, 19:]
    assert np.std(q[:, 0:3], axis=0) == pytest.approx([0.01] * 3, rel=0.05)
    assert np.std(v[:, 6:], axis=0) == pytest.approx([0.2] * 12, rel=0.05)
    np.testing.assert_array_equal(q[:, 7:], 0.0)  # no joint position noise asked for
    np.testing.assert_allclose(np.linalg.norm(q[:, 3:7], axis=1), 1.0)
    other = Sensor((SensorNoise(base_position_std=0.01, seed=4),))
    other.reset(_state(0.0))
    assert not np.array_equal(other.measure().q, samples[0][0, :19])


def test_measuring_before_a_reset_is_an_error():
    with pytest.raises(ValueError, match="reset"):
        Sensor(()).measure()


def test_the_contact_estimate_is_as_late_as_the_state_and_not_noisy():
    sensor = Sensor((Latency(delay=0.01), SensorNoise(base_position_std=0.01, seed=3)))
    q = np.zeros(19)
    q[6] = 1.0
    sensor.reset(RobotState(time=0.0, q=q, v=np.zeros(18), foot_contact=[True] * 4))
    for k in range(1, 9):
        contact = [True, True, True, k == 4]  # the fourth foot is down only at 10 ms
        sensor.record(RobotState(time=k * 0.0025, q=q, v=np.zeros(18), foot_contact=contact))
    state = sensor.measure()
    assert state.time == pytest.approx(0.01)
    assert state.foot_contact.tolist() == [True, True, True, True]  # the 10 ms state's, not the newest
    assert state.q[0] != 0.0  # noisy position, exact contacts


def test_the_noise_is_six_draws_of_the_seeded_generator_in_the_documented_order():
    noise = SensorNoise(
        base_position_std=0.01,
        base_orientation_std=0.02,
        base_linear_velocity_std=0.03,
        base_angular_velocity_std=0.04,
        joint_position_std=0.005,
        joint_velocity_std=0.2,
        seed=7,
    )
    sensor = Sensor((noise,))
    sensor.reset(_state(0.0))
    rng = np.random.default_rng(7)
    for _ in range(3):
        measured = sensor.measure()
        position, orientation, linear, angular = (rng.normal(0.0, s, 3) for s in (0.01, 0.02, 0.03, 0.04))
        joints, joint_velocities = rng.normal(0.0, 0.005, 12), rng.normal(0.0, 0.2, 12)
        np.testing.assert_array_equal(measured.q[0:3], _state(0.0).q[0:3] + position)
        np.testing.assert_array_equal(measured.q[7:], _state(0.0).q[7:] + joints)
        np.testing.assert_array_equal(measured.v[6:], _state(0.0).v[6:] + joint_velocities)
        # The true torso is not turned: the world-frame velocity noise is the base-frame one.
        np.testing.assert_allclose(measured.v[0:3], _state(0.0).v[0:3] + linear, rtol=0, atol=1e-15)
        np.testing.assert_allclose(measured.v[3:6], _state(0.0).v[3:6] + angular, rtol=0, atol=1e-15)
        turn = pin.Quaternion(pin.exp3(orientation)).coeffs()
        np.testing.assert_allclose(np.abs(measured.q[3:7] @ turn), 1.0, atol=1e-12)
