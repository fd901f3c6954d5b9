"""The external-wrench observer: exact on consistent dynamics, filtered, clipped, and seen in MuJoCo."""

import dataclasses
import warnings

import numpy as np
import pytest

from controller.control.contact_model import GRAVITY_WORLD
from controller.control.external_wrench import ExternalWrench, ObserverSettings, WrenchObserver, _solve
from controller.control.inverse_dynamics import WholeBodyController
from controller.control.kinodynamics import LegKinematics, body_model, states_from_pinocchio, step
from controller.control.targets import Targets
from controller.control.wbc_terms import compute_kinematics
from controller.errors import ControllerInputError
from robots.rotations import rpy_to_quaternion_xyzw


def _leg_columns(robot):
    return 6 + np.array([np.asarray(ix) for ix in robot.leg_joint_indices])


def _state(robot, rng):
    joints = robot.standing_joint_positions + rng.uniform(-0.1, 0.1, 12)
    q = robot.configuration(
        np.array([0.1, -0.05, 0.5]), rpy_to_quaternion_xyzw(rng.uniform(-0.1, 0.1, 3)), joints
    )
    return q, rng.normal(scale=0.2, size=18)


def _consistent_torques(kin, acceleration, forces, wrench, stance):
    """Torques for which ``M a + h = S' tau + J_c' f + J_base' w`` holds on the joint rows.

    The base rows hold too when ``wrench`` is chosen as what the contact forces leave unexplained there.
    """
    generalized = kin.mass_matrix @ acceleration + kin.nonlinear
    contact = kin.contact_jacobian.T @ (forces * stance[:, None]).ravel()
    return (generalized - contact - wrench.generalized(kin.base_jacobian))[6:]


@pytest.mark.parametrize("stance", [[True] * 4, [True, False, True, True]])
def test_a_sample_recovers_the_wrench_of_consistent_dynamics(robot, stance):
    rng = np.random.default_rng(3)
    stance = np.array(stance)
    data = robot.create_data()
    q, v = _state(robot, rng)
    kin = compute_kinematics(robot, data, q, v)
    acceleration = rng.normal(scale=0.5, size=18)
    forces = rng.normal(scale=60.0, size=(4, 3)) + np.array([0.0, 0.0, 120.0])
    # The wrench the base rows need for these forces and accelerations (any wrench would need other
    # forces; the observer must find exactly this one).
    generalized = kin.mass_matrix @ acceleration + kin.nonlinear
    base = generalized[:6] - kin.contact_jacobian[:, :6].T @ (forces * stance[:, None]).ravel()
    w = np.linalg.solve(kin.base_jacobian[:, :6].T, base)
    wrench = ExternalWrench(w[:3], w[3:])
    torques = _consistent_torques(kin, acceleration, forces, wrench, stance)
    dt = 0.0025
    observer = WrenchObserver(robot.mass, _leg_columns(robot))
    sample = observer.sample(
        dt,
        v,
        v - dt * acceleration,
        torques,
        kin.mass_matrix,
        kin.nonlinear,
        kin.contact_jacobian,
        kin.base_jacobian,
        stance,
    )
    np.testing.assert_allclose(sample, w, atol=1e-6)


