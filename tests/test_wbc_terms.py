"""The inverse dynamics' terms, each on its own: against Pinocchio and finite differences."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from controller.control.contact_model import ContactModel
from controller.control.external_wrench import ExternalWrench
from controller.control.targets import Targets
from controller.control.wbc_terms import (
    ACCELERATION,
    FORCES,
    N_V,
    N_X,
    ConstraintRows,
    ContactForces,
    FloatingBaseDynamics,
    ForceRegularizationTask,
    JointPostureTask,
    Kinematics,
    StanceFootAcceleration,
    SwingFootTask,
    TaskResidual,
    TorqueLimits,
    TorsoOrientationTask,
    TorsoPositionTask,
    _contact_key,
    compute_kinematics,
    joint_torque_map,
    orientation_error,
    structural_kinematics,
)
from controller.errors import ControllerInputError
from robots.rotations import rpy_to_quaternion_xyzw


@pytest.fixture
def state(robot):
    rng = np.random.default_rng(7)
    joints = robot.standing_joint_positions + rng.uniform(-0.2, 0.2, 12)
    q = robot.configuration(
        np.array([0.2, -0.1, 0.5]), rpy_to_quaternion_xyzw(rng.uniform(-0.2, 0.2, 3)), joints
    )
    v = rng.normal(scale=0.5, size=18)
    return q, v, compute_kinematics(robot, robot.create_data(), q, v)


def _targets(robot, q, rng, contact=(True, False, True, False), forces=None):
    return Targets(
        q[:3] + rng.normal(scale=0.02, size=3),
        rpy_to_quaternion_xyzw(rng.normal(scale=0.1, size=3)),
        rng.normal(size=3),
        rng.normal(size=3),
        rng.normal(size=3),
        rng.normal(size=3),
        q[7:] + rng.normal(scale=0.05, size=12),
        rng.normal(size=12),
        robot.foot_positions(q) + rng.normal(scale=0.02, size=(4, 3)),
        rng.normal(size=(4, 3)),
        rng.normal(size=(4, 3)),
        np.asarray(contact),
        forces,
    )


TASKS = [
    (TorsoPositionTask(100.0, 400.0, 40.0), 3),
    (TorsoOrientationTask(100.0, 400.0, 40.0), 3),
    (SwingFootTask(100.0, 900.0, 60.0), 6),  # two feet in swing
    (JointPostureTask(1.0, 100.0, 20.0), 12),
]


@pytest.mark.parametrize(("task", "rows"), TASKS, ids=lambda t: type(t).__name__)
def test_a_task_costs_nothing_exactly_at_its_desired_acceleration(robot, state, task, rows):
    q, _v, kin = state
    rng = np.random.default_rng(1)
    residual = task.residual(kin, _targets(robot, q, rng))
    assert residual.jacobian.shape == (rows, N_V) and residual.target.shape == (rows,)
    assert residual.columns == ACCELERATION
    # The least-norm acceleration that realizes the task: J a = a_des - Jdot v.
    x = np.zeros(N_X)
    x[:N_V] = np.linalg.lstsq(residual.jacobian, residual.target, rcond=None)[0]
    assert residual.cost(x) == pytest.approx(0.0, abs=1e-12 * (1 + residual.target @ residual.target))
    P, qv = residual.contribution()
    np.testing.assert_allclose(P @ x + qv, 0.0, atol=1e-8 * np.abs(qv).max())  # its gradient vanishes there
    # (P, q) is the cost up to the constant 1/2 w b'b.
    y = rng.normal(size=N_X)
    constant = 0.5 * residual.weight * residual.target @ residual.target
    assert 0.5 * y @ P @ y + qv @ y + constant == pytest.approx(residual.cost(y), rel=1e-9)
    assert np.all(P[FORCES] == 0.0)


def test_the_torso_position_task_is_the_pd_law_on_the_base(robot, state):
    q, _v, kin = state
    targets = _targets(robot, q, np.random.default_rng(2))
    residual = TorsoPositionTask(100.0, 400.0, 40.0).residual(kin, targets)
    desired = (
        targets.base_linear_acceleration
        + 400.0 * (targets.base_position - q[:3])
        + 40.0 * (targets.base_linear_velocity - kin.base_velocity[:3])
    )
    np.testing.assert_allclose(residual.target, desired - kin.base_drift[:3])


def test_the_orientation_error_is_the_rotation_to_the_target():
    rotation = pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)
    error = np.array([0.05, -0.02, 0.1])
    target = pin.exp3(error) @ rotation
    quaternion = pin.Quaternion(target).coeffs()  # x, y, z, w
    np.testing.assert_allclose(orientation_error(rotation, quaternion), error, atol=1e-12)
    np.testing.assert_allclose(orientation_error(rotation, 3.0 * quaternion), error, atol=1e-12)  # normalized


def test_the_swing_task_has_rows_only_for_swing_feet(robot, state):
    q, _v, kin = state
    rng = np.random.default_rng(3)
    task = SwingFootTask(100.0, 900.0, 60.0)
    assert task.residual(kin, _targets(robot, q, rng, contact=(True,) * 4)).rows == 0
    residual = task.residual(kin, _targets(robot, q, rng, contact=(True, True, False, True)))
    np.testing.assert_array_equal(residual.jacobian, kin.foot_jacobians[2])


def test_the_force_regularization_pulls_toward_the_reference_or_an_even_split(robot, state):
    q, _v, kin = state
    rng = np.random.default_rng(4)
    task = ForceRegularizationTask(1e-3, robot.mass, ContactModel())
    even = task.residual(kin, _targets(robot, q, rng, contact=(True, True, False, True)))
    assert even.columns == FORCES and even.jacobian.shape == (12, 12)
    np.testing.assert_allclose(
        even.target.reshape(4, 3)[:, 2], [robot.mass * 9.81 / 3] * 2 + [0.0] + [robot.mass * 9.81 / 3]
    )
    reference = rng.normal(size=(4, 3))
    given = task.residual(kin, _targets(robot, q, rng, forces=reference))
    np.testing.assert_array_equal(given.target, reference.ravel())
    x = np.zeros(N_X)
    x[FORCES] = reference.ravel()
    assert given.cost(x) == 0.0


def test_the_foot_and_base_jacobians_match_finite_differences(robot, state):
    q, v, kin = state
    data = robot.create_data()
    eps = 1e-6
    later = compute_kinematics(robot, data, pin.integrate(robot.model, q, v * eps), v)
    np.testing.assert_allclose(
        (later.foot_positions - kin.foot_positions) / eps, kin.foot_velocities, atol=1e-4
    )
    np.testing.assert_allclose(
        (later.base_position - kin.base_position) / eps, kin.base_velocity[:3], atol=1e-4
    )
    np.testing.assert_allclose(kin.foot_velocities, kin.foot_jacobians @ v, atol=1e-12)
    rotation_rate = pin.log3(later.base_rotation @ kin.base_rotation.T) / eps  # world frame
    np.testing.assert_allclose(rotation_rate, kin.base_velocity[3:], atol=1e-4)


def test_the_drift_is_the_feet_acceleration_at_zero_joint_acceleration(robot, state):
    # Along q(t) = q + t v with a constant v, d/dt (J(q) v) = Jdot v.
    q, v, kin = state
    data = robot.create_data()
    eps = 1e-6
    ahead = compute_kinematics(robot, data, pin.integrate(robot.model, q, v * eps), v)
    behind = compute_kinematics(robot, data, pin.integrate(robot.model, q, -v * eps), v)
    np.testing.assert_allclose(
        (ahead.foot_velocities - behind.foot_velocities) / (2 * eps), kin.foot_drift, atol=1e-4
    )
    np.testing.assert_allclose(
        (ahead.base_velocity[:3] - behind.base_velocity[:3]) / (2 * eps), kin.base_drift[:3], atol=1e-4
    )


def test_the_dynamics_rows_and_torque_map_are_the_equations_of_motion(robot, state):
    q, v, kin = state
    rng = np.random.default_rng(5)
    a, f = rng.normal(size=18), rng.normal(scale=50.0, size=12)
    x = np.concatenate([a, f])
    # rnea gives M a + h; the contact forces add J_c' f.
    generalized = pin.rnea(robot.model, robot.create_data(), q, v, a) - kin.contact_jacobian.T @ f
    targets = _targets(robot, q, rng)
    rows = FloatingBaseDynamics().rows(kin, targets)
    assert rows.matrix.shape == (6, N_X)
    np.testing.assert_allclose(rows.matrix @ x - rows.lower, generalized[:6], atol=1e-8)
    np.testing.assert_array_equal(rows.lower, rows.upper)  # equalities
    # An external wrench on the torso is one more generalized force on the base rows: J_base' w.
    wrench = ExternalWrench(rng.normal(scale=30.0, size=3), rng.normal(scale=5.0, size=3))
    rows = FloatingBaseDynamics().rows(kin, dataclasses.replace(targets, external_wrench=wrench))
    external = kin.base_jacobian.T @ np.concatenate([wrench.force_world, wrench.torque_world])
    np.testing.assert_allclose(rows.matrix @ x - rows.lower, generalized[:6] - external[:6], atol=1e-8)
    np.testing.assert_allclose(external[6:], 0.0)  # a wrench on the torso moves no joint
    matrix, offset = joint_torque_map(kin)
    np.testing.assert_allclose(matrix @ x + offset, generalized[6:], atol=1e-8)
    np.testing.assert_allclose(kin.mass_matrix, kin.mass_matrix.T)


def test_stance_rows_are_equalities_and_swing_rows_free(robot, state):
    q, _v, kin = state
    targets = _targets(robot, q, np.random.default_rng(6), contact=(True, False, True, False))
    rows = StanceFootAcceleration(10.0).rows(kin, targets)
    assert rows.matrix.shape == (12, N_X) and np.all(rows.matrix[:, FORCES] == 0.0)
    bound = (-kin.foot_drift - 10.0 * kin.foot_velocities).ravel()
    stance = np.repeat([True, False, True, False], 3)
    np.testing.assert_array_equal(rows.lower[stance], bound[stance])
    np.testing.assert_array_equal(rows.upper[stance], bound[stance])
    assert np.all(rows.lower[~stance] == -np.inf) and np.all(rows.upper[~stance] == np.inf)


def test_the_contact_force_rows_are_the_friction_pyramid(robot, state):
    q, _v, kin = state
    model = ContactModel(friction=0.5, f_min=5.0, f_max=300.0)
    targets = _targets(robot, q, np.random.default_rng(7), contact=(True, True, True, False))
    rows = ContactForces(model).rows(kin, targets)
    assert rows.matrix.shape == (20, N_X) and np.all(rows.matrix[:, ACCELERATION] == 0.0)

    def feasible(force, foot):
        x = np.zeros(N_X)
        x[FORCES.start + 3 * foot : FORCES.start + 3 * foot + 3] = force
        return _only(rows, x, foot) <= 1e-12

    slope = 0.5 / np.sqrt(2)
    assert feasible([slope * 100.0, -slope * 100.0, 100.0], 0)  # on the pyramid's edge
    assert not feasible([slope * 100.0 + 1.0, 0.0, 100.0], 0)  # outside it
    assert not feasible([0.0, 0.0, 1.0], 1)  # below f_min
    assert not feasible([0.0, 0.0, 301.0], 1)  # above f_max
    assert feasible([0.0, 0.0, 0.0], 3) and not feasible([0.0, 0.0, 1.0], 3)  # swing: f = 0
    assert not feasible([1.0, 0.0, 0.0], 3)


def _only(rows: ConstraintRows, x: np.ndarray, foot: int) -> float:
    """The violation of one foot's five rows."""
    block = slice(5 * foot, 5 * foot + 5)
    value = rows.matrix[block] @ x
    return float(max(np.max(rows.lower[block] - value), np.max(value - rows.upper[block])))


