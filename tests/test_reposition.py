"""Reposition tasks: given footholds to given footholds, one foot at a time, validated."""

import numpy as np
import pytest

from library.provenance import PlanProvenance
from library.validator import validate_motion
from planner.errors import PlanningError
from planner.pipeline import effective_settings, plan
from planner.reposition import SNAP_HEIGHT, snap_footholds
from planner.sampler import PoseValidity
from planner.settings import PlannerSettings
from planner.stances import StanceSequencer, Transition

from .conftest import make_scenario

FLAT = "ground_height = 0.0\nground_steppable = true"
PIT = """ground_height = -0.6
ground_steppable = false

[[terrain.boxes]]
center = [0.0, 0.0, -0.15]
size = [1.0, 1.2, 0.3]
"""
"""A 1.0 m x 1.2 m platform (top at 0) over a pit: footholds 5 cm inside its edges, |x| <= 0.45 m."""


def _nominal(robot, x: float = 0.0, top: float = 0.0) -> np.ndarray:
    """The nominal stance of a level torso at ``(x, 0)``, heading 0, over a top at height ``top``."""
    feet = robot.standing_foot_positions_base.copy()
    feet[:, 0] += x
    feet[:, 2] = top + 0.0075
    return feet


def _toml(feet: np.ndarray) -> str:
    return "[" + ", ".join(f"[{x!r}, {y!r}, {z!r}]" for x, y, z in feet.tolist()) + "]"


def _reposition(start_feet, goal_feet, goal_x: float = 0.05, ground: str = FLAT, frame: str = "relative"):
    task = f"""
[task]
kind = "reposition"
frame = "{frame}"
feet_start = {_toml(start_feet)}
feet_goal = {_toml(goal_feet)}
"""
    return make_scenario(
        start="[0.0, 0.0, 0.5, 0.0]", goal=f"[{goal_x}, 0.0, 0.5, 0.0]", ground=ground, extra=task
    )


def _swings(contact: np.ndarray) -> list[int]:
    """Per foot, how many times it leaves contact."""
    return [int(np.sum(np.diff(contact[:, leg].astype(int)) == -1)) for leg in range(4)]


@pytest.fixture(scope="module")
def two_feet(robot):
    """LF 10 cm forward, RH 5 cm outwards, the torso 5 cm forward: ``(scenario, result, start, goal)``."""
    start = _nominal(robot)
    goal = start.copy()
    goal[0, 0] += 0.10
    goal[3, 1] -= 0.05
    scenario = _reposition(start, goal)
    return scenario, plan(scenario, effective_settings(scenario), robot=robot), start, goal


def test_a_reposition_plans_a_valid_motion_from_the_start_to_the_goal_footholds(two_feet, robot):
    scenario, result, start, goal = two_feet
    motion = result.motion
    report = validate_motion(motion, scenario, robot)
    assert report.valid, report.summary()
    np.testing.assert_allclose(motion.foot_positions[0], start, atol=2e-3)
    np.testing.assert_allclose(motion.foot_positions[-1], goal, atol=2e-3)
    np.testing.assert_allclose(motion.base_position[-1, :2], [0.05, 0.0], atol=1e-6)
    assert motion.frame == "relative"


def test_exactly_the_moved_feet_swing_and_the_others_never_leave_contact(two_feet):
    _, result, _, _ = two_feet
    motion = result.motion
    assert _swings(motion.contact) == [1, 0, 0, 1]  # LF, RF, LH, RH
    for leg in (1, 2):  # RF and LH stay put
        assert motion.contact[:, leg].all()
        assert np.abs(motion.foot_positions[:, leg] - motion.foot_positions[0, leg]).max() < 1e-6
    assert motion.contact.sum(axis=1).min() == 3
    assert sorted(step.leg for step in result.sequence.steps) == [0, 3]


def test_a_reposition_has_a_full_provenance(two_feet):
    _, result, _, _ = two_feet
    provenance = PlanProvenance.from_dict(result.motion.provenance)
    assert "reposition" in provenance.planner
    assert provenance.steps == 2 and provenance.knots == 2 + 5 * 2
    assert provenance.pose_path.states == result.pose_path.shape[0] == 4  # start, two swings, goal
    assert provenance.stances.expansions >= 2
    assert provenance.nlp.status == "Solve_Succeeded" and provenance.nlp.variables == 18 * provenance.knots
    assert provenance.validation.valid
    assert [a.to_dict() for a in provenance.attempts] == [
        {"seed": 0, "stage": "validation", "outcome": "valid"}
    ]
    assert set(provenance.timings_s) == {"pose_path", "stances", "refinement", "validation"}
    assert {"casadi", "pin"} <= set(provenance.versions)
    assert provenance.settings == PlannerSettings.for_robot("anymal_c").to_dict()


