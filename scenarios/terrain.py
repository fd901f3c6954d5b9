"""The terrain: a ground plane and boxes (platforms, stones, steps, obstacles), and queries on it.

All coordinates are in the world frame (z up) and in metres; yaw is the rotation about z [rad]. A box's
*footprint* is the horizontal rectangle it covers; its *top face* is that rectangle at height ``top_z``.

Margins: the ``margin`` [m] of the top-face queries shrinks the top face inwards on every side (a negative
margin grows it). When the shrunk face would have no interior (``2 * margin >= min(size_x, size_y)``) it is
*empty*: :meth:`Box.top_polygon_xy` and :meth:`Box.nearest_top_point_xy` return ``None`` and
:meth:`Box.contains_xy` returns ``False``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from scenarios import _checks
from scenarios.errors import FieldError
from scenarios.geometry import (
    clamp_to_rectangle,
    rectangle_signed_distance,
    segment_rectangle_distance,
)
from scenarios.limits import MAX_BOX_SIZE_M, MAX_BOXES, MAX_COORDINATE_M

Vector3 = tuple[float, float, float]

_LOCAL_CORNER_SIGNS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])  # counter-clockwise


@dataclass(frozen=True)
class Box:
    """A rigid box of the terrain.

    Attributes:
        center: The box centre, world frame [m], each coordinate within +-1000 m
            (:data:`~scenarios.limits.MAX_COORDINATE_M`).
        size: The full edge lengths along the box's own x, y, z axes [m], each in (0, 100]
            (:data:`~scenarios.limits.MAX_BOX_SIZE_M`).
        yaw: The rotation of the box about the world z axis [rad], normalised into (-pi, pi].
        steppable: Whether a foot may stand on its top face; ``False`` makes the box an obstacle the robot
            must keep clear of.
    """

    center: Vector3
    size: Vector3
    yaw: float = 0.0
    steppable: bool = True

    def __post_init__(self) -> None:
        center = _checks.vector(
            self.center, "center", 3, minimum=-MAX_COORDINATE_M, maximum=MAX_COORDINATE_M, unit="m"
        )
        size = _checks.vector(self.size, "size", 3, positive=True, maximum=MAX_BOX_SIZE_M, unit="m")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "yaw", _checks.angle(self.yaw, "yaw"))
        object.__setattr__(self, "steppable", _checks.boolean(self.steppable, "steppable"))

    @property
    def top_z(self) -> float:
        """The height of the top face, world frame [m]."""
        return self.center[2] + 0.5 * self.size[2]

    @property
    def bottom_z(self) -> float:
        """The height of the bottom face, world frame [m]."""
        return self.center[2] - 0.5 * self.size[2]

    @property
    def rotation(self) -> np.ndarray:
        """The rotation world-from-box (a yaw about z), shape (3, 3)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    @property
    def half_extents_xy(self) -> np.ndarray:
        """Half the footprint's edge lengths along the box's x and y axes, shape (2,) [m]."""
        return 0.5 * np.array(self.size[:2])

    def to_local_xy(self, xy: np.ndarray) -> np.ndarray:
        """Expresses a horizontal world point in the box's frame (origin at the centre, axes along its edges).

        Args:
            xy: A point, world frame, shape (2,) [m].

        Returns:
            The point in the box frame, shape (2,) [m].
        """
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        d = np.asarray(xy, dtype=float)[:2] - np.array(self.center[:2])
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])

    def to_world_xy(self, local_xy: np.ndarray) -> np.ndarray:
        """Expresses horizontal points of the box's frame in the world frame.

        Args:
            local_xy: Points in the box frame, shape (2,) or (n, 2) [m].

        Returns:
            The points, world frame, same shape [m].
        """
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rotation = np.array([[c, -s], [s, c]])
        return np.asarray(local_xy, dtype=float) @ rotation.T + np.array(self.center[:2])

    def corners_xy(self) -> np.ndarray:
        """The footprint's corners, counter-clockwise, world frame.

        Returns:
            Shape (4, 2) [m].
        """
        return self.to_world_xy(_LOCAL_CORNER_SIGNS * self.half_extents_xy)

    def _shrunk_half_extents(self, margin: float) -> np.ndarray | None:
        half = self.half_extents_xy - margin
        return None if np.any(half <= 0.0) else half

    def top_polygon_xy(self, margin: float = 0.0) -> np.ndarray | None:
        """The top face shrunk inwards by a margin, as a polygon.

        Args:
            margin: How far to shrink every side [m]; negative grows the face.

        Returns:
            The corners, counter-clockwise, world frame, shape (4, 2) [m]; ``None`` when the shrunk face is
            empty (``2 * margin >= min(size_x, size_y)``).
        """
        half = self._shrunk_half_extents(margin)
        return None if half is None else self.to_world_xy(_LOCAL_CORNER_SIGNS * half)

    def contains_xy(self, xy: np.ndarray, margin: float = 0.0) -> bool:
        """Tells whether a horizontal point lies on the top face shrunk by a margin (boundary included).

        Args:
            xy: The point, world frame, shape (2,) [m]; a third element is ignored.
            margin: How far to shrink every side [m]; negative grows the face.

        Returns:
            True when inside; ``False`` when the shrunk face is empty.
        """
        half = self._shrunk_half_extents(margin)
        return half is not None and bool(np.all(np.abs(self.to_local_xy(xy)) <= half))

    def contains_point(self, point: np.ndarray) -> bool:
        """Tells whether a point lies in the box's volume (boundary included).

        Args:
            point: The point, world frame, shape (3,) [m].

        Returns:
            True when inside.
        """
        p = np.asarray(point, dtype=float)
        return self.contains_xy(p[:2]) and self.bottom_z <= float(p[2]) <= self.top_z

    def nearest_top_point_xy(self, xy: np.ndarray, margin: float = 0.0) -> tuple[np.ndarray, float] | None:
        """The point of the shrunk top face nearest to a horizontal point.

        Args:
            xy: The point, world frame, shape (2,) [m].
            margin: How far to shrink every side of the top face [m]; negative grows it.

        Returns:
            The nearest point (world frame, shape (2,) [m]) and its distance to ``xy`` [m], zero when ``xy``
            is on the shrunk face; ``None`` when the shrunk face is empty.
        """
        half = self._shrunk_half_extents(margin)
        if half is None:
            return None
        local = self.to_local_xy(xy)
        nearest_local = clamp_to_rectangle(local, half)
        return self.to_world_xy(nearest_local), float(np.linalg.norm(local - nearest_local))

    def signed_distance_xy_to_edges(self, xy: np.ndarray) -> float:
        """The horizontal distance from a point to the nearest edge of the top face.

        Args:
            xy: The point, world frame, shape (2,) [m].

        Returns:
            The distance [m]: positive inside the footprint, negative outside.
        """
        return rectangle_signed_distance(self.to_local_xy(xy), self.half_extents_xy)

    def distance_xy_to_segment(self, a_xy: np.ndarray, b_xy: np.ndarray) -> float:
        """The horizontal distance between the footprint and a segment (zero when they meet).

        Args:
            a_xy: The segment's first end, world frame, shape (2,) [m].
            b_xy: The segment's second end, world frame, shape (2,) [m].

        Returns:
            The distance [m], >= 0.
        """
        return segment_rectangle_distance(
            self.to_local_xy(a_xy), self.to_local_xy(b_xy), self.half_extents_xy
        )


