"""Scenario families of the generalization benchmark: steps, stairs, gaps, stones, curves, bars and more.

A family is a function ``(index) -> Scenario``: the index (an integer >= 0) seeds
``numpy.random.default_rng([index, crc32(family name)])``, from which every random choice is drawn, so an
index always gives the same scenario (the same TOML, byte for byte), and equal indices of two families
draw independently. The scenario is named ``<family>_<index:02d>`` (``steps_03``) and, like those of
:mod:`scenarios.generator`, written as TOML and read back, so it is valid by construction.

Shared geometry (world frame, metres; that of :mod:`scenarios.generator`): the start platform
1.4 x 1.2 x 0.3 m centred on the origin, top at z = 0, front edge at x = 0.7; the torso starting at
[0, 0, 0.5] with yaw 0; the pit floor at z = -0.6, not steppable; goal tolerances 0.1 m and 0.2 rad.
Straight courses run along +x on the centre line y = 0. Platforms are 1.2 m wide and 0.3 m thick (thinner
where they would reach below the pit floor); abutting platforms share a face, with no gap. The goal torso is
0.5 m above the top of the platform it is on, on the centre line, at least 0.6 m from that platform's
edges (:data:`GOAL_MARGIN` from the far and the side edges, the drawn distance from the near one). Stones
stand in two staggered rows ``ROW_OFFSET`` = 0.3 m either side of the centre line, stone ``i`` in the
left row for even ``i``, half a pitch (along the path) after stone ``i - 1``, 0.15 m beyond the start
platform for the first and 0.125 m before the goal platform for the last (along the path); stones and
bars are 0.3 m and 0.1 m thick. Every value below is drawn uniformly from its range; a choice ("up or
down") is drawn with equal chances:

==========  =====================================================================================
steps       1 or 2 platforms after the start platform, abutting; each a step up or down of
            0.05-0.20 m from the one before (so "up then down" is one of the courses); each
            0.6-1.5 m long; the goal 0.6-1.5 m past the last step's edge, the last platform
            lengthened to the goal + 0.6 m when it is shorter.
stairs      2-4 rises of 0.05-0.09 m each, all up or all down; between them treads of
            0.30-0.45 m; after the last rise a landing with the goal 0.6-1.0 m past its edge
            (the landing reaches 0.6 m beyond the goal).
gaps        1 or 2 gaps of 0.10-0.40 m over the pit; a platform of 0.6-1.2 m between two gaps;
            after the last gap the 1.2 m goal platform, goal at its centre; every top at z = 0.
stones      6-12 stones of 0.15-0.25 m (square), pitch along each row 0.25-0.40 m, tops within
            ±0.08 m of the platform tops, lateral jitter ±0.03 m; then the 1.2 m goal platform,
            goal at its centre.
curved      stones as above but tops within ±0.05 m, along an arc of constant curvature turning by
            [-1, -0.3] ∪ [0.3, 1] rad (the turn's direction drawn); the goal platform (1.2 m) and
            the goal yaw turned with the path's final heading.
overhead    a non-steppable bar across the walkway (1.4 m wide, so it cannot be walked around),
            its underside 0.55-0.75 m above the highest top under it, 0.1-0.4 m deep; side posts
            from the pit floor or none. Either flat: the bar's near face 0.4-0.8 m past the start
            platform, or over a step: a 0.6-1.0 m platform, then a step up or down of
            0.05-0.10 m whose edge lies under the bar. The goal is 0.9-1.3 m past the bar.
turned      a scenario of another feasible family (drawn; index drawn in 0-9999) rotated by a
            heading in [-pi, pi) about the start (:func:`scenarios.rotation.rotate_scenario`):
            boxes get a yaw; start and goal yaws turn with it. :func:`turned_source` tells which.
mixed       two distinct features in sequence (an ordered pair drawn from step, stairs, gap,
            stones, bar), each followed by its exit platform: 0.6-0.9 m long after the first, the
            goal platform (goal 0.6-1.0 m past its edge) after the second. step: up or down
            0.05-0.20 m; stairs: 2-3 rises of 0.05-0.09 m, all up or all down, treads
            0.30-0.45 m; gap: 0.10-0.40 m; stones: 4-6 stones of 0.15-0.25 m, pitch 0.25-0.35 m,
            tops ±0.05 m, lateral ±0.03 m; bar: as overhead (flat), on its own abutting platform,
            its near face 0.4-0.6 m past that platform's edge, 0.5-0.7 m of platform (or the goal
            0.9-1.1 m) after it.
infeasible  one gap of 0.6-0.8 m between the start and the 1.2 m goal platform, goal at its centre:
            wider than ANYmal C's longest step (about 0.5 m), so no crawl crosses it.
==========  =====================================================================================

A stone layout whose stones come within 2 cm of each other or of a platform (:data:`STONE_CLEARANCE`, the
separating-axis test of :func:`scenarios.geometry.convex_polygons_overlap`) is redrawn from the same
generator, at most :data:`MAX_REDRAWS` times; the layouts kept are uniform over the valid ones. Boxes never
overlap except in shared faces (checked for every scenario).

:data:`FAMILIES` maps the feasible families' names to their functions and :data:`INFEASIBLE` the
infeasible one's; :func:`benchmark_suite` is the fixed benchmark suite.
"""

