"""Where a leg can put its foot: a reachability model derived from the leg's kinematics, and footholds.

**The model.** For a torso pose ``(x, y, z, yaw)`` with roll and pitch zero, a leg reaches a foothold
``f`` (a foot-frame position, world frame) when

* its horizontal offset from the leg's standing foot position (``RobotModel.standing_foot_positions_base``
  turned by ``yaw`` and moved to ``(x, y)``) lies inside an ellipse with semi-axes ``reach_forward``
  along the heading and ``reach_lateral`` across it, and
* the base is ``leg_height_min`` to ``leg_height_max`` above it (``z - f_z``); with the torso tilted by
  roll ``phi`` and pitch ``theta`` the height is measured at the leg's hip,
  ``z - x_l sin(theta) + y_l sin(phi) - f_z``, with ``(x_l, y_l)`` the leg's standing foot position in
  the base frame (``leg_heights``).

The region is the robot's (:class:`robots.dimensions.ReachRegion`, the settings' defaults): every point of
it is reached by inverse kinematics within the planning joint ranges (:mod:`robots.joint_ranges`), which
``tests/test_workspace.py`` checks on a grid for every robot. It is narrower across the heading because the
hip abduction joints allow little inward reach when the base is low.

**The swing's reach.** The forward reach shrinks as the base rises (ANYmal C's foot reaches 0.49 m ahead of
its standing position with the base 0.35 m above it, 0.38 m at 0.5 m and 0.30 m at 0.55 m), and
``reach_forward`` holds over the whole height range. A swinging leg bears little weight at lift-off and
touchdown, so there it may stretch to ``swing_reach_forward`` (the ellipse with ``reach_lateral`` across)
while its base-to-foothold height is at most the robot's ``swing_reach_height_max``. The crawl search uses
it only where the ``reach_forward`` ellipse allows no step, to cross gaps.

**Footholds.** The steppable regions are the top faces of steppable boxes shrunk by the edge margin
(and the ground, when it is steppable). A foothold is a point of a region; its height is the top's
height plus the foot frame's height over the sole contact (:attr:`LegWorkspace.foot_frame_height`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.settings import PlannerSettings
from robots.dimensions import robot_dimensions
from robots.model import RobotModel
from robots.rotations import planar_rotation
from scenarios.terrain import Terrain


@dataclass(frozen=True)
class SteppableRegions:
    """The steppable top faces of a terrain, shrunk by the edge margin.

    Attributes:
        polygons_xy: Counter-clockwise corners of each region, world frame [m], shape (B, 4, 2).
        heights: Height of each region's top face [m], shape (B,).
        box_indices: Index into ``terrain.boxes`` of each region, shape (B,).
        ground_height: Height of the ground [m], or ``None`` when the ground is not steppable.
    """

    polygons_xy: np.ndarray
    heights: np.ndarray
    box_indices: np.ndarray
    ground_height: float | None

    def __post_init__(self) -> None:
        n = self.polygons_xy.shape[0]
        if (
            self.polygons_xy.shape != (n, 4, 2)
            or self.heights.shape != (n,)
            or self.box_indices.shape != (n,)
        ):
            raise ValueError("SteppableRegions expects polygons (B, 4, 2), heights (B,) and indices (B,)")

    @classmethod
    def from_terrain(cls, terrain: Terrain, edge_margin: float) -> SteppableRegions:
        """Collects the steppable top faces of a terrain.

        Args:
            terrain: The terrain.
            edge_margin: How far footholds keep from the edges of a top face [m].

        Returns:
            The regions; a face too small for the margin is left out.
        """
        polygons, heights, indices = [], [], []
        for index, box in terrain.steppable_boxes():
            polygon = box.top_polygon_xy(edge_margin)
            if polygon is None:
                continue
            # A face covered by another box above it is not steppable there; keep it (rare) but
            # drop faces entirely buried under a taller box.
            polygons.append(polygon)
            heights.append(box.top_z)
            indices.append(index)
        return cls(
            polygons_xy=np.array(polygons, dtype=float).reshape(-1, 4, 2),
            heights=np.array(heights, dtype=float),
            box_indices=np.array(indices, dtype=int),
            ground_height=terrain.ground_height if terrain.ground_steppable else None,
        )

    def closest_points(
        self, target_xy: np.ndarray, yaw: float, scale_xy: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The point of each region closest to a target in a scaled metric.

        The metric measures a horizontal offset ``d`` (in the frame turned by ``yaw``) as
        ``|d / scale_xy|``: with the reach semi-axes as the scale, a distance at most 1 is inside the
        reachable ellipse around the target.

        Args:
            target_xy: The target, world frame [m], shape (2,).
            yaw: The heading the metric's axes follow [rad].
            scale_xy: The metric's scale along and across the heading [m], shape (2,).

        Returns:
            ``(points_xy (R, 2) [m], heights (R,) [m], scaled_distances (R,))`` over the R regions,
            the ground (when steppable) last with the target itself as its point.
        """
        rot = planar_rotation(yaw)
        local = (self.polygons_xy - target_xy) @ rot / scale_xy  # (B, 4, 2) in the scaled heading frame
        points_local, distances = _closest_polygon_points_to_origin(local)
        points = (points_local * scale_xy) @ rot.T + target_xy
        heights = self.heights
        if self.ground_height is not None:
            points = np.vstack([points, target_xy[None, :]])
            heights = np.append(heights, self.ground_height)
            distances = np.append(distances, 0.0)
        return points, heights, distances