def test_update_filters_toward_a_steady_wrench_and_clips_it(robot):
    rng = np.random.default_rng(5)
    data = robot.create_data()
    q, v = _state(robot, rng)
    v = np.zeros(18)
    kin = compute_kinematics(robot, data, q, v)
    stance = np.ones(4, dtype=bool)
    # A standing robot whose feet carry its weight and 60 N more: the base rows need a wrench.
    forces = np.tile([0.0, 0.0, (robot.mass * 9.81 + 60.0) / 4], (4, 1))
    generalized = kin.nonlinear
    base = generalized[:6] - kin.contact_jacobian[:, :6].T @ forces.ravel()
    needed = np.linalg.solve(kin.base_jacobian[:, :6].T, base)
    true = ExternalWrench(needed[:3], needed[3:])
    torques = _consistent_torques(kin, np.zeros(18), forces, true, stance)
    settings = ObserverSettings(time_constant_s=0.1)
    observer = WrenchObserver(robot.mass, _leg_columns(robot), settings)
    dt = 0.0025
    args = (kin.mass_matrix, kin.nonlinear, kin.contact_jacobian, kin.base_jacobian, stance)
    for k in range(400):  # 1 s: ten time constants
        observer.record_torques(k * dt, torques)
        estimate = observer.update(k * dt, v, *args)
    np.testing.assert_allclose(estimate.force_world, true.force_world, rtol=1e-3, atol=1e-3)
    np.testing.assert_allclose(estimate.torque_world, true.torque_world, rtol=1e-3, atol=1e-3)
    # After one time constant it has about 63 % of a new wrench (first-order filter).
    observer.reset()
    for k in range(41):
        observer.record_torques(k * dt, torques)
        estimate = observer.update(k * dt, v, *args)
    ratio = estimate.force_world[2] / true.force_world[2]
    assert 0.55 < ratio < 0.7
    # A limit of 0.05 body weights holds the estimate there.
    tight = WrenchObserver(robot.mass, _leg_columns(robot), ObserverSettings(estimate_limit_force=0.05))
    for k in range(400):
        tight.record_torques(k * dt, torques)
        estimate = tight.update(k * dt, v, *args)
    assert np.linalg.norm(estimate.force_world) <= 0.05 * robot.mass * 9.81 + 1e-9


def test_a_repeated_or_first_measurement_changes_nothing(robot):
    observer = WrenchObserver(robot.mass, _leg_columns(robot))
    kin = compute_kinematics(robot, robot.create_data(), *_state(robot, np.random.default_rng(0)))
    args = (kin.mass_matrix, kin.nonlinear, kin.contact_jacobian, kin.base_jacobian, np.ones(4, bool))
    np.testing.assert_array_equal(observer.update(0.0, np.zeros(18), *args).force_world, 0.0)
    # No torques recorded before the last measurement: nothing to compare with.
    np.testing.assert_array_equal(observer.update(0.0025, np.ones(18), *args).force_world, 0.0)
    assert observer.samples == 0


def test_bad_settings_and_inputs_are_refused(robot):
    with pytest.raises(ControllerInputError, match="time_constant_s"):
        ObserverSettings(time_constant_s=0.0)
    with pytest.raises(ControllerInputError, match="mass"):
        WrenchObserver(-1.0, _leg_columns(robot))
    with pytest.raises(ControllerInputError, match=r"\(4, 3\)"):
        WrenchObserver(robot.mass, np.zeros((3, 3)))
    with pytest.raises(ControllerInputError, match=r"\(12,\)"):
        WrenchObserver(robot.mass, _leg_columns(robot)).record_torques(0.0, np.zeros(11))
    with pytest.raises(ValueError, match="force_world"):
        ExternalWrench(np.array([np.nan, 0, 0]), np.zeros(3))


def test_torque_about_another_point_moves_the_moment():
    wrench = ExternalWrench(np.array([0.0, 0.0, -10.0]), np.zeros(3))
    # A downward force at the torso's origin seen from 0.1 m behind it turns the robot nose down (+y).
    np.testing.assert_allclose(wrench.torque_about(np.array([-0.1, 0, 0]), np.zeros(3)), [0, 1.0, 0])


