"""The MPC's QP terms: their shapes, their rows against finite differences of the nonlinear model, the foot
sensitivity, and the cached value-update path against a fresh build."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controller.control import kinodynamics as kd
from controller.control import mpc_terms as mt
from controller.control.contact_model import ContactModel
from controller.control.mpc import MpcController
from controller.control.mpc_problem import build_mpc_qp, fresh_layout, iteration_data, mpc_terms
from controller.control.reference import MotionReference
from controller.state import RobotState

from .conftest import PLATFORM, make_scenario
from .mpc_helpers import swing_motion


@pytest.fixture(scope="module")
def mpc(robot):
    scenario = make_scenario(boxes=PLATFORM)
    return MpcController(MotionReference(swing_motion(robot), robot), robot, scenario.terrain)


def _measured(robot, mpc, time_s, offset=(0.0, 0.01, 0.0)):
    sample = mpc.motion_reference.at(time_s)
    q = robot.configuration(
        sample.base_position + np.asarray(offset), sample.base_quaternion_xyzw, sample.joint_positions
    )
    return RobotState(time=time_s, q=q, v=np.zeros(18))


def _args(mpc, horizon):
    return (mpc.body, mpc.legs, mpc.reference, mpc.terrain, horizon, mpc.settings)


@pytest.fixture(scope="module")
def swinging(robot, mpc):
    """Data of an iteration whose horizon has a swing and a touchdown (foot 1 lands at 1.6 s)."""
    horizon = mpc.horizon(_measured(robot, mpc, 1.0))
    return iteration_data(*_args(mpc, horizon))


def _term_matrix(term, data, rows=True):
    """One term alone, unscaled: (A or P as dense, q, lower, upper) over z."""
    columns = mt.Columns.of(data.n, data.legs.leg_joints)
    costs, constraints = ([], [term]) if rows else ([term], [])
    layout = mt.create_layout(costs, constraints, data, 1.0, ())
    qp = mt.assemble(costs, constraints, data, layout)
    if rows:
        return qp.A.toarray(), qp.lower, qp.upper, columns
    upper = qp.P.toarray()
    return upper + np.triu(upper, 1).T, qp.q, columns


def _perturbed(data, rng, scale=1.0):
    """A random deviation ``z`` (knots 1..N and stages) and its ``dx`` (N + 1, 24), ``du`` (N, 24)."""
    n = data.n
    dx = np.zeros((n + 1, kd.NX))
    dx[1:] = scale * rng.normal(size=(n, kd.NX))
    du = scale * rng.normal(size=(n, kd.NU))
    z = np.concatenate([dx[1:].ravel(), du.ravel()])
    return z, dx, du


def test_every_term_writes_blocks_and_bounds_of_consistent_shapes(mpc, swinging):
    costs, constraints = mpc_terms(mpc.settings, mpc.terrain)
    columns = mt.Columns.of(swinging.n, swinging.legs.leg_joints)
    widths = {
        "dynamics": 24,
        "friction": 20,
        "stance_velocity": 12,
        "swing_height": 4,
        "touchdown": 16,
        "joint_limits": 12,
        "joint_velocity_limits": 12,
    }
    assert [term.name for term in constraints] == list(widths)
    for term in constraints:
        out = mt.QpWriter(recording=True)
        term.write(swinging, columns, out)
        assert out.row_count == swinging.n * widths[term.name], term.name
        lower, upper = np.concatenate(out.lower), np.concatenate(out.upper)
        assert lower.shape == upper.shape == (out.row_count,)
        assert np.all(lower <= upper) and not np.any(np.isnan(lower) | np.isnan(upper))
        for rows, cols, values in zip(out.rows, out.cols, out.values, strict=True):
            assert rows.shape == cols.shape == values.shape and np.all(np.isfinite(values))
            assert rows.max() < out.row_count and cols.max() < columns.n_z
    for term in costs:
        out = mt.QpWriter(recording=True)
        term.write(swinging, columns, out)
        assert out.row_count == 0 and out.values
        for cols, values in zip(out.gradient_cols, out.gradient, strict=True):
            assert cols.shape == values.shape and np.all(np.isfinite(values))


def test_the_foot_sensitivity_equals_finite_differences_of_the_feet(robot, mpc):
    rng = np.random.default_rng(0)
    count, eps = 3, 1e-7
    states = kd.KnotStates(
        rng.normal(size=(count, 3)),
        np.array([pin.exp3(0.4 * rng.normal(size=3)) for _ in range(count)]),
        rng.normal(size=(count, 3)),
        rng.normal(size=(count, 3)),
        robot.standing_joint_positions + 0.2 * rng.normal(size=(count, 12)),
    )
    lin = kd.linearize(mpc.body, mpc.legs, states, np.zeros((count, 4, 3)), 0.05)
    sensitivity = lin.foot_sensitivity()
    assert sensitivity.shape == (count, 4, 3, kd.FOOT_SENSITIVITY_COLUMNS)
    delta = rng.normal(size=(count, kd.NX))
    moved = kd.retract(states, eps * delta)
    feet = kd.foot_positions_world(mpc.body, moved, mpc.legs(moved.joint_positions)[0])
    expected = (feet - lin.feet_world) / eps
    np.testing.assert_allclose(lin.foot_displacements(delta, mpc.legs.leg_joints), expected, atol=1e-5)
    stacked = kd.foot_state_columns(delta, mpc.legs.leg_joints)
    np.testing.assert_allclose(np.einsum("kiab,kib->kia", sensitivity, stacked), expected, atol=1e-5)
    with pytest.raises(ValueError, match="dx"):
        lin.foot_displacements(np.zeros((count, 3)), mpc.legs.leg_joints)


def test_dynamics_rows_are_the_linearized_step(mpc, swinging):
    """At z = 0 the rows equal the nominal's defect; for a small z they predict the nonlinear step."""
    A, lower, upper, _ = _term_matrix(mt.DynamicsConstraint(), swinging)
    np.testing.assert_array_equal(lower, upper)
    np.testing.assert_allclose(lower.reshape(swinging.n, kd.NX), swinging.residual)
    rng = np.random.default_rng(1)
    eps = 1e-6
    z, dx, du = _perturbed(swinging, rng)
    n, nominal = swinging.n, swinging.nominal
    du_forces = du[:, :12].reshape(n, 4, 3)
    after = kd.step(
        swinging.body,
        swinging.legs,
        kd.retract(nominal.take(slice(0, n)), eps * dx[:-1]),
        swinging.nominal_forces + eps * du_forces,
        swinging.nominal_joint_velocities + eps * du[:, 12:],
        swinging.dt,
    )
    # dx_k+1 - A dx_k - B du_k = residual: the next state's deviation from the nominal knot.
    predicted = (A @ (eps * z)).reshape(n, kd.NX) - eps * dx[1:]
    actual = kd.difference(after, nominal.take(slice(1, n + 1))) - swinging.residual
    np.testing.assert_allclose(-predicted / eps, actual / eps, atol=2e-4)


