"""``controller.scaling``: ANYmal C's tuned values are its own; another robot's follow the scaling laws."""

from __future__ import annotations

import math

import pytest

from controller.control.contact_model import ContactModel
from controller.control.external_wrench import ObserverSettings
from controller.control.inverse_dynamics import Gains
from controller.control.mpc_problem import MpcSettings
from controller.control.reference_clock import ClockSettings
from controller.control.touchdown import TouchdownSettings
from controller.harness.failures import FALL_HEIGHT, fall_height_m
from controller.scaling import RobotScale
from robots.model import load_robot


def test_anymal_c_gets_the_tuned_values_bit_for_bit():
    robot = load_robot("anymal_c")
    assert RobotScale.of(robot) == RobotScale(1.0, 1.0)
    assert Gains.for_robot(robot) == Gains()
    assert ContactModel.for_robot(robot) == ContactModel()
    assert MpcSettings.for_robot(robot) == MpcSettings()
    assert ObserverSettings.for_robot(robot) == ObserverSettings()
    assert TouchdownSettings.for_robot(robot) == TouchdownSettings()
    assert ClockSettings.for_robot(robot) == ClockSettings()
    assert fall_height_m(robot) == FALL_HEIGHT


def test_go2_follows_the_scaling_laws():
    robot = load_robot("go2")
    scale = RobotScale.of(robot)
    lam, mu = scale.length, scale.mass
    assert 0.6 < lam < 0.7 and 0.3 < mu < 0.32
    tuned, gains = Gains(), Gains.for_robot(robot)
    assert gains.kp_base == pytest.approx(tuned.kp_base / lam)
    assert gains.kd_swing == pytest.approx(tuned.kd_swing / math.sqrt(lam))
    assert gains.w_force == pytest.approx(tuned.w_force / mu**2) and gains.w_base == tuned.w_base
    contact = ContactModel.for_robot(robot)
    assert contact.f_max == pytest.approx(600.0 * mu) and contact.friction == ContactModel().friction
    mpc, reference = MpcSettings.for_robot(robot, rate_hz=25.0), MpcSettings()
    assert mpc.rate_hz == 25.0 and mpc.contact == contact
    assert mpc.w_position == pytest.approx(reference.w_position / lam**2)
    assert mpc.w_linear_velocity == pytest.approx(reference.w_linear_velocity / lam)
    assert mpc.w_angular_velocity == pytest.approx(reference.w_angular_velocity * lam)
    assert mpc.w_force == pytest.approx(reference.w_force / mu**2)
    assert mpc.touchdown_margin == pytest.approx(0.04 * lam) and mpc.w_orientation == reference.w_orientation
    observer = ObserverSettings.for_robot(robot)
    assert observer.estimate_limit_torque == pytest.approx(40.0 * mu * lam)
    assert observer.estimate_limit_force == ObserverSettings().estimate_limit_force  # body weights already
    assert TouchdownSettings.for_robot(robot).search_velocity == pytest.approx(0.3 * math.sqrt(lam))
    assert ClockSettings.for_robot(robot).stop_error_m == pytest.approx(0.10 * lam)
    assert fall_height_m(robot) == pytest.approx(FALL_HEIGHT * lam)
    assert fall_height_m(robot) < robot.standing_base_height - 0.1
