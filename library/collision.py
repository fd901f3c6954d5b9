"""Distances between the torso's collision shapes and the terrain, with coal.

Used by the planner's pose sampler (with a clearance margin) and by the validator (no margin), so
both judge a torso pose by the same geometry: the URDF's torso collision shapes against every box and
the ground plane.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from library.robot import RobotModel
from scenarios.terrain import Terrain


class TorsoTerrainDistance:
    """Signed distances from the torso's collision shapes to the terrain's boxes and ground.

    Holds the coal objects of one terrain; not thread safe (one instance per thread).
    """

    def __init__(self, robot: RobotModel, terrain: Terrain) -> None:
        self._shapes = [(shape.geometry, shape.placement_base) for shape in robot.torso_shapes]
        for geometry, _ in self._shapes:
            geometry.computeLocalAABB()
        # Radius of a sphere about the base origin enclosing every torso shape [m].
        self.torso_radius = max(
            float(np.linalg.norm(placement.translation)) + float(geometry.aabb_radius)
            for geometry, placement in self._shapes
        )
        self._boxes = []
        for box in terrain.boxes:
            rotation = box.rotation
            geometry = coal.Box(*box.size)
            self._boxes.append(
                (
                    geometry,
                    coal.Transform3s(rotation, np.array(box.center, dtype=float)),
                    np.array(box.center, dtype=float),
                    0.5 * float(np.linalg.norm(box.size)),
                )
            )
        self._ground_height = terrain.ground_height
        self._ground = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
        self._ground_tf = coal.Transform3s(np.eye(3), np.array([0.0, 0.0, terrain.ground_height]))
        self._request = coal.DistanceRequest()
        self._result = coal.DistanceResult()

    def _shape_transforms(self, base: pin.SE3) -> list[tuple[coal.CollisionGeometry, coal.Transform3s]]:
        out = []
        for geometry, placement in self._shapes:
            world = base * placement
            out.append((geometry, coal.Transform3s(world.rotation, world.translation)))
        return out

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
        base = pin.SE3(np.asarray(base_rotation, dtype=float), np.asarray(base_position, dtype=float))
        shapes = self._shape_transforms(base)
        best = float(base_position[2] - self._ground_height)
        if best < self.torso_radius + horizon:
            for geometry, tf in shapes:
                self._result.clear()
                d = coal.distance(geometry, tf, self._ground, self._ground_tf, self._request, self._result)
                best = min(best, d)
                if best < stop_below:
                    return best
        for box_geometry, box_tf, center, radius in self._boxes:
            if np.linalg.norm(center - base_position) > radius + self.torso_radius + horizon:
                continue
            for geometry, tf in shapes:
                self._result.clear()
                d = coal.distance(geometry, tf, box_geometry, box_tf, self._request, self._result)
                best = min(best, d)
                if best < stop_below:
                    return best
        return best
