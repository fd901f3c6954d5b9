"""A scenario made for one robot, scaled to another: its terrain by leg length, its torso heights by stance.

The scenario's lengths (boxes, the ground, start and goal positions, a pose task's offsets, a reposition
task's footholds) are multiplied by the ratio of the two robots' leg lengths, ``lambda``. A torso height is
the robot's nominal one over the top under it (its preferred base height over the footholds plus its foot
frame's height over the sole: :class:`robots.dimensions.RobotDimensions`), plus the source's deviation from
its own nominal height, scaled; so a crouch stays a crouch. Angles, timing, tolerances' angles and planner
settings that are no robot dimension stay; a ``[planner]`` override of a robot dimension is dropped (the
target robot's own applies). Disturbances stay as written (a disturbance suite scales its own by mass:
``scenarios.profiles``). Scaling a scenario to its own robot returns it unchanged.
"""

from __future__ import annotations

import dataclasses

from robots.dimensions import PLANNER_SETTINGS, RobotDimensions, robot_dimensions
from robots.model import load_robot
from scenarios.generator import validated
from scenarios.model import BasePose, Box, Goal, PlannerSettings, Scenario, Terrain
from scenarios.task import PoseKeyframe, Task

__all__ = ["nominal_torso_height", "resolve_for_robot", "scaled_for_robot"]

_DECIMALS = 4  # scaled coordinates are kept to 0.1 mm, as the generators keep theirs


def nominal_torso_height(dimensions: RobotDimensions) -> float:
    """A robot's torso height over the top its feet stand on when it stands at its preferred height [m]."""
    return dimensions.reach.base_height + dimensions.foot_frame_height


def scaled_for_robot(scenario: Scenario, robot_id: str) -> Scenario:
    """The scenario scaled from its robot to another (see the module docstring).

    Args:
        scenario: The scenario.
        robot_id: The target robot.

    Returns:
        The scaled scenario, read back from its TOML (valid by construction), with the same name and the
        description saying it is scaled.

    Raises:
        RobotModelError: For an unknown robot.
        ScenarioError: When the scaled scenario is not valid (a length out of the format's bounds).
    """
    if robot_id == scenario.robot:
        return scenario
    source = robot_dimensions(load_robot(scenario.robot))
    target = robot_dimensions(load_robot(robot_id))
    ratio = target.length_scale / source.length_scale

    def length(value: float) -> float:
        return round(float(value) * ratio, _DECIMALS) + 0.0

    terrain = scenario.terrain
    boxes = tuple(
        Box(
            center=tuple(length(c) for c in box.center),
            size=tuple(length(s) for s in box.size),
            yaw=box.yaw,
            steppable=box.steppable,
        )
        for box in terrain.boxes
    )
    scaled_terrain = Terrain(length(terrain.ground_height), terrain.ground_steppable, boxes)

    def pose(base: BasePose) -> BasePose:
        top = terrain.support_height(base.x, base.y, base.z)
        deviation = base.z - top - nominal_torso_height(source)
        z = length(top) + nominal_torso_height(target) + deviation * ratio
        return BasePose(length(base.x), length(base.y), round(z, _DECIMALS), base.yaw)

    goal = scenario.goal
    planner = PlannerSettings(
        {key: value for key, value in scenario.planner.items() if key not in PLANNER_SETTINGS}
    )
    return validated(
        dataclasses.replace(
            scenario,
            robot=robot_id,
            description=f"{scenario.description} (scaled to {robot_id})",
            start=pose(scenario.start),
            goal=Goal(pose(goal.base), length(goal.position_tolerance), goal.yaw_tolerance),
            terrain=scaled_terrain,
            planner=planner,
            task=_scaled_task(scenario.task, length),
            text=None,
            content_sha256="",
        )
    )


def _scaled_task(task: Task, length) -> Task:
    keyframes = tuple(
        PoseKeyframe(k.t, (*(length(v) for v in k.offset[:3]), *k.offset[3:])) for k in task.keyframes
    )
    feet = {
        key: None if value is None else tuple(tuple(length(v) for v in foot) for foot in value)
        for key, value in (("feet_start", task.feet_start), ("feet_goal", task.feet_goal))
    }
    return dataclasses.replace(task, keyframes=keyframes, **feet)


def resolve_for_robot(reference: str, robot: str | None) -> Scenario:
    """A scenario file or packaged name (:func:`scenarios.reader.resolve_scenario`), scaled to ``robot``.

    Raises:
        ScenarioError: For an unreadable scenario.
        RobotModelError: For an unknown robot.
    """
    from scenarios.reader import resolve_scenario

    scenario = resolve_scenario(reference)
    return scenario if robot is None else scaled_for_robot(scenario, robot)