def test_contact_force_rows_are_the_contact_models(mpc, swinging):
    model = ContactModel(friction=0.5, f_min=10.0, f_max=400.0)
    A, lower, upper, columns = _term_matrix(mt.ContactForceConstraint(model), swinging)
    n = swinging.n
    rows = A.reshape(n, 4, 5, -1)
    k, i = 3, 1
    np.testing.assert_allclose(rows[k, i][:, columns.u[k, 3 * i : 3 * i + 3]], model.force_rows())
    expected_lower, expected_upper = model.force_bounds(swinging.stance)
    at_nominal = np.einsum("ab,kib->kia", model.force_rows(), swinging.nominal_forces)
    np.testing.assert_allclose(lower.reshape(n, 4, 5), expected_lower - at_nominal)
    np.testing.assert_allclose(upper.reshape(n, 4, 5), expected_upper - at_nominal)
    # At the nominal (z = 0) the rows hold where the nominal forces satisfy the model.
    assert not swinging.stance.all()


def test_foot_position_rows_equal_finite_differences_of_the_feet(mpc, swinging):
    """Swing-height and touchdown rows: the z and the half-space rows of the foot's first-order motion."""
    rng = np.random.default_rng(2)
    eps = 1e-7
    z, dx, _ = _perturbed(swinging, rng)
    moved = kd.retract(swinging.nominal, eps * dx)
    feet = kd.foot_positions_world(swinging.body, moved, swinging.legs(moved.joint_positions)[0])
    motion = (feet - swinging.linearization.feet_world)[1:] / eps  # (N, 4, 3)
    n = swinging.n

    A, lower, upper, _ = _term_matrix(mt.SwingHeightConstraint(0.01), swinging)
    np.testing.assert_allclose((A @ z).reshape(n, 4), motion[..., 2], atol=1e-5)
    swing = ~swinging.schedule[1:]
    height = swinging.terrain_height[1:] + 0.01 - swinging.linearization.feet_world[1:, :, 2]
    np.testing.assert_allclose(lower.reshape(n, 4)[swing], height[swing])
    assert np.all(np.isinf(lower.reshape(n, 4)[~swing])) and np.all(np.isinf(upper))

    term = mt.TouchdownConstraint.on(mpc.terrain, 0.04)
    A, lower, upper, _ = _term_matrix(term, swinging)
    touchdown = swinging.schedule[1:] & ~swinging.schedule[:-1]
    assert touchdown.sum() == 1
    k, i = (int(a[0]) for a in np.nonzero(touchdown))
    normals = term.normals[swinging.box[k + 1, i]]
    rows = (A @ z).reshape(n, 4, 4)
    np.testing.assert_allclose(rows[k, i], normals @ motion[k, i, :2], atol=1e-5)
    assert np.all(rows[~touchdown] == 0.0) and np.all(np.isinf(upper.reshape(n, 4, 4)[~touchdown]))
    # The nominal foot is on the stone: the rows hold at z = 0.
    assert np.all(upper.reshape(n, 4, 4)[k, i] >= 0.0)


