"""How the controller's tuned values carry over from the reference robot (ANYmal C) to another robot.

Gains, weights, bounds and thresholds were tuned on ANYmal C. For another robot each is scaled by what it
measures, with the robot's leg length ``L`` and mass ``m`` over ANYmal C's (``lambda``, ``mu``:
:class:`robots.dimensions.RobotDimensions`), as dynamically similar robots (Froude scaling, time as
``sqrt(L / g)``) would have them: lengths by ``lambda``, forces by ``mu``, torques by ``mu lambda``,
velocities by ``sqrt(lambda)``, rates by ``1 / sqrt(lambda)``, stiffnesses by ``1 / lambda``, and a cost
weight by the inverse square of its quantity's scale. Every ratio is exactly 1 for ANYmal C, so its values
are the tuned ones, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robots.dimensions import robot_dimensions
from robots.model import RobotModel


@dataclass(frozen=True)
class RobotScale:
    """A robot's ratios to the reference robot.

    Attributes:
        length: Leg length over ANYmal C's.
        mass: Mass over ANYmal C's.
    """

    length: float
    mass: float

    @classmethod
    def of(cls, robot: RobotModel) -> RobotScale:
        """The ratios of a robot."""
        dimensions = robot_dimensions(robot)
        return cls(dimensions.length_scale, dimensions.mass_scale)

    def length_m(self, value: float) -> float:
        """A length [m]."""
        return value * self.length

    def force_n(self, value: float) -> float:
        """A force [N]."""
        return value * self.mass

    def torque_nm(self, value: float) -> float:
        """A torque [N m]."""
        return value * self.mass * self.length

    def velocity_mps(self, value: float) -> float:
        """A linear velocity [m/s]."""
        return value * math.sqrt(self.length)

    def rate_per_s(self, value: float) -> float:
        """A rate or damping gain [1/s], an angular velocity [rad/s]."""
        return value / math.sqrt(self.length)

    def stiffness_per_s2(self, value: float) -> float:
        """A stiffness gain [1/s^2]."""
        return value / self.length

    def per_length2(self, weight: float) -> float:
        """A cost weight on a squared length [1/m^2]."""
        return weight / self.length**2

    def per_velocity2(self, weight: float) -> float:
        """A cost weight on a squared linear velocity [s^2/m^2]."""
        return weight / self.length

    def per_rate2(self, weight: float) -> float:
        """A cost weight on a squared angular velocity [s^2/rad^2]."""
        return weight * self.length

    def per_force2(self, weight: float) -> float:
        """A cost weight on a squared force [1/N^2]."""
        return weight / self.mass**2
