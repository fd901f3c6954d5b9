"""The whole planner: plans pass the independent validator, deterministically."""

import dataclasses

import numpy as np
import pytest

from library.motion import motion_to_dict
from library.validator import validate_motion
from planner.errors import PlanningError
from planner.pipeline import STAGES, attempt_seed, effective_settings, plan
from planner.settings import MAX_SEED
from scenarios.families import benchmark_suite
from scenarios.generator import generate
from scenarios.reader import load_scenario
from scenarios.scaling import scaled_for_robot

from .conftest import GAP_07, PLATFORM, SCENARIOS, make_scenario

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def reference_plan(reference_scenario):
    return plan(reference_scenario, effective_settings(reference_scenario))


def _without_timings(motion):
    document = motion_to_dict(motion)
    provenance = document["provenance"]
    for key in ("timings_s", "planning_time_s"):
        provenance.pop(key)
    return document


def test_reference_plan_passes_the_validator(reference_plan, reference_scenario):
    report = validate_motion(reference_plan.motion, reference_scenario)
    assert report.valid, report.summary()
    assert report.min_com_margin_m >= 0.02
    assert set(reference_plan.stage_times_s) == set(STAGES)


def test_reference_plan_is_sampled_densely_and_starts_and_ends_right(reference_plan, reference_scenario):
    motion = reference_plan.motion
    assert np.diff(motion.t).max() <= 0.05
    np.testing.assert_allclose(motion.base_position[0], reference_scenario.start.position, atol=1e-9)
    goal = reference_scenario.goal.base
    assert np.hypot(*(motion.base_position[-1, :2] - [goal.x, goal.y])) <= 1e-6
    assert motion.contact.sum(axis=1).min() == 3


def test_provenance_names_planner_settings_seed_timings_and_versions(reference_plan):
    provenance = reference_plan.motion.provenance
    assert provenance["seed"] == 0 and "rrtconnect" in provenance["planner"]
    assert set(provenance["timings_s"]) == set(STAGES)
    assert {"ompl", "coal", "casadi", "pin"} <= set(provenance["versions"])
    assert provenance["settings"]["shift_duration"] > 0


def test_same_seed_same_motion_apart_from_timings(reference_plan, reference_scenario):
    again = plan(reference_scenario, effective_settings(reference_scenario))
    assert _without_timings(again.motion) == _without_timings(reference_plan.motion)


@pytest.mark.parametrize("name", ["flat", "step_up_down"])
def test_packaged_scenarios_plan_valid_motions(name):
    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    result = plan(scenario, effective_settings(scenario))
    assert validate_motion(result.motion, scenario).valid


@pytest.mark.parametrize("seed", [1, 2])
def test_generated_stone_fields_of_moderate_difficulty_plan(seed):
    scenario = generate("stones", seed, "moderate")
    result = plan(scenario, effective_settings(scenario))
    assert validate_motion(result.motion, scenario).valid


def test_overhead_bar_makes_the_torso_duck():
    scenario = generate("overhead", 0, "moderate")
    result = plan(scenario, effective_settings(scenario))
    bar = next(box for box in scenario.terrain.boxes if not box.steppable and box.bottom_z > 0.3)
    under = np.abs(result.motion.base_position[:, 0] - bar.center[0]) < 0.1
    assert result.motion.base_position[under, 2].max() < bar.bottom_z - 0.19
    assert result.report.valid


def test_go2s_thighs_that_meet_a_bar_are_held_under_it():
    # Go2 ducking under the generalization suite's overhead_01 (scaled to it): its hind thighs rise to the bar
    # in every crawl, so the plan is valid only through the NLP that holds the upper legs under it.
    scenario = next(s for _, s in benchmark_suite(8) if s.name == "overhead_01")
    scenario = scaled_for_robot(scenario, "go2")
    result = plan(scenario, effective_settings(scenario))
    assert result.report.valid
    assert result.report.min_leg_clearance_m >= 0.01


def test_a_gap_wider_than_a_step_fails_at_once_with_that_reason():
    scenario = make_scenario(boxes=GAP_07, goal="[2.1, 0, 0.5, 0]")
    with pytest.raises(PlanningError, match="no crawl exists at this resolution") as error:
        plan(scenario, effective_settings(scenario))
    assert error.value.stage == "stances" and not error.value.cut_short and error.value.attempts == ()


