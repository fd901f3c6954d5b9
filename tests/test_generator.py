"""Tests of scenarios.generator: determinism, validity and the geometry of the generated scenarios."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from scenarios.errors import ScenarioError
from scenarios.generator import (
    DIFFICULTIES,
    KINDS,
    PRESETS,
    curved_stone_path,
    generate,
    overhead_bar,
    stepping_stone_field,
)
from scenarios.geometry import convex_polygons_overlap
from scenarios.reader import parse_scenario, resolve_scenario
from scenarios.writer import scenario_to_toml

ALL = list(itertools.product(KINDS, DIFFICULTIES))
TORSO_TOP_ABOVE_ORIGIN = 0.09  # ANYmal C: half the torso box height, and the end cylinders' radius [m]


@pytest.mark.parametrize(("kind", "difficulty"), ALL, ids=[f"{k}-{d}" for k, d in ALL])
def test_same_seed_gives_identical_toml(kind: str, difficulty: str) -> None:
    assert scenario_to_toml(generate(kind, 11, difficulty)) == scenario_to_toml(
        generate(kind, 11, difficulty)
    )


@pytest.mark.parametrize(("kind", "difficulty"), ALL, ids=[f"{k}-{d}" for k, d in ALL])
def test_different_seeds_give_different_terrain(kind: str, difficulty: str) -> None:
    assert generate(kind, 1, difficulty).terrain != generate(kind, 2, difficulty).terrain


@pytest.mark.parametrize(("kind", "difficulty"), ALL, ids=[f"{k}-{d}" for k, d in ALL])
def test_generated_scenarios_round_trip_and_load(kind: str, difficulty: str, tmp_path) -> None:
    scenario = generate(kind, 5, difficulty)
    assert scenario.name == f"{kind}_{difficulty}_seed5"
    text = scenario_to_toml(scenario)
    assert parse_scenario(text) == scenario
    path = tmp_path / "generated.toml"
    path.write_text(text, encoding="utf-8")
    assert resolve_scenario(str(path)) == scenario
    assert scenario.content_sha256  # set by the reader the generator runs through


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("kind", ["stones", "curved"])
@pytest.mark.parametrize("difficulty", DIFFICULTIES)
def test_stones_and_platforms_do_not_overlap(kind: str, difficulty: str, seed: int) -> None:
    boxes = generate(kind, seed, difficulty).terrain.boxes
    for a, b in itertools.combinations(boxes, 2):
        assert not convex_polygons_overlap(a.corners_xy(), b.corners_xy(), gap=0.02)


@pytest.mark.parametrize(("kind", "difficulty"), ALL, ids=[f"{k}-{d}" for k, d in ALL])
def test_start_and_goal_are_on_platforms(kind: str, difficulty: str) -> None:
    scenario = generate(kind, 7, difficulty)
    terrain = scenario.terrain
    start_xy, goal_xy = scenario.start.position[:2], scenario.goal.base.position[:2]
    start_platform, goal_platform = terrain.boxes[0], terrain.boxes[-1 if kind != "overhead" else 0]
    assert start_platform.steppable and goal_platform.steppable
    assert start_platform.contains_xy(start_xy, margin=0.4)
    assert goal_platform.contains_xy(goal_xy, margin=0.4)
    assert scenario.start.z - terrain.height_at(start_xy) == pytest.approx(0.5)
    assert scenario.goal.base.z - terrain.height_at(goal_xy) == pytest.approx(0.5)
    assert not terrain.ground_steppable


def test_default_field_reproduces_the_reference_geometry() -> None:
    reference = resolve_scenario("stepping_stones")
    flat = stepping_stone_field(0, height_jitter=0.0, position_jitter=0.0)
    assert len(flat.terrain.boxes) == len(reference.terrain.boxes)
    for mine, theirs in zip(flat.terrain.boxes, reference.terrain.boxes, strict=True):
        assert mine.center[:2] == pytest.approx(theirs.center[:2])
        assert mine.size == pytest.approx(theirs.size)
    assert flat.goal == reference.goal
    assert flat.start == reference.start
    assert flat.terrain.ground_height == reference.terrain.ground_height


def test_stone_jitter_stays_within_bounds() -> None:
    nominal = stepping_stone_field(0, height_jitter=0.0, position_jitter=0.0).terrain.boxes
    jittered = stepping_stone_field(9, height_jitter=0.04, position_jitter=0.02).terrain.boxes
    for a, b in zip(nominal[1:-1], jittered[1:-1], strict=True):
        assert abs(a.top_z - b.top_z) <= 0.04 + 1e-4
        assert np.max(np.abs(np.subtract(a.center[:2], b.center[:2]))) <= 0.02 + 1e-4
    rows = [np.sign(box.center[1]) for box in jittered[1:-1]]
    assert rows == [1.0, -1.0] * 5


def test_curved_path_turns_by_the_angle() -> None:
    scenario = curved_stone_path(3, turn_angle=0.8)
    goal_platform = scenario.terrain.boxes[-1]
    assert goal_platform.yaw == pytest.approx(0.8)
    assert scenario.goal.base.yaw == pytest.approx(0.8)
    stone_yaws = [box.yaw for box in scenario.terrain.boxes[1:-1]]
    assert stone_yaws == sorted(stone_yaws) and 0.0 < stone_yaws[0] < stone_yaws[-1] < 0.8
    right = curved_stone_path(3, turn_angle=-0.8)
    assert right.goal.base.y == pytest.approx(-scenario.goal.base.y, abs=0.01)


def test_overhead_bar_forces_a_crouch_but_is_passable() -> None:
    for clearance in (0.45, 0.5, 0.55):
        scenario = overhead_bar(seed=4, clearance_z=clearance)
        platform, bar, *posts = scenario.terrain.boxes
        assert not bar.steppable and all(not post.steppable for post in posts) and len(posts) == 2
        assert bar.bottom_z == pytest.approx(clearance)
        assert scenario.start.z + TORSO_TOP_ABOVE_ORIGIN > clearance  # the nominal stance does not fit
        # the bar spans the whole walkway, so the robot cannot walk around it
        assert bar.size[1] >= platform.size[1]
        path_a, path_b = scenario.start.position[:2], scenario.goal.base.position[:2]
        assert bar.distance_xy_to_segment(path_a, path_b) == 0.0
        # a torso crouched 5 cm below the bar fits, and the posts leave the walkway free
        crouched_top = clearance - 0.05
        assert crouched_top - TORSO_TOP_ABOVE_ORIGIN > platform.top_z + 0.25
        for post in posts:
            assert abs(post.center[1]) - post.size[1] / 2 >= platform.size[1] / 2 - 1e-9
            assert post.top_z == pytest.approx(bar.bottom_z)


def test_overhead_without_posts() -> None:
    scenario = overhead_bar(seed=0, side_posts=False)
    assert len(scenario.terrain.boxes) == 2


def test_presets_cover_every_kind_and_difficulty() -> None:
    assert set(PRESETS) == set(KINDS)
    assert all(set(PRESETS[k]) == set(DIFFICULTIES) for k in KINDS)
    bars = [generate("overhead", 0, d).terrain.boxes[1].bottom_z for d in DIFFICULTIES]
    assert bars == sorted(bars, reverse=True)  # harder: lower
    sizes = [generate("stones", 0, d).terrain.boxes[1].size[0] for d in DIFFICULTIES]
    assert sizes == sorted(sizes, reverse=True)  # harder: smaller stones


@pytest.mark.parametrize(
    ("call", "key"),
    [
        (lambda: generate("spiral", 0), "kind"),
        (lambda: generate("stones", 0, "insane"), "difficulty"),
        (lambda: generate("stones", -1), "seed"),
        (lambda: stepping_stone_field(0, n_stones=0), "n_stones"),
        (lambda: curved_stone_path(0, turn_angle=3.0), "turn_angle"),
        (lambda: stepping_stone_field(0, spacing_x=0.05), None),  # stones would overlap
        (lambda: overhead_bar(0, bar_x=0.5), "bar_x"),
    ],
    ids=["kind", "difficulty", "seed", "n_stones", "turn_angle", "overlap", "bar_x"],
)
def test_bad_parameters_are_rejected(call, key: str | None) -> None:
    with pytest.raises(ScenarioError) as caught:
        call()
    assert caught.value.key == key


def test_seed_alone_determines_the_jitter() -> None:
    a, b = stepping_stone_field(1), stepping_stone_field(1)
    assert a == b and a.content_sha256 == b.content_sha256
    heights = [box.top_z for box in stepping_stone_field(2).terrain.boxes[1:-1]]
    assert not all(math.isclose(h, 0.0) for h in heights)
