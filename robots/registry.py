"""The robots cairn knows: one description file each in ``robots/descriptions/``, found by name.

Listing and reading descriptions needs neither Pinocchio nor the model files, so a scenario can name its
robot and be checked cheaply; :func:`robots.model.load_robot` loads the model.
"""

from __future__ import annotations

import functools
from pathlib import Path

from robots.description import RobotDescription, read_description
from robots.errors import RobotModelError

DESCRIPTIONS = Path(__file__).resolve().parent / "descriptions"
"""The folder of the packaged robot descriptions (``<id>.toml``)."""


@functools.cache
def robot_ids() -> tuple[str, ...]:
    """The ids of every packaged robot, sorted."""
    return tuple(sorted(path.stem for path in DESCRIPTIONS.glob("*.toml")))


@functools.cache
def robot_description(robot_id: str) -> RobotDescription:
    """The description of a known robot.

    Raises:
        RobotModelError: For an unknown id, or a description whose id is not its file's name.
    """
    if not isinstance(robot_id, str) or robot_id not in robot_ids():
        shown = robot_id if isinstance(robot_id, str) and len(robot_id) <= 64 else "?"
        raise RobotModelError(f"unknown robot {shown!r} (expected one of {', '.join(robot_ids())})")
    description = read_description(DESCRIPTIONS / f"{robot_id}.toml")
    if description.robot_id != robot_id:
        raise RobotModelError(
            f"{description.path}: id: expected {robot_id!r} (the file's name), got {description.robot_id!r}"
        )
    return description