def test_the_model_step_carries_the_wrench(robot):
    body, legs = body_model(robot), LegKinematics(robot)
    q = robot.configuration(np.array([0, 0, 0.5]), np.array([0, 0, 0, 1.0]), robot.standing_joint_positions)
    states = states_from_pinocchio(body, q, np.zeros(18))
    forces = np.zeros((1, 4, 3))
    qd = np.zeros((1, 12))
    force, torque = np.array([0.0, 0.0, body.mass * 9.81]), np.array([0.0, 2.0, 0.0])
    free = step(body, legs, states, forces, qd, 0.01)
    held = step(body, legs, states, forces, qd, 0.01, external=(force, torque))
    np.testing.assert_allclose(free.com_velocity[0], 0.01 * GRAVITY_WORLD)
    np.testing.assert_allclose(held.com_velocity[0], 0.0, atol=1e-12)  # the force holds the weight
    expected = 0.01 * np.linalg.solve(body.inertia_base, torque)
    np.testing.assert_allclose(held.angular_velocity[0], expected, atol=1e-12)


def test_the_inverse_dynamics_counts_on_the_estimate(robot):
    q, _ = _state(robot, np.random.default_rng(1))
    v = np.zeros(18)
    feet = robot.foot_positions(q)
    zeros = np.zeros(3)
    targets = Targets(
        q[:3],
        q[3:7],
        zeros,
        zeros,
        zeros,
        zeros,
        q[7:],
        np.zeros(12),
        feet,
        np.zeros((4, 3)),
        np.zeros((4, 3)),
        np.ones(4, dtype=bool),
    )
    controller = WholeBodyController(robot, observer=False)
    plain = controller.solve(q, v, targets)
    lifted = controller.solve(
        q, v, dataclasses.replace(targets, external_wrench=ExternalWrench(np.array([0, 0, 100.0]), zeros))
    )
    # 100 N lifting the torso: the feet carry 100 N less.
    assert plain.forces[:, 2].sum() - lifted.forces[:, 2].sum() == pytest.approx(100.0, abs=1.0)
    assert controller.external_wrench is None
    np.testing.assert_array_equal(WholeBodyController(robot).external_wrench.force_world, 0.0)


def test_the_observers_solves_are_numpys():
    # The observer calls numpy's LAPACK kernels without np.linalg.solve's wrapper: the same numbers, bit for
    # bit, and a singular matrix still raises LinAlgError (without a warning).
    rng = np.random.default_rng(12)
    legs, rhs = rng.normal(size=(4, 3, 3)), rng.normal(size=(4, 3, 1))
    base, vector = rng.normal(size=(6, 6)), rng.normal(size=6)
    with np.errstate(all="ignore"):
        assert np.array_equal(_solve(legs, rhs), np.linalg.solve(legs, rhs))
        assert np.array_equal(_solve(base.T, vector), np.linalg.solve(base.T, vector))
        legs[2] = 0.0
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with pytest.raises(np.linalg.LinAlgError):
                _solve(legs, rhs)
    single = base.astype(np.float32)
    assert _solve(single, vector.astype(np.float32)).dtype == np.float32  # np.linalg.solve's own


def test_a_straight_leg_gives_no_sample(robot):
    data = robot.create_data()
    q, v = _state(robot, np.random.default_rng(2))
    kin = compute_kinematics(robot, data, q, v)
    jacobian = kin.contact_jacobian.copy()
    jacobian[3:6] = 0.0  # the second leg's block is singular
    observer = WrenchObserver(robot.mass, _leg_columns(robot))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sample = observer.sample(
            0.0025,
            v,
            v,
            np.zeros(12),
            kin.mass_matrix,
            kin.nonlinear,
            jacobian,
            kin.base_jacobian,
            np.ones(4, dtype=bool),
        )
    assert np.array_equal(sample, np.zeros(6))


def test_an_adopted_wrench_is_a_constructed_one():
    force, torque = np.array([1.0, -2.0, 3.0]), np.array([0.5, 0.0, -0.5])
    adopted = ExternalWrench._adopt(force.copy(), torque.copy())
    assert np.array_equal(adopted.force_world, force) and np.array_equal(adopted.torque_world, torque)
    assert not adopted.force_world.flags.writeable and not adopted.torque_world.flags.writeable
    with pytest.raises(ValueError, match=r"ExternalWrench\.torque_world"):
        ExternalWrench._adopt(force.copy(), np.array([0.0, np.nan, 0.0]))
