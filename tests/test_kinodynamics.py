"""The MPC's kinodynamic model: the rigid body is Pinocchio's; the linearization equals finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controller.control import kinodynamics as kd


@pytest.fixture(scope="module")
def body(robot):
    return kd.body_model(robot)


@pytest.fixture(scope="module")
def legs(robot):
    return kd.LegKinematics(robot)


def _random_states(robot, rng, count):
    return kd.KnotStates(
        rng.normal(size=(count, 3)),
        np.array([pin.exp3(0.4 * rng.normal(size=3)) for _ in range(count)]),
        rng.normal(size=(count, 3)),
        rng.normal(size=(count, 3)),
        robot.standing_joint_positions + 0.3 * rng.normal(size=(count, 12)),
    )


def test_the_rigid_body_has_the_robots_mass_and_com(robot, body):
    q = robot.configuration(np.zeros(3), np.array([0, 0, 0, 1.0]), robot.standing_joint_positions)
    assert body.mass == pytest.approx(robot.mass)
    np.testing.assert_allclose(body.com_base, robot.center_of_mass(q), atol=1e-12)
    np.testing.assert_allclose(body.inertia_base, body.inertia_base.T)
    assert np.all(np.linalg.eigvalsh(body.inertia_base) > 0.1)


def test_leg_kinematics_equal_pinocchio_in_the_base_frame(robot, legs):
    rng = np.random.default_rng(1)
    joints = robot.standing_joint_positions + 0.3 * rng.normal(size=(5, 12))
    positions, jacobians = legs(joints)
    for k in range(5):
        q = robot.configuration(np.zeros(3), np.array([0, 0, 0, 1.0]), joints[k])
        np.testing.assert_allclose(positions[k], robot.foot_positions(q), atol=1e-12)
        for i, idx in enumerate(robot.leg_joint_indices):
            for j, joint in enumerate(idx):
                bumped = joints[k].copy()
                bumped[joint] += 1e-7
                qb = robot.configuration(np.zeros(3), np.array([0, 0, 0, 1.0]), bumped)
                derivative = (robot.foot_positions(qb)[i] - positions[k, i]) / 1e-7
                np.testing.assert_allclose(jacobians[k, i, :, j], derivative, atol=1e-5)


@pytest.mark.parametrize("with_wrench", [False, True])
def test_the_linearization_equals_finite_differences_of_the_step(robot, body, legs, with_wrench):
    rng = np.random.default_rng(0)
    count, dt, eps = 4, 0.05, 1e-6
    states = _random_states(robot, rng, count)
    forces = 50 * rng.normal(size=(count, 4, 3)) + np.array([0.0, 0.0, 120.0])
    joint_velocities = rng.normal(size=(count, 12))
    # An external wrench (world force, torque about the COM) as the observer's estimate enters.
    external = (np.array([5.0, -3.0, -90.0]), np.array([2.0, -8.0, 1.0])) if with_wrench else None
    lin = kd.linearize(body, legs, states, forces, dt, None if external is None else external[1])
    base = kd.step(body, legs, states, forces, joint_velocities, dt, external=external)
    # The step given the linearization's rotation increments and feet is the same step.
    reused = kd.step(
        body, legs, states, forces, joint_velocities, dt, lin.feet_base, external, turns=lin.A[:, 3:6, 3:6]
    )
    np.testing.assert_array_equal(kd.difference(reused, base), np.zeros((count, kd.NX)))
    for j in range(kd.NX):
        delta = np.zeros((count, kd.NX))
        delta[:, j] = eps
        moved = kd.step(
            body, legs, kd.retract(states, delta), forces, joint_velocities, dt, external=external
        )
        np.testing.assert_allclose(kd.difference(moved, base) / eps, lin.A[:, :, j], atol=2e-5)
    for j in range(kd.NU):
        f, qd = forces.reshape(count, 12).copy(), joint_velocities.copy()
        if j < 12:
            f[:, j] += eps
        else:
            qd[:, j - 12] += eps
        moved = kd.step(body, legs, states, f.reshape(count, 4, 3), qd, dt, external=external)
        np.testing.assert_allclose(kd.difference(moved, base) / eps, lin.B[:, :, j], atol=2e-5)


def test_retract_and_difference_are_inverse(robot):
    rng = np.random.default_rng(2)
    a = _random_states(robot, rng, 3)
    delta = 0.3 * rng.normal(size=(3, kd.NX))
    np.testing.assert_allclose(kd.difference(kd.retract(a, delta), a), delta, atol=1e-10)


def test_without_forces_the_body_falls_and_keeps_spinning(robot, body, legs):
    rng = np.random.default_rng(3)
    states = _random_states(robot, rng, 2)
    after = kd.step(body, legs, states, np.zeros((2, 4, 3)), np.zeros((2, 12)), 0.1)
    np.testing.assert_allclose(after.com_velocity - states.com_velocity, [[0, 0, -0.981]] * 2, atol=1e-12)
    np.testing.assert_allclose(after.angular_velocity, states.angular_velocity)
    np.testing.assert_allclose(after.joint_positions, states.joint_positions)


def test_pinocchio_state_round_trips_through_the_model_state(robot, body):
    rng = np.random.default_rng(4)
    rotation = pin.exp3(rng.normal(size=3))
    q = robot.configuration(
        rng.normal(size=3), pin.Quaternion(rotation).coeffs(), robot.standing_joint_positions
    )
    v = rng.normal(size=18)
    state = kd.states_from_pinocchio(body, q, v)
    position, velocity = kd.torso_from_states(body, state)
    np.testing.assert_allclose(position[0], q[:3], atol=1e-12)
    np.testing.assert_allclose(velocity[0], rotation @ v[:3], atol=1e-12)
    np.testing.assert_allclose(state.angular_velocity[0], rotation @ v[3:6], atol=1e-12)


def test_knot_states_check_their_shapes():
    with pytest.raises(ValueError, match="rotation"):
        kd.KnotStates(
            np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 12))
        )
    with pytest.raises(ValueError, match="mass"):
        kd.BodyModel(0.0, np.eye(3), np.zeros(3))


def test_the_so3_maps_equal_pinocchios():
    rng = np.random.default_rng(5)
    # Ordinary, tiny and near-pi angles.
    phi = np.concatenate(
        [
            rng.normal(size=(20, 3)),
            1e-6 * rng.normal(size=(5, 3)),
            (np.pi - 1e-4) * np.eye(3),
            np.zeros((1, 3)),
        ]
    )
    rotations = kd.exp_so3(phi)
    np.testing.assert_allclose(rotations, [pin.exp3(p) for p in phi], atol=1e-12)
    np.testing.assert_allclose(kd.left_jacobian_so3(phi), [pin.Jexp3(-p) for p in phi], atol=1e-12)
    np.testing.assert_allclose(kd.log_so3(rotations), [pin.log3(r) for r in rotations], atol=1e-9)
    a, b = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    np.testing.assert_allclose(kd.cross(a, b), np.cross(a, b), atol=1e-15)


def test_the_single_vector_exp_is_the_stacked_one():
    rng = np.random.default_rng(8)
    phi = np.concatenate([rng.normal(size=(50, 3)), 1e-6 * rng.normal(size=(5, 3)), np.zeros((1, 3))])
    stacked = kd.exp_so3(phi)
    for p, expected in zip(phi, stacked, strict=True):
        np.testing.assert_array_equal(kd.exp_so3_vector(p), expected)


def test_exp_and_left_jacobian_together_are_each_alone():
    rng = np.random.default_rng(9)
    phi = np.concatenate([rng.normal(size=(20, 3)), 1e-6 * rng.normal(size=(5, 3)), np.zeros((1, 3))])
    turn, left = kd.exp_and_left_jacobian_so3(phi)
    np.testing.assert_array_equal(turn, kd.exp_so3(phi))
    np.testing.assert_array_equal(left, kd.left_jacobian_so3(phi))


def test_the_closed_form_legs_equal_pinocchios_knot_by_knot(robot, legs):
    rng = np.random.default_rng(6)
    joints = robot.standing_joint_positions + 0.5 * rng.normal(size=(7, 12))
    positions, jacobians = legs(joints)
    expected_positions, expected_jacobians = legs.pinocchio_feet(joints)
    np.testing.assert_allclose(positions, expected_positions, atol=1e-12)
    np.testing.assert_allclose(jacobians, expected_jacobians, atol=1e-12)
    with pytest.raises(ValueError, match="joint positions"):
        legs(np.zeros((3, 11)))


def test_gravity_is_the_contact_models():
    from controller.control.contact_model import GRAVITY_WORLD

    assert kd.GRAVITY_WORLD is GRAVITY_WORLD