@dataclass(frozen=True)
class Terrain:
    """A ground plane and boxes, world frame.

    Attributes:
        ground_height: The height of the ground plane [m], within +-1000 m
            (:data:`~scenarios.limits.MAX_COORDINATE_M`).
        ground_steppable: Whether feet may stand on the ground; ``False`` makes it a pit floor whose every
            contact is a failure.
        boxes: The boxes, at most 2000 (:data:`~scenarios.limits.MAX_BOXES`); their indices are the
            ``terrain.boxes`` indices of the scenario file.
    """

    ground_height: float
    ground_steppable: bool
    boxes: tuple[Box, ...] = field(default=())

    def __post_init__(self) -> None:
        ground_height = _checks.number(
            self.ground_height, "ground_height", minimum=-MAX_COORDINATE_M, maximum=MAX_COORDINATE_M, unit="m"
        )
        object.__setattr__(self, "ground_height", ground_height)
        object.__setattr__(
            self, "ground_steppable", _checks.boolean(self.ground_steppable, "ground_steppable")
        )
        boxes = tuple(self.boxes)
        if len(boxes) > MAX_BOXES:
            raise FieldError(f"{len(boxes)} boxes", key="boxes", expected=f"at most {MAX_BOXES} boxes")
        for i, box in enumerate(boxes):
            if not isinstance(box, Box):
                raise FieldError(f"got {type(box).__name__}", key=f"boxes[{i}]", expected="a Box")
        object.__setattr__(self, "boxes", boxes)

    def steppable_boxes(self) -> tuple[tuple[int, Box], ...]:
        """The boxes a foot may stand on, with their indices.

        Returns:
            ``(index, box)`` pairs in index order.
        """
        return tuple((i, box) for i, box in enumerate(self.boxes) if box.steppable)

    def swing_apex_height(self, lift: np.ndarray, land: np.ndarray, radius: float, reach_up: float) -> float:
        """The highest terrain a swing foot passes over between two footholds [m].

        Counts the boxes within ``radius`` [m] of the straight line between the footholds (horizontally)
        whose bottom lies below the higher foothold plus ``reach_up``: boxes a foot could hit from above,
        not overhead obstacles such as a bar the torso ducks under (the robot's ``swing_band`` and
        ``swing_ceiling``, :class:`robots.dimensions.RobotDimensions`).

        Args:
            lift: The lift-off foothold, world frame (3,) [m].
            land: The landing foothold (3,) [m].
            radius: How far from the line a box still counts [m].
            reach_up: How far above the higher foothold a box's bottom may be and still count [m].
        """
        height = max(float(lift[2]), float(land[2]), self.ground_height)
        ceiling = height + reach_up
        for box in self.boxes:
            if box.bottom_z >= ceiling or box.top_z <= height:
                continue
            if box.distance_xy_to_segment(lift[:2], land[:2]) <= radius:
                height = max(height, box.top_z)
        return height

    def support_height(self, x: float, y: float, z: float) -> float:
        """The height of the top a torso at ``(x, y, z)`` stands over [m].

        The highest steppable box top under ``(x, y)`` below ``z``; else the ground, or the highest box top
        below ``z`` over a pit.
        """
        xy = np.array([x, y], dtype=float)
        under = [box for box in self.boxes if box.top_z < z and box.contains_xy(xy)]
        steppable = [box.top_z for box in under if box.steppable]
        if steppable:
            return max(steppable)
        if self.ground_steppable or not under:
            return self.ground_height
        return max(box.top_z for box in under)

    def height_at(self, xy: np.ndarray) -> float:
        """The terrain height at a horizontal point.

        Args:
            xy: The point, world frame, shape (2,) [m].

        Returns:
            The highest top face of the boxes whose footprint contains ``xy`` (steppable or not), never below
            ``ground_height``; ``ground_height`` where there is no box [m].
        """
        tops = [box.top_z for box in self.boxes if box.contains_xy(xy)]
        return max([self.ground_height, *tops])

    @cached_property
    def _footprints(self) -> tuple[np.ndarray, ...]:
        """The boxes' footprint centres, yaw cosines and sines, half extents and top heights, as arrays."""
        return (
            np.array([box.center[:2] for box in self.boxes], dtype=float).reshape(-1, 2),
            np.cos([box.yaw for box in self.boxes]),
            np.sin([box.yaw for box in self.boxes]),
            np.array([box.half_extents_xy for box in self.boxes], dtype=float).reshape(-1, 2),
            np.array([box.top_z for box in self.boxes], dtype=float),
        )

    def heights_at(self, xy: np.ndarray) -> np.ndarray:
        """:meth:`height_at` for many points at once.

        Args:
            xy: Points, world frame, shape (M, 2) [m]; further columns are ignored.

        Returns:
            Shape (M,) [m].
        """
        inside = self.footprints_contain(xy)
        tops = np.where(inside, self._footprints[4][None], -np.inf)
        return np.maximum(tops.max(axis=1, initial=-np.inf), self.ground_height)

    def heights_below(self, points: np.ndarray, tolerance: float = 0.02) -> np.ndarray:
        """The terrain height under many points, counting only tops at most ``tolerance`` above them.

        Unlike :meth:`heights_at`, a box whose top is above the point (a bar the point passes under)
        does not count.

        Args:
            points: Points, world frame, shape (M, 3) [m].
            tolerance: How far above a point a top may be and still count [m].

        Returns:
            The highest counted top, never below ``ground_height``, shape (M,) [m].
        """
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        inside = self.footprints_contain(points)
        tops = self._footprints[4][None] if self.boxes else np.zeros((1, 0))
        counted = inside & (tops <= points[:, 2:3] + tolerance)
        tops = np.where(counted, tops, -np.inf)
        return np.maximum(tops.max(axis=1, initial=-np.inf), self.ground_height)

    def footprints_contain(self, xy: np.ndarray) -> np.ndarray:
        """Which box footprints contain which points, for many points at once (as :meth:`Box.contains_xy`).

        Args:
            xy: Points, world frame, shape (M, 2) [m]; further columns are ignored.

        Returns:
            Shape (M, number of boxes), boundary included.
        """
        return self.footprints_contain_grown(xy, 0.0)

    def footprints_contain_grown(self, xy: np.ndarray, margin: float) -> np.ndarray:
        """:meth:`footprints_contain` with every footprint grown by ``margin`` on each side [m].

        Args:
            xy: Points, world frame, shape (M, 2) [m]; further columns are ignored.
            margin: How far each footprint is grown (a rectangle, corners not rounded) [m].

        Returns:
            Shape (M, number of boxes).
        """
        xy = np.asarray(xy, dtype=float).reshape(-1, np.shape(xy)[-1])[:, :2]
        if not self.boxes:
            return np.zeros((len(xy), 0), dtype=bool)
        centre, cos, sin, half, _ = self._footprints
        d = xy[:, None, :] - centre[None]
        local_x = cos * d[..., 0] + sin * d[..., 1]
        local_y = -sin * d[..., 0] + cos * d[..., 1]
        return (np.abs(local_x) <= half[:, 0] + margin) & (np.abs(local_y) <= half[:, 1] + margin)

    def max_height_along_segment(self, a_xy: np.ndarray, b_xy: np.ndarray, radius: float = 0.0) -> float:
        """The highest terrain under a horizontal segment swept by a disc.

        Exact (not sampled): a box counts when its footprint comes within ``radius`` of the segment, i.e. the
        segment touches the footprint grown by ``radius`` with rounded corners.

        Args:
            a_xy: The segment's first end, world frame, shape (2,) [m].
            b_xy: The segment's second end, world frame, shape (2,) [m].
            radius: The disc radius [m], >= 0.

        Returns:
            The highest top face of the counted boxes, never below ``ground_height`` [m].
        """
        tops = [box.top_z for box in self.boxes if box.distance_xy_to_segment(a_xy, b_xy) <= radius]
        return max([self.ground_height, *tops])

    def bounds_xy(self) -> tuple[float, float, float, float] | None:
        """The horizontal bounding rectangle of all box footprints, world frame.

        Returns:
            ``(xmin, xmax, ymin, ymax)`` [m], or ``None`` when there are no boxes.
        """
        if not self.boxes:
            return None
        corners = np.concatenate([box.corners_xy() for box in self.boxes])
        xmin, ymin = corners.min(axis=0)
        xmax, ymax = corners.max(axis=0)
        return float(xmin), float(xmax), float(ymin), float(ymax)
