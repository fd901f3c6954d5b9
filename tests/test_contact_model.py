"""The contact model shared by the controller QPs: gravity, friction pyramid, force bounds, even split."""

import math

import numpy as np
import pytest

from controller.control.contact_model import (
    GRAVITY_WORLD,
    ROWS_PER_FOOT,
    STANDARD_GRAVITY,
    ContactModel,
)
from controller.errors import ControllerInputError


def test_gravity_points_down_and_cannot_be_changed():
    np.testing.assert_array_equal(GRAVITY_WORLD, [0.0, 0.0, -STANDARD_GRAVITY])
    with pytest.raises(ValueError):
        GRAVITY_WORLD[2] = 0.0


def test_the_force_rows_are_the_inscribed_pyramid_and_the_normal_force():
    model = ContactModel(friction=0.8)
    rows = model.force_rows()
    assert rows.shape == (ROWS_PER_FOOT, 3)
    slope = 0.8 / math.sqrt(2.0)
    assert model.pyramid_slope == pytest.approx(slope)
    np.testing.assert_array_equal(rows[4], [0.0, 0.0, 1.0])
    lower, upper = model.force_bounds(np.array(True))
    for force, inside in [
        ([slope * 10.0, slope * 10.0, 10.0], True),  # a corner of the pyramid, inside the cone
        ([0.0, 0.0, 10.0], True),
        ([slope * 10.0 + 0.01, 0.0, 10.0], False),
        ([0.0, -slope * 10.0 - 0.01, 10.0], False),
        ([0.0, 0.0, -1.0], False),  # pulling
    ]:
        value = rows @ np.array(force)
        assert bool(np.all(value >= lower - 1e-12) and np.all(value <= upper + 1e-12)) == inside, force


def test_the_pyramid_lies_inside_the_friction_cone():
    model = ContactModel(friction=0.6)
    rows = model.force_rows()
    rng = np.random.default_rng(0)
    forces = rng.uniform([-50, -50, 0], [50, 50, 100], size=(2000, 3))
    in_pyramid = np.all(forces @ rows[:4].T <= 0.0, axis=1)
    assert in_pyramid.any()
    tangential = np.linalg.norm(forces[in_pyramid, :2], axis=1)
    assert np.all(tangential <= model.friction * forces[in_pyramid, 2] + 1e-9)


def test_force_bounds_of_stance_and_swing_feet():
    model = ContactModel(f_min=5.0, f_max=300.0)
    lower, upper = model.force_bounds(np.array([[True, False, True, True]]))
    assert lower.shape == upper.shape == (1, 4, ROWS_PER_FOOT)
    np.testing.assert_array_equal(lower[0, :, 4], [5.0, 0.0, 5.0, 5.0])
    np.testing.assert_array_equal(upper[0, :, 4], [300.0, 0.0, 300.0, 300.0])
    assert np.all(lower[..., :4] == -np.inf) and np.all(upper[..., :4] == 0.0)
    # A swing foot: f_z = 0 and the pyramid rows <= 0 leave only f = 0.
    rows = model.force_rows()
    assert np.all(rows @ np.zeros(3) <= upper[0, 1]) and not np.all(rows @ [1.0, 0.0, 0.0] <= upper[0, 1])


def test_the_even_split_carries_the_weight_on_the_stance_feet():
    model = ContactModel()
    forces = model.even_split(50.0, np.array([True, True, False, True]))
    assert forces.shape == (4, 3)
    np.testing.assert_allclose(
        forces[:, 2], [50.0 * STANDARD_GRAVITY / 3] * 2 + [0.0] + [50.0 * STANDARD_GRAVITY / 3]
    )
    assert np.all(forces[:, :2] == 0.0)
    np.testing.assert_array_equal(model.even_split(50.0, np.zeros(4, dtype=bool)), np.zeros((4, 3)))
    batch = model.even_split(50.0, np.ones((7, 4), dtype=bool))
    assert batch.shape == (7, 4, 3) and batch[..., 2].sum(axis=-1) == pytest.approx(
        [50.0 * STANDARD_GRAVITY] * 7
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"friction": 0.0}, "friction"),
        ({"friction": float("nan")}, "friction"),
        ({"f_min": -1.0}, "f_min"),
        ({"f_min": float("inf"), "f_max": float("inf")}, "f_min"),
        ({"f_min": 10.0, "f_max": 10.0}, "f_max"),
        ({"f_max": float("inf")}, "f_max"),
    ],
)
def test_bad_contact_models_are_refused(kwargs, match):
    with pytest.raises(ControllerInputError, match=match):
        ContactModel(**kwargs)
