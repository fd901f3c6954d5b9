"""The contact model every controller QP shares: gravity, the friction pyramid and the normal-force bounds.

The inverse dynamics and the MPC constrain each foot's force ``f = (f_x, f_y, f_z)`` (world frame [N]) the
same way, with five rows ``G f``:

* four rows of the friction pyramid inscribed in the cone ``|f_t| <= mu f_z``: ``+-f_x - mu' f_z <= 0`` and
  ``+-f_y - mu' f_z <= 0`` with ``mu' = mu / sqrt(2)``;
* one row ``f_z`` bounded by ``[f_min, f_max]`` for a stance foot.

A swing foot's rows get the bounds ``f_z in [0, 0]`` and the pyramid rows ``<= 0``, which leave only
``f = 0``. The terrain is taken as level at each foot (the pyramid's axis is the world's z), as both QPs
always did.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.errors import ControllerInputError
from controller.scaling import RobotScale
from robots.model import RobotModel

STANDARD_GRAVITY = 9.81
"""The magnitude of gravity [m/s^2]."""
GRAVITY_WORLD = np.array([0.0, 0.0, -STANDARD_GRAVITY])
"""Gravity's acceleration, world frame [m/s^2], shape (3,)."""
GRAVITY_WORLD.setflags(write=False)

ROWS_PER_FOOT = 5
"""How many constraint rows :meth:`ContactModel.force_rows` has per foot."""


@dataclass(frozen=True)
class ContactModel:
    """Friction and force bounds of the feet.

    Attributes:
        friction: The friction coefficient ``mu`` assumed between a foot and the terrain (the pyramid is
            inscribed in its cone), > 0.
        f_min: The least normal force of a stance foot [N], so it does not slip or lift off, >= 0.
        f_max: The largest normal force of a foot [N], > ``f_min``.
    """

    friction: float = 0.6
    f_min: float = 5.0
    f_max: float = 600.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.friction) and self.friction > 0.0):
            raise ControllerInputError(f"friction: expected a finite number > 0, got {self.friction}")
        if not (math.isfinite(self.f_min) and self.f_min >= 0.0):
            raise ControllerInputError(f"f_min: expected a finite force >= 0 N, got {self.f_min}")
        if not (math.isfinite(self.f_max) and self.f_max > self.f_min):
            raise ControllerInputError(
                f"f_max: expected a finite force > f_min ({self.f_min} N), got {self.f_max}"
            )

    @classmethod
    def for_robot(cls, robot: RobotModel) -> ContactModel:
        """The contact model of a robot: the force bounds tuned on ANYmal C scaled by its mass."""
        scale = RobotScale.of(robot)
        return cls(f_min=scale.force_n(cls.f_min), f_max=scale.force_n(cls.f_max))

    @property
    def pyramid_slope(self) -> float:
        """``mu / sqrt(2)``: the slope of the inscribed pyramid's faces."""
        return self.friction / math.sqrt(2.0)

    def force_rows(self) -> np.ndarray:
        """The rows ``G`` (shape (5, 3)) acting on one foot's force: four pyramid faces, then ``f_z``."""
        m = self.pyramid_slope
        return np.array(
            [[1.0, 0.0, -m], [-1.0, 0.0, -m], [0.0, 1.0, -m], [0.0, -1.0, -m], [0.0, 0.0, 1.0]], dtype=float
        )

    def force_bounds(self, stance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of ``G f`` for feet in stance or swing.

        Args:
            stance: Whether each foot is in stance, any shape ``S`` of booleans.

        Returns:
            ``lower, upper`` of shape ``S + (5,)``: a stance foot's pyramid rows in ``[-inf, 0]`` and its
            ``f_z`` in ``[f_min, f_max]``; a swing foot's rows force ``f = 0``.
        """
        stance = np.asarray(stance, dtype=bool)
        lower = np.full((*stance.shape, ROWS_PER_FOOT), -np.inf)
        upper = np.zeros((*stance.shape, ROWS_PER_FOOT))
        lower[..., 4] = np.where(stance, self.f_min, 0.0)
        upper[..., 4] = np.where(stance, self.f_max, 0.0)
        return lower, upper

    def even_split(self, mass_kg: float, stance: np.ndarray) -> np.ndarray:
        """The robot's weight split evenly over the stance feet, world frame [N], shape ``S + (3,)``.

        Args:
            mass_kg: The robot's mass [kg].
            stance: Whether each foot is in stance, shape ``S + (4,)``; with no foot in stance, all zero.
        """
        stance = np.asarray(stance, dtype=bool)
        count = np.maximum(stance.sum(axis=-1, keepdims=True), 1)
        forces = np.zeros((*stance.shape, 3))
        forces[..., 2] = np.where(stance, mass_kg * STANDARD_GRAVITY / count, 0.0)
        return forces
