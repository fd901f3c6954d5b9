"""The plan steps the CLI, the service and the batch share (``library.planning``): request, fetch, store.

The backend is the real planner's settings with one real plan of the packaged ``flat`` scenario (and of the
``crouch`` primitive for ANYmal C and Go2), handed out again by a counting backend, so each path says whether
it planned.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from library.errors import ReportMismatchError
from library.motion import motion_to_json
from library.planning import (
    PlannerUnavailableError,
    PlanRequest,
    fetch_plan,
    plan_key,
    plan_or_fetch,
    plan_request,
    store_plan,
)
from library.store import Library
from planner.backend import PlannerBackend
from planner.pipeline import PlanResult
from robots.model import load_robot
from scenarios.reader import resolve_scenario

from .service_helpers import crouch_plan, crouch_scenario


@pytest.fixture(scope="module")
def flat():
    return resolve_scenario("flat")


@pytest.fixture(scope="module")
def planned(flat) -> PlanResult:
    return PlannerBackend().plan(flat, PlannerBackend().settings(flat, {}))


class CountingBackend:
    """The real settings; ``plan`` hands out a plan made once (renamed as asked) and counts the calls."""

    def __init__(self, result: PlanResult, report: Any = None) -> None:
        self.result = result
        self.report = result.report if report is None else report
        self.plans: list[tuple[str, dict[str, Any], str | None]] = []

    def settings(self, scenario, overrides):
        return PlannerBackend().settings(scenario, overrides)

    def plan(self, scenario, settings, name=None):
        self.plans.append((scenario.name, dict(settings), name))
        motion = self.result.motion if name is None else dataclasses.replace(self.result.motion, name=name)
        return dataclasses.replace(self.result, motion=motion, report=self.report)


@pytest.fixture
def library(tmp_path):
    with Library(tmp_path / "library.sqlite3") as opened:
        yield opened


def test_the_first_request_plans_and_stores_with_the_planners_report_then_the_library_answers(
    library, planned, flat
):
    # A report the validator would not make: stored as given, so the store took it and did not validate.
    backend = CountingBackend(planned, dataclasses.replace(planned.report, min_com_margin_m=0.0777))
    entry, cached = plan_or_fetch(library, backend, flat, {"seed": 0})
    assert not cached and len(backend.plans) == 1 and entry.reference == "flat@1"
    assert entry.checked and entry.validation["min_com_margin_m"] == 0.0777
    assert entry.scenario_text == flat.text and entry.scenario_sha256 == flat.content_sha256
    assert entry.plan_key == plan_key(flat.content_sha256, backend.settings(flat, {"seed": 0}), "anymal_c")
    again, cached = plan_or_fetch(library, backend, flat, {"seed": 0, "time_limit": 5.0})  # not keyed
    assert cached and again == entry and len(backend.plans) == 1


def test_other_settings_or_another_name_plan_again(library, planned, flat):
    backend = CountingBackend(planned)
    first, _ = plan_or_fetch(library, backend, flat, {})
    other, cached = plan_or_fetch(library, backend, flat, {"seed": 5})
    assert not cached and other.plan_key != first.plan_key
    named, cached = plan_or_fetch(library, backend, flat, {}, name="walk")
    assert not cached and named.reference == "walk@1" and named.plan_key == first.plan_key
    assert backend.plans[-1][2] == "walk" and len(backend.plans) == 3
    assert plan_or_fetch(library, backend, flat, {}, name="walk") == (named, True)
    assert plan_or_fetch(library, backend, flat, {}) == (named, True)  # any name does without one


def test_a_foreign_report_from_the_backend_is_refused_and_nothing_is_stored(library, planned, flat):
    foreign = dataclasses.replace(planned.report, scenario_sha256="0" * 64)
    with pytest.raises(ReportMismatchError, match="the scenario: the report is for sha256 0000"):
        plan_or_fetch(library, CountingBackend(planned, foreign), flat, {})
    assert library.list() == []


def test_the_halves_work_apart_as_the_service_uses_them(library, planned, flat):
    backend = CountingBackend(planned)
    request = plan_request(backend, flat, {"seed": 0}, name=None)
    assert request.key == plan_key(flat.content_sha256, request.settings, "anymal_c")
    assert fetch_plan(library, request) is None
    entry = store_plan(library, request, planned.motion, planned.report)
    assert fetch_plan(library, request) == entry
    assert fetch_plan(library, dataclasses.replace(request, name="other")) is None
    by_text = store_plan(library, request, motion_to_json(planned.motion), None)  # validated by the store
    assert by_text.reference == "flat@2" and by_text.validation == entry.validation
    assert fetch_plan(library, request) == by_text  # the latest with the key


def test_no_backend_and_a_scenario_built_in_memory_are_errors_saying_what_was_expected(library, flat):
    with pytest.raises(PlannerUnavailableError, match="no planner backend is installed") as raised:
        plan_or_fetch(library, None, flat, {})
    assert raised.value.exit_code == 2
    in_memory = dataclasses.replace(flat, content_sha256="", text=None)
    with pytest.raises(
        ValueError, match=r"has no content digest \(built in memory\); expected a scenario read"
    ):
        PlanRequest(in_memory, {})
    with pytest.raises(ValueError, match=r"PlanRequest\.name: expected a non-empty string or None"):
        PlanRequest(flat, {}, name="")


# -- the robot is part of the key ----------------------------------------------------------------------------


def test_the_key_is_the_robots_and_its_models(library, planned, flat):
    request = plan_request(CountingBackend(planned), flat, {"seed": 0})
    model_sha256 = load_robot("anymal_c").model_sha256
    assert request.robot == "anymal_c" and request.model_sha256 == model_sha256
    key = plan_key(flat.content_sha256, request.settings, "anymal_c", model_sha256)
    assert request.key == key
    # An updated URDF or SRDF (another model digest) or another robot is another plan.
    assert plan_key(flat.content_sha256, request.settings, "anymal_c", "0" * 64) != key
    assert plan_key(flat.content_sha256, request.settings, "go2", model_sha256) != key
    stale = library.store(
        planned.motion, flat, plan_key=plan_key(flat.content_sha256, request.settings, "anymal_c", "0" * 64)
    )
    assert fetch_plan(library, request) is None  # planned with another model: not this request's plan
    assert library.find_by_plan_key(stale.plan_key) == stale


class TwoRobotBackend(CountingBackend):
    """Hands out the crouch plan of the scenario's robot."""

    def __init__(self, plans: dict[str, PlanResult]) -> None:
        super().__init__(plans["anymal_c"])
        self.by_robot = plans

    def plan(self, scenario, settings, name=None):
        self.result = self.by_robot[scenario.robot]
        self.report = self.result.report
        return super().plan(scenario, settings, name)


def test_the_same_primitive_for_two_robots_is_two_plans_of_one_name(library):
    scenarios = {robot: crouch_scenario(robot) for robot in ("anymal_c", "go2")}
    backend = TwoRobotBackend({robot: crouch_plan(robot) for robot in scenarios})
    entries = {}
    for robot, scenario in scenarios.items():
        entry, cached = plan_or_fetch(library, backend, scenario, {"seed": 0})
        assert not cached and (entry.reference, entry.robot) == ("crouch@1", robot)
        entries[robot] = entry
    assert entries["anymal_c"].plan_key != entries["go2"].plan_key
    for robot, scenario in scenarios.items():
        again, cached = plan_or_fetch(library, backend, scenario, {"seed": 0})
        assert cached and again == entries[robot]
        request = plan_request(backend, scenario, {"seed": 0}, name="crouch")
        assert fetch_plan(library, request) == entries[robot]
    assert len(backend.plans) == 2
    assert [(s.name, s.robot, s.version) for s in library.list()] == [
        ("crouch", "anymal_c", 1),
        ("crouch", "go2", 1),
    ]
