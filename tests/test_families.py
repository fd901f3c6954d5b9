"""Tests of scenarios.families and scenarios.rotation: determinism, validity, ranges, rotation invariants."""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from collections.abc import Callable

import numpy as np
import pytest

from cairn import cli as dispatcher
from robots.rotations import wrap_angle
from scenarios.cli import register
from scenarios.errors import ScenarioError
from scenarios.families import (
    FAMILIES,
    INFEASIBLE,
    MIXED_FEATURES,
    benchmark_suite,
    infeasible_suite,
    turned_source,
)
from scenarios.geometry import convex_polygons_overlap
from scenarios.model import Box, Push, Scenario
from scenarios.reader import parse_scenario
from scenarios.rotation import rotate_scenario
from scenarios.writer import scenario_to_toml

ALL = {**FAMILIES, **INFEASIBLE}
INDICES = range(10)
TOL = 2e-4  # [m]: rounding of the generated coordinates (0.1 mm) and sums of them


@dataclasses.dataclass(frozen=True)
class Platform:
    near: float
    far: float
    top: float

    @property
    def length(self) -> float:
        return self.far - self.near


def platforms(scenario: Scenario) -> list[Platform]:
    """The platforms of a straight course (steppable, 1.2 m wide, unrotated), in order along +x."""
    found = [
        Platform(b.center[0] - b.size[0] / 2, b.center[0] + b.size[0] / 2, b.top_z)
        for b in scenario.terrain.boxes
        if b.steppable and b.size[1] == pytest.approx(1.2) and b.yaw == 0.0
    ]
    return sorted(found, key=lambda p: p.near)


def is_stone(box: Box) -> bool:
    return box.steppable and max(box.size[:2]) <= 0.25 + 1e-9


def stones_of(scenario: Scenario) -> list[Box]:
    return [b for b in scenario.terrain.boxes if is_stone(b)]


def goal_past_last_edge(scenario: Scenario) -> float:
    return scenario.goal.base.x - platforms(scenario)[-1].near


def boxes_overlap(a: Box, b: Box) -> bool:
    """Volumes sharing more than a face (1 mm), or a stone within 2 cm of another box's footprint."""
    if is_stone(a) or is_stone(b):
        return convex_polygons_overlap(a.corners_xy(), b.corners_xy(), gap=0.02)
    z_overlap = min(a.top_z, b.top_z) - max(a.bottom_z, b.bottom_z)
    return z_overlap > 1e-3 and convex_polygons_overlap(a.corners_xy(), b.corners_xy(), gap=-1e-3)


# ---------------------------------------------------------------- every family


@pytest.mark.parametrize("family", list(ALL))
def test_same_index_gives_identical_toml(family: str) -> None:
    assert scenario_to_toml(ALL[family](3)) == scenario_to_toml(ALL[family](3))
    assert ALL[family](1).terrain != ALL[family](2).terrain


def test_the_suite_is_deterministic_and_ordered() -> None:
    first, second = benchmark_suite(2), benchmark_suite(2)
    assert [scenario_to_toml(s) for _, s in first] == [scenario_to_toml(s) for _, s in second]
    assert [family for family, _ in first] == [f for f in FAMILIES for _ in range(2)]
    assert [s.name for _, s in first] == [f"{f}_{i:02d}" for f in FAMILIES for i in range(2)]
    assert "infeasible" not in FAMILIES and len(benchmark_suite()) == 8 * len(FAMILIES)
    assert [s.name for _, s in infeasible_suite(3)] == ["infeasible_00", "infeasible_01", "infeasible_02"]


@pytest.mark.parametrize("index", INDICES)
@pytest.mark.parametrize("family", list(ALL))
def test_every_family_yields_valid_physical_scenarios(family: str, index: int) -> None:
    scenario = ALL[family](index)
    assert scenario.name == f"{family}_{index:02d}"
    assert parse_scenario(scenario_to_toml(scenario)) == scenario
    terrain = scenario.terrain
    assert terrain.ground_height == -0.6 and not terrain.ground_steppable
    assert all(box.bottom_z >= -0.6 - 1e-9 for box in terrain.boxes)
    for (i, a), (j, b) in itertools.combinations(enumerate(terrain.boxes), 2):
        assert not boxes_overlap(a, b), f"boxes {i} and {j} overlap"
    start, goal = scenario.start, scenario.goal.base
    start_box = terrain.boxes[0]
    assert start_box.size == (1.4, 1.2, 0.3) and start_box.contains_xy(start.position[:2], margin=0.5)
    assert start.z - terrain.height_at(start.position[:2]) == pytest.approx(0.5)
    assert goal.z - terrain.height_at(goal.position[:2]) == pytest.approx(0.5)
    under = [b for b in terrain.boxes if b.contains_xy(goal.position[:2])]
    assert len(under) == 1 and under[0].steppable
    for box in terrain.steppable_boxes():
        # at least 0.5 m from every edge of the platform under it and from every other steppable box
        assert abs(box[1].signed_distance_xy_to_edges(goal.position[:2])) >= 0.5 - 1e-9
    distance = math.dist(start.position[:2], goal.position[:2])
    assert 1.3 <= distance <= 4.6
    assert scenario.goal.position_tolerance == 0.1 and scenario.goal.yaw_tolerance == 0.2