from __future__ import annotations

import itertools
import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from scenarios.errors import ScenarioError
from scenarios.generator import (
    BLOCK_HEIGHT,
    PIT_HEIGHT,
    POSITION_TOLERANCE,
    ROBOT,
    START,
    START_PLATFORM,
    TORSO_HEIGHT,
    YAW_TOLERANCE,
    rounded,
    validated,
)
from scenarios.geometry import convex_polygons_overlap
from scenarios.kinds import FAMILY_NAMES, INFEASIBLE_NAMES
from scenarios.model import BasePose, Box, Goal, Scenario, Terrain
from scenarios.rotation import rotate_scenario

PLATFORM_WIDTH = 1.2
"""The width (y) of every platform [m]."""

START_FRONT_X = START_PLATFORM.center[0] + 0.5 * START_PLATFORM.size[0]
"""The x of the start platform's front edge [m]."""

GOAL_MARGIN = 0.6
"""How far the goal platform reaches beyond the goal (and to either side of it) [m]."""

GOAL_PLATFORM_LENGTH = 1.2
"""The length of the goal platform after gaps and stones; the goal is at its centre [m]."""

ROW_OFFSET = 0.3
"""The stone rows' distance from the centre line [m]."""

STONE_GAP_START = 0.15
"""The gap (along the path) between the platform before the stones and the first stone [m]."""

STONE_GAP_END = 0.125
"""The gap (along the path) between the last stone and the platform after the stones [m]."""

STONE_CLEARANCE = 0.02
"""The least horizontal distance of a stone to any other box [m]."""

ABUT_TOLERANCE = 1e-3
"""How far two boxes that share a face may interpenetrate (rounding) [m]."""

BAR_THICKNESS = 0.1
"""The bar's extent along z [m]."""

BAR_SPAN = 1.4
"""The bar's extent across the walkway [m]: wider than the platforms, so it cannot be walked around."""

POST_WIDTH = 0.1
"""The side posts' extent across the walkway [m]; they stand just outside the platforms."""

MAX_REDRAWS = 100
"""How many times a family draws a stone layout before it gives up."""

MIXED_FEATURES: tuple[str, ...] = ("step", "stairs", "gap", "stones", "bar")
"""The features the ``mixed`` family strings together."""


def _family_rng(family: str, index: int) -> np.random.Generator:
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise ScenarioError(
            f"got {index!r}", source=f"<family {family}>", key="index", expected="an integer >= 0"
        )
    return np.random.default_rng([index, zlib.crc32(family.encode())])


def _sign(rng: np.random.Generator) -> float:
    """+1 or -1 with equal chances."""
    return 1.0 if rng.random() < 0.5 else -1.0


def _thickness(top_z: float) -> float:
    """A block's height: 0.3 m, or less (whole millimetres) so its bottom is not below the pit floor [m]."""
    return min(BLOCK_HEIGHT, math.floor(round((top_z - PIT_HEIGHT) * 1000, 6)) / 1000)


