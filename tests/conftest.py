"""Shared fixtures: the robot model, packaged scenarios and small scenario files written on the fly."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")  # before anything imports mujoco: offscreen rendering

import pytest

from robots.model import load_robot
from scenarios.reader import load_scenario, parse_scenario

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = REPO / "scenarios"


@pytest.fixture(scope="session")
def robot():
    return load_robot("anymal_c")


@pytest.fixture(scope="session")
def reference_scenario():
    return load_scenario(SCENARIOS / "stepping_stones.toml")


@pytest.fixture(scope="session")
def step_up_down_scenario():
    return load_scenario(SCENARIOS / "step_up_down.toml")


@pytest.fixture(scope="session")
def flat_scenario():
    return load_scenario(SCENARIOS / "flat.toml")


def scenario_text(
    boxes: str = "",
    start: str = "[0, 0, 0.5, 0]",
    goal: str = "[1.0, 0, 0.5, 0]",
    ground: str = "ground_height = -0.6\nground_steppable = false",
    name: str = "test",
    extra: str = "",
) -> str:
    """A small cairn.scenario/1 document for tests."""
    return f"""format = "cairn.scenario/1"
name = "{name}"
description = "a test scenario"
robot = "anymal_c"

[start]
base = {start}

[goal]
base = {goal}
position_tolerance = 0.1
yaw_tolerance = 0.2

[terrain]
{ground}
{boxes}
{extra}
"""


PLATFORM = """
[[terrain.boxes]]
center = [0.5, 0.0, -0.15]
size = [3.0, 1.2, 0.3]
"""


GAP_07 = """
[[terrain.boxes]]
center = [0.0, 0.0, -0.15]
size = [1.4, 1.2, 0.3]

[[terrain.boxes]]
center = [2.1, 0.0, -0.15]
size = [1.4, 1.2, 0.3]
"""
"""Two platforms 0.7 m apart: wider than any step (the reach ellipse's diameter is 0.52 m)."""


def make_scenario(**kwargs):
    """Parses :func:`scenario_text` into a Scenario."""
    return parse_scenario(scenario_text(**kwargs), source="<test>")


@pytest.fixture(autouse=True)
def _private_library(tmp_path, monkeypatch):
    """Every test gets its own motion library: nothing is written to the user's."""
    monkeypatch.setenv("CAIRN_LIBRARY", str(tmp_path / "library.sqlite3"))


@pytest.fixture(scope="session")
def flat_crawl(robot, flat_scenario):
    """The crawl on the packaged flat scenario with default settings: ``(sequence, settings)``."""
    import dataclasses

    from planner.centering import center_path
    from planner.sampler import PoseValidity, plan_pose_path
    from planner.settings import PlannerSettings
    from planner.stances import StanceSequencer

    settings = PlannerSettings.for_robot("anymal_c")
    validity = PoseValidity(robot, flat_scenario, settings)
    path = plan_pose_path(robot, flat_scenario, settings)
    path = dataclasses.replace(path, poses=center_path(path.poses, validity, settings.path_resolution))
    return StanceSequencer(robot, validity, settings).sequence(path), settings