def test_stance_velocity_rows_are_the_sensitivity_on_the_velocities(mpc, swinging):
    A, lower, upper, _ = _term_matrix(mt.StanceVelocityConstraint(), swinging)
    n = swinging.n
    rng = np.random.default_rng(3)
    z, dx, du = _perturbed(swinging, rng)
    velocity = np.concatenate([dx[:-1, 6:12], du[:, 12:]], axis=1)  # [c_dot, omega, q_dot] per stage
    stacked = np.concatenate(
        [
            np.broadcast_to(velocity[:, None, :6], (n, 4, 6)),
            velocity[:, 6:][:, np.stack(mpc.legs.leg_joints)],
        ],
        axis=-1,
    )
    expected = np.einsum("kiab,kib->kia", swinging.sensitivity[:-1], stacked)
    np.testing.assert_allclose((A @ z).reshape(n, 4, 3), expected, atol=1e-12)
    stance = swinging.stance
    np.testing.assert_array_equal(lower.reshape(n, 4, 3)[stance], upper.reshape(n, 4, 3)[stance])
    assert np.all(np.isinf(lower.reshape(n, 4, 3)[~stance]))


def test_cost_terms_are_their_documented_quadratics(mpc, swinging):
    rng = np.random.default_rng(4)
    z, dx, du = _perturbed(swinging, rng, 0.01)
    n = swinging.n

    def value(P, q, z):
        return 0.5 * z @ P @ z + q @ z

    # State tracking: 1/2 sum w |dx - (x_ref - x_bar)|^2 up to a constant.
    weights = mpc.settings.state_weights
    P, q, _ = _term_matrix(mt.StateTrackingCost(weights, 5.0), swinging, rows=False)
    w = np.tile(weights, (n + 1, 1))
    w[0], w[-1] = 0.0, 5.0 * weights
    expected = 0.5 * np.sum(w * ((dx - swinging.state_target) ** 2 - swinging.state_target**2))
    assert value(P, q, z) == pytest.approx(expected, rel=1e-9)

    # Swing feet: 1/2 sum w |M dx - (r_ref - r_bar)|^2 over swinging feet at knots 1..N.
    P, q, _ = _term_matrix(mt.SwingFootCost(1e4), swinging, rows=False)
    dr = swinging.linearization.foot_displacements(dx, mpc.legs.leg_joints)
    swing = ~swinging.schedule
    swing[0] = False
    target = swinging.feet_target
    expected = 0.5 * 1e4 * np.sum(swing[..., None] * ((dr - target) ** 2 - target**2))
    assert value(P, q, z) == pytest.approx(expected, rel=1e-9)

    # Inputs.
    P, q, _ = _term_matrix(mt.ForceCost(1e-4), swinging, rows=False)
    f_target = swinging.force_target.reshape(n, 12)
    expected = 0.5 * 1e-4 * np.sum((du[:, :12] - f_target) ** 2 - f_target**2)
    assert value(P, q, z) == pytest.approx(expected, rel=1e-9)
    P, q, _ = _term_matrix(mt.JointVelocityCost(10.0), swinging, rows=False)
    jv = swinging.joint_velocity_target
    expected = 0.5 * 10.0 * np.sum((du[:, 12:] - jv) ** 2 - jv**2)
    assert value(P, q, z) == pytest.approx(expected, rel=1e-9)