CentreLine = Callable[[float, float], tuple[np.ndarray, float]]
"""A path's centre line: ``(arc length [m], lateral offset [m]) -> (xy [m], heading [rad])``, world frame."""


def _centre_line(start_xy: tuple[float, float], heading: float, curvature: float) -> CentreLine:
    """A centre line of constant curvature (a straight line for zero curvature).

    Args:
        start_xy: Where the line begins [m].
        heading: Its heading there [rad].
        curvature: Its constant curvature [1/m], positive turning left.
    """
    origin = np.array(start_xy, dtype=float)

    def along(s: float, lateral: float) -> tuple[np.ndarray, float]:
        h = heading + curvature * s
        if abs(curvature) < 1e-12:
            local = np.array([s, 0.0])
        else:
            local = np.array([math.sin(curvature * s), 1 - math.cos(curvature * s)]) / curvature
        c, s_ = math.cos(heading), math.sin(heading)
        centre = origin + np.array([c * local[0] - s_ * local[1], s_ * local[0] + c * local[1]])
        return centre + lateral * np.array([-math.sin(h), math.cos(h)]), h

    return along


@dataclass(frozen=True)
class StoneLayout:
    """The drawn parameters of a stone field.

    Attributes:
        count: The number of stones, >= 1.
        size: The stones' edge length [m], > 0.
        pitch: The distance between consecutive stones of one row, along the path [m], > 0.
    """

    count: int
    size: float
    pitch: float

    def __post_init__(self) -> None:
        if self.count < 1 or self.size <= 0 or self.pitch <= 0:
            raise ScenarioError(
                f"got {self}", source="<families>", key="stones", expected="count >= 1, size > 0, pitch > 0"
            )

    @property
    def run_length(self) -> float:
        """The path length from the platform before the stones to the platform after them [m]."""
        return STONE_GAP_START + self.size + 0.5 * self.pitch * (self.count - 1) + STONE_GAP_END

    @staticmethod
    def draw(
        rng: np.random.Generator, counts: tuple[int, int], pitches: tuple[float, float] = (0.25, 0.40)
    ) -> StoneLayout:
        """Draws a count in ``counts`` (inclusive), a size in 0.15-0.25 m and a pitch in ``pitches`` [m]."""
        count = int(rng.integers(counts[0], counts[1] + 1))
        return StoneLayout(count, rounded(rng.uniform(0.15, 0.25)), rounded(rng.uniform(*pitches)))


def _stones(
    rng: np.random.Generator,
    along: CentreLine,
    layout: StoneLayout,
    top_z: float,
    top_jitter: float,
    lateral_jitter: float,
) -> list[Box]:
    """The stones of a layout along a centre line (its arc length 0 at the platform edge before them)."""
    stones = []
    for i in range(layout.count):
        side = ROW_OFFSET if i % 2 == 0 else -ROW_OFFSET
        xy, heading = along(
            STONE_GAP_START + 0.5 * layout.size + 0.5 * layout.pitch * i,
            side + rng.uniform(-lateral_jitter, lateral_jitter),
        )
        top = top_z + rng.uniform(-top_jitter, top_jitter)
        height = _thickness(top)
        stones.append(
            Box(
                center=(rounded(xy[0]), rounded(xy[1]), rounded(top - 0.5 * height)),
                size=(layout.size, layout.size, height),
                yaw=rounded(heading),
            )
        )
    return stones