@pytest.mark.parametrize("family", list(ALL))
def test_bad_indices_are_rejected(family: str) -> None:
    for index in (-1, 1.5, True):
        with pytest.raises(ScenarioError) as caught:
            ALL[family](index)
        assert caught.value.key == "index"
    with pytest.raises(ScenarioError):
        benchmark_suite(-1)


# ---------------------------------------------------------------- ranges, measured from the boxes

MANY = range(40)


def test_steps_ranges() -> None:
    patterns = set()
    for index in MANY:
        scenario = FAMILIES["steps"](index)
        course = platforms(scenario)
        assert len(course) in (2, 3) and len(course) == len(scenario.terrain.boxes)
        rises = []
        for before, after in itertools.pairwise(course):
            assert after.near == pytest.approx(before.far, abs=TOL)  # abutting, no gap
            rises.append(after.top - before.top)
            assert 0.05 - TOL <= abs(rises[-1]) <= 0.20 + TOL
        for platform in course[1:-1]:
            assert 0.6 - TOL <= platform.length <= 1.5 + TOL
        goal_past = goal_past_last_edge(scenario)
        assert 0.6 - TOL <= goal_past <= 1.5 + TOL
        assert course[-1].far - scenario.goal.base.x >= 0.6 - TOL
        assert 0.6 - TOL <= course[-1].length <= max(1.5, goal_past + 0.6) + TOL
        patterns.add(tuple(np.sign(rises)))
    assert {(1.0,), (-1.0,), (1.0, -1.0)} <= patterns  # up, down, and up then down


def test_stairs_ranges() -> None:
    counts, directions = set(), set()
    for index in MANY:
        scenario = FAMILIES["stairs"](index)
        course = platforms(scenario)
        rises = [b.top - a.top for a, b in itertools.pairwise(course)]
        assert 2 <= len(rises) <= 4
        assert all(0.05 - TOL <= abs(r) <= 0.09 + TOL for r in rises)
        assert len({np.sign(r) for r in rises}) == 1  # all up or all down
        assert all(b.near == pytest.approx(a.far, abs=TOL) for a, b in itertools.pairwise(course))
        assert all(0.30 - TOL <= tread.length <= 0.45 + TOL for tread in course[1:-1])
        assert 0.6 - TOL <= goal_past_last_edge(scenario) <= 1.0 + TOL
        counts.add(len(rises))
        directions.add(np.sign(rises[0]))
    assert counts == {2, 3, 4} and directions == {1.0, -1.0}


def test_gaps_ranges() -> None:
    counts = set()
    for index in MANY:
        scenario = FAMILIES["gaps"](index)
        course = platforms(scenario)
        widths = [b.near - a.far for a, b in itertools.pairwise(course)]
        assert len(widths) in (1, 2) and all(0.10 - TOL <= w <= 0.40 + TOL for w in widths)
        assert all(p.top == pytest.approx(0.0) for p in course)  # the same height
        assert all(0.6 - TOL <= p.length <= 1.2 + TOL for p in course[1:-1])
        assert goal_past_last_edge(scenario) == pytest.approx(0.6, abs=TOL)
        counts.add(len(widths))
    assert counts == {1, 2}


def check_stone_rows(stones: list[Box], top_range: float, straight: bool) -> None:
    assert 6 <= len(stones) <= 12
    sizes = {b.size[:2] for b in stones}
    assert len(sizes) == 1 and 0.15 - 1e-9 <= stones[0].size[0] <= 0.25 + 1e-9
    assert stones[0].size[0] == stones[0].size[1]
    assert all(-top_range - TOL <= b.top_z <= top_range + TOL for b in stones)
    for a, b in itertools.combinations(stones, 2):
        assert not convex_polygons_overlap(a.corners_xy(), b.corners_xy(), gap=0.02)
    if straight:
        assert [np.sign(b.center[1]) for b in stones] == [(-1.0) ** i for i in range(len(stones))]
        assert all(abs(abs(b.center[1]) - 0.3) <= 0.03 + TOL for b in stones)
        steps = np.diff([b.center[0] for b in stones])
        assert np.allclose(steps, steps[0], atol=TOL)  # half a pitch between consecutive stones
        assert 0.25 - TOL <= 2 * steps[0] <= 0.40 + TOL