def test_attempts_are_recorded_and_a_failed_plan_names_them():
    island = (
        PLATFORM
        + """
[[terrain.boxes]]
center = [1.6, 0.0, -0.15]
size = [0.3, 1.2, 0.3]
steppable = false
"""
    )
    scenario = make_scenario(boxes=island, goal="[1.0, 0, 0.5, 0]")
    settings = effective_settings(scenario, {"attempts": 2, "pose_path_checks": 300, "stance_expansions": 5})
    with pytest.raises(PlanningError, match=r"\(the last of 2 attempts\)") as error:
        plan(scenario, settings)
    assert len(error.value.attempts) == 2


def test_the_plan_records_its_attempts_and_leg_clearances(reference_plan):
    provenance = reference_plan.motion.provenance
    assert provenance["attempts"][-1] == {
        "seed": provenance["attempt_seed"],
        "stage": "validation",
        "outcome": "valid",
    }
    assert [a.to_dict() for a in reference_plan.attempts] == provenance["attempts"]
    assert provenance["validation"]["min_leg_clearance_m"] >= 0.01
    assert set(provenance["validation"]["leg_clearance_by_group_m"]) >= {"hip", "thigh", "knee", "shank"}
    assert 0 < provenance["stances"]["expansions"] <= provenance["settings"]["stance_expansions"]


def test_attempt_seeds_are_derived_deterministically():
    seeds = [attempt_seed(7, k) for k in range(6)]
    assert seeds[0] == 7 and len(set(seeds)) == 6 and seeds == [attempt_seed(7, k) for k in range(6)]
    assert all(0 <= seed <= MAX_SEED for seed in seeds)


def test_impossible_goal_names_the_stage():
    scenario = make_scenario(boxes=PLATFORM, goal="[4.0, 0, 0.5, 0]")
    with pytest.raises(PlanningError) as error:
        plan(scenario, effective_settings(scenario, {"time_limit": 2.0}))
    assert error.value.stage == "pose_path"


def test_scenario_planner_table_overrides_defaults():
    scenario = make_scenario(boxes=PLATFORM, extra="[planner]\nseed = 7\nstride = 0.3\n")
    settings = effective_settings(scenario, {"time_limit": 3.0})
    assert settings.seed == 7 and settings.stride == 0.3 and settings.time_limit == 3.0


def test_no_pose_path_is_searched_twice_across_attempts(monkeypatch):
    from planner.stances import StanceSequencer
    from scenarios.families import gaps

    searched: list[bytes] = []
    sequence = StanceSequencer.sequence

    def recording(self, path, clock=None):
        searched.append(path.poses.tobytes())
        return sequence(self, path, clock)

    monkeypatch.setattr(StanceSequencer, "sequence", recording)
    scenario = gaps(0)  # a crawl exists but not within 40 tested steps
    settings = effective_settings(scenario, {"attempts": 3, "stance_expansions": 40})
    with pytest.raises(PlanningError, match="budget of 40 tested steps") as error:
        plan(scenario, settings)
    assert len(error.value.attempts) == 3
    # Each attempt's centred and sampled paths, less those an earlier attempt searched already.
    assert 2 <= len(searched) <= 6 and len(set(searched)) == len(searched)


def test_the_plans_report_is_the_final_motions_and_its_provenance_is_typed(
    reference_plan, reference_scenario
):
    from library.motion import motion_content_sha256
    from library.provenance import PlanProvenance, ValidationSummary

    report = reference_plan.report
    assert report.motion_sha256 == motion_content_sha256(reference_plan.motion)  # with its provenance written
    assert report.scenario_sha256 == reference_scenario.content_sha256
    typed = reference_plan.provenance
    assert isinstance(typed, PlanProvenance) and typed.to_dict() == reference_plan.motion.provenance
    assert typed.validation == ValidationSummary.from_report(report)
    assert typed.attempts == reference_plan.attempts and typed.seed == 0


@pytest.mark.parametrize(("robot_id", "height"), [("go2", 0.5), ("anymal_c", 0.28)])
def test_a_torso_height_the_robot_cannot_stand_at_is_refused_naming_its_range(robot_id, height):
    from planner.errors import StanceHeightError

    scenario = make_scenario(boxes=PLATFORM, start=f"[0, 0, {height}, 0]", goal=f"[0.3, 0, {height}, 0]")
    scenario = dataclasses.replace(scenario, robot=robot_id)
    with pytest.raises(
        StanceHeightError, match=rf"the start torso is {height:.3f} m .* {robot_id} stands at"
    ) as e:
        plan(scenario, effective_settings(scenario))
    assert e.value.exit_code == 2 and "cairn scenario scale" in str(e.value)