def first_overlap(
    boxes: tuple[Box, ...] | list[Box], stones: set[int] | frozenset[int] = frozenset()
) -> tuple[int, int] | None:
    """The first pair of boxes that overlap, or ``None``.

    Two boxes overlap when their volumes share more than a face (up to :data:`ABUT_TOLERANCE`); a stone
    (an index in ``stones``) and any other box overlap when their footprints come within
    :data:`STONE_CLEARANCE` of each other, whatever their heights.

    Args:
        boxes: The boxes.
        stones: The indices of the stones.

    Returns:
        ``(i, j)`` with ``i < j``, or ``None``.
    """
    for (i, a), (j, b) in itertools.combinations(enumerate(boxes), 2):
        if i in stones or j in stones:
            if convex_polygons_overlap(a.corners_xy(), b.corners_xy(), gap=STONE_CLEARANCE):
                return i, j
        elif min(a.top_z, b.top_z) - max(a.bottom_z, b.bottom_z) > ABUT_TOLERANCE and convex_polygons_overlap(
            a.corners_xy(), b.corners_xy(), gap=-ABUT_TOLERANCE
        ):
            return i, j
    return None


@dataclass
class _Course:
    """A straight course along +x under construction (a builder, private to this module).

    Attributes:
        boxes: The boxes so far, the start platform first.
        stones: The indices of the stones among them.
        x: Where the next part begins: the far edge of the last platform or stone run [m].
        top: The top height of the last platform [m].
        goal: The goal torso pose, once the goal platform is placed.
    """

    boxes: list[Box] = field(default_factory=lambda: [START_PLATFORM])
    stones: set[int] = field(default_factory=set)
    x: float = START_FRONT_X
    top: float = 0.0
    goal: BasePose | None = None

    def platform(self, length: float, rise: float = 0.0, gap: float = 0.0) -> Box:
        """Adds a platform: ``length`` [m] long, ``gap`` [m] past the course, ``rise`` [m] above the last top.

        Returns:
            The platform.
        """
        near = self.x + gap
        self.top = rounded(self.top + rise)
        height = _thickness(self.top)
        box = Box(
            center=(rounded(near + 0.5 * length), 0.0, rounded(self.top - 0.5 * height)),
            size=(rounded(length), PLATFORM_WIDTH, height),
        )
        self.boxes.append(box)
        self.x = rounded(near + length)
        return box

    def goal_platform(
        self, goal_past: float, length: float = 0.0, rise: float = 0.0, gap: float = 0.0
    ) -> None:
        """Adds the last platform and the goal ``goal_past`` [m] beyond its near edge.

        The platform is ``length`` [m] long, or longer to reach :data:`GOAL_MARGIN` beyond the goal.
        """
        near = self.x + gap
        self.platform(max(length, goal_past + GOAL_MARGIN), rise, gap)
        self.goal = BasePose(rounded(near + goal_past), 0.0, rounded(self.top + TORSO_HEIGHT), 0.0)

    def stone_run(
        self, rng: np.random.Generator, layout: StoneLayout, top_jitter: float, lateral_jitter: float
    ) -> None:
        """Adds the stones of a layout, tops around the last platform's top."""
        along = _centre_line((self.x, 0.0), 0.0, 0.0)
        for stone in _stones(rng, along, layout, self.top, top_jitter, lateral_jitter):
            self.stones.add(len(self.boxes))
            self.boxes.append(stone)
        self.x = rounded(self.x + layout.run_length)

    def bar(self, near_x: float, depth: float, bottom_z: float, posts: bool) -> None:
        """Adds a non-steppable bar across the walkway, its underside at ``bottom_z`` [m] (to the millimetre).

        With ``posts``, two non-steppable posts just outside the platforms hold it up from the pit floor.
        """
        x = rounded(near_x + 0.5 * depth)
        bottom_z = round(bottom_z, 3)
        self.boxes.append(
            Box(
                center=(x, 0.0, rounded(bottom_z + 0.5 * BAR_THICKNESS)),
                size=(rounded(depth), BAR_SPAN, BAR_THICKNESS),
                steppable=False,
            )
        )
        if posts:
            height = rounded(bottom_z - PIT_HEIGHT)
            for side in (1.0, -1.0):
                self.boxes.append(
                    Box(
                        center=(
                            x,
                            side * 0.5 * (PLATFORM_WIDTH + POST_WIDTH),
                            rounded(PIT_HEIGHT + 0.5 * height),
                        ),
                        size=(rounded(depth), POST_WIDTH, height),
                        steppable=False,
                    )
                )

    def clear(self) -> bool:
        """Whether no boxes overlap (:func:`first_overlap`)."""
        return first_overlap(self.boxes, self.stones) is None

    def scenario(self, name: str, description: str) -> Scenario:
        """The finished course as a validated scenario.

        Raises:
            ScenarioError: When the goal is missing or boxes overlap.
        """
        if self.goal is None:
            raise ScenarioError("the course has no goal", source=f"<family {name}>")
        return _scenario(name, description, self.boxes, self.stones, self.goal)