def test_torque_limit_rows_bound_the_torques(robot, state):
    _q, _v, kin = state
    limits = TorqueLimits(np.asarray(robot.effort_limit, dtype=float))
    rows = limits.rows(kin, None)
    matrix, offset = joint_torque_map(kin)
    np.testing.assert_array_equal(rows.matrix, matrix)
    x = np.linalg.lstsq(matrix, robot.effort_limit - offset, rcond=None)[0]  # every torque at its limit
    np.testing.assert_allclose(rows.matrix @ x, rows.upper, atol=1e-6)
    assert rows.violation(x) < 1e-6
    assert rows.violation(2 * x - np.linalg.lstsq(matrix, -offset, rcond=None)[0]) > 1.0


def test_the_structural_kinematics_covers_every_nonzero_entry(robot, state):
    _q, _v, kin = state
    structure = structural_kinematics(robot)
    for name in ("mass_matrix", "foot_jacobians", "base_jacobian"):
        value, mask = getattr(kin, name), getattr(structure, name) != 0.0
        assert np.all(value[~mask] == 0.0), name
        assert mask.sum() < mask.size, name  # there is structure to exploit


def test_bad_shapes_and_values_are_refused(state):
    _q, _v, kin = state
    with pytest.raises(ControllerInputError, match=r"Kinematics.nonlinear: expected shape \(18,\)"):
        Kinematics(**{**vars(kin), "nonlinear": np.zeros(17)})
    with pytest.raises(ControllerInputError, match="task bad"):
        TaskResidual("bad", np.zeros((3, 18)), np.zeros(2), 1.0)
    with pytest.raises(ControllerInputError, match="weight >= 0"):
        TaskResidual("bad", np.zeros((3, 18)), np.zeros(3), -1.0)
    with pytest.raises(ControllerInputError, match="constraint bad"):
        ConstraintRows("bad", np.zeros((3, 30)), np.zeros(3), np.zeros(2))
    with pytest.raises(ControllerInputError, match=r"SwingFootTask\.kp"):
        SwingFootTask(1.0, float("nan"), 1.0)
    with pytest.raises(ControllerInputError, match=r"StanceFootAcceleration\.kd"):
        StanceFootAcceleration(-1.0)
    with pytest.raises(ControllerInputError, match=r"TorqueLimits.effort_limit: expected shape \(12,\)"):
        TorqueLimits(np.ones(11))
    with pytest.raises(ControllerInputError, match="limits > 0"):
        TorqueLimits(np.zeros(12))
    with pytest.raises(ControllerInputError, match="mass_kg"):
        ForceRegularizationTask(1.0, 0.0)


