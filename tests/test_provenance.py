"""The planner's provenance, typed (``library.provenance``): exactly today's JSON, both ways, strictly."""

from __future__ import annotations

import copy
import json

import pytest

from library.errors import ProvenanceError
from library.provenance import (
    Attempt,
    NlpStats,
    PlanProvenance,
    PosePathStats,
    StanceStats,
    ValidationSummary,
    claimed_scenario_sha256,
    plan_provenance_of,
)

DOCUMENTED_ORDER = [
    "planner",
    "settings",
    "seed",
    "attempt_seed",
    "scenario_sha256",
    "steps",
    "knots",
    "pose_path",
    "stances",
    "nlp",
    "versions",
    "validation",
    "attempts",
    "timings_s",
    "planning_time_s",
]


def _provenance() -> PlanProvenance:
    return PlanProvenance(
        planner="cairn sampling+optimization (rrtconnect + crawl + ipopt refinement)",
        settings={"planner": "rrtconnect", "seed": 3, "time_limit": 60.0, "nlp_tolerance": 1e-06},
        seed=3,
        attempt_seed=123456,
        scenario_sha256="ab" * 32,
        steps=18,
        knots=92,
        pose_path=PosePathStats(states=121, validity_checks=745),
        stances=StanceStats(expansions=160, swing_steps=3, crouched_steps=1),
        nlp=NlpStats(status="Solve_Succeeded", iterations=11, variables=1656, constraints=1382),
        versions={"python": "3.11.9", "pin": "4.1.0"},
        validation=ValidationSummary(
            valid=True,
            min_com_margin_m=0.0327,
            min_torso_clearance_m=0.4085,
            min_leg_clearance_m=0.0292,
            leg_clearance_by_group_m={"hip": 0.4351, "shank": 0.0293, "foot": 0.0058},
        ),
        attempts=(
            Attempt(3, "stances", "no crawl follows the path"),
            Attempt(123456, "validation", "valid"),
        ),
        timings_s={"pose_path": 0.329, "stances": 1.4261, "refinement": 1.1133, "validation": 0.101},
        planning_time_s=2.9694,
    )


def test_to_dict_writes_the_documented_keys_in_order_and_from_dict_reads_them_back():
    provenance = _provenance()
    document = provenance.to_dict()
    assert list(document) == DOCUMENTED_ORDER
    assert document["attempts"][-1] == {"seed": 123456, "stage": "validation", "outcome": "valid"}
    assert document["pose_path"] == {"states": 121, "validity_checks": 745}
    assert document["stances"] == {"expansions": 160, "swing_steps": 3, "crouched_steps": 1}
    assert document["validation"]["leg_clearance_by_group_m"] == {
        "hip": 0.4351,
        "shank": 0.0293,
        "foot": 0.0058,
    }
    text = json.dumps(document, allow_nan=False)
    again = PlanProvenance.from_dict(json.loads(text))
    assert again == provenance and json.dumps(again.to_dict(), allow_nan=False) == text


def test_keys_the_planner_does_not_write_are_kept_after_its_own():
    document = {**_provenance().to_dict(), "tagged_by": "a test", "run": {"k": 2}}
    provenance = PlanProvenance.from_dict(document)
    assert provenance.extra == {"tagged_by": "a test", "run": {"k": 2}}
    assert list(provenance.to_dict()) == [*DOCUMENTED_ORDER, "tagged_by", "run"]
    assert provenance.to_dict() == document
    with pytest.raises(ValueError, match=r"keys \['seed'\] are the planner's fields"):
        PlanProvenance(**{**_provenance().__dict__, "extra": {"seed": 1}})


def test_the_object_is_frozen_and_owns_copies_of_its_dicts():
    settings = {"seed": 1}
    provenance = PlanProvenance(**{**_provenance().__dict__, "settings": settings})
    settings["seed"] = 2
    assert provenance.settings == {"seed": 1}
    with pytest.raises(AttributeError):
        provenance.seed = 4  # type: ignore[misc]
    document = provenance.to_dict()
    document["settings"]["seed"] = 9
    assert provenance.settings == {"seed": 1}


def _without(document: dict, dotted: str) -> dict:
    spoiled = copy.deepcopy(document)
    *parents, last = dotted.split(".")
    target = spoiled
    for key in parents:
        target = target[key]
    del target[last]
    return spoiled


def _with(document: dict, dotted: str, value: object) -> dict:
    spoiled = copy.deepcopy(document)
    *parents, last = dotted.split(".")
    target = spoiled
    for key in parents:
        target = target[int(key)] if isinstance(target, list) else target[key]
    target[last] = value
    return spoiled