def _scenario(name: str, description: str, boxes: list[Box], stones: set[int], goal: BasePose) -> Scenario:
    overlap = first_overlap(boxes, stones)
    if overlap is not None:
        raise ScenarioError(
            f"boxes {overlap[0]} and {overlap[1]} overlap", source=f"<family {name}>", expected="boxes apart"
        )
    return validated(
        Scenario(
            name=name,
            description=description,
            robot=ROBOT,
            start=START,
            goal=Goal(goal, POSITION_TOLERANCE, YAW_TOLERANCE),
            terrain=Terrain(PIT_HEIGHT, False, tuple(boxes)),
        )
    )


def _redrawn(family: str, attempt: Callable[[], _Course | None]) -> _Course:
    """The first course ``attempt`` builds with its boxes apart (each call draws anew)."""
    for _ in range(MAX_REDRAWS):
        course = attempt()
        if course is not None and course.clear():
            return course
    raise ScenarioError(
        f"no stone layout without overlaps in {MAX_REDRAWS} draws",
        source=f"<family {family}>",
        expected="ranges that admit stones apart",
    )


def _step_words(rise: float) -> str:
    """``up 12 cm`` or ``down 7 cm``."""
    return f"{'up' if rise > 0 else 'down'} {abs(rise) * 100:.0f} cm"


def steps(index: int) -> Scenario:
    """A step up or down, or two (up then down among them), between abutting platforms.

    Args:
        index: The index, >= 0; it seeds the random choices.

    Returns:
        The scenario ``steps_<index>``.

    Raises:
        ScenarioError: On a bad index.
    """
    rng = _family_rng("steps", index)
    count = int(rng.integers(1, 3))
    rises = [_sign(rng) * rng.uniform(0.05, 0.20) for _ in range(count)]
    lengths = [rng.uniform(0.6, 1.5) for _ in range(count)]
    goal_past = rng.uniform(0.6, 1.5)
    course = _Course()
    for rise, length in zip(rises[:-1], lengths[:-1], strict=True):
        course.platform(length, rise)
    course.goal_platform(goal_past, lengths[-1], rises[-1])
    heights = ", then ".join(_step_words(r) for r in rises)
    return course.scenario(f"steps_{index:02d}", f"Step {heights} between abutting platforms over a pit")


def stairs(index: int) -> Scenario:
    """A flight of 2-4 low steps, all up or all down, onto a landing.

    Args:
        index: The index, >= 0; it seeds the random choices.

    Returns:
        The scenario ``stairs_<index>``.

    Raises:
        ScenarioError: On a bad index.
    """
    rng = _family_rng("stairs", index)
    course = _Course()
    rises = _flight(rng, course, int(rng.integers(2, 5)))
    course.goal_platform(rng.uniform(0.6, 1.0), rise=rises[-1])
    direction = "up" if rises[0] > 0 else "down"
    return course.scenario(
        f"stairs_{index:02d}", f"Climb {direction} {len(rises)} steps of 5-9 cm onto a landing over a pit"
    )


def _flight(rng: np.random.Generator, course: _Course, count: int) -> list[float]:
    """Adds the treads of a flight of ``count`` rises; returns the rises [m], the last one still to add."""
    sign = _sign(rng)
    rises = [sign * rng.uniform(0.05, 0.09) for _ in range(count)]
    for rise in rises[:-1]:
        course.platform(rng.uniform(0.30, 0.45), rise)
    return rises


