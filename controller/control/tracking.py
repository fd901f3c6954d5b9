"""The controller interface and the naive set-point tracking controller (the MPC's baseline).

A controller maps (time, estimated state) to targets for the whole-body inverse dynamics
(``controller.control.inverse_dynamics.Targets``). The tracking controller takes the motion's sample at the
current reference time (one set point, no look-ahead; :mod:`controller.control.reference_clock`) and the
motion's contact schedule.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from controller.control.external_wrench import ExternalWrench
from controller.control.reference import MotionReference
from controller.control.reference_clock import ReferenceClock
from controller.control.targets import Targets
from controller.state import RobotState


class Controller(Protocol):
    """What the closed loop asks of a controller."""

    name: str

    def targets(
        self, time_s: float, measured: RobotState, external_wrench: ExternalWrench | None = None
    ) -> Targets:
        """Targets for the inverse dynamics at ``time_s`` [s] from the measured state.

        ``measured.time`` is when the measured state was true (earlier than ``time_s`` under latency).
        ``external_wrench`` is the inverse dynamics' estimate of the unmodelled wrench on the torso (a
        controller may use it in its model; the inverse dynamics counts on it in any case).
        """
        ...


class TrackingController:
    """Follows the motion's sample at the current time, with its contact schedule."""

    name = "tracking"

    def __init__(self, reference: MotionReference, clock: ReferenceClock | None = None) -> None:
        self.reference = reference
        self.clock = clock or ReferenceClock.identity()

    def targets(
        self, time_s: float, measured: RobotState, external_wrench: ExternalWrench | None = None
    ) -> Targets:
        """The motion's sample at ``time_s`` as targets (velocities from the motion, no accelerations).

        The sample is the motion's at the reference clock's time, its velocities scaled by the clock's
        rate. A set point has no model, so ``external_wrench`` is not used here.
        """
        clock = self.clock
        sample = self.reference.at(clock.reference_time(time_s))
        rate = clock.rate
        zeros = np.zeros(3)
        return Targets(
            base_position=sample.base_position,
            base_quaternion_xyzw=sample.base_quaternion_xyzw,
            base_linear_velocity=rate * sample.base_linear_velocity,
            base_angular_velocity=rate * sample.base_angular_velocity,
            base_linear_acceleration=zeros,
            base_angular_acceleration=zeros,
            joint_positions=sample.joint_positions,
            joint_velocities=rate * sample.joint_velocities,
            foot_positions=sample.foot_positions,
            foot_velocities=rate * sample.foot_velocities,
            foot_accelerations=np.zeros((4, 3)),
            contact=sample.contact,
        )
