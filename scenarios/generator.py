"""Seeded scenario generators: stepping-stone fields, curved stone paths and overhead bars.

Every random choice draws from ``numpy.random.default_rng(seed)``, so a seed always gives the same scenario
(the same TOML, byte for byte). Each generator builds a :class:`~scenarios.model.Scenario` and passes it
through :func:`~scenarios.writer.scenario_to_toml` and :func:`~scenarios.reader.parse_scenario`, so what it
returns is a valid ``cairn.scenario/1`` document by construction; jittered values are rounded to 0.1 mm.

Shared geometry (world frame, metres), mirroring the packaged ``stepping_stones.toml``: a start platform
1.4 x 1.2 x 0.3 m centred on the origin with its top at z = 0; stones and platforms 0.3 m tall with nominal
tops at z = 0; the pit floor at z = -0.6, not steppable; the torso starting at [0, 0, 0.5] with yaw 0; goal
tolerances 0.1 m and 0.2 rad; the goal torso ``goal_inset`` [m] beyond the goal platform's near edge at
z = 0.5.

:func:`generate` maps a kind (``"stones"``, ``"curved"``, ``"overhead"``) and a difficulty (``"easy"``,
``"moderate"``, ``"hard"``) to a generator and a parameter set; :data:`PRESETS` holds the sets:

============  ==========================================================================================
stones        easy: 8 stones of 0.25 m, height jitter ±0.02 m, xy jitter ±0.01 m;
              moderate: the defaults (10 stones of 0.2 m, ±0.04 m, ±0.02 m);
              hard: 12 stones of 0.16 m, rows at ±0.32 m, spacing 0.19 m, ±0.06 m, ±0.03 m.
curved        easy: a 0.3 rad turn with 0.25 m stones, ±0.02 m, ±0.01 m;
              moderate: a 0.6 rad turn, the stone defaults;
              hard: a 1.0 rad turn, 12 stones of 0.18 m, ±0.05 m, ±0.02 m.
overhead      easy: bar bottom at 0.68 m, 0.1 m deep, no posts;
              moderate: at 0.64 m, 0.2 m deep, side posts;
              hard: at 0.61 m, 0.4 m deep, side posts.
============  ==========================================================================================
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from scenarios.errors import ScenarioError
from scenarios.geometry import convex_polygons_overlap
from scenarios.kinds import DIFFICULTIES, KINDS
from scenarios.model import BasePose, Box, Goal, Scenario, Terrain
from scenarios.reader import parse_scenario
from scenarios.writer import scenario_to_toml

ROBOT = "anymal_c"
"""The robot every generated scenario names."""

PIT_HEIGHT = -0.6
"""The height of the (non-steppable) pit floor [m]."""

BLOCK_HEIGHT = 0.3
"""The height of every platform and stone [m]; nominal tops are at z = 0."""

START_PLATFORM = Box(center=(0.0, 0.0, -0.15), size=(1.4, 1.2, 0.3))
"""The start platform, top at z = 0, front edge at x = 0.7 m."""

START = BasePose(0.0, 0.0, 0.5, 0.0)
"""The start torso pose, world frame."""

TORSO_HEIGHT = 0.5
"""The nominal torso height above a platform top [m]."""

POSITION_TOLERANCE = 0.1
"""The goal position tolerance [m]."""

YAW_TOLERANCE = 0.2
"""The goal yaw tolerance [rad]."""

GOAL_PLATFORM_SIZE = (1.2, 1.2, 0.3)
"""The goal platform's edge lengths [m]."""

DECIMALS = 4
"""Jittered coordinates are rounded to this many decimals (0.1 mm)."""


def stepping_stone_field(
    seed: int,
    n_stones: int = 10,
    stone_size: float = 0.2,
    row_offset_y: float = 0.3,
    spacing_x: float = 0.175,
    height_jitter: float = 0.04,
    position_jitter: float = 0.02,
    gap_start: float = 0.15,
    gap_end: float = 0.125,
    goal_inset: float = 0.55,
    name: str | None = None,
) -> Scenario:
    """Two staggered rows of square stepping stones over a pit, between a start and a goal platform.

    Stone ``i`` sits nominally at x = 0.7 + ``gap_start`` + ``stone_size``/2 + ``spacing_x`` * i, in the
    left row (y = +``row_offset_y``) for even i and the right row for odd i; its top height is drawn
    uniformly in ±``height_jitter`` around 0 and its centre moved by up to ±``position_jitter`` in x and y.
    The defaults reproduce the geometry of ``stepping_stones.toml``.

    Args:
        seed: The random seed, >= 0.
        n_stones: The number of stones, >= 1.
        stone_size: The stones' edge length in x and y [m].
        row_offset_y: The rows' distance from the centre line [m].
        spacing_x: The x distance between consecutive stones (alternating rows) [m].
        height_jitter: The largest change of a stone's top height [m].
        position_jitter: The largest change of a stone's x and of its y [m].
        gap_start: The nominal gap between the start platform and the first stone [m].
        gap_end: The nominal gap between the last stone and the goal platform [m].
        goal_inset: How far beyond the goal platform's near edge the goal torso is [m].
        name: The scenario name; ``stones_seed<seed>`` by default.

    Returns:
        The scenario.

    Raises:
        ScenarioError: When the parameters would make stones overlap each other or a platform.
    """
    return curved_stone_path(
        seed,
        turn_angle=0.0,
        n_stones=n_stones,
        stone_size=stone_size,
        row_offset=row_offset_y,
        spacing=spacing_x,
        height_jitter=height_jitter,
        position_jitter=position_jitter,
        gap_start=gap_start,
        gap_end=gap_end,
        goal_inset=goal_inset,
        name=name or f"stones_seed{seed}",
        description=f"Cross two staggered rows of {n_stones} stepping stones of {stone_size:g} m over a pit",
    )