def gaps(index: int) -> Scenario:
    """One or two gaps over the pit between platforms of the same height.

    Args:
        index: The index, >= 0; it seeds the random choices.

    Returns:
        The scenario ``gaps_<index>``.

    Raises:
        ScenarioError: On a bad index.
    """
    rng = _family_rng("gaps", index)
    widths = [rng.uniform(0.10, 0.40) for _ in range(int(rng.integers(1, 3)))]
    course = _Course()
    for width in widths[:-1]:
        course.platform(rng.uniform(0.6, 1.2), gap=width)
    course.goal_platform(0.5 * GOAL_PLATFORM_LENGTH, GOAL_PLATFORM_LENGTH, gap=widths[-1])
    shown = " and ".join(f"{rounded(w) * 100:.0f} cm" for w in widths)
    return course.scenario(f"gaps_{index:02d}", f"Cross gaps of {shown} between platforms over a pit")


def stones(index: int) -> Scenario:
    """Two staggered rows of 6-12 stepping stones between the start and the goal platform.

    Args:
        index: The index, >= 0; it seeds the random choices.

    Returns:
        The scenario ``stones_<index>``.

    Raises:
        ScenarioError: On a bad index, or when no layout without overlaps is drawn.
    """
    rng = _family_rng("stones", index)

    def attempt() -> _Course:
        layout = StoneLayout.draw(rng, (6, 12))
        course = _Course()
        course.stone_run(rng, layout, 0.08, 0.03)
        course.goal_platform(0.5 * GOAL_PLATFORM_LENGTH, GOAL_PLATFORM_LENGTH)
        return course

    course = _redrawn("stones", attempt)
    layout_count = len(course.stones)
    size = course.boxes[min(course.stones)].size[0]
    return course.scenario(
        f"stones_{index:02d}",
        f"Cross {layout_count} staggered stepping stones of {size * 100:.0f} cm over a pit",
    )


def curved(index: int) -> Scenario:
    """Staggered stepping stones along an arc turning by 0.3-1 rad, left or right.

    Args:
        index: The index, >= 0; it seeds the random choices.

    Returns:
        The scenario ``curved_<index>``; the goal platform and the goal yaw are turned with the path.

    Raises:
        ScenarioError: On a bad index, or when no layout without overlaps is drawn.
    """
    rng = _family_rng("curved", index)
    turn = rounded(_sign(rng) * rng.uniform(0.3, 1.0))

    def attempt() -> _Course:
        layout = StoneLayout.draw(rng, (6, 12))
        length = layout.run_length
        along = _centre_line((START_FRONT_X, 0.0), 0.0, turn / length)
        course = _Course()
        for stone in _stones(rng, along, layout, 0.0, 0.05, 0.03):
            course.stones.add(len(course.boxes))
            course.boxes.append(stone)
        edge, heading = along(length, 0.0)
        forward = np.array([math.cos(heading), math.sin(heading)])
        centre = edge + 0.5 * GOAL_PLATFORM_LENGTH * forward
        course.boxes.append(
            Box(
                center=(rounded(centre[0]), rounded(centre[1]), -0.5 * BLOCK_HEIGHT),
                size=(GOAL_PLATFORM_LENGTH, PLATFORM_WIDTH, BLOCK_HEIGHT),
                yaw=rounded(heading),
            )
        )
        course.goal = BasePose(rounded(centre[0]), rounded(centre[1]), TORSO_HEIGHT, rounded(heading))
        return course

    course = _redrawn("curved", attempt)
    side = "left" if turn > 0 else "right"
    return course.scenario(
        f"curved_{index:02d}",
        f"Follow {len(course.stones)} staggered stepping stones along an arc turning {abs(turn):.2f} rad "
        f"to the {side} over a pit",
    )


