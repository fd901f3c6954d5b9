"""Planar convex-polygon helpers against brute force."""

import numpy as np
import pytest

from planner.polygons import (
    clip,
    closest_point,
    convex_hull_ccw,
    ellipse_polygon,
    half_planes,
    intersect,
    polygon_margin,
)


def _inside(polygon, points):
    a, b = half_planes(polygon)
    return np.all(points @ a.T <= b + 1e-12, axis=1)


def test_hull_contains_every_point_and_is_counter_clockwise():
    rng = np.random.default_rng(0)
    for _ in range(20):
        points = rng.normal(size=(8, 2))
        hull = convex_hull_ccw(points)
        assert np.all(_inside(hull, points))
        x, y = hull[:, 0], hull[:, 1]
        assert np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)) > 0


def test_margin_is_the_distance_to_the_nearest_edge_inside():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    assert polygon_margin(np.array([0.5, 0.2]), square) == pytest.approx(0.2)
    assert polygon_margin(np.array([1.5, 0.5]), square) == pytest.approx(-0.5)


def test_shrunk_half_planes_keep_points_at_least_the_margin_inside():
    rng = np.random.default_rng(1)
    hull = convex_hull_ccw(rng.normal(size=(6, 2)))
    a, b = half_planes(hull, 0.1)
    points = rng.normal(size=(500, 2))
    inside = np.all(points @ a.T <= b, axis=1)
    margins = np.array([polygon_margin(p, hull) for p in points])
    assert np.all(margins[inside] >= 0.1 - 1e-9)
    assert np.all(margins[~inside] < 0.1 + 1e-9)


def test_clip_and_intersect():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    half = clip(square, np.array([1.0, 0.0]), 0.5)
    assert np.allclose(half[:, 0].max(), 0.5)
    assert len(intersect(square, np.array([[1.0, 0.0]]), np.array([-1.0]))) == 0


def test_closest_point_matches_brute_force():
    rng = np.random.default_rng(2)
    polygon = ellipse_polygon(np.array([0.2, -0.1]), np.array([0.3, 0.1]), 0.4)
    samples = rng.uniform(-1, 1, size=(20000, 2))
    inside = samples[_inside(polygon, samples)]
    for _ in range(20):
        point = rng.uniform(-1, 1, 2)
        best = closest_point(polygon, point)
        brute = inside[np.argmin(np.linalg.norm(inside - point, axis=1))]
        assert np.linalg.norm(best - point) <= np.linalg.norm(brute - point) + 1e-9


def test_ellipse_polygon_is_inscribed():
    polygon = ellipse_polygon(np.zeros(2), np.array([0.3, 0.1]), 0.0, corners=16)
    assert np.allclose((polygon[:, 0] / 0.3) ** 2 + (polygon[:, 1] / 0.1) ** 2, 1.0)