def curved_stone_path(
    seed: int,
    turn_angle: float = 0.6,
    n_stones: int = 10,
    stone_size: float = 0.2,
    row_offset: float = 0.3,
    spacing: float = 0.175,
    height_jitter: float = 0.04,
    position_jitter: float = 0.02,
    gap_start: float = 0.15,
    gap_end: float = 0.125,
    goal_inset: float = 0.55,
    name: str | None = None,
    description: str | None = None,
) -> Scenario:
    """Two staggered rows of stepping stones along a circular arc that turns by ``turn_angle``.

    The arc's centre line leaves the start platform's front edge (x = 0.7, y = 0) heading along +x and turns
    at constant curvature (to the left for a positive angle) so that its heading at the goal platform's near
    edge is ``turn_angle``. Stones sit at arc lengths as in :func:`stepping_stone_field`, ``row_offset`` to
    the left (even i) or right (odd i) of the centre line, yawed with the arc's heading. The goal platform
    and the goal heading are yawed by ``turn_angle``. A zero angle gives a straight field.

    Args:
        seed: The random seed, >= 0.
        turn_angle: The total turn [rad], in [-pi/2, pi/2].
        n_stones: The number of stones, >= 1.
        stone_size: The stones' edge length [m].
        row_offset: The rows' distance from the centre line [m].
        spacing: The arc length between consecutive stones (alternating rows) [m].
        height_jitter: The largest change of a stone's top height [m].
        position_jitter: The largest change of a stone's x and of its y [m].
        gap_start: The nominal gap (along the arc) between the start platform and the first stone [m].
        gap_end: The nominal gap (along the arc) between the last stone and the goal platform [m].
        goal_inset: How far beyond the goal platform's near edge the goal torso is [m].
        name: The scenario name; ``curved_seed<seed>`` by default.
        description: The description; a generated one by default.

    Returns:
        The scenario.

    Raises:
        ScenarioError: When the parameters are out of range or would make boxes overlap.
    """
    rng = _rng(seed)
    _require(n_stones >= 1, "n_stones", n_stones, "at least 1")
    _require(stone_size > 0, "stone_size", stone_size, "> 0")
    _require(abs(turn_angle) <= math.pi / 2, "turn_angle", turn_angle, "in [-pi/2, pi/2]")
    _require(min(height_jitter, position_jitter) >= 0, "jitter", (height_jitter, position_jitter), ">= 0")
    front_x = START_PLATFORM.center[0] + 0.5 * START_PLATFORM.size[0]
    first_s = gap_start + 0.5 * stone_size
    length = first_s + spacing * (n_stones - 1) + 0.5 * stone_size + gap_end
    curvature = turn_angle / length

    def along(s: float, lateral: float) -> tuple[np.ndarray, float]:
        heading = curvature * s
        if abs(curvature) < 1e-12:
            centre = np.array([front_x + s, 0.0])
        else:
            centre = np.array([front_x + math.sin(heading) / curvature, (1 - math.cos(heading)) / curvature])
        return centre + lateral * np.array([-math.sin(heading), math.cos(heading)]), heading

    boxes = [START_PLATFORM]
    for i in range(n_stones):
        xy, heading = along(first_s + spacing * i, row_offset if i % 2 == 0 else -row_offset)
        dx, dy = rng.uniform(-position_jitter, position_jitter, size=2)
        top = rng.uniform(-height_jitter, height_jitter)
        boxes.append(
            Box(
                center=(_r(xy[0] + dx), _r(xy[1] + dy), _r(top - 0.5 * BLOCK_HEIGHT)),
                size=(stone_size, stone_size, BLOCK_HEIGHT),
                yaw=_r(heading),
            )
        )
    edge, heading = along(length, 0.0)
    forward = np.array([math.cos(heading), math.sin(heading)])
    platform_xy = edge + 0.5 * GOAL_PLATFORM_SIZE[0] * forward
    boxes.append(
        Box(
            center=(_r(platform_xy[0]), _r(platform_xy[1]), -0.5 * BLOCK_HEIGHT),
            size=GOAL_PLATFORM_SIZE,
            yaw=_r(heading),
        )
    )
    _require_disjoint(boxes)
    goal_xy = edge + goal_inset * forward
    scenario = Scenario(
        name=name or f"curved_seed{seed}",
        description=description
        or f"Follow {n_stones} staggered stepping stones along an arc turning {turn_angle:g} rad over a pit",
        robot=ROBOT,
        start=START,
        goal=Goal(
            BasePose(_r(goal_xy[0]), _r(goal_xy[1]), TORSO_HEIGHT, _r(heading)),
            POSITION_TOLERANCE,
            YAW_TOLERANCE,
        ),
        terrain=Terrain(PIT_HEIGHT, False, tuple(boxes)),
    )
    return _validated(scenario)