def test_compute_kinematics_reads_pinocchio_exactly(robot, state):
    # Pinocchio's quantities, read frame by frame (what compute_kinematics gathers in fewer calls): equal
    # bit for bit, the mass matrix symmetric from CRBA's upper triangle.
    q, v, kin = state
    model, data = robot.model, robot.create_data()
    pin.computeAllTerms(model, data, q, v)
    pin.updateFramePlacements(model, data)
    frame = pin.LOCAL_WORLD_ALIGNED
    mass = data.M.copy()
    lower = np.tril_indices(N_V, -1)
    mass[lower] = mass.T[lower]
    assert np.array_equal(kin.mass_matrix, mass) and np.array_equal(kin.mass_matrix, kin.mass_matrix.T)
    for i, fid in enumerate(robot.foot_frame_ids):
        assert np.array_equal(kin.foot_jacobians[i], pin.getFrameJacobian(model, data, fid, frame)[:3])
        assert np.array_equal(
            kin.foot_drift[i], pin.getFrameClassicalAcceleration(model, data, fid, frame).linear
        )
        assert np.array_equal(kin.foot_positions[i], data.oMf[fid].translation)
    base = model.getFrameId("base")
    assert np.array_equal(kin.base_jacobian, pin.getFrameJacobian(model, data, base, frame))
    assert np.array_equal(kin.base_drift, pin.getFrameClassicalAcceleration(model, data, base, frame).vector)
    assert np.array_equal(kin.base_rotation, data.oMf[base].rotation)
    assert np.array_equal(kin.base_position, data.oMf[base].translation)
    assert np.array_equal(kin.nonlinear, data.nle) and np.array_equal(kin.joint_positions, q[7:])
    assert np.array_equal(kin.foot_velocities, kin.foot_jacobians @ v)
    assert np.array_equal(kin.base_velocity, kin.base_jacobian @ v)
    checked = Kinematics(**{name: getattr(kin, name) for name in Kinematics.__dataclass_fields__})
    assert all(getattr(checked, name) is getattr(kin, name) for name in Kinematics.__dataclass_fields__)


