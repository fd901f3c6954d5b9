"""What a controller asks of the whole-body inverse dynamics at one instant: :class:`Targets`.

The controllers (tracking, MPC) produce targets, the touchdown handler edits them, and the inverse
dynamics (``controller.control.inverse_dynamics``) and its terms (``controller.control.wbc_terms``) read
them; this module imports none of those.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.control.external_wrench import ExternalWrench
from controller.trusted import trusted


@dataclass(frozen=True)
class Targets:
    """What the controller asks of the inverse dynamics at one instant (world frame unless stated).

    Attributes:
        base_position: Torso position [m], (3,).
        base_quaternion_xyzw: Torso orientation, (4,).
        base_linear_velocity: [m/s], (3,).
        base_angular_velocity: [rad/s], (3,).
        base_linear_acceleration: Feed-forward [m/s^2], (3,).
        base_angular_acceleration: Feed-forward [rad/s^2], (3,).
        joint_positions: [rad], (12,), the model's joint order.
        joint_velocities: [rad/s], (12,).
        foot_positions: [m], (4, 3), canonical ``LEG_NAMES`` order.
        foot_velocities: [m/s], (4, 3).
        foot_accelerations: [m/s^2], (4, 3).
        contact: Which feet bear weight, (4,).
        contact_forces: Reference forces [N], (4, 3), or ``None`` for an even split of the weight.
        external_wrench: The unmodelled wrench on the torso the inverse dynamics counts on (its observer's
            estimate, :mod:`controller.control.external_wrench`), or ``None`` for none.
    """

    base_position: np.ndarray
    base_quaternion_xyzw: np.ndarray
    base_linear_velocity: np.ndarray
    base_angular_velocity: np.ndarray
    base_linear_acceleration: np.ndarray
    base_angular_acceleration: np.ndarray
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    foot_positions: np.ndarray
    foot_velocities: np.ndarray
    foot_accelerations: np.ndarray
    contact: np.ndarray
    contact_forces: np.ndarray | None = None
    external_wrench: ExternalWrench | None = None

    def __post_init__(self) -> None:
        for name, shape in _SHAPES:
            value = getattr(self, name)
            # An array's own shape (np.asarray would return it as is); anything else is converted.
            actual = value.shape if type(value) is np.ndarray else np.asarray(value).shape
            if actual != shape:
                raise ValueError(f"Targets.{name}: expected shape {shape}, got {actual}")
        if self.contact_forces is not None and np.asarray(self.contact_forces).shape != (4, 3):
            raise ValueError("Targets.contact_forces: expected shape (4, 3)")
        _check_wrench(self.external_wrench)

    def with_external_wrench(self, wrench: ExternalWrench | None) -> Targets:
        """These targets with ``external_wrench`` replaced (``dataclasses.replace``, once per control tick).

        The other fields were checked when these targets were made and are shared, not checked again.

        Raises:
            ValueError: When ``wrench`` is not an :class:`ExternalWrench` or ``None``.
        """
        _check_wrench(wrench)
        return trusted(type(self), **{**self.__dict__, "external_wrench": wrench})


_SHAPES = (
    ("base_position", (3,)),
    ("base_quaternion_xyzw", (4,)),
    ("base_linear_velocity", (3,)),
    ("base_angular_velocity", (3,)),
    ("base_linear_acceleration", (3,)),
    ("base_angular_acceleration", (3,)),
    ("joint_positions", (12,)),
    ("joint_velocities", (12,)),
    ("foot_positions", (4, 3)),
    ("foot_velocities", (4, 3)),
    ("foot_accelerations", (4, 3)),
    ("contact", (4,)),
)
"""Each array field of :class:`Targets` and its shape."""


def _check_wrench(wrench: object) -> None:
    if wrench is not None and not isinstance(wrench, ExternalWrench):
        raise ValueError(
            f"Targets.external_wrench: expected an ExternalWrench or None, got {type(wrench).__name__}"
        )
