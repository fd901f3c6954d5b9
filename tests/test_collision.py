"""The torso-terrain distance: exact against every (shape, box) pair asked of coal directly."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from library.collision import TorsoTerrainDistance
from robots.rotations import rotation_x, rotation_y, rotation_z
from scenarios.families import mixed, overhead


def _exhaustive(robot, terrain, position, rotation) -> float:
    """The smallest coal distance over every torso shape and every box and the ground."""
    base = pin.SE3(rotation, position)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    others = [
        (coal.Box(*box.size), coal.Transform3s(box.rotation, np.array(box.center))) for box in terrain.boxes
    ]
    others.append(
        (
            coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0),
            coal.Transform3s(np.eye(3), np.array([0, 0, terrain.ground_height])),
        )
    )
    best = np.inf
    for shape in robot.torso_shapes:
        world = base * shape.placement_base
        tf = coal.Transform3s(world.rotation, world.translation)
        for geometry, other_tf in others:
            result.clear()
            best = min(best, coal.distance(shape.geometry, tf, geometry, other_tf, request, result))
    return best


@pytest.mark.parametrize("scenario", [overhead(7), mixed(3)], ids=["bar", "mixed"])
def test_min_distance_is_the_exhaustive_minimum_where_the_terrain_is_near(robot, scenario):
    distance = TorsoTerrainDistance(robot, scenario.terrain)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(300):
        position = np.array([rng.uniform(-0.5, 3.0), rng.uniform(-0.4, 0.4), rng.uniform(0.25, 0.7)])
        rotation = (
            rotation_z(rng.uniform(-3, 3))
            @ rotation_y(rng.uniform(-0.35, 0.35))
            @ rotation_x(rng.uniform(-0.35, 0.35))
        )
        truth = _exhaustive(robot, scenario.terrain, position, rotation)
        found = distance.min_distance(position, rotation)
        if truth < 0.3:  # within the horizon the distance is exact
            assert found == pytest.approx(truth, abs=1e-9)
            checked += 1
        else:  # beyond it, never below the truth's horizon
            assert found > 0.3 - 1e-9
        # With a threshold, the answer says the same about the threshold.
        assert (distance.min_distance(position, rotation, stop_below=0.03) < 0.03) == (truth < 0.03)
    assert checked > 50
