"""Stance sequencing: a crawl, one leg at a time, every stance reachable and balanced."""

import dataclasses
import time
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path
from scipy.spatial import cKDTree

from planner.budget import WallClock
from planner.centering import center_path
from planner.errors import PlanningError
from planner.polygons import convex_hull_ccw, polygon_margin
from planner.sampler import PosePath, PoseValidity, plan_pose_path
from planner.settings import PlannerSettings
from planner.stances import (
    CRAWL_ORDER,
    GOAL_SLACK,
    StanceSequencer,
    Step,
    _CrawlSearch,
)
from robots.rotations import planar_rotation, rotation_x, rotation_y, rotation_z

from .conftest import GAP_07, make_scenario


@pytest.fixture(scope="module")
def reference_crawl(robot, reference_scenario):
    settings = PlannerSettings.for_robot("anymal_c")
    validity = PoseValidity(robot, reference_scenario, settings)
    path = plan_pose_path(robot, reference_scenario, settings)
    path = dataclasses.replace(path, poses=center_path(path.poses, validity, settings.path_resolution))
    sequencer = StanceSequencer(robot, validity, settings)
    return sequencer, sequencer.sequence(path), validity


def test_one_leg_moves_per_step_mostly_in_crawl_order(reference_crawl):
    sequencer, sequence, _ = reference_crawl
    footholds = sequence.start_footholds
    previous, in_order = None, 0
    for step in sequence.steps:
        np.testing.assert_array_equal(step.footholds_before, footholds)
        moved = np.flatnonzero(np.linalg.norm(step.footholds_after - footholds, axis=1) > 0)
        assert list(moved) == [step.leg]
        assert np.linalg.norm(step.foothold[:2] - footholds[step.leg, :2]) <= sequencer.max_swing_step + 1e-9
        if previous is not None:
            in_order += step.leg == CRAWL_ORDER[(CRAWL_ORDER.index(previous) + 1) % 4]
        previous = step.leg
        footholds = step.footholds_after
    assert in_order >= 0.8 * (len(sequence.steps) - 1)  # the order is chosen per step, the crawl's mostly
    assert 0 < sequence.expansions <= PlannerSettings.for_robot("anymal_c").stance_expansions


def _assert_step_is_feasible(sequencer: StanceSequencer, step: Step) -> None:
    """The transition test's promises: reach at lift-off and touchdown, the COM over the triangle."""
    workspace = sequencer.workspace
    others = [leg for leg in range(4) if leg != step.leg]
    hull = convex_hull_ccw(step.footholds_before[others, :2])
    for pose, footholds in (
        (step.torso_pose, step.footholds_before),
        (step.landing_pose, step.footholds_after),
    ):
        offsets = (footholds[:, :2] - workspace.nominal_feet_xy(pose)) @ planar_rotation(pose[3])
        scaled = np.linalg.norm(offsets / workspace.reach_xy, axis=1)
        stretched = np.linalg.norm(offsets / workspace.swing_reach_xy, axis=1)
        assert np.all(scaled[others] <= 1 + 1e-9)  # the standing legs within the standing reach
        assert stretched[step.leg] <= 1 + 1e-9  # the swinging leg at most stretched to the swing's
        # the COM over the three standing feet at both ends, so all the way in between
        assert polygon_margin(sequencer.com_xy(pose), hull) >= sequencer.com_margin - 1e-6
    travel = step.landing_pose[:2] - step.torso_pose[:2]
    assert np.linalg.norm(travel) <= sequencer.dims.max_swing_travel + 1e-9


def test_every_swing_pose_reaches_its_footholds_with_the_com_over_the_triangle(reference_crawl):
    sequencer, sequence, validity = reference_crawl
    for step in sequence.steps:
        _assert_step_is_feasible(sequencer, step)
        if step.test == "standing":  # a plain step: one torso position reaches both footholds
            assert validity.workspace.reaches(step.torso_pose, step.footholds_before, slack=1 + 1e-9)
            assert validity.workspace.reaches(step.torso_pose, step.footholds_after, slack=1 + 1e-9)


