"""Late touchdowns: a scheduled-stance foot in the air steps down as a swing foot until it touches."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control.targets import Targets
from controller.control.touchdown import TouchdownHandler, TouchdownSettings
from controller.errors import ControllerInputError
from controller.state import RobotState

FEET = np.array([[0.3, 0.2, 0.0], [0.3, -0.2, 0.0], [-0.3, 0.2, 0.0], [-0.3, -0.2, 0.0]])


def _targets(contact, forces=True) -> Targets:
    return Targets(
        np.array([0.0, 0.0, 0.5]),
        np.array([0.0, 0.0, 0.0, 1.0]),
        np.zeros(3),
        np.zeros(3),
        np.zeros(3),
        np.zeros(3),
        np.zeros(12),
        np.zeros(12),
        FEET.copy(),
        np.full((4, 3), 0.1),
        np.full((4, 3), 0.2),
        np.asarray(contact, dtype=bool),
        np.tile([0.0, 0.0, 150.0], (4, 1)) if forces else None,
    )


def _measured(time_s: float, sensed) -> RobotState:
    q = np.zeros(19)
    q[6] = 1.0
    return RobotState(
        time=time_s, q=q, v=np.zeros(18), foot_contact=None if sensed is None else np.array(sensed)
    )


THREE = [True, True, True, False]
FOUR = [True, True, True, True]


def test_the_initial_stance_counts_as_landed_and_changes_nothing():
    handler = TouchdownHandler()
    targets = _targets(FOUR)
    out = handler.adjust(0.0, targets, _measured(0.0, [False] * 4))
    assert out is targets
    assert handler.stats.late == 0


def test_without_contact_sensing_the_targets_pass_through():
    handler = TouchdownHandler()
    handler.adjust(0.0, _targets(THREE), _measured(0.0, None))
    targets = _targets(FOUR)
    assert handler.adjust(0.1, targets, _measured(0.1, None)) is targets


def test_a_late_foot_is_a_swing_foot_stepping_down_until_it_touches():
    settings = TouchdownSettings(search_velocity=0.3, search_depth=0.02)
    handler = TouchdownHandler(settings)
    handler.adjust(0.0, _targets(THREE), _measured(0.0, THREE))
    out = handler.adjust(1.0, _targets(FOUR), _measured(1.0, THREE))  # scheduled touchdown, in the air
    assert out.contact.tolist() == THREE
    assert out.contact_forces[3] == pytest.approx(np.zeros(3))
    assert out.contact_forces[:3] == pytest.approx(np.tile([0.0, 0.0, 150.0], (3, 1)))
    assert out.foot_positions[3] == pytest.approx(FEET[3] - [0.0, 0.0, 0.02])
    assert out.foot_velocities[3] == pytest.approx([0.0, 0.0, -0.3])
    assert out.foot_accelerations[3] == pytest.approx(np.zeros(3))
    assert out.foot_positions[:3] == pytest.approx(FEET[:3])  # the others are untouched
    out = handler.adjust(1.1, _targets(FOUR), _measured(1.1, THREE))  # still in the air: deeper
    assert out.foot_positions[3, 2] == pytest.approx(-0.02 - 0.3 * 0.1)
    out = handler.adjust(1.15, _targets(FOUR), _measured(1.15, FOUR))  # touched
    assert out.contact.tolist() == FOUR
    assert out.foot_positions == pytest.approx(FEET)
    assert handler.stats.late == 1
    assert handler.stats.longest_late_s == pytest.approx(0.15)
    # A bounce does not make it a swing foot again within the same stance phase.
    out = handler.adjust(1.2, _targets(FOUR), _measured(1.2, THREE))
    assert out.contact.tolist() == FOUR


def test_a_foot_that_touches_on_time_is_not_late_and_a_new_stance_phase_latches_anew():
    handler = TouchdownHandler()
    handler.adjust(0.0, _targets(THREE), _measured(0.0, THREE))
    assert handler.adjust(1.0, _targets(FOUR), _measured(1.0, FOUR)).contact.tolist() == FOUR
    handler.adjust(2.0, _targets(THREE), _measured(2.0, FOUR))  # lift-off (the sensor lags)
    out = handler.adjust(3.0, _targets(FOUR), _measured(3.0, THREE))  # the next touchdown is late
    assert out.contact.tolist() == THREE
    assert handler.stats.late == 1


def test_a_stance_that_ends_with_the_foot_never_down_is_missed_not_landed():
    handler = TouchdownHandler()
    handler.adjust(0.0, _targets(THREE), _measured(0.0, THREE))
    handler.adjust(1.0, _targets(FOUR), _measured(1.0, THREE))
    handler.adjust(1.5, _targets(THREE), _measured(1.5, THREE))  # lift-off, never touched
    assert handler.stats.late == 1 and handler.stats.missed == 1
    assert handler.stats.longest_late_s == 0.0


def test_two_late_feet_step_down_each_from_its_own_scheduled_touchdown():
    settings = TouchdownSettings(search_velocity=0.3, search_depth=0.02)
    handler = TouchdownHandler(settings)
    two = [True, True, False, False]
    handler.adjust(0.0, _targets(two), _measured(0.0, two))
    handler.adjust(1.0, _targets(THREE), _measured(1.0, two))
    out = handler.adjust(1.05, _targets(FOUR), _measured(1.05, two))
    assert out.contact.tolist() == two
    assert out.foot_positions[2, 2] == pytest.approx(-0.02 - 0.3 * 0.05)
    assert out.foot_positions[3, 2] == pytest.approx(-0.02)
    out = handler.adjust(1.1, _targets(FOUR), _measured(1.1, THREE))  # the third foot is down
    assert out.contact.tolist() == THREE
    assert out.foot_positions[3, 2] == pytest.approx(-0.02 - 0.3 * 0.05)
    assert handler.stats.late == 2 and handler.stats.longest_late_s == pytest.approx(0.1)


def test_forces_none_stay_none():
    handler = TouchdownHandler()
    handler.adjust(0.0, _targets(THREE, forces=False), _measured(0.0, THREE))
    out = handler.adjust(1.0, _targets(FOUR, forces=False), _measured(1.0, THREE))
    assert out.contact_forces is None and out.contact.tolist() == THREE


@pytest.mark.parametrize(
    "kwargs", [{"search_velocity": 0.0}, {"search_velocity": float("nan")}, {"search_depth": -0.01}]
)
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ControllerInputError):
        TouchdownSettings(**kwargs)
