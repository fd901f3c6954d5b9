"""Leg inverse kinematics with Pinocchio: joint positions that put the feet at given positions.

Each leg has three joints and one foot, so the four 3x3 problems are solved together by damped
Newton iterations on the foot frames' Jacobians, within given joint ranges (the model's by default; the
planner passes its narrower ``robots.joint_ranges.planning_joint_limits``). The planner and the controller
both use it (the controller for the stance its robot stands in), so it lives with the robot model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robots.model import RobotModel


@dataclass(frozen=True)
class IKResult:
    """The outcome of a leg inverse-kinematics solve.

    Attributes:
        joint_positions: Joint positions in ``robot.joint_names`` order [rad], shape (12,).
        foot_errors: Per foot, the remaining distance to its target [m], shape (4,).
    """

    joint_positions: np.ndarray
    foot_errors: np.ndarray

    def __post_init__(self) -> None:
        if self.joint_positions.shape != (12,) or self.foot_errors.shape != (4,):
            raise ValueError("IKResult expects 12 joint positions and 4 foot errors")

    def converged(self, tolerance: float = 1e-4) -> bool:
        """Whether every foot reached its target within ``tolerance`` [m]."""
        return bool(np.all(self.foot_errors <= tolerance))


class LegIK:
    """Solves leg inverse kinematics for one robot; holds its own Pinocchio data (one per thread)."""

    def __init__(self, robot: RobotModel, joint_limits: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Prepares the solver.

        Args:
            robot: The robot model.
            joint_limits: ``(lower, upper)`` joint positions in ``robot.joint_names`` order [rad], each (12,);
                the model's limits when ``None``.
        """
        self.robot = robot
        self._data = robot.create_data()
        lower, upper = joint_limits if joint_limits is not None else (robot.joint_lower, robot.joint_upper)
        self.lower, self.upper = np.array(lower, dtype=float), np.array(upper, dtype=float)

    def solve(
        self,
        base_position_world: np.ndarray,
        base_quaternion_xyzw: np.ndarray,
        foot_targets_world: np.ndarray,
        initial_joint_positions: np.ndarray,
        legs: tuple[int, ...] = (0, 1, 2, 3),
        max_iterations: int = 100,
        tolerance: float = 1e-6,
    ) -> IKResult:
        """Finds joint positions putting the chosen feet at their targets, the base fixed.

        Args:
            base_position_world: Base position [m], shape (3,).
            base_quaternion_xyzw: Base orientation, shape (4,).
            foot_targets_world: Foot frame targets in the world frame [m], shape (4, 3), canonical
                order; rows of legs not in ``legs`` are ignored.
            initial_joint_positions: The starting guess [rad], shape (12,); joints of other legs keep it.
            legs: Indices (canonical ``LEG_NAMES`` order) of the legs to solve.
            max_iterations: Newton iterations at most.
            tolerance: Stop once every solved foot is this close [m].

        Returns:
            The joint positions and the remaining foot errors (zero for legs not solved).
        """
        robot, model, data = self.robot, self.robot.model, self._data
        joints = np.clip(np.array(initial_joint_positions, dtype=float), self.lower, self.upper)
        q = robot.configuration(base_position_world, base_quaternion_xyzw, joints)
        errors = np.zeros(4)
        for _ in range(max_iterations):
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            done = True
            for leg in legs:
                fid = robot.foot_frame_ids[leg]
                residual = foot_targets_world[leg] - data.oMf[fid].translation
                errors[leg] = float(np.linalg.norm(residual))
                if errors[leg] <= tolerance:
                    continue
                done = False
                cols = [6 + i for i in robot.leg_joint_indices[leg]]
                jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3, cols]
                damping = 1e-6 + 1e-3 * errors[leg]
                step = np.linalg.solve(jac.T @ jac + damping * np.eye(3), jac.T @ residual)
                idx = list(robot.leg_joint_indices[leg])
                joints[idx] = np.clip(joints[idx] + step, self.lower[idx], self.upper[idx])
            if done:
                break
            q[7:] = joints
        pin.framesForwardKinematics(model, data, q)
        for leg in legs:
            errors[leg] = float(
                np.linalg.norm(foot_targets_world[leg] - data.oMf[robot.foot_frame_ids[leg]].translation)
            )
        return IKResult(joints.copy(), errors)
