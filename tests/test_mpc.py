"""The MPC's real-time iterations: the solution satisfies the QP's constraints, steers back to the motion,
and a QP OSQP cannot solve keeps the previous solution."""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin
import pytest

from controller.control import kinodynamics as kd
from controller.control.mpc import MpcController
from controller.control.mpc_worker import MpcWorker
from controller.control.reference import MotionReference
from controller.errors import ControllerError
from controller.state import RobotState
from robots.inverse_kinematics import LegIK
from robots.joint_ranges import planning_joint_limits

from .conftest import PLATFORM, make_scenario
from .mpc_helpers import swing_motion


@pytest.fixture
def mpc(robot):
    scenario = make_scenario(boxes=PLATFORM)
    return MpcController(MotionReference(swing_motion(robot), robot), robot, scenario.terrain)


def _measured(robot, mpc, time_s, offset=(0.0, 0.0, 0.0), joints=None, v=None):
    """The motion's state at ``time_s`` with the torso moved by ``offset`` and the feet where they were."""
    sample = mpc.motion_reference.at(time_s)
    base = sample.base_position + np.asarray(offset)
    if joints is None:
        result = LegIK(robot, planning_joint_limits(robot)).solve(
            base, sample.base_quaternion_xyzw, sample.foot_positions, sample.joint_positions
        )
        joints = result.joint_positions
    q = robot.configuration(base, sample.base_quaternion_xyzw, joints)
    return RobotState(time=time_s, q=q, v=np.zeros(18) if v is None else v)


def _solve_qp(mpc, measured):
    qp = mpc.build(measured)
    result = mpc._solve(qp)
    return qp, result.x  # in the QP's (scaled) variables


@pytest.mark.parametrize("time_s", [0.2, 0.9, 1.2])
def test_the_solution_satisfies_the_qp_constraints(robot, mpc, time_s):
    qp, y = _solve_qp(mpc, _measured(robot, mpc, time_s, offset=(0.0, 0.02, 0.0)))
    value = qp.A @ y
    tolerance = 1e-3 + 1e-3 * np.abs(value).max()
    assert np.abs(value).max() < 10.0  # every row of order one: forces in units of the weight
    assert np.all(value >= qp.lower - tolerance) and np.all(value <= qp.upper + tolerance)
    z = qp.scale * y
    n = mpc.settings.intervals
    forces = qp.horizon.nominal_forces + z[n * kd.NX :].reshape(n, kd.NU)[:, :12].reshape(n, 4, 3)
    assert np.all(np.abs(forces[~qp.stance]) < 1.0)
    assert np.all(forces[qp.stance][:, 2] >= mpc.settings.contact.f_min - 1.0)


def test_the_prediction_starts_at_the_measured_state(robot, mpc):
    measured = _measured(robot, mpc, 0.5, offset=(0.01, -0.02, 0.005))
    mpc.iterate(measured)
    targets = mpc.prediction(0.5)
    np.testing.assert_allclose(targets.base_position, measured.q[:3], atol=1e-6)
    np.testing.assert_allclose(targets.joint_positions, measured.q[7:], atol=1e-6)


def test_the_prediction_interpolates_the_solution_between_its_knots(robot, mpc):
    measured = _measured(robot, mpc, 0.5, offset=(0.01, -0.02, 0.005))
    sol = mpc.iterate(measured)
    for k in (0, 3, 7):  # at a knot: the knot's values
        targets = mpc.prediction(sol.t0 + k * sol.dt)
        np.testing.assert_allclose(targets.base_position, sol.torso_position[k], atol=1e-12)
        np.testing.assert_allclose(targets.joint_positions, sol.states.joint_positions[k], atol=1e-12)
        rotation = pin.Quaternion(targets.base_quaternion_xyzw).toRotationMatrix()
        np.testing.assert_allclose(rotation, sol.states.rotation[k], atol=1e-12)
    k, a = 4, 0.3  # between knots: linear, and the rotation on the geodesic
    targets = mpc.prediction(sol.t0 + (k + a) * sol.dt)
    np.testing.assert_allclose(
        targets.base_position, (1 - a) * sol.torso_position[k] + a * sol.torso_position[k + 1], atol=1e-12
    )
    start, end = sol.states.rotation[k], sol.states.rotation[k + 1]
    expected = pin.exp3(a * pin.log3(end @ start.T)) @ start
    rotation = pin.Quaternion(targets.base_quaternion_xyzw).toRotationMatrix()
    np.testing.assert_allclose(rotation, expected, atol=1e-9)
    np.testing.assert_allclose(
        targets.base_linear_acceleration,
        (sol.states.com_velocity[k + 1] - sol.states.com_velocity[k]) / sol.dt,
        atol=1e-12,
    )


