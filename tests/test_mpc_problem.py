"""The MPC's QP, built without a solver: its friction-cone, stance-velocity and touchdown rows, its bounds."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controller.control import kinodynamics as kd
from controller.control.contact_model import ContactModel
from controller.control.mpc import MpcController
from controller.control.mpc_problem import MpcSettings, u_index, x_index
from controller.control.reference import MotionReference
from controller.errors import ControllerInputError
from controller.state import RobotState

from .conftest import PLATFORM, make_scenario
from .mpc_helpers import swing_motion


@pytest.fixture(scope="module")
def platform():
    return make_scenario(boxes=PLATFORM)


@pytest.fixture(scope="module")
def mpc(robot, platform):
    return MpcController(MotionReference(swing_motion(robot), robot), robot, platform.terrain)


def _measured(robot, mpc, time_s, offset=(0.0, 0.0, 0.0), v=None):
    sample = mpc.motion_reference.at(time_s)
    q = robot.configuration(
        sample.base_position + np.asarray(offset), sample.base_quaternion_xyzw, sample.joint_positions
    )
    return RobotState(time=time_s, q=q, v=np.zeros(18) if v is None else v)


def test_the_qp_has_the_documented_size(robot, mpc):
    qp = mpc.build(_measured(robot, mpc, 0.5))
    n = mpc.settings.intervals
    assert n >= 20 and mpc.settings.horizon_s == 1.0
    assert qp.P.shape == (n * kd.NX + n * kd.NU,) * 2
    assert qp.rows["dynamics"].stop - qp.rows["dynamics"].start == n * kd.NX
    assert np.all(qp.lower <= qp.upper)
    # Upper triangular, as OSQP expects.
    rows, cols = qp.P.nonzero()
    assert np.all(rows <= cols)


def test_the_sparsity_pattern_does_not_depend_on_the_schedule(robot, mpc):
    standing = mpc.build(_measured(robot, mpc, 1.8))
    swinging = mpc.build(_measured(robot, mpc, 1.1))
    assert standing.stance.all() and not swinging.stance.all()
    for a, b in ((standing.P, swinging.P), (standing.A, swinging.A)):
        np.testing.assert_array_equal(a.indptr, b.indptr)
        np.testing.assert_array_equal(a.indices, b.indices)


def test_friction_rows_are_the_inscribed_pyramid_on_stance_feet_and_zero_on_swing_feet(robot, mpc):
    qp = mpc.build(_measured(robot, mpc, 1.0))
    n, mu = mpc.settings.intervals, mpc.settings.contact.friction / np.sqrt(2)
    rows = np.arange(qp.rows["friction"].start, qp.rows["friction"].stop).reshape(n, 4, 5)
    stance = qp.stance
    assert not stance.all() and stance.any()
    nominal = qp.horizon.nominal_forces
    dense = qp.A.tocsr()
    for k in range(n):
        for i in range(4):
            block = dense[rows[k, i]].toarray()
            columns = u_index(k, n)[3 * i : 3 * i + 3]
            others = np.delete(block, columns, axis=1)
            assert not others.any()
            np.testing.assert_allclose(
                block[:, columns], [[1, 0, -mu], [-1, 0, -mu], [0, 1, -mu], [0, -1, -mu], [0, 0, 1]]
            )

            def feasible(force, k=k, i=i):
                y = np.zeros(qp.P.shape[0])  # the QP's variables: forces in units of the weight
                columns = u_index(k, n)[3 * i : 3 * i + 3]
                y[columns] = (force - nominal[k, i]) / qp.scale[columns]
                value = dense[rows[k, i]] @ y
                return bool(
                    np.all(value >= qp.lower[rows[k, i]] - 1e-9)
                    and np.all(value <= qp.upper[rows[k, i]] + 1e-9)
                )

            if stance[k, i]:
                assert feasible(np.array([0.3 * 100 * mu, -0.5 * 100 * mu, 100.0]))
                assert not feasible(np.array([1.1 * 100 * mu, 0.0, 100.0]))  # outside the pyramid
                assert not feasible(np.array([0.0, 0.0, 1.0]))  # below f_min
                assert not feasible(np.array([0.0, 0.0, mpc.settings.contact.f_max + 1]))
            else:
                assert feasible(np.zeros(3))
                assert not feasible(np.array([0.0, 0.0, 1.0]))
                assert not feasible(np.array([1.0, 0.0, 0.0]))


def test_stance_velocity_rows_are_the_foot_velocity_of_the_model(robot, mpc):
    qp = mpc.build(_measured(robot, mpc, 0.3))
    n = mpc.settings.intervals
    rows = np.arange(qp.rows["stance_velocity"].start, qp.rows["stance_velocity"].stop).reshape(n, 4, 3)
    rng = np.random.default_rng(0)
    k = 3
    z = np.zeros(qp.P.shape[0])
    x, u = x_index(k, n), u_index(k, n)
    com_velocity, omega, joint_velocity = rng.normal(size=3), rng.normal(size=3), rng.normal(size=12)
    nominal = qp.horizon.nominal.take(slice(k, k + 1))
    z[x[kd.CD]] = com_velocity - nominal.com_velocity[0]
    z[x[kd.OM]] = omega - nominal.angular_velocity[0]
    z[u[kd.QD]] = joint_velocity - qp.horizon.nominal_joint_velocities[k]
    # The rows give A z = v_foot - v_foot(nominal): compare v_foot with a finite difference of the kinematics.
    eps = 1e-7
    moved = kd.KnotStates(
        nominal.com + eps * com_velocity,
        np.array([pin.exp3(eps * omega) @ nominal.rotation[0]]),
        nominal.com_velocity,
        nominal.angular_velocity,
        nominal.joint_positions + eps * joint_velocity,
    )
    feet_before = kd.foot_positions_world(mpc.body, nominal, mpc.legs(nominal.joint_positions)[0])
    feet_after = kd.foot_positions_world(mpc.body, moved, mpc.legs(moved.joint_positions)[0])
    velocity = (feet_after - feet_before)[0] / eps
    dense = qp.A.tocsr()
    for i in range(4):
        lower = qp.lower[rows[k, i]]
        # For stance feet the bounds are -v_foot(nominal): A z - lower = v_foot.
        assert qp.stance[k, i]
        np.testing.assert_allclose(dense[rows[k, i]] @ z - lower, velocity[i], atol=1e-5)
        np.testing.assert_array_equal(qp.lower[rows[k, i]], qp.upper[rows[k, i]])


def test_swing_feet_have_free_velocity_and_a_height_bound(robot, mpc):
    qp = mpc.build(_measured(robot, mpc, 1.0))
    n = mpc.settings.intervals
    velocity = np.arange(qp.rows["stance_velocity"].start, qp.rows["stance_velocity"].stop).reshape(n, 4, 3)
    height = np.arange(qp.rows["swing_height"].start, qp.rows["swing_height"].stop).reshape(n, 4)
    for k in range(n):
        for i in range(4):
            if not qp.stance[k, i]:
                assert np.all(np.isinf(qp.lower[velocity[k, i]])) and np.all(
                    np.isinf(qp.upper[velocity[k, i]])
                )
    swing_next = ~mpc.reference.contact[qp.horizon.grid[1:]]
    assert swing_next.any()
    assert np.all(np.isfinite(qp.lower[height][swing_next]))
    assert np.all(np.isinf(qp.lower[height][~swing_next]))


def test_touchdown_rows_keep_the_foot_on_its_planned_stone(robot, mpc, platform):
    qp = mpc.build(_measured(robot, mpc, 1.0))
    n = mpc.settings.intervals
    rows = np.arange(qp.rows["touchdown"].start, qp.rows["touchdown"].stop).reshape(n, 4, 4)
    contact = mpc.reference.contact[qp.horizon.grid]
    touchdown = contact[1:] & ~contact[:-1]
    assert touchdown.sum() == 1
    k, i = (int(a[0]) for a in np.nonzero(touchdown))
    bounds = qp.upper[rows[k, i]]
    assert np.all(np.isfinite(bounds))
    assert np.all(np.isinf(np.delete(qp.upper[rows].reshape(n * 4, 4), k * 4 + i, axis=0)))
    # Moving the foot by 2 m in x (through the COM) leaves the 3 m platform; staying keeps it on.
    dense = qp.A.tocsr()
    z = np.zeros(qp.P.shape[0])
    assert np.all(dense[rows[k, i]] @ z <= bounds + 1e-9)
    z[x_index(k + 1, n)[0]] = 2.0
    assert np.any(dense[rows[k, i]] @ z > bounds)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"intervals": 10}, r"intervals: expected an integer >= 20, got 10"),
        ({"intervals": 20.0}, "intervals: expected an integer"),
        ({"rate_hz": 0.0}, r"rate_hz: expected a finite number > 0, got 0.0"),
        ({"horizon_s": float("nan")}, "horizon_s"),
        ({"w_foot": -1.0}, r"w_foot: expected a finite number >= 0"),
        ({"terminal_factor": float("inf")}, "terminal_factor"),
        ({"osqp_max_iter": 0}, "osqp_max_iter"),
        ({"measurement_gain_pose": 1.5}, r"measurement_gain_pose: expected a number in \(0, 1\]"),
        ({"contact": 0.6}, "expected a ContactModel"),
    ],
)
def test_bad_settings_are_refused(changes, match):
    with pytest.raises(ControllerInputError, match=match):
        MpcSettings(**changes)


def test_settings_are_checked():
    with pytest.raises(ControllerInputError, match="f_max"):
        MpcSettings(contact=ContactModel(f_min=10.0, f_max=5.0))
    assert MpcSettings(contact=ContactModel(friction=0.4)).contact.pyramid_slope == pytest.approx(
        0.4 / np.sqrt(2)
    )
    assert MpcSettings().dt == pytest.approx(0.05)


def test_the_reference_grid_has_the_terrain_height_and_stone_of_every_foot(mpc, platform):
    reference, terrain = mpc.reference, platform.terrain
    for g in range(0, len(reference.contact), 7):
        for i in range(4):
            foot = reference.feet_world[g, i]
            assert reference.terrain_height[g, i] == terrain.height_at(foot[:2])
            expected = 0 if reference.contact[g, i] and terrain.boxes[0].contains_xy(foot) else -1
            assert reference.box[g, i] == expected
