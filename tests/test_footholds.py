"""The crawl search's candidate footholds: a grid on the steppable tops, along each leg's track."""

import numpy as np
import pytest

from planner.footholds import FootholdGrid, _face_grid, foothold_grid
from planner.settings import PlannerSettings
from planner.workspace import LegWorkspace, SteppableRegions
from robots.dimensions import robot_dimensions
from robots.model import load_robot
from scenarios.model import Box, Terrain

DIMS = robot_dimensions(load_robot("anymal_c"))


def _grid(robot, terrain, poses, resolution=0.05):
    settings = PlannerSettings.for_robot("anymal_c")
    regions = SteppableRegions.from_terrain(terrain, settings.edge_margin)
    workspace = LegWorkspace.from_settings(robot, settings)
    grid = foothold_grid(terrain, regions, workspace, poses, resolution, robot_dimensions(robot))
    return grid, regions, workspace


def _line(x0, x1, n=60, z=0.5):
    return np.column_stack([np.linspace(x0, x1, n), np.zeros(n), np.full(n, z), np.zeros(n)])


def test_a_face_grid_keeps_its_border_and_the_spacing():
    square = np.array([[0.0, 0.0], [0.23, 0.0], [0.23, 0.1], [0.0, 0.1]])
    points = _face_grid(square, 0.05)
    for corner in square:
        assert np.min(np.linalg.norm(points - corner, axis=1)) < 1e-9
    xs, ys = np.unique(points[:, 0].round(9)), np.unique(points[:, 1].round(9))
    assert np.max(np.diff(xs)) <= 0.05 + 1e-9 and np.max(np.diff(ys)) <= 0.05 + 1e-9
    degenerate = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])  # a face shrunk to a point
    assert len(_face_grid(degenerate, 0.05)) == 1


def test_candidates_lie_on_the_tops_within_the_edge_margin(robot, reference_scenario):
    terrain = reference_scenario.terrain
    grid, regions, _ = _grid(robot, terrain, _line(0.0, 3.3))
    margin = PlannerSettings.for_robot("anymal_c").edge_margin
    for points, labels in zip(grid.points, grid.regions, strict=True):
        assert len(points) > 0
        for point, label in zip(points, labels, strict=True):
            box = terrain.boxes[regions.box_indices[label]]
            assert box.contains_xy(point[:2], margin - 1e-9)
            assert point[2] == pytest.approx(box.top_z + robot.foot_frame_height)


def test_no_candidate_near_a_riser_or_under_a_box(robot):
    floor = Box(center=(1.0, 0.0, -0.15), size=(3.0, 1.2, 0.3))
    step = Box(center=(1.5, 0.0, 0.0), size=(1.0, 1.2, 0.3))  # 15 cm higher, on the floor
    terrain = Terrain(ground_height=-0.6, ground_steppable=False, boxes=(floor, step))
    grid, regions, _ = _grid(robot, terrain, _line(0.0, 2.5))
    for points, labels in zip(grid.points, grid.regions, strict=True):
        low = points[regions.box_indices[labels] == 0]
        assert len(low) > 0
        distance_to_step = np.maximum(np.abs(low[:, 0] - 1.5) - 0.5, 0.0)
        assert np.all(distance_to_step >= DIMS.riser_margin - 1e-9)  # none under or beside the step
        assert np.any(distance_to_step < DIMS.riser_margin + 0.06)  # up to the margin, at the grid's spacing


def test_each_leg_keeps_the_candidates_along_its_own_track(robot, reference_scenario):
    poses = _line(0.0, 1.0)
    grid, _, workspace = _grid(robot, reference_scenario.terrain, poses)
    radius = float(workspace.reach_xy.max()) + DIMS.corridor
    for leg in range(4):
        track = np.array([workspace.nominal_feet_xy(pose)[leg] for pose in poses])
        distance = np.min(np.linalg.norm(grid.points[leg][:, None, :2] - track[None], axis=2), axis=1)
        assert np.all(distance <= radius + 1e-9)
    left, right = grid.points[0], grid.points[1]  # LF, RF: their corridors differ
    assert left[:, 1].mean() > right[:, 1].mean()


def test_a_steppable_ground_gets_a_grid_too(robot):
    terrain = Terrain(ground_height=0.0, ground_steppable=True, boxes=())
    grid, _, _ = _grid(robot, terrain, _line(0.0, 1.0), resolution=0.1)
    assert all(len(points) > 50 for points in grid.points)
    assert all(np.all(labels == -1) for labels in grid.regions)
    assert grid.count == sum(len(points) for points in grid.points)


def test_a_grid_too_fine_for_the_terrain_is_refused(robot):
    terrain = Terrain(ground_height=0.0, ground_steppable=True, boxes=())
    with pytest.raises(ValueError, match="more than 200000 candidate footholds"):
        _grid(robot, terrain, _line(0.0, 40.0, n=400), resolution=0.01)


def test_the_grid_checks_its_shapes():
    with pytest.raises(ValueError):
        FootholdGrid((np.zeros((2, 3)),) * 3, (np.zeros(2, dtype=int),) * 3, 0.05)
    with pytest.raises(ValueError):
        FootholdGrid((np.zeros((2, 2)),) * 4, (np.zeros(2, dtype=int),) * 4, 0.05)
    with pytest.raises(ValueError):
        FootholdGrid((np.zeros((2, 3)),) * 4, (np.zeros(2, dtype=int),) * 4, 0.0)


def test_a_bar_overhead_is_no_riser(robot):
    walkway = Box(center=(1.0, 0.0, -0.15), size=(3.0, 1.2, 0.3))
    bar = Box(center=(1.0, 0.0, 0.65), size=(0.2, 1.4, 0.1), steppable=False)  # bottom 0.6 m up
    terrain = Terrain(ground_height=-0.6, ground_steppable=False, boxes=(walkway, bar))
    grid, _, _ = _grid(robot, terrain, _line(0.0, 2.0))
    under = [np.sum(np.abs(points[:, 0] - 1.0) < 0.1) for points in grid.points]
    assert all(count > 0 for count in under)  # the feet may stand under the bar


def test_a_huge_face_is_gridded_only_near_the_box_asked_for():
    polygon = np.array([[-50.0, -50.0], [50.0, -50.0], [50.0, 50.0], [-50.0, 50.0]])
    low, high = np.array([-1.0, -0.5]), np.array([2.0, 0.5])
    clipped = _face_grid(polygon, 0.05, low, high)
    assert len(clipped) < 5000
    inside = np.all((clipped >= low - 1e-9) & (clipped <= high + 1e-9), axis=1)
    # Every grid point of the box is there: 61 x 21 points 5 cm apart.
    assert inside.sum() == 61 * 21
    small = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.5], [0.0, 0.5]])
    np.testing.assert_array_equal(_face_grid(small, 0.05, low, high), _face_grid(small, 0.05))
    with pytest.raises(ValueError, match="more than 200000 candidate footholds"):
        _face_grid(polygon, 0.05)
