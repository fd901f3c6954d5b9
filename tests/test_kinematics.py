"""CasADi kinematics against Pinocchio, and its Jacobian against finite differences."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from planner.kinematics import kinematics_function, kinematics_function_rpy, rotation_rpy
from robots.model import load_robot


@pytest.fixture(scope="module")
def robot():
    return load_robot("anymal_c")


def _random_configuration(robot, rng):
    q = pin.randomConfiguration(
        robot.model, robot.model.lowerPositionLimit.clip(-3, 3), robot.model.upperPositionLimit.clip(-3, 3)
    )
    q[:3] = rng.uniform(-2, 2, 3)
    return q


def test_feet_and_com_equal_pinocchio_at_100_random_configurations(robot):
    rng = np.random.default_rng(0)
    fk = kinematics_function(robot)
    data = robot.create_data()
    for _ in range(100):
        q = _random_configuration(robot, rng)
        rotation = pin.Quaternion(q[3:7]).normalized().toRotationMatrix()
        feet, com = fk(q[:3], rotation, q[7:])
        np.testing.assert_allclose(np.array(feet).T, robot.foot_positions(q, data), atol=1e-9)
        np.testing.assert_allclose(np.array(com).ravel(), robot.center_of_mass(q, data), atol=1e-9)


def test_rpy_rotation_equals_pinocchio(robot):
    rng = np.random.default_rng(1)
    rpy = ca.SX.sym("rpy", 3)
    f = ca.Function("r", [rpy], [rotation_rpy(rpy)])
    for _ in range(50):
        angles = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi])
        np.testing.assert_allclose(np.array(f(angles)), pin.rpy.rpyToMatrix(angles), atol=1e-12)


def test_foot_jacobian_matches_finite_differences(robot):
    rng = np.random.default_rng(2)
    fk = kinematics_function_rpy(robot)
    x = ca.SX.sym("x", 18)
    feet, com = fk(x[:3], x[3:6], x[6:])
    out = ca.vertcat(ca.vec(feet), com)
    f = ca.Function("f", [x], [out])
    jac = ca.Function("j", [x], [ca.jacobian(out, x)])
    for _ in range(10):
        x0 = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-0.5, 0.5, 3), rng.uniform(-1.5, 1.5, 12)])
        analytic = np.array(jac(x0))
        eps = 1e-6
        numeric = np.column_stack(
            [(np.array(f(x0 + eps * e)) - np.array(f(x0 - eps * e))).ravel() / (2 * eps) for e in np.eye(18)]
        )
        np.testing.assert_allclose(analytic, numeric, atol=1e-7)