def overhead(index: int) -> Scenario:
    """A bar over the walkway the torso must duck under, on flat platforms or over a low step.

    Args:
        index: The index, >= 0; it seeds the random choices.

    Returns:
        The scenario ``overhead_<index>``.

    Raises:
        ScenarioError: On a bad index.
    """
    rng = _family_rng("overhead", index)
    clearance = rng.uniform(0.55, 0.75)
    depth = rounded(rng.uniform(0.1, 0.4))
    posts = bool(rng.random() < 0.5)
    stepped = bool(rng.random() < 0.5)
    course = _Course()
    if stepped:
        rise = rounded(_sign(rng) * rng.uniform(0.05, 0.10))
        course.platform(rng.uniform(0.6, 1.0))
        edge = course.x
        near = edge - rng.uniform(0.0, depth)
        goal_x = near + depth + rng.uniform(0.9, 1.3)
        course.goal_platform(goal_x - edge, rise=rise)
        bottom = max(0.0, rise) + clearance
        what = f"over a step {_step_words(rise)}"
    else:
        near = START_FRONT_X + rng.uniform(0.4, 0.8)
        goal_x = near + depth + rng.uniform(0.9, 1.3)
        course.goal_platform(goal_x - START_FRONT_X)
        bottom = clearance
        what = "on flat platforms"
    course.bar(near, depth, rounded(bottom), posts)
    return course.scenario(
        f"overhead_{index:02d}",
        f"Duck under a {depth * 100:.0f} cm deep bar {clearance:.2f} m above the walkway {what}",
    )


def infeasible(index: int) -> Scenario:
    """A gap of 0.6-0.8 m between the start and the goal platform: wider than the robot's longest step.

    Args:
        index: The index, >= 0; it seeds the random choices.

    Returns:
        The scenario ``infeasible_<index>``.

    Raises:
        ScenarioError: On a bad index.
    """
    rng = _family_rng("infeasible", index)
    width = rng.uniform(0.6, 0.8)
    course = _Course()
    course.goal_platform(0.5 * GOAL_PLATFORM_LENGTH, GOAL_PLATFORM_LENGTH, gap=width)
    return course.scenario(
        f"infeasible_{index:02d}", f"A gap of {rounded(width) * 100:.0f} cm over a pit: no crawl crosses it"
    )


def _feature(name: str, rng: np.random.Generator, course: _Course, last: bool) -> str:
    """Adds one feature of the ``mixed`` family and its exit platform; returns its description."""

    def exit_platform(rise: float = 0.0, gap: float = 0.0) -> None:
        if last:
            course.goal_platform(rng.uniform(0.6, 1.0), rise=rise, gap=gap)
        else:
            course.platform(rng.uniform(0.6, 0.9), rise, gap)

    if name == "step":
        rise = rounded(_sign(rng) * rng.uniform(0.05, 0.20))
        exit_platform(rise=rise)
        return f"a step {_step_words(rise)}"
    if name == "stairs":
        rises = _flight(rng, course, int(rng.integers(2, 4)))
        exit_platform(rise=rises[-1])
        return f"{len(rises)} stairs {'up' if rises[0] > 0 else 'down'}"
    if name == "gap":
        width = rounded(rng.uniform(0.10, 0.40))
        exit_platform(gap=width)
        return f"a {width * 100:.0f} cm gap"
    if name == "stones":
        layout = StoneLayout.draw(rng, (4, 6), (0.25, 0.35))
        course.stone_run(rng, layout, 0.05, 0.03)
        exit_platform()
        return f"{layout.count} stones"
    if name == "bar":
        clearance = rng.uniform(0.55, 0.75)
        depth = rounded(rng.uniform(0.1, 0.4))
        posts = bool(rng.random() < 0.5)
        near = course.x + rng.uniform(0.4, 0.6)
        if last:
            course.goal_platform(near + depth + rng.uniform(0.9, 1.1) - course.x)
        else:
            course.platform(near + depth + rng.uniform(0.5, 0.7) - course.x)
        course.bar(near, depth, rounded(course.top + clearance), posts)
        return f"a bar {clearance:.2f} m up"
    raise ScenarioError(
        f"unknown feature {name!r}", source="<family mixed>", expected=", ".join(MIXED_FEATURES)
    )


