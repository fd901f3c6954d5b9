"""How far each leg reaches: inverse kinematics of many foot targets at once, on rays from the standing foot.

A leg of three revolute joints has closed-form forward kinematics from the model's joint placements and axes
(:class:`LegChain`, tested against Pinocchio); damped Newton steps on a whole batch of targets, within the
planning joint ranges (:mod:`robots.joint_ranges`), tell which targets the foot reaches. :func:`reach_table`
measures, for each leg, base height over the foot and horizontal direction (base frame, level base), how far
from the standing foot position the foot reaches, by bisection along the ray: the table
:mod:`robots.dimensions` fits the planner's reach region to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.joint_ranges import planning_joint_limits
from robots.legs import joint_axis
from robots.model import RobotModel

IK_ITERATIONS = 40
"""Newton steps per target (from the standing posture)."""
IK_TOLERANCE = 1e-4
"""A target is reached when the foot ends this close [m]."""
BISECTIONS = 8
"""Halvings of a ray's length: the table's resolution is ``MAX_RADIUS / 2**BISECTIONS`` leg lengths."""
MAX_RADIUS = 1.0
"""The longest ray [leg lengths]."""
DIRECTIONS = 24
"""Horizontal directions per height, evenly from the heading (0) counter-clockwise."""


@dataclass(frozen=True)
class LegChains:
    """The closed-form forward kinematics of the four legs: three revolute joints and the foot frame each.

    Attributes:
        rotations: Per leg and joint, the rotation of its placement in the previous joint's frame (the first
            joint's in the base frame), (4, 3, 3, 3).
        translations: Per leg and joint, the translation of that placement, (4, 3, 3).
        axes: Per leg and joint, its axis in its own frame, (4, 3, 3).
        feet: Per leg, the foot frame's position in the last joint's frame, (4, 3).
    """

    rotations: np.ndarray
    translations: np.ndarray
    axes: np.ndarray
    feet: np.ndarray

    @classmethod
    def of(cls, robot: RobotModel) -> LegChains:
        """The chains of a robot's legs, canonical order."""
        model = robot.model
        legs = [
            [model.getJointId(robot.joint_names[i]) for i in indices] for indices in robot.leg_joint_indices
        ]
        return cls(
            rotations=np.array([[model.jointPlacements[j].rotation for j in leg] for leg in legs]),
            translations=np.array([[model.jointPlacements[j].translation for j in leg] for leg in legs]),
            axes=np.array([[joint_axis(model.joints[j]) for j in leg] for leg in legs]),
            feet=np.array([model.frames[f].placement.translation for f in robot.foot_frame_ids]),
        )

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Foot positions and joint origins and axes in the base frame for joint angles ``q`` (4, N, 3).

        Returns:
            ``(feet (4, N, 3), origins (3, 4, N, 3), axes (3, 4, N, 3))``.
        """
        count = q.shape[1]
        rotation = np.broadcast_to(np.eye(3), (4, count, 3, 3))
        position = np.zeros((4, count, 3))
        origins, axes = [], []
        for k in range(3):
            position = position + (rotation @ self.translations[:, None, k, :, None])[..., 0]
            rotation = rotation @ self.rotations[:, None, k]
            origins.append(position)
            axes.append((rotation @ self.axes[:, None, k, :, None])[..., 0])
            rotation = rotation @ _rotations(self.axes[:, k], q[..., k])
        return position + (rotation @ self.feet[:, None, :, None])[..., 0], np.array(origins), np.array(axes)

    def solve(
        self, targets: np.ndarray, start: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> np.ndarray:
        """Damped Newton steps from ``start`` (4, 3) toward ``targets`` (4, N, 3), within ``[lower, upper]``.

        ``lower`` and ``upper`` are per leg and joint, (4, 3).

        Returns:
            The remaining distance of each foot to its target [m], (4, N).
        """
        q = np.repeat(start[:, None, :], targets.shape[1], axis=1)
        low, high = lower[:, None, :], upper[:, None, :]
        eye = np.eye(3)
        for _ in range(IK_ITERATIONS):
            feet, origins, axes = self.forward(q)
            residual = targets - feet
            jacobian = np.stack([np.cross(axes[k], feet - origins[k]) for k in range(3)], axis=-1)
            transposed = np.swapaxes(jacobian, -1, -2)
            damping = 1e-6 + 1e-3 * np.linalg.norm(residual, axis=-1)
            normal = transposed @ jacobian + damping[..., None, None] * eye
            step = np.linalg.solve(normal, (transposed @ residual[..., None]))[..., 0]
            q = np.clip(q + step, low, high)
        return np.linalg.norm(targets - self.forward(q)[0], axis=-1)


@dataclass(frozen=True)
class ReachTable:
    """How far each leg reaches from its standing foot position, by height and direction.

    Attributes:
        heights: Base heights over the foot frame [m], increasing, (H,).
        directions: Horizontal directions in the base frame [rad], (D,).
        radii: Per leg, height and direction, the reach [m], or -1 where the standing foot position itself
            is out of reach, (4, H, D).
    """

    heights: np.ndarray
    directions: np.ndarray
    radii: np.ndarray


def reach_table(robot: RobotModel, height_step: float = 0.01) -> ReachTable:
    """Measures every leg's reach at every height from 0.15 to 1 leg lengths, ``height_step`` [m] apart."""
    lower, upper = planning_joint_limits(robot)
    indices = np.array(robot.leg_joint_indices)
    length = robot.leg_length
    heights = np.arange(0.15 * length, length, height_step)
    directions = np.linspace(0.0, 2.0 * np.pi, DIRECTIONS, endpoint=False)
    grid_h, grid_d = (a.ravel() for a in np.meshgrid(heights, directions, indexing="ij"))
    ray = np.column_stack([np.cos(grid_d), np.sin(grid_d)])
    chains = LegChains.of(robot)
    centres = robot.standing_foot_positions_base[:, None, :2]
    start = robot.standing_joint_positions[indices]

    def reached(radius: np.ndarray) -> np.ndarray:
        xy = centres + radius[..., None] * ray
        targets = np.concatenate([xy, np.broadcast_to(-grid_h[:, None], (4, grid_h.size, 1))], axis=-1)
        return chains.solve(targets, start, lower[indices], upper[indices]) < IK_TOLERANCE

    inside = reached(np.zeros((4, grid_h.size)))
    low, high = np.zeros((4, grid_h.size)), np.full((4, grid_h.size), MAX_RADIUS * length)
    for _ in range(BISECTIONS):
        middle = 0.5 * (low + high)
        ok = reached(middle)
        low, high = np.where(ok, middle, low), np.where(ok, high, middle)
    radii = np.where(inside, low, -1.0).reshape(4, heights.size, directions.size)
    return ReachTable(heights, directions, radii)


def _rotations(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues' rotations about unit ``axes`` (4, 3), one per leg, by ``angles`` (4, N): (4, N, 3, 3)."""
    x, y, z = (axes[:, i, None] for i in range(3))
    c, s = np.cos(angles), np.sin(angles)
    t = 1.0 - c
    return np.stack(
        [
            np.stack([t * x * x + c, t * x * y - s * z, t * x * z + s * y], axis=-1),
            np.stack([t * x * y + s * z, t * y * y + c, t * y * z - s * x], axis=-1),
            np.stack([t * x * z - s * y, t * y * z + s * x, t * z * z + c], axis=-1),
        ],
        axis=-2,
    )