def test_footholds_lie_on_steppable_tops_away_from_edges(reference_crawl, reference_scenario):
    _, sequence, _ = reference_crawl
    margin = PlannerSettings.for_robot("anymal_c").edge_margin
    boxes = reference_scenario.terrain.boxes
    for step in sequence.steps:
        box = boxes[int(np.flatnonzero([b.contains_xy(step.foothold[:2], margin - 1e-6) for b in boxes])[0])]
        assert box.steppable
        assert step.foothold[2] == pytest.approx(box.top_z + 0.0075)


def test_the_crawl_ends_at_the_goal(reference_crawl, reference_scenario):
    _, sequence, validity = reference_crawl
    goal = reference_scenario.goal.base
    np.testing.assert_allclose(sequence.goal_pose, [goal.x, goal.y, goal.z, goal.yaw])
    assert validity.workspace.reaches(sequence.goal_pose, sequence.final_footholds)


def test_a_gap_wider_than_a_step_fails_in_the_stances_stage(robot):
    # 0.7 m between two platforms; no leg can step that far even stretched to the swing's reach (a window
    # of 2 x 0.33 m). The
    # sampler finds no pose path here, so the crawl is given a straight one.
    scenario = make_scenario(boxes=GAP_07, goal="[2.1, 0, 0.5, 0]")
    settings = PlannerSettings.for_robot("anymal_c", time_limit=5.0)
    validity = PoseValidity(robot, scenario, settings)
    line = np.linspace(0.0, 1.0, 106)[:, None]
    path = PosePath(np.array([0, 0, 0.5, 0]) + line * np.array([2.1, 0, 0, 0]), "rrtconnect", 0.0, 0)
    sequencer = StanceSequencer(robot, validity, settings)
    with pytest.raises(PlanningError, match="no crawl exists at this resolution: the LF foot") as error:
        sequencer.sequence(path)
    assert error.value.stage == "stances" and not error.value.cut_short
    assert sequencer.expansions == 0  # known before any step is tested


def test_the_search_is_bounded_by_work_and_says_how_far_it_got(robot, reference_scenario):
    settings = PlannerSettings.for_robot("anymal_c", stance_expansions=20)
    validity = PoseValidity(robot, reference_scenario, settings)
    path = plan_pose_path(robot, reference_scenario, settings)
    sequencer = StanceSequencer(robot, validity, settings)
    with pytest.raises(PlanningError, match="spent its budget of 20 tested steps") as error:
        sequencer.sequence(path)
    assert sequencer.expansions == 20
    assert "along the path" in error.value.reason and not error.value.cut_short


def test_a_spent_wall_clock_cuts_the_search_short_and_says_so(robot, reference_scenario):
    settings = PlannerSettings.for_robot("anymal_c")
    validity = PoseValidity(robot, reference_scenario, settings)
    path = plan_pose_path(robot, reference_scenario, settings)
    clock = WallClock(1e-6, time.monotonic() - 1.0)
    with pytest.raises(PlanningError, match="wall-clock cap") as error:
        StanceSequencer(robot, validity, settings).sequence(path, clock)
    assert error.value.cut_short


def test_the_same_path_gives_the_same_crawl(robot, reference_scenario, reference_crawl):
    _, sequence, validity = reference_crawl
    settings = PlannerSettings.for_robot("anymal_c")
    path = plan_pose_path(robot, reference_scenario, settings)
    path = dataclasses.replace(path, poses=center_path(path.poses, validity, settings.path_resolution))
    again = StanceSequencer(robot, PoseValidity(robot, reference_scenario, settings), settings).sequence(path)
    assert len(again.steps) == len(sequence.steps)
    for a, b in zip(again.steps, sequence.steps, strict=True):
        assert a.leg == b.leg
        np.testing.assert_array_equal(a.foothold, b.foothold)
        np.testing.assert_array_equal(a.torso_pose, b.torso_pose)


def _hand_made_search(
    points_xy: np.ndarray, max_step: float, goal_feet: np.ndarray, max_swing_step: float | None = None
) -> _CrawlSearch:
    """A search over hand-made candidates: only what the cost-to-go reads (no terrain, no path)."""
    search = object.__new__(_CrawlSearch)
    search.s = SimpleNamespace(max_step=max_step, max_swing_step=max_swing_step or max_step)
    search.workspace = SimpleNamespace(
        reach_xy=np.array([0.26, 0.17]), nominal_feet_xy=lambda pose: goal_feet
    )
    search.goal = np.zeros(4)
    search.points = [np.column_stack([points_xy, np.zeros(len(points_xy))])] * 4
    search.trees = [cKDTree(points_xy)] * 4
    search._pairs = {}
    return search


