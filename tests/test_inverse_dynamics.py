"""Whole-body inverse dynamics: the QP and its solutions."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from controller.control.contact_model import STANDARD_GRAVITY, ContactModel
from controller.control.external_wrench import ExternalWrench
from controller.control.inverse_dynamics import (
    N_V,
    OSQP_SETTINGS,
    QP,
    TORQUE_LIMITS,
    Formulation,
    Gains,
    WholeBodyController,
    build_qp,
    qp_sparsity,
)
from controller.control.qp_solver import OsqpSettings
from controller.control.targets import Targets
from controller.errors import ControllerError, ControllerInputError
from robots.rotations import rpy_to_quaternion_xyzw


def _state(robot, rng):
    joints = robot.standing_joint_positions + rng.uniform(-0.1, 0.1, 12)
    q = robot.configuration(
        np.array([0.1, -0.05, 0.5]), rpy_to_quaternion_xyzw(rng.uniform(-0.1, 0.1, 3)), joints
    )
    v = rng.normal(scale=0.2, size=18)
    return q, v


def _targets(robot, q, contact, feet_offset=0.0):
    feet = robot.foot_positions(q) + feet_offset
    return Targets(
        q[:3],
        q[3:7],
        np.zeros(3),
        np.zeros(3),
        np.zeros(3),
        np.zeros(3),
        q[7:],
        np.zeros(12),
        feet,
        np.zeros((4, 3)),
        np.zeros((4, 3)),
        np.asarray(contact),
    )


@pytest.mark.parametrize("contact", [[True] * 4, [True, True, True, False], [False, True, True, True]])
def test_solution_satisfies_the_equations_of_motion_and_every_constraint(robot, contact):
    rng = np.random.default_rng(sum(contact))
    controller = WholeBodyController(robot)
    gains, contact_model = Gains(), ContactModel()
    for _ in range(5):
        q, v = _state(robot, rng)
        solution = controller.solve(q, v, _targets(robot, q, contact, 0.01))
        kin = controller.kinematics(q, v)
        jac = kin.foot_jacobians.reshape(12, N_V)
        tau = np.concatenate([np.zeros(6), solution.torques])
        residual = (
            kin.mass_matrix @ solution.acceleration + kin.nonlinear - tau - jac.T @ solution.forces.ravel()
        )
        assert np.abs(residual).max() < 1e-3 * robot.mass * 9.81
        down = np.asarray(contact)
        assert np.all(np.abs(solution.forces[~down]) < 1e-3)
        fz = solution.forces[down, 2]
        assert np.all(fz >= contact_model.f_min - 0.05)  # OSQP eps: 1e-5, scaled by the problem
        horizontal = np.abs(solution.forces[down, :2])
        assert np.all(
            horizontal <= contact_model.friction / np.sqrt(2) * fz[:, None] + 0.05
        )  # OSQP eps: 1e-5
        assert np.all(np.abs(solution.torques) <= robot.effort_limit + 1e-9)
        for i in np.flatnonzero(down):  # stance feet: J a + Jdot v = -kd v_foot
            foot_acc = kin.foot_jacobians[i] @ solution.acceleration + kin.foot_drift[i]
            np.testing.assert_allclose(foot_acc, -gains.kd_stance * kin.foot_velocities[i], atol=1e-2)


def test_qp_has_consistent_shapes_and_torque_map(robot):
    rng = np.random.default_rng(0)
    controller = WholeBodyController(robot)
    q, v = _state(robot, rng)
    kin = controller.kinematics(q, v)
    qp = build_qp(kin, _targets(robot, q, [True] * 4), Formulation.standard(robot, Gains()))
    assert qp.P.shape == (30, 30) and np.allclose(qp.P, qp.P.T)
    assert qp.A.shape == (50, 30) and qp.lower.shape == qp.upper.shape == (50,)
    assert qp.rows_of(TORQUE_LIMITS) == slice(38, 50)
    assert np.all(np.linalg.eigvalsh(qp.P) > 0)
    x = rng.normal(size=30)
    tau = qp.torque_map[0] @ x + qp.torque_map[1]
    expected = (kin.mass_matrix @ x[:18] + kin.nonlinear - kin.foot_jacobians.reshape(12, 18).T @ x[18:])[6:]
    np.testing.assert_allclose(tau, expected, atol=1e-9)
    QP(**vars(qp))  # build_qp skips QP's checks (its shapes hold by construction): they pass


def test_the_hessian_is_the_stacked_tasks_least_squares_plus_the_regularization(robot):
    # build_qp stacks the tasks' rows and forms J'WJ in one product: the sum of the tasks' contributions.
    rng = np.random.default_rng(3)
    q, v = _state(robot, rng)
    kin = WholeBodyController(robot).kinematics(q, v)
    targets = _targets(robot, q, [True, False, True, True])
    formulation = Formulation.standard(robot, Gains())
    qp = build_qp(kin, targets, formulation)
    contributions = [task.residual(kin, targets).contribution() for task in formulation.tasks]
    P = sum(c[0] for c in contributions) + 1e-8 * np.eye(30)
    np.testing.assert_allclose(qp.P, P, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(qp.q, sum(c[1] for c in contributions), rtol=1e-12, atol=1e-9)


def test_standing_forces_carry_the_weight(robot):
    q = robot.configuration(np.array([0, 0, 0.5]), np.array([0, 0, 0, 1.0]), robot.standing_joint_positions)
    solution = WholeBodyController(robot).solve(q, np.zeros(18), _targets(robot, q, [True] * 4))
    assert solution.forces[:, 2].sum() == pytest.approx(robot.mass * STANDARD_GRAVITY, rel=1e-3)
    assert solution.status == "solved" and solution.iterations > 0


def test_targets_check_shapes(robot):
    q = pin.neutral(robot.model)
    with pytest.raises(ValueError):
        Targets(
            q[:3],
            q[3:7],
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
            q[7:],
            np.zeros(11),
            np.zeros((4, 3)),
            np.zeros((4, 3)),
            np.zeros((4, 3)),
            np.ones(4, bool),
        )


def test_a_qp_osqp_does_not_solve_raises_controller_error(robot):
    q = robot.configuration(np.array([0, 0, 0.5]), np.array([0, 0, 0, 1.0]), robot.standing_joint_positions)
    v = np.zeros(18)
    v[6:] = 3.0  # far from the warm start: one iteration cannot solve it
    controller = WholeBodyController(robot, settings=OsqpSettings(max_iter=1, check_termination=1))
    with pytest.raises(ControllerError, match="inverse-dynamics QP is not solved"):
        controller.solve(q, v, _targets(robot, q, [True] * 4))


def test_a_contact_model_with_crossed_force_bounds_is_refused():
    with pytest.raises(ControllerInputError, match="f_max"):
        ContactModel(f_min=100.0, f_max=50.0)


def test_the_contact_model_sets_the_force_bounds(robot):
    q = robot.configuration(np.array([0, 0, 0.5]), np.array([0, 0, 0, 1.0]), robot.standing_joint_positions)
    heavy = ContactModel(f_min=150.0, f_max=600.0)  # more than a quarter of the weight on every foot
    solution = WholeBodyController(robot, contact_model=heavy).solve(
        q, np.zeros(18), _targets(robot, q, [True] * 4)
    )
    assert np.all(solution.forces[:, 2] >= heavy.f_min - 0.5)


def test_the_pattern_holds_every_entry_the_qp_can_have(robot):
    rng = np.random.default_rng(3)
    controller = WholeBodyController(robot)
    formulation = Formulation.standard(robot, Gains())
    pattern = qp_sparsity(robot, formulation)
    assert pattern.P.nnz < 30 * 31 // 2 and pattern.A.nnz < 50 * 30  # a real sparsity pattern
    for contact in ([True] * 4, [False, True, True, False], [False] * 4):
        q, v = _state(robot, rng)
        qp = build_qp(controller.kinematics(q, v), _targets(robot, q, contact, 0.02), formulation)
        assert pattern.outside(qp) == 0.0
        sparse_qp = pattern.sparse(qp)
        np.testing.assert_array_equal(sparse_qp.A.toarray(), qp.A)
        np.testing.assert_array_equal(sparse_qp.P.toarray(), np.triu(qp.P))


def test_the_solver_is_set_up_once_and_then_updated(robot):
    rng = np.random.default_rng(4)
    controller = WholeBodyController(robot)
    for contact in ([True] * 4, [True, False, True, True], [True] * 4):
        q, v = _state(robot, rng)
        controller.solve(q, v, _targets(robot, q, contact))
    assert controller._solver.setups == 1
    assert not OSQP_SETTINGS.polishing


def test_torque_limits_that_cannot_be_met_are_relaxed_and_the_torques_clipped(robot):
    import copy

    weak = copy.copy(robot)
    weak.effort_limit = robot.effort_limit * 0.1
    q = robot.configuration(np.array([0, 0, 0.5]), np.array([0, 0, 0, 1.0]), robot.standing_joint_positions)
    targets = _targets(robot, q, [True] * 4)
    v = np.zeros(18)
    v[6:] = 5.0  # the stance feet's drift damping alone asks for more torque than the weak drives have
    assert not WholeBodyController(robot).solve(q, np.zeros(18), targets).torque_limits_relaxed
    solution = WholeBodyController(weak).solve(q, v, targets)
    assert solution.torque_limits_relaxed
    assert np.all(np.abs(solution.torques) <= weak.effort_limit + 1e-12)
    assert np.any(np.isclose(np.abs(solution.torques), weak.effort_limit))


def test_gains_for_a_late_state_keep_bandwidth_times_delay():
    gains = Gains()
    assert gains.for_measurement_age(0.0) is gains
    assert gains.for_measurement_age(gains.full_gain_age_s) is gains
    late = gains.for_measurement_age(2 * gains.full_gain_age_s)
    for name in ("base", "orientation", "swing", "posture"):
        kp, kd = getattr(gains, f"kp_{name}"), getattr(gains, f"kd_{name}")
        assert getattr(late, f"kd_{name}") == pytest.approx(kd / 2)
        assert getattr(late, f"kp_{name}") == pytest.approx(kp / 4)
        # The damping ratio kd / (2 sqrt(kp)) is kept.
        assert getattr(late, f"kd_{name}") / np.sqrt(getattr(late, f"kp_{name}")) == pytest.approx(
            kd / np.sqrt(kp)
        )
    assert late.kd_stance == pytest.approx(gains.kd_stance / 2)
    assert late.w_base == gains.w_base and late.w_force == gains.w_force


@pytest.mark.parametrize("age", [-0.001, float("nan"), float("inf")])
def test_a_bad_measurement_age_is_refused(age):
    with pytest.raises(ControllerInputError, match="measurement age"):
        Gains().for_measurement_age(age)


@pytest.mark.parametrize("value", [0.0, -0.01, float("nan")])
def test_a_full_gain_age_that_is_not_positive_is_refused(value):
    with pytest.raises(ControllerInputError, match="full_gain_age_s"):
        Gains(full_gain_age_s=value)


@pytest.mark.parametrize("name", ["w_base", "kp_swing", "kd_stance"])
def test_a_negative_gain_is_refused(name):
    with pytest.raises(ControllerInputError, match=name):
        Gains(**{name: -1.0})


def test_gains_no_longer_carry_the_contact_model():
    with pytest.raises(TypeError):
        Gains(friction=0.6)


def test_the_qp_is_the_sum_of_its_terms(robot):
    from controller.control.inverse_dynamics import HESSIAN_REGULARIZATION

    rng = np.random.default_rng(8)
    controller = WholeBodyController(robot)
    q, v = _state(robot, rng)
    kin = controller.kinematics(q, v)
    targets = _targets(robot, q, [True, False, True, True], 0.02)
    formulation = Formulation.standard(robot, Gains())
    qp = build_qp(kin, targets, formulation)
    P, q_linear = np.eye(30) * HESSIAN_REGULARIZATION, np.zeros(30)
    for task in formulation.tasks:
        p_task, q_task = task.residual(kin, targets).contribution()
        P, q_linear = P + p_task, q_linear + q_task
    np.testing.assert_allclose(qp.P, P, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(qp.q, q_linear, rtol=1e-12, atol=1e-9)
    for constraint in formulation.constraints:
        rows = constraint.rows(kin, targets)
        block = qp.rows_of(rows.name)
        np.testing.assert_array_equal(qp.A[block], rows.matrix)
        np.testing.assert_array_equal(qp.lower[block], rows.lower)
        np.testing.assert_array_equal(qp.upper[block], rows.upper)
    with pytest.raises(ControllerInputError, match="no constraint 'joint limits'"):
        qp.rows_of("joint limits")


def test_targets_with_an_external_wrench_are_replaced_targets(robot):
    q = robot.configuration(np.array([0, 0, 0.5]), np.array([0, 0, 0, 1.0]), robot.standing_joint_positions)
    targets = _targets(robot, q, [True, False, True, True])
    wrench = ExternalWrench(np.array([1.0, 2.0, 3.0]), np.zeros(3))
    quick, replaced = (
        targets.with_external_wrench(wrench),
        dataclasses.replace(targets, external_wrench=wrench),
    )
    assert type(quick) is Targets and quick.external_wrench is wrench and targets.external_wrench is None
    for name in Targets.__dataclass_fields__:
        assert getattr(quick, name) is getattr(replaced, name)
    assert targets.with_external_wrench(None).external_wrench is None
    with pytest.raises(ValueError, match=r"Targets\.external_wrench: expected an ExternalWrench"):
        targets.with_external_wrench(np.zeros(6))
    with pytest.raises(ValueError, match=r"Targets\.contact: expected shape \(4,\), got \(3,\)"):
        dataclasses.replace(targets, contact=[True, True, False])  # lists are checked too


def test_the_torques_are_clipped_to_the_effort_limits(robot):
    q = robot.configuration(np.array([0, 0, 0.5]), np.array([0, 0, 0, 1.0]), robot.standing_joint_positions)
    targets = _targets(robot, q, [True] * 4)
    controller = WholeBodyController(robot, observer=False)
    solution = controller.solve(q, np.zeros(18), targets)
    unclipped = (
        controller.last_kinematics.torque_map[0]
        @ np.concatenate([solution.acceleration, solution.forces.ravel()])
        + controller.last_kinematics.torque_map[1]
    )
    assert np.array_equal(solution.torques, np.clip(unclipped, -robot.effort_limit, robot.effort_limit))
