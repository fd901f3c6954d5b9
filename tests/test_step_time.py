"""``scenarios.step_time``: a push time as a step and a phase of the contact schedule, and the lift-offs."""

from __future__ import annotations

import numpy as np
import pytest

from scenarios.errors import FieldError, ScenarioError
from scenarios.step_time import MAX_STEP, StepTime, lift_off_times_s

# Two feet: foot 0 lifts at 0.2 s, foot 1 at 0.6 s, both together at 1.0 s (one step), to 1.2 s.
T = np.round(np.arange(0.0, 1.21, 0.1), 6)
CONTACT = np.ones((len(T), 2), dtype=bool)
CONTACT[2:4, 0] = False
CONTACT[6:8, 1] = False
CONTACT[10:12, :] = False


def test_lift_offs_are_the_first_samples_out_of_contact_and_feet_lifting_together_are_one_step():
    assert lift_off_times_s(T, CONTACT).tolist() == [0.2, 0.6, 1.0]


def test_a_motion_that_starts_in_swing_has_no_lift_off_at_its_first_sample():
    contact = CONTACT.copy()
    contact[0, 0] = False
    assert lift_off_times_s(T, contact).tolist() == [0.2, 0.6, 1.0]


@pytest.mark.parametrize(
    ("step", "phase", "expected"),
    [(0, 0.0, 0.2), (0, 0.5, 0.4), (1, 0.25, 0.7), (2, 0.5, 1.1)],  # the last step ends at the motion's end
)
def test_a_step_time_is_its_phase_of_the_way_from_a_lift_off_to_the_next(step, phase, expected):
    assert StepTime(step, phase).resolve(lift_off_times_s(T, CONTACT), 1.2) == pytest.approx(expected)


def test_a_step_the_motion_does_not_have_is_an_error_naming_the_count():
    with pytest.raises(ScenarioError, match=r"step 3: the motion has 3 steps \(0 to 2\)"):
        StepTime(3, 0.0).resolve(lift_off_times_s(T, CONTACT), 1.2)
    with pytest.raises(ScenarioError, match="has 0 steps"):
        StepTime(0, 0.0).resolve(np.zeros(0), 1.2)


@pytest.mark.parametrize(
    ("step", "phase", "key"),
    [(-1, 0.0, "step"), (MAX_STEP + 1, 0.0, "step"), (1.5, 0.0, "step"), (True, 0.0, "step"),
     (0, 1.0, "phase"), (0, -0.1, "phase"), (0, float("nan"), "phase"), (0, "half", "phase")],
)  # fmt: skip
def test_bad_steps_and_phases_are_refused_naming_the_field(step, phase, key):
    with pytest.raises(FieldError) as error:
        StepTime(step, phase)
    assert error.value.key == key


@pytest.mark.parametrize(
    "table", [{"step": 1}, {"phase": 0.5}, {"step": 1, "phase": 0.5, "leg": 0}, [1, 0.5]]
)
def test_a_step_time_table_needs_exactly_step_and_phase(table):
    with pytest.raises(FieldError, match=r"seconds, or \{ step = K, phase = P \}"):
        StepTime.of(table)


def test_a_step_time_table_round_trips():
    value = StepTime.of({"step": 4, "phase": 0.25})
    assert value == StepTime(4, 0.25) and StepTime.of(value.to_dict()) == value