def test_the_dynamics_rows_hold_both_the_base_rows_and_the_torque_map(robot, state):
    _, _, kin = state
    rows = kin.dynamics_rows
    assert rows.shape == (N_V, N_X) and not rows.flags.writeable
    assert np.array_equal(rows[:, ACCELERATION], kin.mass_matrix)
    assert np.array_equal(rows[:, FORCES], -kin.contact_jacobian.T)
    matrix, offset = joint_torque_map(kin)
    assert np.array_equal(matrix, rows[6:]) and np.array_equal(offset, kin.nonlinear[6:])
    targets = _targets(robot, pin.neutral(robot.model), np.random.default_rng(1))
    assert np.array_equal(FloatingBaseDynamics().rows(kin, targets).matrix, rows[:6])


def test_the_swing_task_has_no_rows_without_a_swing_foot(robot, state):
    q, _, kin = state
    targets = _targets(robot, q, np.random.default_rng(2), contact=(True,) * 4)
    residual = SwingFootTask(100.0, 900.0, 60.0).residual(kin, targets)
    assert residual.rows == 0 and residual.jacobian.shape == (0, N_V)
    assert residual.cost(np.zeros(N_X)) == 0.0


def test_a_contact_state_is_one_key_however_it_is_given():
    flags = [True, False, True, True]
    assert _contact_key(flags) == _contact_key(np.array(flags)) == _contact_key(np.array(flags, dtype=int))


