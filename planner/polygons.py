"""Small convex-polygon geometry in the plane: hulls, margins, shrinking, clipping, projection.

Polygons are arrays of shape (K, 2) with counter-clockwise corners [m].
"""

from __future__ import annotations

import numpy as np


def convex_hull_ccw(points_xy: np.ndarray) -> np.ndarray:
    """The convex hull of a few points, counter-clockwise (monotone chain), shape (H, 2)."""
    pts = sorted(map(tuple, np.asarray(points_xy, dtype=float)))
    if len(pts) < 3:
        return np.array(pts)

    def cross(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def edge_normals(polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The start corner and the inward unit normal of each edge of a CCW polygon.

    Edges shorter than 1e-12 m (repeated corners) have no direction and are left out.
    """
    edge = np.roll(polygon, -1, axis=0) - polygon
    keep = np.linalg.norm(edge, axis=1) > 1e-12
    polygon, edge = polygon[keep], edge[keep]
    normal = np.stack([-edge[:, 1], edge[:, 0]], axis=1) / np.linalg.norm(edge, axis=1, keepdims=True)
    return polygon, normal


def polygon_margin(point_xy: np.ndarray, polygon: np.ndarray) -> float:
    """Signed distance of a point to the nearest edge line of a convex CCW polygon (positive inside) [m]."""
    corners, normal = edge_normals(polygon)
    return float(np.min(np.einsum("kj,kj->k", point_xy - corners, normal)))


def half_planes(polygon: np.ndarray, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The polygon shrunk by ``margin`` as half-planes ``A x <= b``."""
    corners, normal = edge_normals(polygon)
    return -normal, -np.einsum("kj,kj->k", corners, normal) - margin


def clip(polygon: np.ndarray, a: np.ndarray, b: float) -> np.ndarray:
    """Clips a convex polygon by the half-plane ``a . x <= b`` (Sutherland-Hodgman), shape (K', 2)."""
    if len(polygon) == 0:
        return polygon
    corners = _clip_list(np.asarray(polygon, dtype=float).tolist(), float(a[0]), float(a[1]), float(b))
    return np.array(corners, dtype=float).reshape(-1, 2)


def intersect(polygon: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Clips a convex polygon by every half-plane ``a[i] . x <= b[i]``.

    Half-planes that contain every corner of the polygon cannot cut it (nor any part of it later), so
    only the others are applied.
    """
    if len(polygon) < 3:
        return np.zeros((0, 2))
    violated = np.flatnonzero(np.any(polygon @ a.T - b > 0.0, axis=0))
    if len(violated) == 0:
        return _proper(polygon)
    corners = polygon.tolist()
    for (ax, ay), bound in zip(a[violated].tolist(), b[violated].tolist(), strict=True):
        corners = _clip_list(corners, ax, ay, bound)
        if len(corners) < 3:
            return np.zeros((0, 2))
    return _proper(np.array(corners, dtype=float))


def _clip_list(corners: list, ax: float, ay: float, bound: float) -> list:
    """:func:`clip` on a list of ``[x, y]`` corners, in plain Python (the polygons here are small)."""
    values = [ax * x + ay * y - bound for x, y in corners]
    n = len(corners)
    out = []
    for i in range(n):
        p, q = corners[i], corners[(i + 1) % n]
        vp, vq = values[i], values[(i + 1) % n]
        if vp <= 0:
            out.append(p)
        if (vp < 0 < vq) or (vq < 0 < vp):
            f = vp / (vp - vq)
            out.append([p[0] + f * (q[0] - p[0]), p[1] + f * (q[1] - p[1])])
    return out


def _proper(polygon: np.ndarray) -> np.ndarray:
    """The polygon without repeated corners, or an empty array when it has no area left."""
    step = np.linalg.norm(np.roll(polygon, -1, axis=0) - polygon, axis=1)
    polygon = polygon[step > 1e-12]
    if len(polygon) < 3:
        return np.zeros((0, 2))
    x, y = polygon[:, 0], polygon[:, 1]
    if 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) <= 1e-12:
        return np.zeros((0, 2))
    return polygon


def ellipse_polygon(center: np.ndarray, semi_axes: np.ndarray, angle: float, corners: int = 16) -> np.ndarray:
    """A polygon inscribed in an ellipse (so inside it), CCW, shape (corners, 2)."""
    t = np.linspace(0.0, 2.0 * np.pi, corners, endpoint=False)
    local = np.stack([semi_axes[0] * np.cos(t), semi_axes[1] * np.sin(t)], axis=1)
    c, s = np.cos(angle), np.sin(angle)
    return center + local @ np.array([[c, -s], [s, c]]).T


def closest_point(polygon: np.ndarray, point: np.ndarray) -> np.ndarray:
    """The point of a convex CCW polygon closest to ``point``."""
    if polygon_margin(point, polygon) >= 0.0:
        return np.array(point, dtype=float)
    a = polygon
    edge = np.roll(polygon, -1, axis=0) - a
    t = np.clip(np.einsum("kj,kj->k", point - a, edge) / np.einsum("kj,kj->k", edge, edge), 0.0, 1.0)
    candidates = a + t[:, None] * edge
    return candidates[np.argmin(np.linalg.norm(candidates - point, axis=1))]
