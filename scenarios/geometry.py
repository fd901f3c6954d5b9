"""Planar geometry of axis-aligned rectangles, segments and points (2-D, any frame).

The terrain queries transform into a box's own frame, where its footprint is the axis-aligned rectangle
``[-hx, hx] x [-hy, hy]`` given by the half extents ``(hx, hy)`` [m], and then use these functions. All
distances are Euclidean, in metres.
"""

from __future__ import annotations

import numpy as np


def clamp_to_rectangle(point: np.ndarray, half_extents: np.ndarray) -> np.ndarray:
    """The point of an origin-centred axis-aligned rectangle nearest to a point.

    Args:
        point: The point, shape (2,) [m].
        half_extents: The rectangle's half extents ``(hx, hy)``, both >= 0 [m].

    Returns:
        The nearest point of the (closed) rectangle, shape (2,) [m].
    """
    return np.clip(point, -half_extents, half_extents)


def rectangle_signed_distance(point: np.ndarray, half_extents: np.ndarray) -> float:
    """Signed distance from a point to the boundary of an origin-centred axis-aligned rectangle.

    Args:
        point: The point, shape (2,) [m].
        half_extents: The rectangle's half extents ``(hx, hy)`` [m].

    Returns:
        The distance to the nearest edge [m]: positive inside, zero on the boundary, negative outside.
    """
    q = np.abs(point) - half_extents
    outside = float(np.linalg.norm(np.maximum(q, 0.0)))
    inside = float(min(max(q[0], q[1]), 0.0))
    return -(outside + inside)


def point_segment_distance(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from a point to a segment.

    Args:
        point: The point, shape (2,) [m].
        a: The segment's first end, shape (2,) [m].
        b: The segment's second end, shape (2,) [m].

    Returns:
        The distance [m].
    """
    ab = b - a
    length_sq = float(ab @ ab)
    t = 0.0 if length_sq == 0.0 else float(np.clip((point - a) @ ab / length_sq, 0.0, 1.0))
    return float(np.linalg.norm(point - (a + t * ab)))


def segment_crosses_rectangle(a: np.ndarray, b: np.ndarray, half_extents: np.ndarray) -> bool:
    """Tells whether a segment has a point in an origin-centred axis-aligned rectangle (Liang-Barsky).

    Args:
        a: The segment's first end, shape (2,) [m].
        b: The segment's second end, shape (2,) [m].
        half_extents: The rectangle's half extents ``(hx, hy)`` [m].

    Returns:
        True when the closed segment and the closed rectangle intersect.
    """
    t_low, t_high = 0.0, 1.0
    d = b - a
    for axis in range(2):
        if d[axis] == 0.0:
            if abs(a[axis]) > half_extents[axis]:
                return False
            continue
        t0 = (-half_extents[axis] - a[axis]) / d[axis]
        t1 = (half_extents[axis] - a[axis]) / d[axis]
        t_low = max(t_low, min(t0, t1))
        t_high = min(t_high, max(t0, t1))
        if t_low > t_high:
            return False
    return True


def segment_rectangle_distance(a: np.ndarray, b: np.ndarray, half_extents: np.ndarray) -> float:
    """Distance between a segment and an origin-centred axis-aligned rectangle.

    Exact: zero when they intersect, otherwise the smaller of the distances from the segment's ends to the
    rectangle and from the rectangle's corners to the segment (the minimum between two disjoint convex
    polygons is attained at a vertex of one of them).

    Args:
        a: The segment's first end, shape (2,) [m].
        b: The segment's second end, shape (2,) [m].
        half_extents: The rectangle's half extents ``(hx, hy)`` [m].

    Returns:
        The distance [m], >= 0.
    """
    if segment_crosses_rectangle(a, b, half_extents):
        return 0.0
    hx, hy = float(half_extents[0]), float(half_extents[1])
    ends = min(float(np.linalg.norm(end - clamp_to_rectangle(end, half_extents))) for end in (a, b))
    corners = min(
        point_segment_distance(np.array(corner), a, b)
        for corner in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))
    )
    return min(ends, corners)


def convex_polygons_overlap(p: np.ndarray, q: np.ndarray, gap: float = 0.0) -> bool:
    """Tells whether two convex polygons come closer than a gap, by the separating-axis test.

    Args:
        p: The first polygon's vertices in order, shape (n, 2) [m].
        q: The second polygon's vertices in order, shape (m, 2) [m].
        gap: Polygons separated along some edge normal by more than this [m] do not overlap; 0 tests for
            a shared interior or boundary point. (Along edge normals only, so for a positive gap this is
            conservative near corners.)

    Returns:
        True when no edge normal of either polygon separates them by more than ``gap``.
    """
    for polygon in (p, q):
        edges = np.roll(polygon, -1, axis=0) - polygon
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        for normal in normals:
            p_proj, q_proj = p @ normal, q @ normal
            if p_proj.max() + gap < q_proj.min() or q_proj.max() + gap < p_proj.min():
                return False
    return True
