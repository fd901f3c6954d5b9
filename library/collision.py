"""Distances between the torso's collision shapes and the terrain, with coal.

Used by the planner's pose sampler (with a clearance margin) and by the validator (no margin), so
both judge a torso pose by the same geometry: the URDF's torso collision shapes against every box and
the ground plane.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from robots.model import RobotModel
from scenarios.terrain import Terrain


class TorsoTerrainDistance:
    """Signed distances from the torso's collision shapes to the terrain's boxes and ground.

    Exact, and cheap where the terrain is far: each shape's enclosing sphere gives a lower bound on its
    distance to each box (the sphere centre's distance to the box, less the radius) and to the ground;
    coal is asked for the pairs in the order of their bounds, and the search stops where the next
    bound is no smaller than the smallest distance found.

    Holds the coal objects of one terrain; not thread safe (one instance per thread).
    """

    def __init__(self, robot: RobotModel, terrain: Terrain) -> None:
        self._shapes = [(shape.geometry, shape.placement_base) for shape in robot.torso_shapes]
        centers, radii = [], []
        for geometry, placement in self._shapes:
            local = np.asarray(geometry.aabb_center, dtype=float)
            centers.append(placement.rotation @ local + placement.translation)
            radii.append(float(geometry.aabb_radius))
        self._sphere_centers_base = np.array(centers)  # (S, 3)
        self._sphere_radii = np.array(radii)  # (S,)
        # Radius of a sphere about the base origin enclosing every torso shape [m].
        self.torso_radius = float(
            np.max(np.linalg.norm(self._sphere_centers_base, axis=1) + self._sphere_radii)
        )
        self._boxes = []
        for box in terrain.boxes:
            geometry = coal.Box(*box.size)
            self._boxes.append((geometry, coal.Transform3s(box.rotation, np.array(box.center, dtype=float))))
        count = len(terrain.boxes)
        self._box_centers = np.array([box.center for box in terrain.boxes], dtype=float).reshape(count, 3)
        self._box_rotations = np.array([box.rotation for box in terrain.boxes], dtype=float).reshape(
            count, 3, 3
        )
        self._box_half_sizes = 0.5 * np.array([box.size for box in terrain.boxes], dtype=float).reshape(
            count, 3
        )
        self._box_radii = np.linalg.norm(self._box_half_sizes, axis=1)
        self._ground_height = terrain.ground_height
        self._ground = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
        self._ground_tf = coal.Transform3s(np.eye(3), np.array([0.0, 0.0, terrain.ground_height]))
        self._request = coal.DistanceRequest()
        self._result = coal.DistanceResult()

    def _shape_transform(self, index: int, base: pin.SE3) -> coal.Transform3s:
        world = base * self._shapes[index][1]
        return coal.Transform3s(world.rotation, world.translation)

    def min_distance(
        self,
        base_position: np.ndarray,
        base_rotation: np.ndarray,
        stop_below: float = -np.inf,
        horizon: float = 0.3,
    ) -> float:
        """The smallest signed distance of the torso to any box or the ground [m].

        Negative values are penetration depths. Boxes farther than ``horizon`` beyond the torso's
        enclosing sphere are skipped (their distance exceeds ``horizon``).

        Args:
            base_position: Base position, world frame [m], shape (3,).
            base_rotation: World-from-base rotation, shape (3, 3).
            stop_below: Return as soon as a distance below this value is found.
            horizon: Distances above this value need not be exact [m].

        Returns:
            The smallest distance found, at most ``horizon`` plus the torso radius when nothing is near.
        """
        position = np.asarray(base_position, dtype=float)
        rotation = np.asarray(base_rotation, dtype=float)
        best = float(position[2] - self._ground_height)
        centers = self._sphere_centers_base @ rotation.T + position  # (S, 3) world
        radii = self._sphere_radii
        bounds, shapes, objects = [], [], []
        if best < self.torso_radius + horizon:
            bounds.append(centers[:, 2] - self._ground_height - radii)
            shapes.append(np.arange(len(radii)))
            objects.append(np.full(len(radii), -1))
        if len(self._box_centers):
            reach = np.linalg.norm(self._box_centers - position, axis=1)
            near = np.flatnonzero(reach <= self._box_radii + self.torso_radius + horizon)
            if len(near):
                # Each sphere centre's signed distance to each near box, in the box's frame.
                local = np.einsum(
                    "bij,sbi->sbj", self._box_rotations[near], centers[:, None, :] - self._box_centers[near]
                )
                excess = np.abs(local) - self._box_half_sizes[near]
                outside = np.linalg.norm(np.maximum(excess, 0.0), axis=2)
                inside = np.minimum(excess.max(axis=2), 0.0)
                lower = outside + inside - radii[:, None]  # (S, N)
                bounds.append(lower.ravel())
                shapes.append(np.repeat(np.arange(len(radii)), len(near)))
                objects.append(np.tile(near, len(radii)))
        if not bounds:
            return best
        bound = np.concatenate(bounds)
        shape_of = np.concatenate(shapes)
        object_of = np.concatenate(objects)
        base = None
        transforms: dict[int, coal.Transform3s] = {}
        for k in np.argsort(bound, kind="stable"):
            if bound[k] >= best:
                break  # no pair left can come closer than the closest found
            if base is None:
                base = pin.SE3(rotation, position)
            shape = int(shape_of[k])
            if shape not in transforms:
                transforms[shape] = self._shape_transform(shape, base)
            geometry = self._shapes[shape][0]
            target = int(object_of[k])
            if target < 0:
                other, other_tf = self._ground, self._ground_tf
            else:
                other, other_tf = self._boxes[target]
            self._result.clear()
            d = coal.distance(geometry, transforms[shape], other, other_tf, self._request, self._result)
            best = min(best, d)
            if best < stop_below:
                return best
        return best