def test_the_mpc_steers_a_displaced_torso_back_to_the_motion(robot, mpc):
    measured = _measured(robot, mpc, 2.2, offset=(0.0, 0.04, 0.0))  # standing still from 2.4 s on
    solution = mpc.iterate(measured)
    times = solution.t0 + solution.dt * np.arange(solution.intervals + 1)
    reference = np.array([mpc.motion_reference.at(t).base_position for t in times])
    offset = solution.torso_position[:, 1] - reference[:, 1]
    assert offset[0] == pytest.approx(0.04, abs=1e-4)
    assert abs(offset[-1]) < 0.5 * abs(offset[0])
    # The sideways correction comes from tangential foot forces (the cost pulls toward vertical ones).
    assert solution.forces[:5, :, 1].sum(axis=1).mean() < -1.0


def test_iterations_warm_start_from_the_shifted_previous_solution(robot, mpc):
    first = mpc.iterate(_measured(robot, mpc, 0.5, offset=(0.0, 0.03, 0.0)))
    horizon = mpc.horizon(_measured(robot, mpc, 0.52, offset=(0.0, 0.03, 0.0)))
    # Knot 0 of the new horizon is the previous solution 20 ms in (between its knots 0 and 1).
    expected = 0.6 * first.states.com[0] + 0.4 * first.states.com[1]
    np.testing.assert_allclose(horizon.nominal.com[0], expected, atol=1e-9)
    assert len(mpc.stats.iteration_s) == 1


def test_targets_resolve_at_the_mpc_rate(robot, mpc):
    for tick in range(9):  # 9 ticks of 2.5 ms: 22.5 ms, so two MPC iterations at 50 Hz
        mpc.targets(0.4 + 0.0025 * tick, _measured(robot, mpc, 0.4 + 0.0025 * tick))
    assert len(mpc.stats.iteration_s) == 2


def test_an_infeasible_qp_keeps_the_previous_solution(robot, mpc):
    good = mpc.iterate(_measured(robot, mpc, 0.5))
    assert good is not None
    # Joints 3 rad beyond their limits cannot be brought back within one interval: infeasible.
    bad = _measured(robot, mpc, 0.52, joints=robot.joint_upper + 3.0)
    assert mpc.iterate(bad) is None
    assert mpc.stats.failed == 1 and mpc.solution is good
    assert "infeasible" in mpc.stats.last_failure or "maximum" in mpc.stats.last_failure
    assert mpc.stats.rejected == {mpc.stats.last_failure: 1}  # counted by reason (the report's)
    assert mpc.stats.rejected_at_s == [(0.52, mpc.stats.last_failure)]  # at the measured state's time


def test_without_any_solution_targets_raise(robot, mpc):
    bad = _measured(robot, mpc, 0.5, joints=robot.joint_upper + 3.0)
    with pytest.raises(ControllerError, match="no solution"):
        mpc.targets(0.5, bad)


def test_fresh_controllers_give_identical_iterations(robot):
    # The same measurements give bit-identical solutions whatever ran before in the process: the OSQP
    # adapter fixes the rho interval (OSQP's default depends on timing) and starts the dual iterate at 0.
    scenario = make_scenario(boxes=PLATFORM)
    runs = []
    for _ in range(3):
        mpc = MpcController(MotionReference(swing_motion(robot), robot), robot, scenario.terrain)
        solutions = [
            mpc.iterate(_measured(robot, mpc, 0.4 + 0.02 * k, offset=(0.0, 0.02, 0.0))) for k in range(4)
        ]
        runs.append(np.concatenate([s.forces.ravel() for s in solutions]))
    assert np.array_equal(runs[0], runs[1])
    assert np.array_equal(runs[1], runs[2])