def _true_steps(points_xy: np.ndarray, max_step: float, at_goal: np.ndarray) -> np.ndarray:
    """The fewest steps (of at most ``max_step``) from each candidate to a goal candidate: a BFS."""
    distance = np.linalg.norm(points_xy[:, None] - points_xy[None], axis=2)
    steps = np.where(at_goal, 0.0, np.inf)
    frontier = at_goal.copy()
    hops = 0
    while frontier.any():
        hops += 1
        reached = np.any(distance[frontier] <= max_step, axis=0) & ~np.isfinite(steps)
        steps[reached] = hops
        frontier = reached
    return steps


def test_the_cost_to_go_never_overestimates_on_a_hand_made_candidate_graph():
    # Candidates along a line with a gap wider than a step, a detour around a "riser" (a corridor that
    # folds back) and a cluster at the goal: the bound is at most the true number of steps, at least
    # the straight-line bound, and infinite where no chain reaches the goal.
    rng = np.random.default_rng(5)
    line = np.column_stack([np.arange(0.0, 1.5, 0.05), np.zeros(30)])
    fold = np.column_stack([np.full(20, 1.5), np.arange(0.0, 1.0, 0.05)])
    back = np.column_stack([np.arange(1.5, 0.3, -0.05), np.full(24, 1.0)])
    cut_off = np.column_stack([np.arange(3.0, 3.3, 0.05), np.zeros(6)])  # 1.5 m from everything
    points = np.vstack([line, fold, back, cut_off, rng.uniform([0.3, 0.9], [0.5, 1.1], (10, 2))])
    goal = np.array([0.4, 1.0])
    max_step = 0.52
    search = _hand_made_search(points, max_step, np.repeat(goal[None], 4, axis=0))
    bound = search._leg_cost_to_go(0)
    at_goal = np.linalg.norm((points - goal) / np.array([0.26, 0.17]), axis=1) <= GOAL_SLACK
    truth = _true_steps(points, max_step, at_goal)
    np.testing.assert_array_equal(np.isfinite(bound), np.isfinite(truth))
    finite = np.isfinite(truth)
    assert np.all(bound[finite] <= truth[finite] + 1e-9)
    assert np.all(bound[at_goal] == 0.0) and np.all(bound[~at_goal & finite] >= 1.0)
    straight = np.maximum(np.linalg.norm(points - goal, axis=1) - GOAL_SLACK * 0.26, 0.0) / max_step
    assert np.all(bound[finite] >= straight[finite] - 1e-9)
    # Around the fold the bound is far above the straight line: the start of the line is 1.0 m from
    # the goal but more than 3 m away through the candidates.
    assert bound[0] > 5.0 > straight[0] + 3.0
    # With swing steps of up to 0.66 m the cut-off cluster (1.5 m away) stays cut off, and the bound
    # stays below the least cost of the steps, each at least max(1, length / max_step).
    swing = _hand_made_search(points, max_step, np.repeat(goal[None], 4, axis=0), max_swing_step=0.66)
    bound = swing._leg_cost_to_go(0)
    least = _least_step_costs(points, max_step, 0.66, at_goal)
    np.testing.assert_array_equal(np.isfinite(bound), np.isfinite(least))
    assert np.all(bound[np.isfinite(least)] <= least[np.isfinite(least)] + 1e-9)
    assert not np.isfinite(bound[len(line) + len(fold) + len(back)])