def mixed(index: int) -> Scenario:
    """Two distinct features in sequence on one course: e.g. a step up then stones, stairs then a bar.

    Args:
        index: The index, >= 0; it seeds the random choices.

    Returns:
        The scenario ``mixed_<index>``.

    Raises:
        ScenarioError: On a bad index, or when no layout without overlaps is drawn.
    """
    rng = _family_rng("mixed", index)
    pairs = list(itertools.permutations(MIXED_FEATURES, 2))
    first, second = pairs[int(rng.integers(len(pairs)))]
    described: list[str] = []

    def attempt() -> _Course:
        course = _Course()
        described[:] = [_feature(first, rng, course, False), _feature(second, rng, course, True)]
        return course

    course = _redrawn("mixed", attempt)
    return course.scenario(
        f"mixed_{index:02d}", f"{described[0].capitalize()}, then {described[1]}, over a pit"
    )


_STRAIGHT: dict[str, Callable[[int], Scenario]] = {
    "steps": steps,
    "stairs": stairs,
    "gaps": gaps,
    "stones": stones,
    "curved": curved,
    "overhead": overhead,
    "mixed": mixed,
}


def turned_source(index: int) -> tuple[str, int, float]:
    """What ``turned_<index>`` rotates: the base family, its index and the heading.

    Args:
        index: The index, >= 0.

    Returns:
        ``(family, base index, heading [rad] in [-pi, pi))``.

    Raises:
        ScenarioError: On a bad index.
    """
    rng = _family_rng("turned", index)
    names = tuple(_STRAIGHT)
    family = names[int(rng.integers(len(names)))]
    return family, int(rng.integers(0, 10_000)), rounded(rng.uniform(-math.pi, math.pi))


def turned(index: int) -> Scenario:
    """A scenario of another feasible family rotated about the start by a heading in [-pi, pi).

    Args:
        index: The index, >= 0; it seeds the random choices.

    Returns:
        The scenario ``turned_<index>``; :func:`turned_source` tells what it rotates.

    Raises:
        ScenarioError: On a bad index.
    """
    family, base_index, heading = turned_source(index)
    base = _STRAIGHT[family](base_index)
    return rotate_scenario(
        base,
        heading,
        name=f"turned_{index:02d}",
        description=f"{base.description}, turned by {heading:.2f} rad ({base.name})",
    )


FAMILIES: dict[str, Callable[[int], Scenario]] = {**_STRAIGHT, "turned": turned}
"""The feasible families by name, in the benchmark's order."""

INFEASIBLE: dict[str, Callable[[int], Scenario]] = {"infeasible": infeasible}
"""The infeasible family by name: no plan exists, the planner must fail (exit code 3)."""
if (tuple(FAMILIES), tuple(INFEASIBLE)) != (FAMILY_NAMES, INFEASIBLE_NAMES):
    raise ImportError(
        f"scenarios.families: families {tuple(FAMILIES)} and {tuple(INFEASIBLE)} are not the names of "
        f"scenarios.kinds, {FAMILY_NAMES} and {INFEASIBLE_NAMES}"
    )


def _suite(families: dict[str, Callable[[int], Scenario]], per_family: int) -> list[tuple[str, Scenario]]:
    if isinstance(per_family, bool) or not isinstance(per_family, int) or per_family < 0:
        raise ScenarioError(
            f"got {per_family!r}", source="<families>", key="per_family", expected="an integer >= 0"
        )
    return [(name, make(index)) for name, make in families.items() for index in range(per_family)]


def benchmark_suite(per_family: int = 8) -> list[tuple[str, Scenario]]:
    """The fixed generalization suite: every feasible family at indices ``0 .. per_family - 1``.

    Args:
        per_family: The number of scenarios per family, >= 0.

    Returns:
        ``(family, scenario)`` pairs, family by family in :data:`FAMILIES` order, then by index.

    Raises:
        ScenarioError: On a bad count.
    """
    return _suite(FAMILIES, per_family)


def infeasible_suite(per_family: int = 8) -> list[tuple[str, Scenario]]:
    """The infeasible scenarios of the benchmark, indices ``0 .. per_family - 1``.

    Args:
        per_family: The number of scenarios, >= 0.

    Returns:
        ``(family, scenario)`` pairs.

    Raises:
        ScenarioError: On a bad count.
    """
    return _suite(INFEASIBLE, per_family)
