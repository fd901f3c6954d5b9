"""The service's plan path without zenoh: a worker's outcome carries its report, and the store takes it.

The service's own end-to-end tests (``tests/test_service.py``) run the real ``cairn serve``; here its plan
steps are driven in-process (no session is opened), with a real worker process and a real library.
"""

from __future__ import annotations

import dataclasses
import threading
import time

import pytest

from library.motion import motion_content_sha256, motion_from_json, motion_to_json
from library.plan_workers import PlanJob, PlanOutcome, WorkerPool
from library.planning import plan_request
from library.service import RECENT_PLANS, PlanService, ServiceConfig, _PlanTask
from library.store import Library
from planner.backend import PlannerBackend
from scenarios.reader import resolve_scenario


@pytest.fixture(scope="module")
def flat():
    return resolve_scenario("flat")


@pytest.fixture(scope="module")
def planned(flat):
    return PlannerBackend().plan(flat, PlannerBackend().settings(flat, {}))


def _service(tmp_path, *, allow_store: bool) -> PlanService:
    library = Library(tmp_path / "library.sqlite3")
    return PlanService(ServiceConfig(listen=(), allow_store=allow_store), PlannerBackend(), library)


def _task(flat, name: str | None = None) -> _PlanTask:
    request = plan_request(PlannerBackend(), flat, {"time_limit": 60.0}, name)
    job = PlanJob(flat.text, flat.source, request.settings, name)
    return _PlanTask(None, request, job, time.monotonic() + 60.0, None)  # type: ignore[arg-type]


def test_a_stored_plan_keeps_the_workers_report_and_answers_from_the_library_after(tmp_path, flat, planned):
    service = _service(tmp_path, allow_store=True)
    try:
        task = _task(flat)
        marked = dataclasses.replace(planned.report, min_com_margin_m=0.0444)  # not what the store would make
        answer = service._keep(task, motion_to_json(planned.motion), marked)
        entry = service.library.get("flat")
        assert answer == entry.motion_json and entry.plan_key == task.request.key
        assert entry.checked and entry.validation["min_com_margin_m"] == 0.0444
        assert entry.scenario_text == flat.text
        assert service._cached(task.request) == (entry.motion_json, f"the library ({entry.reference})")
    finally:
        service.library.close()


def test_a_plan_not_stored_is_remembered_in_memory_only(tmp_path, flat, planned):
    service = _service(tmp_path, allow_store=False)
    try:
        task = _task(flat)
        text = motion_to_json(planned.motion)
        assert service._keep(task, text, planned.report) == text
        assert service.library.list() == [] and service._cached(task.request) == (text, "memory")
        assert service._cached(_task(flat, name="walk").request) is None  # a name asks for the library
        assert RECENT_PLANS == 64
    finally:
        service.library.close()


@pytest.mark.slow
def test_a_workers_outcome_carries_the_report_of_its_motion(flat):
    pool = WorkerPool(1)
    stopping = threading.Event()
    pool.start(stopping)
    try:
        settings = PlannerBackend().settings(flat, {"seed": 2})
        outcome = pool.run(PlanJob(flat.text, flat.source, settings), time.monotonic() + 120.0, stopping)
    finally:
        pool.stop()
    assert outcome.error_type is None and outcome.report is not None and outcome.report.valid
    motion = motion_from_json(outcome.motion_json)
    assert outcome.report.motion_sha256 == motion_content_sha256(motion)
    assert outcome.report.scenario_sha256 == flat.content_sha256


def test_an_outcome_holds_a_report_only_with_its_motion():
    with pytest.raises(ValueError, match=r"PlanOutcome\.report: expected the ValidationReport of its motion"):
        PlanOutcome(None, report=object(), error_type="X")  # type: ignore[arg-type]