def test_stones_ranges() -> None:
    for index in MANY:
        scenario = FAMILIES["stones"](index)
        check_stone_rows(stones_of(scenario), 0.08, straight=True)
        first, last = platforms(scenario)[0], platforms(scenario)[-1]
        assert first.top == last.top == pytest.approx(0.0)
        assert last.length == pytest.approx(1.2) and scenario.goal.base.x == pytest.approx(last.near + 0.6)


def test_curved_ranges() -> None:
    sides = set()
    for index in MANY:
        scenario = FAMILIES["curved"](index)
        goal_platform = scenario.terrain.boxes[-1]
        turn = goal_platform.yaw
        assert 0.3 - 1e-9 <= abs(turn) <= 1.0 + 1e-9
        assert scenario.goal.base.yaw == pytest.approx(turn)
        assert goal_platform.contains_xy(scenario.goal.base.position[:2], margin=0.55)
        stones = stones_of(scenario)
        check_stone_rows(stones, 0.05, straight=False)
        yaws = [b.yaw for b in stones]
        assert yaws == sorted(yaws, reverse=turn < 0) and all(abs(y) < abs(turn) for y in yaws)
        assert np.sign(scenario.goal.base.y) == np.sign(turn)
        sides.add(np.sign(turn))
    assert sides == {1.0, -1.0}


def test_overhead_ranges() -> None:
    variants = set()
    for index in MANY:
        scenario = FAMILIES["overhead"](index)
        bars = [b for b in scenario.terrain.boxes if not b.steppable and b.size[1] == pytest.approx(1.4)]
        assert len(bars) == 1
        bar = bars[0]
        depth = bar.size[0]
        bar_near, bar_far = bar.center[0] - depth / 2, bar.center[0] + depth / 2
        assert 0.1 - TOL <= depth <= 0.4 + TOL
        course = platforms(scenario)
        under = [p.top for p in course if p.near < bar_far and p.far > bar_near]
        assert 0.55 - 1e-3 <= bar.bottom_z - max(under) <= 0.75 + 1e-3
        start, goal = scenario.start.position[:2], scenario.goal.base.position[:2]
        assert bar.distance_xy_to_segment(start, goal) == 0.0  # over the path
        assert scenario.goal.base.x - bar_far >= 0.9 - TOL
        assert all(b.near == pytest.approx(a.far, abs=TOL) for a, b in itertools.pairwise(course))
        if len(course) == 3:  # over a step
            step = course[2].top - course[1].top
            assert 0.05 - TOL <= abs(step) <= 0.10 + TOL
            assert bar_near - TOL <= course[2].near <= bar_far + TOL
        else:
            assert len(course) == 2 and course[1].top == pytest.approx(0.0)
            assert 0.4 - TOL <= bar_near - 0.7 <= 0.8 + TOL
        posts = [b for b in scenario.terrain.boxes if not b.steppable and b is not bar]
        assert len(posts) in (0, 2)
        for post in posts:
            assert post.top_z == pytest.approx(bar.bottom_z, abs=1e-3) and post.bottom_z == pytest.approx(
                -0.6
            )
            assert abs(post.center[1]) - post.size[1] / 2 >= 0.6 - 1e-9
        variants.add((len(course), len(posts)))
    assert variants == {(2, 0), (2, 2), (3, 0), (3, 2)}


def test_mixed_strings_two_distinct_features() -> None:
    seen = set()
    for index in MANY:
        scenario = FAMILIES["mixed"](index)
        words = scenario.description.lower()
        found = {f for f in MIXED_FEATURES if re.search(rf"\b{f}\b", words)}
        assert len(found) == 2, words
        seen |= found
        course = platforms(scenario)
        assert len(course) >= 3  # the start, the first feature's exit and the goal platform
        assert course[-1].far - scenario.goal.base.x >= 0.6 - TOL
    assert seen == set(MIXED_FEATURES)