def _least_step_costs(points_xy: np.ndarray, max_step: float, max_swing_step: float, at_goal) -> np.ndarray:
    """The least cost of a chain of one foot's steps to a goal candidate: each step (at most
    ``max_swing_step`` long) costs at least ``max(1, length / max_step)`` (``planner.stances``)."""
    pairs = cKDTree(points_xy).query_pairs(max_swing_step, output_type="ndarray").reshape(-1, 2)
    length = np.linalg.norm(points_xy[pairs[:, 0]] - points_xy[pairs[:, 1]], axis=1)
    n = len(points_xy)
    graph = coo_matrix((np.maximum(1.0, length / max_step), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    costs = shortest_path(graph.tocsr(), directed=False, indices=np.flatnonzero(at_goal))
    return costs.min(axis=0)


def test_the_cost_to_go_never_overestimates(robot, reference_scenario, reference_crawl):
    """On the reference path: each leg's bound is at most its true number of steps over its candidates."""
    sequencer, _sequence, _validity = reference_crawl
    settings = PlannerSettings.for_robot("anymal_c")
    path = plan_pose_path(robot, reference_scenario, settings)
    search = _CrawlSearch(sequencer, path, WallClock.unlimited())
    for leg in range(4):
        points = search.points[leg][:, :2]
        at_goal = np.zeros(len(points), dtype=bool)
        at_goal[search._goal_candidates(leg)] = True
        truth = _least_step_costs(points, sequencer.max_step, sequencer.max_swing_step, at_goal)
        bound = search.to_go[leg]
        assert np.all(bound[at_goal] == 0.0)
        finite = np.isfinite(truth)
        np.testing.assert_array_equal(np.isfinite(bound), finite)
        assert np.all(bound[finite] <= truth[finite] + 1e-9)


def test_step_checks_its_shapes():
    with pytest.raises(ValueError):
        Step(0, np.zeros(3), np.zeros((4, 3)), np.zeros(3), 0)
    with pytest.raises(ValueError):
        Step(5, np.zeros(4), np.zeros((4, 3)), np.zeros(3), 0)


@pytest.mark.slow
def test_the_torso_pitches_to_pass_under_a_bar_the_level_torso_would_hit(robot):
    from scenarios.families import overhead

    scenario = overhead(7)  # a bar 0.56 m over flat ground: the level torso's lidar cage would touch it
    settings = PlannerSettings.for_robot("anymal_c")
    validity = PoseValidity(robot, scenario, settings)
    path = plan_pose_path(robot, scenario, settings)
    path = dataclasses.replace(path, poses=center_path(path.poses, validity, settings.path_resolution))
    sequence = StanceSequencer(robot, validity, settings).sequence(path)
    pitches = np.array([step.torso_tilt[1] for step in sequence.steps])
    # On flat ground the fitted tilt is level: a pitched step is a ducking one, within the setting.
    assert np.any(np.abs(pitches) > 0.05)
    assert np.all(np.abs(pitches) <= settings.max_torso_tilt + 1e-12)
    for step in sequence.steps:
        rotation = (
            rotation_z(step.torso_pose[3]) @ rotation_y(step.torso_tilt[1]) @ rotation_x(step.torso_tilt[0])
        )
        clearance = validity.distance.min_distance(step.torso_pose[:3], rotation)
        assert clearance >= settings.torso_clearance - 1e-9


@pytest.mark.slow
def test_a_stair_climb_the_straight_line_cost_to_go_dead_ended_on_now_plans(robot):
    from scenarios.families import stairs

    # Four rises with the candidates near each riser dropped: the straight-line cost-to-go spent the
    # whole budget here (1500 tested steps, the torso 0.5 m short of the goal); the cost-to-go through
    # the candidates finds the crawl within it.
    scenario = stairs(3)
    settings = PlannerSettings.for_robot("anymal_c")
    validity = PoseValidity(robot, scenario, settings)
    path = plan_pose_path(robot, scenario, settings)
    path = dataclasses.replace(path, poses=center_path(path.poses, validity, settings.path_resolution))
    sequence = StanceSequencer(robot, validity, settings).sequence(path)
    assert 0 < sequence.expansions <= settings.stance_expansions
    assert validity.workspace.reaches(sequence.goal_pose, sequence.final_footholds)


def _crawl(robot, scenario, settings=None):
    settings = settings or PlannerSettings.for_robot("anymal_c")
    validity = PoseValidity(robot, scenario, settings)
    path = plan_pose_path(robot, scenario, settings)
    path = dataclasses.replace(path, poses=center_path(path.poses, validity, settings.path_resolution))
    sequencer = StanceSequencer(robot, validity, settings)
    return sequencer, sequencer.sequence(path)


@pytest.mark.slow
def test_a_36_cm_gap_is_crossed_by_stretched_swings(robot):
    from scenarios.families import benchmark_suite

    # gaps_00: gaps of 36 and 34 cm, steps of at least 46 cm between the edge margins. No torso position
    # reaches both ends of such a step with the centre of mass over the other three feet within the
    # standing reach: the crawl search spent its budget here before the swing test.
    scenario = dict((s.name, s) for _, s in benchmark_suite(8))["gaps_00"]
    sequencer, sequence = _crawl(robot, scenario)
    swings = [step for step in sequence.steps if step.test == "swing"]
    assert swings
    assert len(swings) < 0.5 * len(sequence.steps)  # only where a plain step fails
    longest = max(np.linalg.norm(s.foothold[:2] - s.footholds_before[s.leg, :2]) for s in swings)
    assert longest > 0.46 + 1e-9
    for step in sequence.steps:
        _assert_step_is_feasible(sequencer, step)
    assert sequence.stats().swing_steps == len(swings)
    # with the swing's reach no longer than the standing one, the same search fails
    settings = PlannerSettings.for_robot(
        "anymal_c", swing_reach_forward=PlannerSettings.for_robot("anymal_c").reach_forward
    )
    with pytest.raises(PlanningError, match="stance_expansions"):
        _crawl(robot, scenario, settings)


def test_the_swing_test_is_used_only_where_the_standing_one_fails(robot, reference_crawl):
    sequencer, sequence, _ = reference_crawl
    for step in sequence.steps[:6]:
        before, leg = step.footholds_before, step.leg
        standing = sequencer.transition(
            step.torso_pose,
            before,
            leg,
            step.foothold,
            step.region,
            step.torso_pose,
            step.torso_tilt,
            "standing",
        )
        anyway = sequencer.transition(
            step.torso_pose, before, leg, step.foothold, step.region, step.torso_pose, step.torso_tilt, "any"
        )
        if standing.step is not None:  # "any" takes the standing step when there is one
            np.testing.assert_array_equal(anyway.step.torso_pose, standing.step.torso_pose)
            assert anyway.step.touchdown_xy is None
    with pytest.raises(ValueError, match="reach"):
        step = sequence.steps[0]
        sequencer.transition(
            step.torso_pose,
            step.footholds_before,
            step.leg,
            step.foothold,
            0,
            step.torso_pose,
            np.zeros(2),
            "far",
        )


@pytest.mark.slow
def test_the_torso_crouches_under_a_bar_pitching_cannot_pass(robot):
    from scenarios.families import benchmark_suite

    # overhead_01: a bar 0.56 m over the walkway. The level torso needs its base 0.592 m up there
    # (0.368 m, the lowest within leg_height_min, plus the lidar cage and the clearance), and pitching
    # raises the hips it lowers the cage by.
    scenario = dict((s.name, s) for _, s in benchmark_suite(8))["overhead_01"]
    settings = PlannerSettings.for_robot("anymal_c")
    sequencer, sequence = _crawl(robot, scenario, settings)
    workspace = sequencer.workspace
    lowest = np.inf
    for step in sequence.steps:
        rotation = (
            rotation_z(step.torso_pose[3]) @ rotation_y(step.torso_tilt[1]) @ rotation_x(step.torso_tilt[0])
        )
        assert (
            sequencer.validity.distance.min_distance(step.torso_pose[:3], rotation)
            >= settings.torso_clearance - 1e-9
        )
        heights = workspace.leg_heights(step.torso_pose, step.footholds_before, np.arange(4), step.torso_tilt)
        lowest = min(lowest, float(heights.min()))
        scale = sequencer.crouch_reach_scale(heights)
        offsets = (
            step.footholds_before[:, :2] - workspace.nominal_feet_xy(step.torso_pose)
        ) @ planar_rotation(step.torso_pose[3])
        # a crouched leg keeps within its shrunk ellipse
        crouched = heights < workspace.height_min
        assert np.all(
            np.linalg.norm(offsets / workspace.reach_xy, axis=1)[crouched] <= scale[crouched] + 1e-9
        )
    assert lowest < settings.leg_height_min  # it crouched
    assert lowest >= settings.leg_height_min - 0.05 - 1e-9


def test_the_crouch_reach_scale_shrinks_linearly_below_the_height_range(robot, reference_crawl):
    sequencer = reference_crawl[0]
    low = sequencer.workspace.height_min
    scale = sequencer.crouch_reach_scale(np.array([low + 0.1, low, low - 0.025, low - 0.05, low - 0.2]))
    np.testing.assert_allclose(scale, [1.0, 1.0, 0.825, 0.65, 0.65])