@pytest.mark.parametrize(
    ("spoil", "message"),
    [
        (lambda d: _without(d, "seed"), r"provenance\.seed: missing, expected it in a plan's provenance"),
        (lambda d: _without(d, "nlp.status"), r"provenance\.nlp\.status: missing"),
        (lambda d: _with(d, "seed", True), r"provenance\.seed: got True, expected an integer"),
        (lambda d: _with(d, "steps", 1.5), r"provenance\.steps: got 1\.5, expected an integer"),
        (lambda d: _with(d, "planner", 3), r"provenance\.planner: got 3, expected a string"),
        (lambda d: _with(d, "settings", []), r"provenance\.settings: got list, expected an object"),
        (lambda d: _with(d, "versions", {"pin": 4}), r"provenance\.versions\.pin: got 4, expected a version"),
        (lambda d: _with(d, "attempts", []), r"provenance\.attempts: got list, expected a non-empty list"),
        (lambda d: _with(d, "attempts", [{"seed": 1}]), r"provenance\.attempts\[0\]\.stage: missing"),
        (lambda d: _with(d, "timings_s", {"stances": "1"}), r"provenance\.timings_s\.stances: got '1'"),
        (lambda d: _with(d, "planning_time_s", float("nan")), r"provenance\.planning_time_s: got nan"),
        (lambda d: _with(d, "validation.valid", 1), r"provenance\.validation\.valid: got 1, expected true"),
        (
            lambda d: _with(d, "scenario_sha256", "abc"),
            r"provenance\.scenario_sha256: got 'abc', expected a sha256",
        ),
    ],
)
def test_from_dict_is_strict_and_names_the_key_and_what_was_expected(spoil, message):
    with pytest.raises(ProvenanceError, match=message) as raised:
        PlanProvenance.from_dict(spoil(_provenance().to_dict()))
    assert raised.value.exit_code == 2


def test_a_margin_may_be_null_as_the_validator_leaves_it():
    document = _with(_provenance().to_dict(), "validation.min_leg_clearance_m", None)
    assert PlanProvenance.from_dict(document).validation.min_leg_clearance_m is None


def test_another_tools_provenance_is_not_a_plans_and_its_claimed_scenario_is_still_read():
    assert plan_provenance_of({}) is None and plan_provenance_of({"planner": "by hand"}) is None
    assert plan_provenance_of(_provenance().to_dict()) == _provenance()
    assert claimed_scenario_sha256({"scenario_sha256": "ab" * 32}) == "ab" * 32
    assert claimed_scenario_sha256({"scenario_sha256": 5}) is None and claimed_scenario_sha256({}) is None
    with pytest.raises(ProvenanceError, match="provenance: got list, expected an object"):
        PlanProvenance.from_dict([])  # type: ignore[arg-type]


def test_the_summary_of_a_report_rounds_the_groups_as_the_planner_writes_them():
    class Report:
        valid = True
        min_com_margin_m = 0.0327857
        min_torso_clearance_m = 0.40856
        min_leg_clearance_m = 0.029294
        leg_clearance_by_group_m = {"hip": 0.435123, "foot": 0.00581}  # noqa: RUF012

    summary = ValidationSummary.from_report(Report())
    assert summary.to_dict() == {
        "valid": True,
        "min_com_margin_m": 0.0327857,
        "min_torso_clearance_m": 0.40856,
        "min_leg_clearance_m": 0.029294,
        "leg_clearance_by_group_m": {"hip": 0.4351, "foot": 0.0058},
    }


@pytest.mark.slow
def test_a_real_plans_provenance_round_trips_exactly(flat_scenario):
    from library.motion import motion_to_json
    from planner.pipeline import effective_settings, plan

    result = plan(flat_scenario, effective_settings(flat_scenario))
    document = result.motion.provenance
    typed = PlanProvenance.from_dict(document)
    assert typed.to_dict() == document and list(document) == DOCUMENTED_ORDER
    assert json.dumps(typed.to_dict()) == json.dumps(document)
    assert result.provenance == typed and typed.extra == {}
    assert typed.validation == ValidationSummary.from_report(result.report)
    assert typed.attempts == result.attempts and typed.scenario_sha256 == flat_scenario.content_sha256
    assert '"provenance": ' + json.dumps(document) in motion_to_json(result.motion)


def test_stances_of_a_motion_planned_before_the_step_counts_read_as_zero():
    document = _provenance().to_dict()
    document["stances"] = {"expansions": 160}
    stances = PlanProvenance.from_dict(document).stances
    assert (stances.expansions, stances.swing_steps, stances.crouched_steps) == (160, 0, 0)
    document["stances"] = {"expansions": 160, "swing_steps": "3"}
    with pytest.raises(ProvenanceError, match="swing_steps"):
        PlanProvenance.from_dict(document)