def test_equal_stances_give_a_torso_shift_without_a_step(robot):
    start = _nominal(robot)
    scenario = _reposition(start, start.copy(), goal_x=0.03, frame="world")
    result = plan(scenario, effective_settings(scenario), robot=robot)
    motion = result.motion
    assert validate_motion(motion, scenario, robot).valid
    assert motion.contact.all()  # no swing
    assert result.sequence.steps == () and motion.frame == "world"
    np.testing.assert_allclose(motion.foot_positions[-1], start, atol=1e-6)
    assert motion.base_position[-1, 0] == pytest.approx(0.03, abs=1e-6)


def test_a_foothold_over_the_pit_is_refused_naming_the_foot(robot):
    start = _nominal(robot)  # x = +-0.36: on the platform
    goal = start.copy()
    goal[0, 0] += 0.15  # LF to x = 0.51: beyond the platform's edge margin, over the pit
    scenario = _reposition(start, goal, ground=PIT)
    with pytest.raises(PlanningError) as error:
        plan(scenario, effective_settings(scenario), robot=robot)
    assert error.value.stage == "stances"
    assert "LF foot's goal foothold" in error.value.reason and "over no steppable top" in error.value.reason
    assert error.value.attempts == (error.value.reason,)


def test_start_footholds_a_little_off_the_top_are_snapped_and_further_ones_refused(robot):
    start = _nominal(robot)
    scenario = _reposition(start, start.copy(), ground=PIT)
    validity = PoseValidity(robot, scenario, PlannerSettings.for_robot("anymal_c"))
    given = start.copy()
    given[2, 2] += 0.015  # LH 1.5 cm above the top: snapped onto it
    given[1, 2] -= 0.01  # RF 1 cm below it
    snapped = snap_footholds(given, validity, "start")
    np.testing.assert_allclose(snapped.footholds, start, atol=1e-12)
    assert snapped.regions == (0, 0, 0, 0)
    given[3, 2] += SNAP_HEIGHT + 0.01  # RH 3 cm above: refused
    with pytest.raises(
        PlanningError, match=r"RH foot's start foothold .* is 0\.030 m above the steppable top"
    ):
        snap_footholds(given, validity, "start")


def test_a_foothold_out_of_reach_is_refused_naming_the_foot(robot):
    start = _nominal(robot)
    goal = start.copy()
    goal[1, 1] -= 0.25  # RF 25 cm outwards: beyond the goal pose's reach (0.17 m across)
    scenario = _reposition(start, goal)
    with pytest.raises(PlanningError, match="does not reach the RF foot's goal foothold") as error:
        plan(scenario, effective_settings(scenario), robot=robot)
    assert error.value.stage == "stances"


def test_the_order_is_chosen_per_step_when_the_crawl_order_fails(robot, monkeypatch):
    start = _nominal(robot)
    goal = start.copy()
    goal[0, 0] += 0.10
    goal[3, 1] -= 0.05
    scenario = _reposition(start, goal)
    settings = PlannerSettings.for_robot("anymal_c")
    sequencer = StanceSequencer(robot, PoseValidity(robot, scenario, settings), settings)
    pose = np.array([0.0, 0.0, 0.5, 0.0])
    target = np.array([0.05, 0.0, 0.5, 0.0])

    def preferred(k, n):
        return pose + (k + 1) / (n + 1) * (target - pose)

    free = sequencer.step_to_stance(start, goal, preferred, target, pose)
    assert [step.leg for step in free.steps] == [0, 3]  # the crawl order: LF before RH
    original = StanceSequencer.transition

    def lf_only_after_rh(self, pose, before, leg, foothold, region, parent_pose, parent_tilt):
        if leg == 0 and np.allclose(before[3], start[3]):
            return Transition(None, 0, "blocked for the test")
        return original(self, pose, before, leg, foothold, region, parent_pose, parent_tilt)

    monkeypatch.setattr(StanceSequencer, "transition", lf_only_after_rh)
    chosen = sequencer.step_to_stance(start, goal, preferred, target, pose)
    assert [step.leg for step in chosen.steps] == [3, 0]
    np.testing.assert_allclose(chosen.steps[-1].footholds_after, goal)
    assert chosen.tested == free.tested + 1

    def never(self, pose, before, leg, foothold, region, parent_pose, parent_tilt):
        return Transition(None, 0, "blocked for the test")

    monkeypatch.setattr(StanceSequencer, "transition", never)
    with pytest.raises(
        PlanningError, match=r"reposition: no order .*: the (LF|RH) foot cannot step .*blocked"
    ):
        sequencer.step_to_stance(start, goal, preferred, target, pose, what="reposition")


def test_a_moving_foots_goal_next_to_a_riser_is_refused(robot):
    start = _nominal(robot)
    goal = start.copy()
    goal[0, 0] += 0.10  # LF to x = 0.46, 6 cm from a 20 cm block: its shank would touch it
    riser = """
[[terrain.boxes]]
center = [0.62, 0.25, 0.1]
size = [0.2, 0.2, 0.2]
steppable = false
"""
    scenario = _reposition(start, goal, ground=FLAT + "\n" + riser)
    with pytest.raises(
        PlanningError, match=r"the LF foot's goal foothold .* within 0.12 m of higher terrain"
    ):
        plan(scenario, effective_settings(scenario), robot=robot)
