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


def test_an_owning_state_freezes_its_arrays_in_place() -> None:
    q, v, contact = np.zeros(19), np.zeros(18), np.array([True, False, True, True])
    q[6] = 1.0
    state = RobotState.owning(0.5, q, v, contact)
    assert state.q is q and state.v is v and state.foot_contact is contact
    assert not q.flags.writeable and not contact.flags.writeable
    np.testing.assert_array_equal(state.q, RobotState(time=0.5, q=q, v=v).q)


@pytest.mark.parametrize(
    "q",
    [
        np.zeros((2, 19))[0],  # a view of other memory
        np.zeros(19, dtype=np.float32),  # not float64
        [0.0] * 19,  # not an array
    ],
)
def test_an_owning_state_copies_what_it_cannot_own(q) -> None:
    state = RobotState.owning(0.0, q, np.zeros(18))
    assert state.q is not q and state.q.dtype == np.float64 and not state.q.flags.writeable
    if isinstance(q, np.ndarray):
        assert q.flags.writeable  # left alone


@pytest.mark.parametrize(
    ("arguments", "match"),
    [
        ((0.0, np.zeros(18), np.zeros(18)), r"q: expected shape \(19,\)"),
        ((float("nan"), np.zeros(19), np.zeros(18)), "time: expected a finite number"),
        ((0.0, np.zeros(19), np.zeros(18), np.ones(3, dtype=bool)), r"foot_contact: expected shape \(4,\)"),
    ],
)
def test_an_owning_state_checks_as_the_constructor(arguments: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RobotState.owning(*arguments)
