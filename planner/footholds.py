"""The crawl search's discretization: candidate footholds on the steppable tops, per leg.

**Resolution.** Every steppable top face, shrunk by the edge margin, carries a grid of candidate
footholds ``foothold_resolution`` apart along the box's own edges, its border included (a face shrunk to
a strip or a point keeps its border points). A steppable ground gets an axis-aligned grid of the same
spacing. A candidate is dropped when another box covers it (its footprint holds the point with a higher
top) or stands higher within the robot's ``riser_margin`` of it: a riser the shank of a foot standing there
would touch (ANYmal C's lower shank is a 1.75 cm tube reaching 0.3 m up from the foot, tilted by up to about
20 degrees, its margin 12 cm; the validator wants 1 cm between it and the terrain). Only boxes reaching down
to within the robot's ``riser_height`` of the top count.

**Corridor.** Each leg keeps only the candidates within ``reach_forward + corridor`` of the standing
positions of that leg along the torso-pose path (``planner.workspace.LegWorkspace.nominal_feet_xy``),
so the search looks along the path, not over the whole terrain.

A foothold is a foot-frame position: the top's height plus the foot frame's height over the sole. The
margins are the robot's dimensions (:class:`robots.dimensions.RobotDimensions`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from planner.workspace import LegWorkspace, SteppableRegions
from robots.dimensions import RobotDimensions
from scenarios.terrain import Terrain

_RISER_TOLERANCE = 0.01  # [m]: a neighbouring top this much higher counts as a riser next to the point
_RING = 12  # points on each circle checked for risers
_MAX_CANDIDATES = 200_000  # over all legs: bounds the work a huge terrain can cause


@dataclass(frozen=True)
class FootholdGrid:
    """Candidate footholds, one array per leg.

    Attributes:
        points: Per leg, candidate foot-frame positions, world frame [m], shape (M_l, 3).
        regions: Per leg, the index of each candidate's region in ``SteppableRegions`` order, -1 for the
            ground, shape (M_l,).
        resolution: The grid's spacing [m].
    """

    points: tuple[np.ndarray, ...]
    regions: tuple[np.ndarray, ...]
    resolution: float

    def __post_init__(self) -> None:
        if len(self.points) != 4 or len(self.regions) != 4:
            raise ValueError("FootholdGrid expects one candidate array per leg (4)")
        for points, regions in zip(self.points, self.regions, strict=True):
            if points.ndim != 2 or points.shape[1] != 3 or regions.shape != (points.shape[0],):
                raise ValueError("FootholdGrid expects points (M, 3) and regions (M,) per leg")
        if not self.resolution > 0.0:
            raise ValueError("FootholdGrid expects a positive resolution")

    def trees(self) -> tuple[cKDTree, ...]:
        """A k-d tree over each leg's horizontal candidate positions."""
        return tuple(cKDTree(points[:, :2]) for points in self.points)

    @property
    def count(self) -> int:
        """The number of candidates over all legs."""
        return int(sum(points.shape[0] for points in self.points))


