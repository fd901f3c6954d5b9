"""Rotating a scenario about its start: the same course, approached with another heading.

A rotation by ``heading`` [rad] about the vertical axis through the start torso position turns every box
(its centre moves, its ``yaw`` grows by ``heading``), the start and goal poses (positions and yaws) and the
world-frame vectors of the disturbances (a ``push`` force, a ``box_offset`` offset). Heights, sizes,
tolerances and the planner table are kept. Coordinates are rounded as the generators round them (0.1 mm),
and yaws are wrapped to [-pi, pi).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from robots.rotations import wrap_angle
from scenarios.disturbances import BoxOffset, Disturbance, Push
from scenarios.generator import rounded, validated
from scenarios.model import BasePose, Box, Goal, Scenario, Terrain


def rotate_scenario(
    scenario: Scenario, heading: float, name: str | None = None, description: str | None = None
) -> Scenario:
    """Rotates a scenario about the vertical axis through its start torso position.

    Args:
        scenario: The scenario.
        heading: The rotation, counter-clockwise seen from above [rad].
        name: The rotated scenario's name; the original's when ``None``.
        description: Its description; the original's with the rotation appended when ``None``.

    Returns:
        The rotated scenario, written as TOML and read back (valid by construction).

    Raises:
        ScenarioError: When the rotated scenario is not valid (it always is for a valid input).
    """
    pivot = np.array(scenario.start.position[:2])
    c, s = math.cos(heading), math.sin(heading)
    rotation = np.array([[c, -s], [s, c]])

    def point(x: float, y: float) -> tuple[float, float]:
        moved = pivot + rotation @ (np.array([x, y]) - pivot)
        return rounded(moved[0]), rounded(moved[1])

    def vector(v: tuple[float, float, float]) -> tuple[float, float, float]:
        turned = rotation @ np.array(v[:2])
        return (rounded(turned[0]), rounded(turned[1]), v[2])

    def pose(base: BasePose) -> BasePose:
        return BasePose(*point(base.x, base.y), base.z, rounded(wrap_angle(base.yaw + heading)))

    def box(b: Box) -> Box:
        return Box(
            center=(*point(b.center[0], b.center[1]), b.center[2]),
            size=b.size,
            yaw=rounded(wrap_angle(b.yaw + heading)),
            steppable=b.steppable,
        )

    def disturbance(d: Disturbance) -> Disturbance:
        if isinstance(d, Push):
            return dataclasses.replace(d, force=vector(d.force))
        if isinstance(d, BoxOffset):
            return dataclasses.replace(d, offset=vector(d.offset))
        return d

    goal = scenario.goal
    terrain = scenario.terrain
    return validated(
        Scenario(
            name=name or scenario.name,
            description=description or f"{scenario.description}, turned by {heading:.3f} rad",
            robot=scenario.robot,
            start=pose(scenario.start),
            goal=Goal(pose(goal.base), goal.position_tolerance, goal.yaw_tolerance),
            terrain=Terrain(
                terrain.ground_height, terrain.ground_steppable, tuple(box(b) for b in terrain.boxes)
            ),
            planner=scenario.planner,
            disturbances=tuple(disturbance(d) for d in scenario.disturbances),
        )
    )
