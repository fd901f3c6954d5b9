"""Tests of scenarios.terrain (and scenarios.geometry): Box and Terrain queries, yawed boxes included."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenarios.errors import FieldError, ScenarioError
from scenarios.geometry import convex_polygons_overlap, segment_rectangle_distance
from scenarios.terrain import Box, Terrain

YAWED = Box(center=(1.0, -0.5, 0.1), size=(0.6, 0.3, 0.2), yaw=0.7)


def random_box(rng: np.random.Generator) -> Box:
    return Box(
        center=tuple(rng.uniform(-1.0, 1.0, 3)),
        size=tuple(rng.uniform(0.1, 1.0, 3)),
        yaw=float(rng.uniform(-math.pi, math.pi)),
    )


def polygon_area(polygon: np.ndarray) -> float:
    """Signed area by the shoelace formula: positive for counter-clockwise vertices."""
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(x @ np.roll(y, -1) - y @ np.roll(x, -1))


def test_top_and_bottom() -> None:
    assert YAWED.top_z == pytest.approx(0.2)
    assert YAWED.bottom_z == pytest.approx(0.0)


def test_rotation_is_a_yaw() -> None:
    rotation = YAWED.rotation
    assert rotation @ rotation.T == pytest.approx(np.eye(3))
    assert rotation @ np.array([1.0, 0.0, 0.0]) == pytest.approx([math.cos(0.7), math.sin(0.7), 0.0])


def test_corners_are_counter_clockwise_and_yawed() -> None:
    corners = YAWED.corners_xy()
    assert corners.shape == (4, 2)
    assert polygon_area(corners) == pytest.approx(0.6 * 0.3)
    assert corners.mean(axis=0) == pytest.approx([1.0, -0.5])
    edge = corners[1] - corners[0]
    assert edge == pytest.approx(0.6 * np.array([math.cos(0.7), math.sin(0.7)]))


def test_top_polygon_shrinks_by_margin() -> None:
    polygon = YAWED.top_polygon_xy(margin=0.05)
    assert polygon is not None
    assert polygon_area(polygon) == pytest.approx(0.5 * 0.2)
    assert all(YAWED.signed_distance_xy_to_edges(p) == pytest.approx(0.05) for p in polygon)
    grown = YAWED.top_polygon_xy(margin=-0.05)
    assert grown is not None and polygon_area(grown) == pytest.approx(0.7 * 0.4)


@pytest.mark.parametrize("margin", [0.15, 0.2, 1.0])
def test_top_face_smaller_than_twice_the_margin_is_empty(margin: float) -> None:
    assert YAWED.top_polygon_xy(margin) is None
    assert YAWED.nearest_top_point_xy(np.array([1.0, -0.5]), margin) is None
    assert not YAWED.contains_xy(np.array([1.0, -0.5]), margin)


def test_contains_xy_matches_the_box_frame() -> None:
    rng = np.random.default_rng(0)
    for _ in range(500):
        xy = rng.uniform(0.4, 1.6, 2) - np.array([0.0, 1.0])
        local = YAWED.rotation[:2, :2].T @ (xy - np.array([1.0, -0.5]))
        inside = abs(local[0]) <= 0.3 - 0.02 and abs(local[1]) <= 0.15 - 0.02
        assert YAWED.contains_xy(xy, margin=0.02) == inside


def test_contains_point_checks_height() -> None:
    assert YAWED.contains_point(np.array([1.0, -0.5, 0.1]))
    assert not YAWED.contains_point(np.array([1.0, -0.5, 0.25]))
    assert not YAWED.contains_point(np.array([1.0, -0.5, -0.01]))
    assert not YAWED.contains_point(np.array([1.4, -0.5, 0.1]))


def test_nearest_top_point_is_on_the_face_and_minimises_distance() -> None:
    rng = np.random.default_rng(1)
    margin = 0.03
    # a dense grid over the shrunk face, in the world frame
    u = np.linspace(-0.3 + margin, 0.3 - margin, 201)
    v = np.linspace(-0.15 + margin, 0.15 - margin, 101)
    grid_local = np.stack(np.meshgrid(u, v), axis=-1).reshape(-1, 2)
    grid = YAWED.to_world_xy(grid_local)
    step = max(u[1] - u[0], v[1] - v[0])
    for _ in range(200):
        xy = rng.uniform(-0.5, 2.5, 2) - np.array([0.0, 1.5])
        result = YAWED.nearest_top_point_xy(xy, margin)
        assert result is not None
        point, distance = result
        assert YAWED.contains_xy(point, margin - 1e-9)
        assert distance == pytest.approx(float(np.linalg.norm(xy - point)), abs=1e-12)
        best = float(np.min(np.linalg.norm(grid - xy, axis=1)))
        assert distance <= best + 1e-12
        assert distance >= best - step
        if YAWED.contains_xy(xy, margin):
            assert distance == 0.0 and point == pytest.approx(xy)


def test_signed_distance_to_edges() -> None:
    box = Box(center=(0.0, 0.0, 0.0), size=(2.0, 1.0, 1.0), yaw=math.pi / 2)  # x extent 1, y extent 2
    assert box.signed_distance_xy_to_edges(np.array([0.0, 0.0])) == pytest.approx(0.5)
    assert box.signed_distance_xy_to_edges(np.array([0.4, 0.0])) == pytest.approx(0.1)
    assert box.signed_distance_xy_to_edges(np.array([0.0, 0.9])) == pytest.approx(0.1)
    assert box.signed_distance_xy_to_edges(np.array([0.5, 0.0])) == pytest.approx(0.0)
    assert box.signed_distance_xy_to_edges(np.array([1.5, 0.0])) == pytest.approx(-1.0)
    assert box.signed_distance_xy_to_edges(np.array([0.8, 1.4])) == pytest.approx(-0.5)


def test_signed_distance_outside_equals_nearest_point_distance() -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        xy = rng.uniform(-1.0, 3.0, 2) - np.array([0.0, 1.5])
        signed = YAWED.signed_distance_xy_to_edges(xy)
        result = YAWED.nearest_top_point_xy(xy)
        assert result is not None
        if signed < 0:
            assert -signed == pytest.approx(result[1])
        else:
            assert result[1] == 0.0
            assert YAWED.contains_xy(xy, margin=signed - 1e-9)
            assert not YAWED.contains_xy(xy, margin=signed + 1e-9)


def test_box_validation() -> None:
    with pytest.raises(FieldError, match="size"):
        Box((0.0, 0.0, 0.0), (1.0, 0.0, 1.0))
    with pytest.raises(ScenarioError, match="center"):
        Box((0.0, 0.0), (1.0, 1.0, 1.0))  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match="yaw"):
        Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), yaw=True)  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match="center"):
        Box((0.0, float("nan"), 0.0), (1.0, 1.0, 1.0))
    with pytest.raises(ScenarioError, match="steppable"):
        Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), steppable=1)  # type: ignore[arg-type]


def test_box_normalises_to_float_tuples_and_is_hashable() -> None:
    box = Box(np.array([0, 1, 2]), [1, 1, 1])  # type: ignore[arg-type]
    assert box.center == (0.0, 1.0, 2.0) and all(isinstance(c, float) for c in box.center)
    assert box == Box((0.0, 1.0, 2.0), (1.0, 1.0, 1.0))
    assert hash(box) == hash(Box((0.0, 1.0, 2.0), (1.0, 1.0, 1.0)))


TERRAIN = Terrain(
    ground_height=-0.6,
    ground_steppable=False,
    boxes=(
        Box((0.0, 0.0, -0.15), (1.4, 1.2, 0.3)),
        Box((1.0, 0.3, -0.1), (0.2, 0.2, 0.3), yaw=0.4),
        Box((1.0, -0.3, 0.5), (0.4, 0.4, 0.2), steppable=False),
        Box((0.0, 0.0, 0.0), (0.2, 0.2, 0.2)),  # a small block on the start platform
        Box((5.0, 0.0, -0.9), (1.0, 1.0, 0.2)),  # buried below the ground plane
    ),
)


def test_steppable_boxes_have_their_indices() -> None:
    assert [i for i, _ in TERRAIN.steppable_boxes()] == [0, 1, 3, 4]
    assert all(box is TERRAIN.boxes[i] for i, box in TERRAIN.steppable_boxes())


def test_height_at() -> None:
    assert TERRAIN.height_at(np.array([0.5, 0.5])) == pytest.approx(0.0)
    assert TERRAIN.height_at(np.array([0.0, 0.0])) == pytest.approx(0.1)  # the higher of two boxes
    assert TERRAIN.height_at(np.array([1.0, 0.3])) == pytest.approx(0.05)
    assert TERRAIN.height_at(np.array([1.0, -0.3])) == pytest.approx(0.6)  # non-steppable boxes count
    assert TERRAIN.height_at(np.array([3.0, 0.0])) == -0.6
    assert TERRAIN.height_at(np.array([5.0, 0.0])) == -0.6  # never below the ground


def test_max_height_along_segment_simple_cases() -> None:
    assert TERRAIN.max_height_along_segment(np.array([2.0, 2.0]), np.array([3.0, 2.0])) == -0.6
    assert TERRAIN.max_height_along_segment(np.array([0.5, 0.5]), np.array([0.6, 0.5])) == pytest.approx(0.0)
    # passes between the stone and the obstacle but within 0.1 of the obstacle
    a, b = np.array([0.9, 0.0]), np.array([1.1, 0.0])
    assert TERRAIN.max_height_along_segment(a, b) == -0.6
    assert TERRAIN.max_height_along_segment(a, b, radius=0.11) == pytest.approx(0.6)
    # a degenerate segment is a point
    assert TERRAIN.max_height_along_segment(np.array([1.0, 0.3]), np.array([1.0, 0.3])) == pytest.approx(0.05)


def _sampled_max_height(terrain: Terrain, a: np.ndarray, b: np.ndarray, radius: float, n: int) -> float:
    points = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    best = terrain.ground_height
    for box in terrain.boxes:
        local = (points - np.array(box.center[:2])) @ box.rotation[:2, :2]  # rows: box-frame coordinates
        half = box.half_extents_xy
        distances = np.linalg.norm(local - np.clip(local, -half, half), axis=1)
        if distances.min() <= radius:
            best = max(best, box.top_z)
    return best


def test_max_height_along_segment_against_dense_sampling() -> None:
    rng = np.random.default_rng(3)
    for _ in range(40):
        terrain = Terrain(-1.0, False, tuple(random_box(rng) for _ in range(6)))
        a, b = rng.uniform(-1.5, 1.5, 2), rng.uniform(-1.5, 1.5, 2)
        radius = float(rng.uniform(0.0, 0.2))
        n = 2000
        step = float(np.linalg.norm(b - a)) / (n - 1)
        exact = terrain.max_height_along_segment(a, b, radius)
        assert _sampled_max_height(terrain, a, b, radius, n) <= exact
        assert exact <= _sampled_max_height(terrain, a, b, radius + step, n)


def test_segment_rectangle_distance_is_exact() -> None:
    half = np.array([1.0, 0.5])
    assert segment_rectangle_distance(np.array([-3.0, 0.0]), np.array([3.0, 0.0]), half) == 0.0  # crosses
    assert segment_rectangle_distance(np.array([0.1, 0.1]), np.array([0.2, 0.2]), half) == 0.0  # inside
    assert segment_rectangle_distance(np.array([-3.0, 1.0]), np.array([3.0, 1.0]), half) == pytest.approx(0.5)
    # passes a corner diagonally: the corner (1, 0.5) is nearest, at its foot point (1.5, 1)
    d = segment_rectangle_distance(np.array([2.0, 0.5]), np.array([1.0, 1.5]), half)
    assert d == pytest.approx(math.sqrt(0.5))


def test_bounds_xy() -> None:
    assert Terrain(0.0, True).bounds_xy() is None
    box = Box((0.0, 0.0, 0.0), (2.0, 2.0, 1.0), yaw=math.pi / 4)
    xmin, xmax, ymin, ymax = Terrain(0.0, True, (box, Box((3.0, 0.0, 0.0), (1.0, 1.0, 1.0)))).bounds_xy()
    assert (xmin, xmax) == pytest.approx((-math.sqrt(2), 3.5))
    assert (ymin, ymax) == pytest.approx((-math.sqrt(2), math.sqrt(2)))


def test_terrain_validation() -> None:
    with pytest.raises(ScenarioError, match="ground_steppable"):
        Terrain(0.0, "yes")  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match=r"boxes\[0\]"):
        Terrain(0.0, True, ((0, 0, 0),))  # type: ignore[arg-type]


def test_polygon_overlap() -> None:
    a = Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)).corners_xy()
    assert convex_polygons_overlap(a, Box((0.7, 0.7, 0.0), (1.0, 1.0, 1.0), yaw=0.3).corners_xy())
    assert not convex_polygons_overlap(a, Box((1.6, 0.0, 0.0), (1.0, 1.0, 1.0), yaw=0.3).corners_xy())
    # rotated 45 degrees near a corner: separated only along the rotated box's own edge normal
    assert not convex_polygons_overlap(a, Box((1.2, 1.2, 0.0), (0.5, 0.5, 1.0), yaw=math.pi / 4).corners_xy())


def _two_overlapping_boxes(second_z: float = 0.0) -> Terrain:
    return Terrain(
        ground_height=-0.5,
        ground_steppable=False,
        boxes=(
            Box(center=(0.0, 0.0, 0.0), size=(0.4, 0.2, 0.1)),
            Box(center=(0.3, 0.1, second_z), size=(0.3, 0.3, 0.2), yaw=0.7, steppable=False),
        ),
    )


def test_footprints_contain_agrees_with_each_boxs_own_test():
    terrain = _two_overlapping_boxes()
    points = np.random.default_rng(0).uniform(-0.5, 0.7, (500, 2))
    expected = np.array([[box.contains_xy(p) for box in terrain.boxes] for p in points])
    np.testing.assert_array_equal(terrain.footprints_contain(points), expected)
    assert Terrain(ground_height=0.0, ground_steppable=True).footprints_contain(points).shape == (500, 0)


def test_heights_at_agrees_with_height_at_point_by_point():
    terrain = _two_overlapping_boxes(second_z=0.05)
    points = np.random.default_rng(1).uniform(-0.5, 0.7, (500, 2))
    expected = np.array([terrain.height_at(p) for p in points])
    np.testing.assert_array_equal(terrain.heights_at(points), expected)
    assert set(np.round(expected, 6)) == {-0.5, 0.05, 0.15}  # ground, the first top, the higher second top
    flat = Terrain(ground_height=0.2, ground_steppable=True)
    np.testing.assert_array_equal(flat.heights_at(points[:3]), [0.2, 0.2, 0.2])


def test_heights_below_skip_a_bar_over_the_point():
    from scenarios.model import Box, Terrain

    walkway = Box(center=(0.0, 0.0, -0.15), size=(2.0, 1.0, 0.3))
    bar = Box(center=(0.0, 0.0, 0.75), size=(0.2, 1.2, 0.1), steppable=False)
    terrain = Terrain(ground_height=-0.6, ground_steppable=False, boxes=(walkway, bar))
    points = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.9], [5.0, 0.0, 0.1], [0.5, 0.0, -0.01]])
    np.testing.assert_allclose(terrain.heights_below(points), [0.0, 0.8, -0.6, 0.0])
    np.testing.assert_allclose(terrain.heights_at(points[:, :2])[:2], [0.8, 0.8])  # heights_at counts the bar