@pytest.mark.parametrize("contact", [(True,) * 4, (True, False, True, False), (False,) * 4])
@pytest.mark.parametrize("with_references", [False, True])
def test_the_standard_terms_rows_pass_the_checks_they_skip(robot, state, contact, with_references):
    # The standard terms make their residuals and rows without the constructors' checks (their shapes hold
    # by construction): the checked constructors take them as they are.
    q, _, kin = state
    rng = np.random.default_rng(4)
    forces = rng.normal(size=(4, 3)) if with_references else None
    targets = _targets(robot, q, rng, contact=contact, forces=forces)
    if with_references:
        targets = targets.with_external_wrench(ExternalWrench(rng.normal(size=3), rng.normal(size=3)))
    tasks = (
        TorsoPositionTask(100.0, 400.0, 40.0),
        TorsoOrientationTask(100.0, 400.0, 40.0),
        SwingFootTask(100.0, 900.0, 60.0),
        JointPostureTask(1.0, 100.0, 20.0),
        ForceRegularizationTask(1e-3, robot.mass),
    )
    for task in tasks:
        residual = task.residual(kin, targets)
        checked = TaskResidual(**vars(residual))
        assert all(getattr(checked, name) is value for name, value in vars(residual).items())
    constraints = (
        FloatingBaseDynamics(),
        StanceFootAcceleration(10.0),
        ContactForces(),
        TorqueLimits(robot.effort_limit),
    )
    for constraint in constraints:
        rows = constraint.rows(kin, targets)
        checked = ConstraintRows(**vars(rows))
        assert all(getattr(checked, name) is value for name, value in vars(rows).items())
