"""The packaged motion primitives: short, movable scenarios (``frame = "relative"``) in ``primitives/``.

Each primitive is a scenario file of its own, named by its file's stem, planned from the start pose
``[0, 0, 0.5, 0]`` on flat steppable ground at height 0 (``step_down`` starts on a 15 cm box, 0.5 m over its
top), with goal tolerances of 0.03 m and 0.05 rad, so that a primitive ends where it says:

=============== ======== =====================================================================
primitive       kind     what
=============== ======== =====================================================================
walk            travel   0.5 m forward
walk_back       travel   0.5 m backward, facing forward
side_left       travel   0.2 m to the left
side_right      travel   0.2 m to the right
turn_left       travel   90 degrees left on the spot
turn_right      travel   90 degrees right on the spot
step_up         travel   up a 15 cm step whose edge is 0.4 m ahead, the goal 0.8 m ahead on it
step_down       travel   down a 15 cm step whose edge is 0.3 m ahead, the goal 0.7 m ahead
crouch          pose     the torso 12 cm down, held, and back up
sway            pose     roll 0.2 rad one way, then the other, and back
nod             pose     pitch 0.2 rad down, then up, and back
twist           pose     yaw 0.3 rad left, then right, and back
=============== ======== =====================================================================

``cairn library add-primitives [--robot ID]`` plans (or fetches) every one, scaled to the robot
(:mod:`scenarios.scaling`), and stores it under its name. The folder is
separate from the packaged scenarios (``scenarios.reader.packaged_scenario_names`` lists only this package's
own ``*.toml`` files), so primitives are loaded by :func:`load_primitive` or by their path.
"""

from __future__ import annotations

from pathlib import Path

from scenarios.model import Scenario
from scenarios.reader import load_scenario, scenario_names_in, scenario_path_in

__all__ = [
    "PRIMITIVES_DIR",
    "PRIMITIVE_NAMES",
    "load_primitive",
    "load_primitives",
    "primitive_names",
    "primitive_path",
]

PRIMITIVES_DIR = Path(__file__).resolve().parent / "primitives"
"""The folder of the primitives' scenario files (package data, shipped with cairn)."""

PRIMITIVE_NAMES: tuple[str, ...] = (
    "walk",
    "walk_back",
    "side_left",
    "side_right",
    "turn_left",
    "turn_right",
    "step_up",
    "step_down",
    "crouch",
    "sway",
    "nod",
    "twist",
)
"""The packaged primitives, in the order :func:`primitive_names` gives them (the module docstring's)."""


def primitive_names() -> list[str]:
    """The names of the primitives shipped with cairn.

    Returns:
        The stems of the ``*.toml`` files in :data:`PRIMITIVES_DIR`: those of :data:`PRIMITIVE_NAMES` in its
        order, then any other, sorted.
    """
    found = set(scenario_names_in(PRIMITIVES_DIR))
    known = [name for name in PRIMITIVE_NAMES if name in found]
    return known + sorted(found - set(PRIMITIVE_NAMES))


def primitive_path(name: str) -> Path:
    """The scenario file of a packaged primitive.

    Args:
        name: The primitive's name, e.g. ``"walk"``.

    Returns:
        The path of ``<name>.toml`` in :data:`PRIMITIVES_DIR`.

    Raises:
        ScenarioError: When no primitive has that name; the message lists the available ones.
    """
    return scenario_path_in(PRIMITIVES_DIR, name, primitive_names(), "packaged primitive")


def load_primitive(name: str, robot: str | None = None) -> Scenario:
    """Reads a packaged primitive's scenario, for a robot.

    Args:
        name: The primitive's name.
        robot: The robot; the files' own (ANYmal C) when ``None``, else the primitive scaled to it
            (:func:`scenarios.scaling.scaled_for_robot`: the same moves, in the robot's size).

    Returns:
        The scenario (its ``text`` and ``content_sha256`` set).

    Raises:
        ScenarioError: When no primitive has that name, or its file is not a valid scenario.
        RobotModelError: For an unknown robot.
    """
    scenario = load_scenario(primitive_path(name))
    if robot is None or robot == scenario.robot:
        return scenario
    from scenarios.scaling import scaled_for_robot

    return scaled_for_robot(scenario, robot)


def load_primitives(robot: str | None = None) -> list[Scenario]:
    """Reads every packaged primitive for a robot (see :func:`load_primitive`), in their order.

    Raises:
        ScenarioError: When a primitive's file is not a valid scenario.
    """
    return [load_primitive(name, robot) for name in primitive_names()]