def test_infeasible_gaps_are_at_least_60_cm() -> None:
    for index in MANY:
        scenario = INFEASIBLE["infeasible"](index)
        start, goal = platforms(scenario)
        assert len(scenario.terrain.boxes) == 2
        assert 0.6 <= goal.near - start.far <= 0.8 + TOL
        assert start.top == goal.top == pytest.approx(0.0)


# ---------------------------------------------------------------- rotation


@pytest.mark.parametrize("index", INDICES)
def test_turned_keeps_distances(index: int) -> None:
    family, base_index, heading = turned_source(index)
    assert family in FAMILIES and family != "turned" and -math.pi <= heading < math.pi
    turned, base = FAMILIES["turned"](index), FAMILIES[family](base_index)
    assert len(turned.terrain.boxes) == len(base.terrain.boxes)
    rotation = np.array([[math.cos(heading), -math.sin(heading)], [math.sin(heading), math.cos(heading)]])
    for mine, theirs in zip(turned.terrain.boxes, base.terrain.boxes, strict=True):
        assert mine.size == theirs.size and mine.steppable == theirs.steppable
        assert mine.center[2] == theirs.center[2]
        assert np.allclose(mine.center[:2], rotation @ np.array(theirs.center[:2]), atol=TOL)
        assert wrap_angle(mine.yaw - theirs.yaw - heading) == pytest.approx(0.0, abs=1e-3)
    centres = [np.array(b.center) for b in turned.terrain.boxes]
    base_centres = [np.array(b.center) for b in base.terrain.boxes]
    for (a, b), (c, d) in zip(
        itertools.combinations(centres, 2), itertools.combinations(base_centres, 2), strict=True
    ):
        assert np.linalg.norm(a - b) == pytest.approx(np.linalg.norm(c - d), abs=2 * TOL)
    goal, base_goal = turned.goal.base, base.goal.base
    assert turned.start.position == pytest.approx(base.start.position)
    assert turned.start.yaw == pytest.approx(wrap_angle(heading), abs=1e-4)
    assert math.dist(goal.position, turned.start.position) == pytest.approx(
        math.dist(base_goal.position, base.start.position), abs=TOL
    )
    assert wrap_angle(goal.yaw - turned.start.yaw - (base_goal.yaw - base.start.yaw)) == pytest.approx(
        0.0, abs=1e-3
    )


def test_turned_draws_headings_all_round() -> None:
    headings = [turned_source(i)[2] for i in range(40)]
    assert min(headings) < -2.0 and max(headings) > 2.0


def test_rotation_turns_world_frame_disturbances_and_keeps_the_rest() -> None:
    base = FAMILIES["steps"](0)
    pushed = dataclasses.replace(base, disturbances=(Push(at=1.0, duration=0.2, force=(100.0, 0.0, 5.0)),))
    turned = rotate_scenario(pushed, math.pi / 2, name="turned")
    assert turned.name == "turned"
    assert turned.disturbances[0].force == pytest.approx((0.0, 100.0, 5.0))
    assert turned.goal.base.x == pytest.approx(0.0, abs=TOL) and turned.goal.base.y == pytest.approx(
        base.goal.base.x
    )
    back = rotate_scenario(turned, -math.pi / 2)
    for mine, theirs in zip(back.terrain.boxes, base.terrain.boxes, strict=True):
        assert mine.center == pytest.approx(theirs.center, abs=TOL)
        assert mine.yaw == pytest.approx(theirs.yaw, abs=1e-4)


def test_wrap_angle() -> None:
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(0.3) == pytest.approx(0.3)


# ---------------------------------------------------------------- the command line


class _ScenariosEntry:
    name = "scenarios"

    def load(self) -> Callable:
        return register


@pytest.fixture
def cairn(monkeypatch: pytest.MonkeyPatch) -> Callable[[list[str]], int]:
    monkeypatch.setattr(dispatcher, "entry_points", lambda group: [_ScenariosEntry()])
    return dispatcher.main


def test_generate_a_family_scenario(cairn, capsys) -> None:
    assert cairn(["scenario", "generate", "bench-stairs", "--seed", "4"]) == 0
    assert parse_scenario(capsys.readouterr().out) == FAMILIES["stairs"](4)
    assert cairn(["scenario", "generate", "bench-infeasible", "--seed", "1"]) == 0
    assert parse_scenario(capsys.readouterr().out) == INFEASIBLE["infeasible"](1)


def test_generate_a_family_rejects_a_difficulty(cairn, capsys) -> None:
    assert cairn(["scenario", "generate", "bench-steps", "--seed", "1", "--difficulty", "hard"]) == 2
    assert "difficulty" in capsys.readouterr().err