def _face_grid(
    polygon: np.ndarray, resolution: float, low: np.ndarray | None = None, high: np.ndarray | None = None
) -> np.ndarray:
    """Grid points of a (rotated) rectangle given by its 4 CCW corners, border included, shape (K, 2).

    With ``low`` and ``high`` (a world-frame box [m]) only the grid lines that can meet that box are
    made, so a huge face costs only the part of it near the path.

    Raises:
        ValueError: When the grid would hold more than ``_MAX_CANDIDATES`` points (checked before any
            point is made).
    """
    origin, u, v = polygon[0], polygon[1] - polygon[0], polygon[3] - polygon[0]
    nu = max(1, math.ceil(np.linalg.norm(u) / resolution - 1e-9))
    nv = max(1, math.ceil(np.linalg.norm(v) / resolution - 1e-9))
    rows, columns = np.arange(nu + 1), np.arange(nv + 1)
    if low is not None and high is not None:
        # The box's corners in the face's (a, b) coordinates bound the grid lines that can meet it.
        corners = np.array([[low[0], low[1]], [high[0], low[1]], [high[0], high[1]], [low[0], high[1]]])
        ab = np.linalg.solve(np.column_stack([u, v]), (corners - origin).T).T
        a_range = np.clip([ab[:, 0].min() * nu - 1, ab[:, 0].max() * nu + 1], 0, nu)
        b_range = np.clip([ab[:, 1].min() * nv - 1, ab[:, 1].max() * nv + 1], 0, nv)
        rows = rows[(rows >= a_range[0]) & (rows <= a_range[1])]
        columns = columns[(columns >= b_range[0]) & (columns <= b_range[1])]
    if len(rows) * len(columns) > _MAX_CANDIDATES:
        raise ValueError(
            f"a top face of {np.linalg.norm(u):.1f} m x {np.linalg.norm(v):.1f} m holds more than "
            f"{_MAX_CANDIDATES} candidate footholds near the path at {resolution} m resolution"
        )
    a, b = np.meshgrid(rows / nu, columns / nv, indexing="ij")
    points = origin + a.reshape(-1, 1) * u + b.reshape(-1, 1) * v
    return np.unique(np.round(points, 9), axis=0)


def uncovered(terrain: Terrain, points_xy: np.ndarray, top: float, dimensions: RobotDimensions) -> np.ndarray:
    """Which points of a top at height ``top`` have no higher terrain on them or within the riser margin.

    Only boxes reaching down to within the robot's ``riser_height`` of the top count: a bar far overhead is
    the torso's concern, not the foot's.
    """
    reach_up = dimensions.riser_height
    risers = np.array(
        [box.top_z > top + _RISER_TOLERANCE and box.bottom_z < top + reach_up for box in terrain.boxes],
        dtype=bool,
    )
    if not np.any(risers):
        return np.ones(len(points_xy), dtype=bool)

    def clear(xy: np.ndarray) -> np.ndarray:
        return ~np.any(terrain.footprints_contain(xy)[:, risers], axis=1)

    keep = clear(points_xy)
    angles = np.linspace(0.0, 2.0 * np.pi, _RING, endpoint=False)
    margin = dimensions.riser_margin
    for radius in (margin / 3.0, 2.0 * margin / 3.0, margin):
        if not np.any(keep):
            break
        ring = radius * np.column_stack([np.cos(angles), np.sin(angles)])
        around = (points_xy[keep, None, :] + ring[None]).reshape(-1, 2)
        ok = np.all(clear(around).reshape(-1, _RING), axis=1)
        keep[np.flatnonzero(keep)[~ok]] = False
    return keep