def overhead_bar(
    seed: int = 0,
    clearance_z: float = 0.64,
    bar_x: float = 1.5,
    bar_x_jitter: float = 0.1,
    bar_depth: float = 0.1,
    bar_thickness: float = 0.1,
    platform_width: float = 1.2,
    side_posts: bool = True,
    post_width: float = 0.1,
    goal_x: float = 3.0,
    name: str | None = None,
) -> Scenario:
    """A long platform over a pit, crossed by a non-steppable bar the torso must duck under.

    The platform (top at z = 0) runs from the start platform's back edge (x = -0.7) to 0.7 m beyond the
    goal. The bar spans the platform's full width (and the posts), so the robot cannot walk around it; its
    bottom face is at ``clearance_z``. ANYmal C's torso collision shapes reach 0.19 m above the torso origin
    (the lidar cage), so at the nominal height of 0.5 m it needs ``clearance_z`` > 0.69 m: any lower bar
    forces a crouch to below ``clearance_z`` - 0.19 m; the legs allow a base as low as about 0.36 m, so bars
    below about 0.6 m cannot be passed. With
    ``side_posts`` two non-steppable posts, just outside the platform, hold the bar up from the pit floor.

    Args:
        seed: The random seed, >= 0: draws the bar's x within ±``bar_x_jitter``.
        clearance_z: The height of the bar's bottom face above the platform top [m], > 0.
        bar_x: The bar's nominal x [m].
        bar_x_jitter: The largest change of the bar's x [m].
        bar_depth: The bar's extent along x [m].
        bar_thickness: The bar's extent along z [m].
        platform_width: The platform's width (y), the width of the gate's opening [m].
        side_posts: Whether posts hold the bar up.
        post_width: The posts' extent along y [m].
        goal_x: The goal torso x [m].
        name: The scenario name; ``overhead_seed<seed>`` by default.

    Returns:
        The scenario.

    Raises:
        ScenarioError: When the parameters are out of range.
    """
    rng = _rng(seed)
    _require(clearance_z > 0, "clearance_z", clearance_z, "> 0")
    _require(
        bar_x - bar_x_jitter > 0.7 and bar_x + bar_x_jitter < goal_x - 0.7,
        "bar_x",
        bar_x,
        "a bar between the start and the goal, 0.7 m clear of both",
    )
    x = _r(bar_x + rng.uniform(-bar_x_jitter, bar_x_jitter))
    back_x, front_x = -0.7, goal_x + 0.7
    platform = Box(
        center=(0.5 * (back_x + front_x), 0.0, -0.5 * BLOCK_HEIGHT),
        size=(front_x - back_x, platform_width, 0.3),
    )
    span = platform_width + (2 * post_width if side_posts else 0.2)
    boxes = [
        platform,
        Box(
            center=(x, 0.0, clearance_z + 0.5 * bar_thickness),
            size=(bar_depth, span, bar_thickness),
            steppable=False,
        ),
    ]
    if side_posts:
        post_height = clearance_z - PIT_HEIGHT
        for side in (1.0, -1.0):
            boxes.append(
                Box(
                    center=(x, side * 0.5 * (platform_width + post_width), PIT_HEIGHT + 0.5 * post_height),
                    size=(bar_depth, post_width, post_height),
                    steppable=False,
                )
            )
    scenario = Scenario(
        name=name or f"overhead_seed{seed}",
        description=f"Duck under a bar {clearance_z:g} m above the walkway",
        robot=ROBOT,
        start=START,
        goal=Goal(BasePose(goal_x, 0.0, TORSO_HEIGHT, 0.0), POSITION_TOLERANCE, YAW_TOLERANCE),
        terrain=Terrain(PIT_HEIGHT, False, tuple(boxes)),
    )
    return _validated(scenario)