def test_the_asynchronous_mpc_solves_in_a_child_and_hands_over_the_same_solution(robot):
    # Until the spawned child is ready the loop solves; then the child, from the horizon the loop took.
    # Given the same measurements, the child's solution is the loop's within OSQP's tolerance (not bit for
    # bit: the child's OSQP instance did not adapt its step size on the loop's earlier iterations).
    scenario = make_scenario(boxes=PLATFORM)
    reference = MotionReference(swing_motion(robot), robot)
    inline = MpcController(reference, robot, scenario.terrain)
    child = MpcController(reference, robot, scenario.terrain, asynchronous=True)
    try:
        assert child._worker.poll_ready(timeout_s=120.0)
        for k in range(3):
            t = 0.4 + 0.02 * k
            inline.targets(t, _measured(robot, inline, t, offset=(0.0, 0.02, 0.0)))
            child.targets(t, _measured(robot, child, t, offset=(0.0, 0.02, 0.0)))
            if child._worker.busy:  # wait for the child: compare like for like
                child._take(child._worker.wait())
            # Each within about 1 N of the exact solution (OSQP's 1e-3 in body weights, about 0.5 N a row).
            np.testing.assert_allclose(child.solution.forces, inline.solution.forces, atol=2.0)  # [N]
            np.testing.assert_allclose(
                child.solution.torso_position, inline.solution.torso_position, atol=1e-3
            )
        assert child._worker._process.pid != os.getpid()
        assert len(child.stats.iteration_s) == 3 and child.stats.skipped == 0
        assert len(child.stats.handover_s) == 2  # the first iteration ran in the loop
    finally:
        child.close()
    child.close()  # idempotent
    assert child._worker is None


@pytest.fixture
def async_mpc(robot):
    """An asynchronous MPC on the swing motion, its child stopped after the test."""
    scenario = make_scenario(boxes=PLATFORM)
    mpc = MpcController(
        MotionReference(swing_motion(robot), robot), robot, scenario.terrain, asynchronous=True
    )
    yield mpc
    mpc.close()


def test_until_the_child_is_ready_the_loop_solves(robot, async_mpc):
    mpc = async_mpc
    mpc._worker.ready = False  # as if it were still starting
    mpc._worker.poll_ready = lambda timeout_s=0.0: False
    for k in range(3):
        mpc.targets(0.4 + 0.02 * k, _measured(robot, mpc, 0.4 + 0.02 * k))
    assert len(mpc.stats.iteration_s) == 3 and mpc.stats.handover_s == [] and not mpc._worker.busy


def test_an_iteration_due_while_the_child_solves_is_skipped_and_close_takes_the_last(robot, async_mpc):
    mpc = async_mpc
    assert mpc._worker.poll_ready(timeout_s=120.0)
    mpc.targets(0.4, _measured(robot, mpc, 0.4))  # in the loop: the first solution
    first = mpc.solution
    mpc.targets(0.42, _measured(robot, mpc, 0.42))  # submitted
    assert mpc._worker.busy
    mpc.targets(0.44, _measured(robot, mpc, 0.44))  # due again: skipped unless already received
    mpc.close()  # waits for the child's iteration and takes it
    assert len(mpc.stats.iteration_s) + mpc.stats.skipped == 3
    assert mpc.solution is not first and mpc.solution.t0 >= 0.42


def _refusing_solver():
    """A child solver whose every iteration fails (module level: the spawned child imports it)."""
    return _refuse


def _refuse(horizon):
    raise ControllerError("OSQP refused the QP")


def _unbuildable_solver():
    raise ControllerError("no robot 'spot'")


def test_the_childs_errors_are_raised_in_the_loop():
    worker = MpcWorker(_refusing_solver, ())
    try:
        assert worker.poll_ready(timeout_s=120.0)
        worker.submit("a horizon")
        with pytest.raises(ControllerError, match="refused"):
            worker.wait()
        assert not worker.busy
    finally:
        worker.close()
    broken = MpcWorker(_unbuildable_solver, ())
    try:
        with pytest.raises(ControllerError, match="spot"):
            broken.poll_ready(timeout_s=120.0)
    finally:
        broken.close()


def test_a_dead_child_is_a_controller_error(robot, async_mpc):
    mpc = async_mpc
    assert mpc._worker.poll_ready(timeout_s=120.0)
    mpc.targets(0.4, _measured(robot, mpc, 0.4))
    mpc._worker._process.kill()
    mpc._worker._process.join()
    with pytest.raises(ControllerError, match="worker process"):
        mpc.targets(0.42, _measured(robot, mpc, 0.42))  # due: sent to the dead child, or
        mpc.targets(0.4225, _measured(robot, mpc, 0.4225))  # its answer polled at the next tick