def _closest_polygon_points_to_origin(polygons: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For convex counter-clockwise polygons (B, K, 2), the points closest to the origin and distances."""
    if polygons.shape[0] == 0:
        return np.zeros((0, 2)), np.zeros(0)
    a = polygons
    b = np.roll(polygons, -1, axis=1)
    edge = b - a
    # Inside when the origin is left of (or on) every edge.
    cross = edge[..., 0] * (-a[..., 1]) - edge[..., 1] * (-a[..., 0])
    inside = np.all(cross >= 0.0, axis=1)
    t = np.clip(
        np.einsum("bkj,bkj->bk", -a, edge) / np.maximum(np.einsum("bkj,bkj->bk", edge, edge), 1e-18), 0, 1
    )
    candidates = a + t[..., None] * edge  # (B, K, 2)
    norms = np.linalg.norm(candidates, axis=2)
    best = np.argmin(norms, axis=1)
    rows = np.arange(polygons.shape[0])
    points = candidates[rows, best]
    distances = norms[rows, best]
    points[inside] = 0.0
    distances[inside] = 0.0
    return points, distances


@dataclass(frozen=True)
class LegWorkspace:
    """The reachability model of the four legs (see the module docstring).

    Attributes:
        standing_feet_base_xy: Standing foot positions in the base frame [m], shape (4, 2), feet order.
        reach_xy: The ellipse's semi-axes along and across the heading [m], shape (2,).
        height_min: Smallest base-to-foothold height [m].
        height_max: Largest base-to-foothold height [m].
        foot_frame_height: The foot frame's height over the sole on a flat top [m] (the robot's).
        swing_height_max: The largest base-to-foothold height at which the swing reach holds [m].
        swing_reach_xy: The semi-axes of a swinging leg's ellipse at lift-off and touchdown, at most
            ``swing_height_max`` above the foothold [m], shape (2,); ``reach_xy`` when ``None``.
    """

    standing_feet_base_xy: np.ndarray
    reach_xy: np.ndarray
    height_min: float
    height_max: float
    foot_frame_height: float
    swing_height_max: float
    swing_reach_xy: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.standing_feet_base_xy.shape != (4, 2) or self.reach_xy.shape != (2,):
            raise ValueError("LegWorkspace expects standing feet (4, 2) and reach (2,)")
        if not 0.0 < self.height_min < self.height_max:
            raise ValueError("LegWorkspace expects 0 < height_min < height_max")
        if self.swing_reach_xy is None:
            object.__setattr__(self, "swing_reach_xy", self.reach_xy.copy())
        if self.swing_reach_xy.shape != (2,) or np.any(self.swing_reach_xy < self.reach_xy):
            raise ValueError("LegWorkspace expects a swing reach (2,) at least the reach")

    @property
    def max_step(self) -> float:
        """The longest step within the standing reach: the reach ellipse's diameter [m]."""
        return 2.0 * float(self.reach_xy.max())

    @property
    def max_swing_step(self) -> float:
        """The longest step of any kind: the swing's reach ellipse's diameter [m]."""
        return 2.0 * float(self.swing_reach_xy.max())

    @classmethod
    def from_settings(cls, robot: RobotModel, settings: PlannerSettings) -> LegWorkspace:
        """The workspace of a robot's legs with the reach given by the planner settings."""
        return cls(
            standing_feet_base_xy=robot.standing_foot_positions_base[:, :2].copy(),
            reach_xy=np.array([settings.reach_forward, settings.reach_lateral]),
            height_min=settings.leg_height_min,
            height_max=settings.leg_height_max,
            foot_frame_height=robot.foot_frame_height,
            swing_height_max=robot_dimensions(robot).reach.swing_reach_height_max,
            swing_reach_xy=np.array([settings.swing_reach_forward, settings.reach_lateral]),
        )

    def nominal_feet_xy(self, pose: np.ndarray) -> np.ndarray:
        """Standing foot positions of a torso pose ``(x, y, z, yaw)``, world frame [m], shape (4, 2)."""
        return pose[:2] + self.standing_feet_base_xy @ planar_rotation(pose[3]).T

    def scaled_offsets(self, pose: np.ndarray, footholds: np.ndarray) -> np.ndarray:
        """Each foothold's offset from its leg's standing position, in units of the reach ellipse.

        Args:
            pose: Torso pose ``(x, y, z, yaw)`` [m, rad].
            footholds: One foothold per leg, world frame [m], shape (4, 3).

        Returns:
            Shape (4,); at most 1 is inside the ellipse.
        """
        offsets = (footholds[:, :2] - self.nominal_feet_xy(pose)) @ planar_rotation(pose[3])
        return np.linalg.norm(offsets / self.reach_xy, axis=1)

    def hip_offsets(self, legs: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        """How much higher each leg's hip stands for a torso tilt ``(roll, pitch)`` [m], shape like ``legs``.

        Args:
            legs: Leg indices.
            tilt: Roll and pitch [rad], shape (2,).
        """
        x, y = self.standing_feet_base_xy[legs, 0], self.standing_feet_base_xy[legs, 1]
        return -x * np.sin(tilt[1]) + y * np.sin(tilt[0])

    def leg_heights(self, pose: np.ndarray, footholds: np.ndarray, legs: np.ndarray, tilt=None) -> np.ndarray:
        """The base-to-foothold heights of legs at a torso pose and tilt [m] (see the module docstring).

        Args:
            pose: Torso pose ``(x, y, z, yaw)`` [m, rad].
            footholds: The legs' footholds, world frame [m], shape (M, 3).
            legs: Each foothold's leg index, shape (M,).
            tilt: Roll and pitch [rad], shape (2,); level when ``None``.
        """
        heights = pose[2] - footholds[:, 2]
        return heights if tilt is None else heights + self.hip_offsets(legs, np.asarray(tilt, dtype=float))

    def reaches(
        self,
        pose: np.ndarray,
        footholds: np.ndarray,
        legs: tuple[int, ...] = (0, 1, 2, 3),
        slack: float = 1.0,
        tilt: np.ndarray | None = None,
    ) -> bool:
        """Whether a torso pose reaches the given footholds of the given legs.

        Args:
            pose: Torso pose ``(x, y, z, yaw)`` [m, rad].
            footholds: One foothold per leg, world frame [m], shape (4, 3).
            legs: The legs to check.
            slack: Scale of the ellipse (1: the model's; below 1: stricter).
            tilt: The torso's roll and pitch [rad], shape (2,); level when ``None``.

        Returns:
            True when every chosen leg reaches its foothold.
        """
        idx = list(legs)
        heights = self.leg_heights(pose, footholds[idx], np.array(idx, dtype=int), tilt)
        if np.any(heights < self.height_min) or np.any(heights > self.height_max):
            return False
        return bool(np.all(self.scaled_offsets(pose, footholds)[idx] <= slack))

    def region_distances(self, pose: np.ndarray, regions: SteppableRegions) -> tuple[np.ndarray, np.ndarray]:
        """Each leg's distance to each steppable top, in reach-ellipse units about its standing position.

        Args:
            pose: Torso pose ``(x, y, ., yaw)`` [m, rad]; the height is not used.
            regions: The steppable regions.

        Returns:
            ``(distances (4, R), heights (R,) [m])`` over the R regions, the ground (when steppable) last
            at distance 0.
        """
        targets = self.nominal_feet_xy(pose)
        n = regions.polygons_xy.shape[0]
        heights = regions.heights
        if n:
            rot = planar_rotation(pose[3])
            local = (regions.polygons_xy[None] - targets[:, None, None, :]) @ rot / self.reach_xy
            _, distances = _closest_polygon_points_to_origin(local.reshape(4 * n, 4, 2))
            distances = distances.reshape(4, n)
        else:
            distances = np.zeros((4, 0))
        if regions.ground_height is not None:
            distances = np.column_stack([distances, np.zeros(4)])
            heights = np.append(heights, regions.ground_height)
        return distances, heights

    def legs_can_reach(
        self,
        pose: np.ndarray,
        regions: SteppableRegions,
        height_slack: np.ndarray | None = None,
        distances: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """Whether each leg reaches some steppable point from a torso pose, shape (4,) bool.

        Args:
            pose: Torso pose ``(x, y, z, yaw)`` [m, rad].
            regions: The steppable regions.
            height_slack: Per leg, how far the height range is widened at both ends [m], shape (4,).
            distances: :meth:`region_distances` of the pose, when already known.
        """
        slack = np.zeros(4) if height_slack is None else np.asarray(height_slack, dtype=float)
        scaled, heights = distances if distances is not None else self.region_distances(pose, regions)
        foot_heights = pose[2] - (heights + self.foot_frame_height)
        low, high = self.height_min - slack[:, None], self.height_max + slack[:, None]
        height_ok = (foot_heights[None] >= low) & (foot_heights[None] <= high)
        return np.any((scaled <= 1.0) & height_ok, axis=1)

    def nearest_top_heights(
        self,
        pose: np.ndarray,
        regions: SteppableRegions,
        distances: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray | None:
        """Per leg, the height of the steppable top nearest its standing position [m], shape (4,).

        Nearest in the reach ellipse's metric; ``None`` when there is no steppable surface.

        Args:
            pose: Torso pose ``(x, y, ., yaw)`` [m, rad].
            regions: The steppable regions.
            distances: :meth:`region_distances` of the pose, when already known.
        """
        scaled, heights = distances if distances is not None else self.region_distances(pose, regions)
        if scaled.shape[1] == 0:
            return None
        return heights[np.argmin(scaled, axis=1)]

    def leg_can_reach(self, pose: np.ndarray, regions: SteppableRegions, leg: int) -> bool:
        """Whether one leg reaches some steppable point from a torso pose (see :meth:`legs_can_reach`)."""
        return bool(self.legs_can_reach(pose, regions)[leg])