def foothold_grid(
    terrain: Terrain,
    regions: SteppableRegions,
    workspace: LegWorkspace,
    path_poses: np.ndarray,
    resolution: float,
    dimensions: RobotDimensions,
) -> FootholdGrid:
    """The candidate footholds of each leg along a torso-pose path (see the module docstring).

    Args:
        terrain: The terrain.
        regions: Its steppable tops shrunk by the edge margin.
        workspace: The legs' reach model.
        path_poses: Torso poses ``(x, y, z, yaw)`` along the path, shape (N, 4).
        resolution: The grid's spacing [m].
        dimensions: The robot's dimensions (the corridor, the riser margin and height).

    Returns:
        The grid.

    Raises:
        ValueError: When the corridor holds more than 200 000 candidates (a finer resolution than the
            terrain's size allows).
    """
    tracks = np.stack([workspace.nominal_feet_xy(pose) for pose in path_poses], axis=1)  # (4, N, 2)
    radius = float(workspace.reach_xy.max()) + dimensions.corridor
    lift = workspace.foot_frame_height
    low = tracks.reshape(-1, 2).min(axis=0) - radius
    high = tracks.reshape(-1, 2).max(axis=0) + radius
    points, labels = [], []
    for index, (polygon, height) in enumerate(zip(regions.polygons_xy, regions.heights, strict=True)):
        if np.any(polygon.max(axis=0) < low) or np.any(polygon.min(axis=0) > high):
            continue
        grid = _face_grid(polygon, resolution, low, high)
        grid = grid[uncovered(terrain, grid, float(height), dimensions)]
        points.append(np.column_stack([grid, np.full(len(grid), height + lift)]))
        labels.append(np.full(len(grid), index))
        if sum(len(p) for p in points) > _MAX_CANDIDATES:
            raise ValueError(f"more than {_MAX_CANDIDATES} candidate footholds at {resolution} m resolution")
    if regions.ground_height is not None:
        nx, ny = np.ceil((high - low) / resolution).astype(int) + 1
        if nx * ny > _MAX_CANDIDATES:
            raise ValueError(f"more than {_MAX_CANDIDATES} candidate footholds at {resolution} m resolution")
        gx, gy = np.meshgrid(low[0] + resolution * np.arange(nx), low[1] + resolution * np.arange(ny))
        grid = np.column_stack([gx.ravel(), gy.ravel()])
        grid = grid[uncovered(terrain, grid, regions.ground_height, dimensions)]
        points.append(np.column_stack([grid, np.full(len(grid), regions.ground_height + lift)]))
        labels.append(np.full(len(grid), -1))
    all_points = np.concatenate(points) if points else np.zeros((0, 3))
    all_labels = np.concatenate(labels) if labels else np.zeros(0, dtype=int)
    per_leg_points, per_leg_labels = [], []
    for leg in range(4):
        if len(all_points):
            distance, _ = cKDTree(tracks[leg]).query(all_points[:, :2], distance_upper_bound=radius)
            near = np.isfinite(distance)
        else:
            near = np.zeros(0, dtype=bool)
        per_leg_points.append(all_points[near])
        per_leg_labels.append(all_labels[near].astype(int))
    return FootholdGrid(tuple(per_leg_points), tuple(per_leg_labels), resolution)


def _polygon_distance(p: np.ndarray, q: np.ndarray) -> float:
    """The distance between two convex CCW polygons [m], 0 when they overlap."""
    for polygon in (p, q):
        edges = np.roll(polygon, -1, axis=0) - polygon
        normals = np.column_stack([edges[:, 1], -edges[:, 0]])  # outward for CCW
        for corner, normal in zip(polygon, normals, strict=True):
            if np.all((q if polygon is p else p) @ normal - corner @ normal > 1e-12):
                break  # a separating axis
        else:
            continue
        break
    else:
        return 0.0
    best = np.inf
    for a_poly, b_poly in ((p, q), (q, p)):
        a, b = b_poly, np.roll(b_poly, -1, axis=0)
        edge = b - a
        for point in a_poly:
            t = np.clip(np.einsum("kj,kj->k", point - a, edge) / np.einsum("kj,kj->k", edge, edge), 0.0, 1.0)
            best = min(best, float(np.min(np.linalg.norm(a + t[:, None] * edge - point, axis=1))))
    return best


def region_components(regions: SteppableRegions, max_step: float) -> np.ndarray:
    """Groups of steppable tops a foot can move between, one step bridging at most ``max_step`` [m].

    Returns:
        A component label per region, shape (B,).
    """
    n = regions.polygons_xy.shape[0]
    rows, columns = [], []
    boxes_min, boxes_max = regions.polygons_xy.min(axis=1), regions.polygons_xy.max(axis=1)
    for i in range(n):
        for j in range(i + 1, n):
            if np.any(boxes_min[j] - boxes_max[i] > max_step) or np.any(
                boxes_min[i] - boxes_max[j] > max_step
            ):
                continue
            if _polygon_distance(regions.polygons_xy[i], regions.polygons_xy[j]) <= max_step:
                rows.append(i)
                columns.append(j)
    graph = coo_matrix((np.ones(len(rows)), (rows, columns)), shape=(n, n))
    return connected_components(graph, directed=False)[1]
