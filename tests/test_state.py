"""Tests of controller.state: the state type the controllers read, and its rotation."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controller.state import RobotState, frozen_array, rotation_from_xyzw


def _state(**changes) -> RobotState:
    q = np.zeros(19)
    q[6] = 1.0
    values = {"time": 0.0, "q": q, "v": np.zeros(18), **changes}
    return RobotState(**values)


def test_rotation_equals_pinocchio_at_random_quaternions() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        xyzw = rng.normal(size=4)
        expected = pin.Quaternion(xyzw / np.linalg.norm(xyzw)).toRotationMatrix()
        assert rotation_from_xyzw(xyzw) == pytest.approx(expected, abs=1e-12)
        assert rotation_from_xyzw(3.0 * xyzw) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    ("quaternion", "match"),
    [(np.zeros(4), "nonzero"), (np.array([0.0, 0.0, np.nan, 1.0]), "finite"), (np.ones(3), "4 finite")],
)
def test_bad_quaternions_raise(quaternion: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        rotation_from_xyzw(quaternion)


def test_world_frame_velocities_rotate_the_base_frame_ones() -> None:
    yaw = 0.7
    q = np.zeros(19)
    q[3:7] = [0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]
    v = np.zeros(18)
    v[0] = 1.0  # forward in the base frame
    v[5] = 0.3  # yaw rate
    state = RobotState(time=1.5, q=q, v=v)
    assert state.base_linear_velocity_world == pytest.approx([np.cos(yaw), np.sin(yaw), 0.0])
    assert state.base_angular_velocity_world == pytest.approx([0.0, 0.0, 0.3])
    assert state.base_rotation == pytest.approx(pin.rpy.rpyToMatrix(0.0, 0.0, yaw))


def test_arrays_are_read_only_copies() -> None:
    q = np.zeros(19)
    q[6] = 1.0
    state = RobotState(time=0.0, q=q, v=np.zeros(18))
    q[0] = 5.0
    assert state.q[0] == 0.0
    with pytest.raises(ValueError):
        state.q[0] = 1.0


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"q": np.zeros(18)}, r"q: expected shape \(19,\)"),
        ({"v": np.zeros(19)}, r"v: expected shape \(18,\)"),
        ({"time": float("nan")}, "time: expected a finite number"),
        ({"foot_contact": [True, False]}, r"foot_contact: expected shape \(4,\)"),
    ],
)
def test_bad_states_raise(changes: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _state(**changes)


def test_frozen_array_names_the_field() -> None:
    with pytest.raises(ValueError, match=r"force: expected shape \(3,\), got \(2,\)"):
        frozen_array([1.0, 2.0], (3,), "force")