def test_the_cached_value_update_gives_the_qp_of_a_fresh_build(robot, mpc):
    first = build_mpc_qp(*_args(mpc, mpc.horizon(_measured(robot, mpc, 0.3))))  # records the layout
    horizon = mpc.horizon(_measured(robot, mpc, 1.05, offset=(0.01, -0.02, 0.0)))
    cached = build_mpc_qp(*_args(mpc, horizon))
    assert cached.layout is first.layout
    fresh = build_mpc_qp(*_args(mpc, horizon), layout=fresh_layout(*_args(mpc, horizon)))
    assert fresh.layout is not cached.layout
    for a, b in ((cached.P, fresh.P), (cached.A, fresh.A)):
        np.testing.assert_array_equal(a.indptr, b.indptr)
        np.testing.assert_array_equal(a.indices, b.indices)
        np.testing.assert_array_equal(a.data, b.data)
    for name in ("q", "lower", "upper", "scale"):
        np.testing.assert_array_equal(getattr(cached, name), getattr(fresh, name))
    assert cached.rows == fresh.rows


def test_terms_and_the_writer_refuse_bad_input(mpc, swinging):
    with pytest.raises(ValueError, match="weights"):
        mt.StateTrackingCost(np.ones(3), 1.0)
    with pytest.raises(ValueError, match="normals"):
        mt.TouchdownConstraint(0.04, np.zeros((0, 4, 2)), np.zeros((0, 4)))
    with pytest.raises(ValueError, match="residual"):
        iteration_dict = {name: getattr(swinging, name) for name in swinging.__dataclass_fields__}
        iteration_dict["residual"] = np.zeros((3, kd.NX))
        mt.IterationData(**iteration_dict)
    out = mt.QpWriter(recording=False, shapes=[(2, 3)])
    with pytest.raises(RuntimeError, match="layout changed"):
        out.diagonal(np.zeros((3, 3), dtype=int), np.zeros((3, 3), dtype=int), 1.0)
    costs, constraints = mpc_terms(mpc.settings, mpc.terrain)
    layout = mt.create_layout(costs, constraints, swinging, 1.0, ())
    shorter = {name: getattr(swinging, name) for name in swinging.__dataclass_fields__}
    with pytest.raises(ValueError, match="intervals"):
        mt.assemble(costs, constraints, _shortened(shorter), layout)
    with pytest.raises(ValueError, match="joint positions"):
        mpc.legs(np.zeros(12))
    with pytest.raises(ValueError, match="force rows 'forces'"):
        mt.create_layout(costs, constraints, swinging, 1.0, ("forces",))
    with pytest.raises(RuntimeError, match="blocks written"):
        mt.assemble(costs[:-1], constraints, swinging, layout)


def _shortened(fields: dict) -> mt.IterationData:
    """The same data one interval shorter."""
    out = dict(fields)
    out["nominal"] = fields["nominal"].take(slice(0, -1))
    for name in (
        "nominal_forces",
        "nominal_joint_velocities",
        "residual",
        "force_target",
        "joint_velocity_target",
    ):
        out[name] = fields[name][:-1]
    for name in ("sensitivity", "schedule", "state_target", "feet_target", "terrain_height", "box"):
        out[name] = fields[name][:-1]
    return mt.IterationData(**out)


def test_cost_terms_sum_to_the_objective_plus_its_constant(robot, mpc):
    """``MpcQP.cost_terms`` at any z equals 1/2 z'Pz + q'z (unscaled) plus the constant at z = 0."""
    fresh = MpcController(mpc.motion_reference, robot, mpc.terrain)
    fresh.iterate(_measured(robot, fresh, 1.0, offset=(0.0, 0.03, 0.0)))
    # Linearized about the shifted previous solution, not the reference: every target is off zero.
    qp = fresh.build(_measured(robot, fresh, 1.02, offset=(0.0, 0.03, 0.0)))
    upper = qp.P.toarray()
    hessian = upper + np.triu(upper, 1).T
    rng = np.random.default_rng(3)
    at_zero = qp.cost_terms(np.zeros(qp.n))
    for name in ("state_tracking", "swing_foot", "force", "joint_velocity"):
        assert at_zero[name] > 1.0, (name, at_zero[name])
    constant = sum(at_zero.values())
    for _ in range(3):
        y = rng.normal(scale=1e-2, size=qp.n)
        objective = 0.5 * y @ hessian @ y + qp.q @ y
        total = sum(qp.cost_terms(qp.scale * y).values())
        assert total == pytest.approx(objective + constant, rel=1e-9, abs=1e-9)
    assert set(at_zero) == {"state_tracking", "swing_foot", "force", "joint_velocity", "regularization"}
    with pytest.raises(ValueError, match="expected z of shape"):
        qp.cost_terms(np.zeros(3))