GENERATORS: Mapping[str, Callable[..., Scenario]] = {
    "stones": stepping_stone_field,
    "curved": curved_stone_path,
    "overhead": overhead_bar,
}
"""The generator of each kind."""
if tuple(GENERATORS) != KINDS:
    raise ImportError(f"scenarios.generator: generators {tuple(GENERATORS)} are not the kinds {KINDS}")

PRESETS: Mapping[str, Mapping[str, Mapping[str, Any]]] = {
    "stones": {
        "easy": {"n_stones": 8, "stone_size": 0.25, "height_jitter": 0.02, "position_jitter": 0.01},
        "moderate": {},
        "hard": {
            "n_stones": 12,
            "stone_size": 0.16,
            "row_offset_y": 0.32,
            "spacing_x": 0.19,
            "height_jitter": 0.06,
            "position_jitter": 0.03,
        },
    },
    "curved": {
        "easy": {"turn_angle": 0.3, "stone_size": 0.25, "height_jitter": 0.02, "position_jitter": 0.01},
        "moderate": {"turn_angle": 0.6},
        "hard": {
            "turn_angle": 1.0,
            "n_stones": 12,
            "stone_size": 0.18,
            "height_jitter": 0.05,
            "position_jitter": 0.02,
        },
    },
    "overhead": {
        "easy": {"clearance_z": 0.68, "bar_depth": 0.1, "side_posts": False},
        "moderate": {"clearance_z": 0.64, "bar_depth": 0.2, "side_posts": True},
        "hard": {"clearance_z": 0.61, "bar_depth": 0.4, "side_posts": True},
    },
}
"""The generator parameters of each kind and difficulty (the generator's defaults fill in the rest)."""


def generate(kind: str, seed: int, difficulty: str = "moderate") -> Scenario:
    """Generates a scenario of a kind and difficulty.

    Args:
        kind: One of :data:`KINDS`.
        seed: The random seed, >= 0.
        difficulty: One of :data:`DIFFICULTIES`; the parameter sets are in :data:`PRESETS`.

    Returns:
        The scenario, named ``<kind>_<difficulty>_seed<seed>``.

    Raises:
        ScenarioError: On an unknown kind or difficulty, or a negative seed.
    """
    if kind not in GENERATORS:
        raise ScenarioError(
            f"unknown kind {kind!r}", source="<generator>", key="kind", expected="one of: " + ", ".join(KINDS)
        )
    if difficulty not in DIFFICULTIES:
        raise ScenarioError(
            f"unknown difficulty {difficulty!r}",
            source="<generator>",
            key="difficulty",
            expected="one of: " + ", ".join(DIFFICULTIES),
        )
    return GENERATORS[kind](seed, name=f"{kind}_{difficulty}_seed{seed}", **PRESETS[kind][difficulty])


def validated(scenario: Scenario) -> Scenario:
    """The scenario written as TOML and read back, as every generator here returns it.

    For generators in other modules (:mod:`scenarios.families`): the result is a valid ``cairn.scenario/1``
    document by construction, with ``source`` and ``content_sha256`` set.

    Args:
        scenario: The scenario.

    Returns:
        The equal scenario read back from its TOML text.

    Raises:
        ScenarioError: When the scenario does not read back (it cannot be written as a valid document).
    """
    return _validated(scenario)


def rounded(value: float) -> float:
    """A coordinate rounded as the generators here round them: to :data:`DECIMALS` decimals, -0.0 as 0.0.

    Args:
        value: A coordinate [m] or angle [rad].

    Returns:
        The rounded value, same unit.
    """
    return _r(value)


def _rng(seed: int) -> np.random.Generator:
    _require(
        isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0, "seed", seed, "an integer >= 0"
    )
    return np.random.default_rng(seed)


def _r(value: float) -> float:
    return round(float(value), DECIMALS) + 0.0  # + 0.0 turns -0.0 into 0.0


def _require(condition: bool, key: str, value: object, expected: str) -> None:
    if not condition:
        raise ScenarioError(f"got {value!r}", source="<generator>", key=key, expected=expected)


def _require_disjoint(boxes: list[Box]) -> None:
    for i, a in enumerate(boxes):
        for j in range(i + 1, len(boxes)):
            if convex_polygons_overlap(a.corners_xy(), boxes[j].corners_xy()):
                raise ScenarioError(
                    f"boxes {i} and {j} overlap",
                    source="<generator>",
                    expected="parameters that keep boxes apart",
                )


def _validated(scenario: Scenario) -> Scenario:
    """The scenario written as TOML and read back: valid by construction, with source and hash set."""
    return parse_scenario(scenario_to_toml(scenario), source=f"<generated {scenario.name}>")
