"""The zenoh plan service end to end: the real ``cairn serve`` in a subprocess, real clients, real SQLite.

Every service here listens on a free loopback port with multicast scouting off; clients connect to
that endpoint explicitly. Planning is expensive (the packaged ``flat`` scenario takes about 2 s), so a
module-scoped service with ``flat`` planned once serves the robustness and malformed-query tests.
"""

from __future__ import annotations

import json
import multiprocessing
import queue
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

from library.client import ServiceClient
from library.errors import RemoteInputError, ServiceError, ServiceUnavailableError
from library.motion import motion_to_json
from library.service import KEY_SERVICE_PREFIX, zenoh_config
from library.store import Library

from .conftest import SCENARIOS, scenario_text
from .service_helpers import (
    QUERY_KINDS,
    client_process,
    crouch_text,
    endpoint_of,
    error_document,
    free_port,
    kill_service,
    read_log,
    running_service,
    service_process,
    sha256,
    start_service,
    stop_service,
    wait_ready,
)
from .service_helpers import raw_session as open_raw_session

FLAT_TOML = SCENARIOS / "flat.toml"
PLAN_SEED = 0  # the seed the shared service's flat motion was planned with
CLIENTS = 4
QUERIES_PER_CLIENT = 100


@dataclass
class Populated:
    """The shared service: ``flat`` (seed :data:`PLAN_SEED`) stored as ``flat@1``."""

    process: subprocess.Popen
    endpoint: str
    library_path: Path
    port: int
    flat_json: str

    @property
    def flat_sha256(self) -> str:
        return sha256(self.flat_json)

    def log(self) -> str:
        return read_log(self.library_path, self.port)


@pytest.fixture(scope="module")
def populated(tmp_path_factory):
    library_path = tmp_path_factory.mktemp("service") / "library.sqlite3"
    port = free_port()
    with service_process(library_path, port) as (process, endpoint):
        with ServiceClient([endpoint], timeout=60.0) as client:
            flat_json = motion_to_json(client.plan(packaged="flat", seed=PLAN_SEED))
        yield Populated(process, endpoint, library_path, port, flat_json)


@pytest.fixture(scope="module")
def raw_session(populated):
    """A plain zenoh session connected to the shared service (no client-side checks)."""
    session = zenoh.open(zenoh_config((), [populated.endpoint], False))
    try:
        deadline = time.monotonic() + 20
        while not any(r.ok is not None for r in session.liveliness().get(f"{KEY_SERVICE_PREFIX}/*")):
            assert time.monotonic() < deadline, "the raw session never saw the service"
            time.sleep(0.05)
        yield session
    finally:
        session.close()


def _replies(session: zenoh.Session, selector: str, payload: bytes | None = None) -> list:
    return list(session.get(selector, payload=payload, timeout=10))


# -- 1. two processes, explicit endpoints: list, get, plan ---------------------------------------------


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_client_lists_gets_and_plans_on_a_service_in_another_process(tmp_path):
    library_path = tmp_path / "library.sqlite3"
    with running_service(library_path) as endpoint, ServiceClient([endpoint], timeout=60.0) as client:
        assert client.list() == []

        began = time.monotonic()
        planned = client.plan(packaged="flat", seed=3)
        first_s = time.monotonic() - began
        planned_json = motion_to_json(planned)
        assert planned.name == "flat"

        entries = client.list()
        assert [(e["name"], e["version"], e["scenario"]) for e in entries] == [("flat", 1, "flat")]
        assert entries[0]["motion_sha256"] == sha256(planned_json)
        assert client.get_json("flat") == planned_json
        assert client.get_json("flat@1") == planned_json
        assert motion_to_json(client.get("flat")) == planned_json

        # The same request again: answered from the library, not planned again.
        began = time.monotonic()
        again = client.plan(packaged="flat", seed=3)
        cached_s = time.monotonic() - began
        assert motion_to_json(again) == planned_json
        assert cached_s < 1.0 and cached_s < first_s / 2, (first_s, cached_s)
        # The same content sent as a payload (a file, then its text) is the same request.
        assert motion_to_json(client.plan(FLAT_TOML, seed=3)) == planned_json
        assert motion_to_json(client.plan(FLAT_TOML.read_text(encoding="utf-8"), seed=3)) == planned_json
        assert len(client.list()) == 1

        # A new scenario as TOML text is planned and stored under the name asked for.
        short_text = FLAT_TOML.read_text(encoding="utf-8").replace(
            "base = [2.0, 0.0, 0.5, 0.0]", "base = [1.0, 0.0, 0.5, 0.0]"
        )
        assert short_text != FLAT_TOML.read_text(encoding="utf-8")
        short = client.plan(short_text, seed=3, name="short_walk", time_limit=5.0)
        assert short.name == "short_walk"
        assert short.duration < planned.duration
        entries = client.list()
        assert [(e["name"], e["version"]) for e in entries] == [("flat", 1), ("short_walk", 1)]
        assert client.get_json("short_walk@1") == motion_to_json(short)
        assert client.get_json("flat@1") == planned_json

        with pytest.raises(RemoteInputError) as caught:
            client.get("flat@2")
        assert caught.value.code == "unknown_motion" and caught.value.exit_code == 2

        log = read_log(library_path, int(endpoint.rsplit(":", 1)[1]))
        assert log.count("planned in") == 2, log
        assert log.count("answered from the library") == 3, log

    with Library(library_path) as library:
        assert library.integrity_check() == "ok"
        assert [e.reference for e in library.list()] == ["flat@1", "short_walk@1"]


# -- 2. four client processes x 100 mixed queries at once ---------------------------------------------


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_four_clients_each_send_a_hundred_mixed_queries_at_once(populated):
    context = multiprocessing.get_context("spawn")
    results = context.Queue()
    barrier = context.Barrier(CLIENTS)
    processes = [
        context.Process(
            target=client_process,
            args=(
                results,
                index,
                populated.endpoint,
                QUERIES_PER_CLIENT,
                index,
                populated.flat_sha256,
                PLAN_SEED,
                barrier,
            ),
            daemon=True,
        )
        for index in range(CLIENTS)
    ]
    for process in processes:
        process.start()
    try:
        answers = dict(results.get(timeout=150) for _ in processes)
        for process in processes:
            process.join(30)
            assert process.exitcode == 0
    finally:
        for process in processes:
            if process.is_alive():
                process.kill()
                process.join(10)

    assert sorted(answers) == list(range(CLIENTS))
    for index, answer in sorted(answers.items()):
        assert "crashed" not in answer, answer
        assert answer["failures"] == [], (index, answer["failures"][:10])
        assert sum(answer["sent"].values()) == QUERIES_PER_CLIENT
        assert answer["ok"] == answer["sent"], (index, answer)
        assert all(answer["sent"][kind] > 0 for kind in QUERY_KINDS), answer
    assert populated.process.poll() is None
    log = populated.log()
    assert log.count("planned in") == 1, "a cached plan request was planned again"
    assert log.count("answered from the library") >= CLIENTS * (QUERIES_PER_CLIENT // len(QUERY_KINDS))
    assert "error internal" not in log and "error busy" not in log


# -- 3. malformed selectors and payloads --------------------------------------------------------------

NO_GOAL_FOOTHOLD = scenario_text(
    boxes="""
[[terrain.boxes]]
center = [0.0, 0.0, -0.15]
size = [1.0, 1.2, 0.3]
""",
    goal="[3.0, 0, 0.5, 0]",
    name="no_goal_foothold",
)
FLAT_TEXT = FLAT_TOML.read_text(encoding="utf-8")
MOTION = "cairn/library/motion"
PLAN = "cairn/planner/plan"

# (id, selector, payload, expected error code)
MALFORMED = [
    ("motions-with-parameter", "cairn/library/motions?x=1", None, "bad_selector"),
    ("motions-with-payload-and-parameter", "cairn/library/motions?version=1", b"x", "bad_selector"),
    ("motions-unknown-robot", "cairn/library/motions?robot=spot", None, "bad_selector"),
    ("motions-empty-robot", "cairn/library/motions?robot=", None, "bad_selector"),
    ("motions-robot-and-other", "cairn/library/motions?robot=anymal_c;x=1", None, "bad_selector"),
    ("motion-unknown-robot", f"{MOTION}/flat?robot=spot", None, "bad_selector"),
    ("motion-empty-robot", f"{MOTION}/flat?robot=", None, "bad_selector"),
    ("motion-robot-with-ampersand", f"{MOTION}/flat?robot=anymal_c&version=1", None, "bad_selector"),
    ("motion-of-another-robot", f"{MOTION}/flat?robot=go2", None, "unknown_motion"),
    ("version-missing-for-robot", f"{MOTION}/flat?robot=anymal_c;version=99", None, "unknown_motion"),
    ("unknown-motion", f"{MOTION}/nope", None, "unknown_motion"),
    ("version-zero", f"{MOTION}/flat?version=0", None, "bad_selector"),
    ("version-negative", f"{MOTION}/flat?version=-1", None, "bad_selector"),
    ("version-text", f"{MOTION}/flat?version=abc", None, "bad_selector"),
    ("version-empty", f"{MOTION}/flat?version=", None, "bad_selector"),
    ("version-fraction", f"{MOTION}/flat?version=1.5", None, "bad_selector"),
    ("version-missing", f"{MOTION}/flat?version=99", None, "unknown_motion"),
    ("version-of-unknown", f"{MOTION}/nope?version=1", None, "unknown_motion"),
    ("unknown-parameter", f"{MOTION}/flat?foo=1", None, "bad_selector"),
    ("bad-name", f"{MOTION}/bad name!", None, "bad_selector"),
    ("name-with-version", f"{MOTION}/flat@1", None, "bad_selector"),
    ("nested-key", f"{MOTION}/a/b", None, "bad_selector"),
    ("wildcard-name", f"{MOTION}/*", None, "bad_selector"),
    ("plan-payload-and-scenario", f"{PLAN}?scenario=flat", FLAT_TEXT.encode(), "bad_selector"),
    ("plan-neither", PLAN, None, "bad_selector"),
    ("plan-unknown-packaged", f"{PLAN}?scenario=nope", None, "bad_selector"),
    ("plan-empty-packaged", f"{PLAN}?scenario=", None, "bad_selector"),
    ("plan-not-utf8", PLAN, b"\xff\xfe", "bad_scenario"),
    ("plan-not-toml", PLAN, b"this is = = not toml", "bad_scenario"),
    ("plan-not-a-scenario", PLAN, b"a = 1\n", "bad_scenario"),
    (
        "plan-bad-field",
        PLAN,
        FLAT_TEXT.replace("position_tolerance = 0.1", "position_tolerance = -0.1").encode(),
        "bad_scenario",
    ),
    ("plan-too-large", PLAN, FLAT_TEXT.encode() + b"#" * 1_100_000, "bad_scenario"),
    ("seed-negative", f"{PLAN}?scenario=flat;seed=-1", None, "bad_selector"),
    ("seed-text", f"{PLAN}?scenario=flat;seed=x", None, "bad_selector"),
    ("seed-fraction", f"{PLAN}?scenario=flat;seed=1.5", None, "bad_selector"),
    ("time-limit-zero", f"{PLAN}?scenario=flat;time_limit=0", None, "bad_selector"),
    ("time-limit-tiny", f"{PLAN}?scenario=flat;time_limit=1e-300", None, "bad_selector"),
    ("time-limit-under-a-plan", f"{PLAN}?scenario=flat;time_limit=0.4", None, "bad_selector"),
    ("time-limit-negative", f"{PLAN}?scenario=flat;time_limit=-1", None, "bad_selector"),
    ("time-limit-nan", f"{PLAN}?scenario=flat;time_limit=nan", None, "bad_selector"),
    ("time-limit-inf", f"{PLAN}?scenario=flat;time_limit=inf", None, "bad_selector"),
    ("time-limit-text", f"{PLAN}?scenario=flat;time_limit=soon", None, "bad_selector"),
    ("planner-unknown", f"{PLAN}?scenario=flat;planner=prm", None, "bad_selector"),
    ("name-bad", f"{PLAN}?scenario=flat;name=bad name", None, "bad_selector"),
    ("name-empty", f"{PLAN}?scenario=flat;name=", None, "bad_selector"),
    ("plan-unknown-parameter", f"{PLAN}?scenario=flat;colour=red", None, "bad_selector"),
    ("plan-seed-twice", f"{PLAN}?scenario=flat;seed=0;seed=1", None, "bad_selector"),
    ("plan-scenario-twice", f"{PLAN}?scenario=flat;scenario=stepping_stones", None, "bad_selector"),
    ("get-version-twice", f"{MOTION}/flat?version=1;version=2", None, "bad_selector"),
    ("list-robot-twice", "cairn/library/motions?robot=anymal_c;robot=go2", None, "bad_selector"),
    ("plan-no-goal-foothold", f"{PLAN}?time_limit=2", NO_GOAL_FOOTHOLD.encode(), "planning_failed"),
]

# Key expressions zenoh itself refuses, before anything is sent.
REFUSED_BY_ZENOH = [
    ("trailing-slash", f"{MOTION}/"),
    ("empty-chunk", f"{MOTION}//flat"),
    ("hash", f"{MOTION}/bad#name"),
    ("dollar-wildcard", f"{MOTION}/$*"),
]


def _check_error_reply(replies: list, code: str) -> dict:
    assert len(replies) == 1, [r.ok or r.err for r in replies]
    (reply,) = replies
    assert reply.ok is None, f"expected {code}, got a motion"
    document = error_document(reply.err.payload.to_string())
    assert reply.err.encoding == zenoh.Encoding.APPLICATION_JSON
    assert document["error"] == code, document
    if code == "planning_failed":
        assert document["stage"] and document["reason"], document
    return document


@pytest.mark.parametrize(
    ("selector", "payload", "code"), [case[1:] for case in MALFORMED], ids=[case[0] for case in MALFORMED]
)
def test_malformed_query_gets_its_error(raw_session, selector, payload, code):
    began = time.monotonic()
    document = _check_error_reply(_replies(raw_session, selector, payload), code)
    assert time.monotonic() - began < 8.0
    if code == "planning_failed":
        assert "goal" in document["reason"]


@pytest.mark.parametrize(
    "selector", [case[1] for case in REFUSED_BY_ZENOH], ids=[c[0] for c in REFUSED_BY_ZENOH]
)
def test_key_expression_zenoh_refuses_raises_before_sending(raw_session, selector):
    with pytest.raises(zenoh.ZError):
        raw_session.get(selector, timeout=5)


def test_service_survives_the_whole_malformed_table(populated, raw_session):
    for _, selector, payload, code in MALFORMED:
        _check_error_reply(_replies(raw_session, selector, payload), code)
    for _, selector in REFUSED_BY_ZENOH:
        with pytest.raises(zenoh.ZError):
            raw_session.get(selector, timeout=5)
    # Wildcards reach several queryables: every one answers, with an error, and nothing is planned.
    for selector, queryables in (("cairn/**", 3), ("cairn/library/**", 2), ("cairn/*/plan", 1)):
        replies = _replies(raw_session, selector)
        assert len(replies) == queryables, selector
        assert {error_document(r.err.payload.to_string())["error"] for r in replies} == {"bad_selector"}

    assert populated.process.poll() is None
    with ServiceClient([populated.endpoint], timeout=10.0) as client:
        entries = client.list()
        assert [(e["name"], e["version"]) for e in entries] == [("flat", 1)]
        assert client.get_json("flat") == populated.flat_json
    log = populated.log()
    assert "Traceback" not in log and "error internal" not in log, log[-2000:]


# -- 4. SIGKILL during a store ------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_sigkill_while_planning_and_storing_leaves_the_library_intact(tmp_path):
    library_path = tmp_path / "library.sqlite3"
    with service_process(library_path) as (process, endpoint):
        with ServiceClient([endpoint], timeout=60.0) as client:
            began = time.monotonic()
            flat_json = motion_to_json(client.plan(packaged="flat", seed=0))
            planning_s = time.monotonic() - began
        # The store of a plan writes about 0.6 MB to the WAL: watching the WAL grow catches the
        # service in the middle of that write (SIGKILL lands within a millisecond of the first page).
        wal = Path(f"{library_path}-wal")
        wal_before = wal.stat().st_size
        session = zenoh.open(zenoh_config((), [endpoint], False))
        try:
            time.sleep(0.3)
            # Sent, not awaited: the service plans seed 11 and stores it as flat@2 ... unless killed first.
            session.get(f"{PLAN}?scenario=flat;seed=11", timeout=30)
            deadline = time.monotonic() + 3 * planning_s + 5
            while wal.stat().st_size <= wal_before and time.monotonic() < deadline:
                time.sleep(0.0002)
            kill_service(process)
        finally:
            session.close()
        assert process.returncode == -signal.SIGKILL

    with Library(library_path) as library:
        assert library.integrity_check() == "ok"
        stored = {entry.reference: entry.motion_sha256 for entry in library.list()}
    assert "flat@1" in stored and set(stored) <= {"flat@1", "flat@2"}, stored

    with running_service(library_path) as endpoint, ServiceClient([endpoint], timeout=30.0) as client:
        assert {e["reference"]: e["motion_sha256"] for e in client.list()} == stored
        assert client.get_json("flat@1") == flat_json
        for reference, digest in stored.items():
            assert sha256(client.get_json(reference)) == digest
        assert motion_to_json(client.plan(packaged="flat", seed=0)) == flat_json  # the plan cache survived
        log = read_log(library_path, int(endpoint.rsplit(":", 1)[1]))
        assert "answered from the library" in log and "planned in" not in log, log
    with Library(library_path) as library:
        assert library.integrity_check() == "ok"


# -- 5. no service ------------------------------------------------------------------------------------


def test_client_without_a_service_times_out_in_the_time_it_asked_for():
    with ServiceClient([endpoint_of(free_port())], timeout=1.0) as client:
        began = time.monotonic()
        with pytest.raises(ServiceUnavailableError) as caught:
            client.list()
        elapsed = time.monotonic() - began
        assert 0.95 <= elapsed <= 2.5, elapsed
        assert caught.value.code == "unavailable" and caught.value.exit_code == 2

        began = time.monotonic()
        with pytest.raises(ServiceUnavailableError):
            client.plan(packaged="flat", timeout=0.5)
        assert 0.45 <= time.monotonic() - began <= 2.0


def _library_list_help() -> str:
    completed = subprocess.run(
        [sys.executable, "-m", "cairn", "library", "list", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    return completed.stdout


_LIST_HELP = _library_list_help()


@pytest.mark.skipif("--connect" not in _LIST_HELP, reason="`cairn library list` has no --connect yet")
def test_cli_library_list_without_a_service_exits_2(tmp_path):
    argv = ["library", "list", "--connect", endpoint_of(free_port())]
    if "--timeout" in _LIST_HELP:
        argv += ["--timeout", "1"]
    began = time.monotonic()
    completed = subprocess.run(
        [sys.executable, "-m", "cairn", *argv],
        capture_output=True,
        text=True,
        timeout=60,
        env={**__import__("os").environ, "CAIRN_LIBRARY": str(tmp_path / "unused.sqlite3")},
    )
    assert completed.returncode == 2, completed.stderr
    assert "unavailable" in completed.stderr or "no cairn service" in completed.stderr, completed.stderr
    if "--timeout" in _LIST_HELP:
        assert time.monotonic() - began < 10.0


# -- 6. clean shutdown ------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_the_service_cleanly_and_withdraws_its_token(tmp_path, signum):
    library_path = tmp_path / "library.sqlite3"
    port = free_port()
    endpoint = endpoint_of(port)
    process = start_service(library_path, port)
    try:
        service_id = wait_ready(process, endpoint)
        with ServiceClient([endpoint], timeout=5.0) as watcher:
            assert service_id in watcher.services()
            assert watcher.list() == []
            began = time.monotonic()
            process.send_signal(signum)
            code = process.wait(10)
            assert code == 0, read_log(library_path, port)
            assert time.monotonic() - began < 10.0
            deadline = time.monotonic() + 5.0
            while service_id in watcher.services(timeout=0.5):
                assert time.monotonic() < deadline, "the liveliness token outlived the service"
                time.sleep(0.05)
            with pytest.raises(ServiceUnavailableError):
                watcher.list(timeout=0.5)
        assert "stopped" in read_log(library_path, port)
    finally:
        kill_service(process)


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_during_a_plan_stops_within_2_s_cancels_it_and_keeps_the_library(tmp_path, signum):
    library_path = tmp_path / "library.sqlite3"
    port = free_port()
    endpoint = endpoint_of(port)
    process = start_service(library_path, port)
    try:
        wait_ready(process, endpoint)
        outcome: queue.Queue = queue.Queue()
        planner = ServiceClient([endpoint], timeout=60.0)

        def plan_in_flight() -> None:
            try:
                outcome.put(motion_to_json(planner.plan(packaged="stepping_stones", seed=5)))
            except Exception as error:
                outcome.put(error)

        with planner, ServiceClient([endpoint], timeout=60.0) as client:
            stored = motion_to_json(client.plan(packaged="flat", seed=0))
            worker = threading.Thread(target=plan_in_flight, daemon=True)
            worker.start()
            time.sleep(1.5)  # the plan is in the planner process (stepping_stones takes seconds)
            began = time.monotonic()
            process.send_signal(signum)
            assert process.wait(10) == 0, read_log(library_path, port)
            stopped_s = time.monotonic() - began
            worker.join(30)
            answer = outcome.get(timeout=1)
        assert isinstance(answer, ServiceError) and answer.code == "shutting_down", answer
        assert stopped_s < 2.0, f"the service took {stopped_s:.2f} s to stop"
        assert "Fatal" not in read_log(library_path, port)
    finally:
        kill_service(process)
    with Library(library_path) as library:
        assert library.integrity_check() == "ok"
        assert [entry.reference for entry in library.list()] == ["flat@1"]
        assert library.get("flat@1").motion_json == stored


# -- 7. one name, two robots ---------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_the_service_lists_gets_and_plans_per_robot(tmp_path):
    library_path = tmp_path / "library.sqlite3"
    robots = ("anymal_c", "go2")
    with running_service(library_path) as endpoint, ServiceClient([endpoint], timeout=120.0) as client:
        planned = {robot: motion_to_json(client.plan(crouch_text(robot))) for robot in robots}
        assert (
            json.loads(planned["go2"])["robot"] == "go2"
            and json.loads(planned["anymal_c"])["robot"] == "anymal_c"
        )
        entries = client.list()
        assert [(e["name"], e["robot"], e["version"]) for e in entries] == [("crouch", r, 1) for r in robots]
        assert [(e["reference"], e["robot"]) for e in client.list(robot="go2")] == [("crouch@1", "go2")]
        assert client.list(robot="anymal_b") == []
        # The plan cache is per robot: the same primitive for each robot is answered from the library.
        for robot in robots:
            assert motion_to_json(client.plan(crouch_text(robot))) == planned[robot]
            assert client.get_json("crouch", robot=robot) == planned[robot]
            assert client.get_json("crouch", version=1, robot=robot) == planned[robot]
        with pytest.raises(RemoteInputError) as caught:
            client.get("crouch")
        assert caught.value.code == "ambiguous_motion" and caught.value.details["robots"] == list(robots)
        with pytest.raises(RemoteInputError) as caught:
            client.get("crouch", robot="anymal_b")
        assert caught.value.code == "unknown_motion" and "for robot 'anymal_b'" in str(caught.value)

        session = open_raw_session(endpoint)
        try:
            (reply,) = _replies(session, f"{MOTION}/crouch?robot=go2;version=1")
            assert reply.ok is not None and reply.ok.payload.to_string() == planned["go2"]
            document = _check_error_reply(_replies(session, f"{MOTION}/crouch"), "ambiguous_motion")
            assert document["robots"] == list(robots) and "add robot=ID" in document["message"]
            document = _check_error_reply(
                _replies(session, f"{MOTION}/crouch?robot=go2&version=1"), "bad_selector"
            )
            assert "separated by ';'" in document["message"]
            document = _check_error_reply(
                _replies(session, "cairn/library/motions?robot=spot"), "bad_selector"
            )
            assert "unknown robot 'spot'" in document["message"] and "go2" in document["message"]
        finally:
            session.close()

        listed = subprocess.run(
            [
                sys.executable,
                "-m",
                "cairn",
                "library",
                "list",
                "--connect",
                endpoint,
                "--robot",
                "go2",
                "--json",
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert listed.returncode == 0, listed.stderr
        assert [(e["reference"], e["robot"]) for e in json.loads(listed.stdout)] == [("crouch@1", "go2")]
        refused = subprocess.run(
            [sys.executable, "-m", "cairn", "library", "list", "--connect", endpoint, "--robot", "spot"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert refused.returncode == 2 and "unknown robot 'spot'" in refused.stderr

        log = read_log(library_path, int(endpoint.rsplit(":", 1)[1]))
        assert log.count("planned in") == 2 and log.count("answered from the library") == 2, log
    with Library(library_path) as library:
        assert library.integrity_check() == "ok"
        assert [(s.robot, s.reference) for s in library.list()] == [(r, "crouch@1") for r in robots]


# -- start-up: answering before the planner workers are ready --------------------------------------------


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_plan_sent_before_the_planner_is_ready_waits_for_it_and_is_answered(tmp_path):
    """The service answers as soon as its token is up: list at once, and a plan request sent then (before
    its workers have imported the planner) waits for a worker and gets its motion. The planner token
    ``cairn/service/<id>/planner`` appears once the workers are ready."""
    from library.service_names import PLANNER_READY

    library_path = tmp_path / "library.sqlite3"
    port = free_port()
    endpoint = endpoint_of(port)
    process = start_service(library_path, port, ("--allow-store", "--workers", "1"))
    try:
        service_id = wait_ready(process, endpoint)
        with ServiceClient([endpoint], timeout=60.0) as client:
            assert client.list() == []
            motion = client.plan(crouch_text(), seed=1)
            assert motion.name == "crouch" and [e["name"] for e in client.list()] == ["crouch"]
        planner_key = f"{KEY_SERVICE_PREFIX}/{service_id}/{PLANNER_READY}"
        session = open_raw_session(endpoint)
        try:
            replies = session.liveliness().get(f"{KEY_SERVICE_PREFIX}/**", timeout=2.0)
            keys = {str(reply.ok.key_expr) for reply in replies if reply.ok is not None}
        finally:
            session.close()
        assert keys == {f"{KEY_SERVICE_PREFIX}/{service_id}", planner_key}, keys
        log = read_log(library_path, port)
        assert "planner worker(s) starting" in log and "1 planner worker(s) ready after" in log, log
    finally:
        code = stop_service(process)
    assert code == 0, read_log(library_path, port)


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_flood_of_bad_requests_is_logged_as_a_count(tmp_path):
    """Thirty bad selectors: the first ten are logged one by one, the rest as one count at the stop."""
    from library.service_log import BURST

    library_path = tmp_path / "library.sqlite3"
    port = free_port()
    with service_process(library_path, port, extra_args=()) as (_process, endpoint):
        session = open_raw_session(endpoint)
        try:
            for k in range(3 * BURST):
                replies = list(session.get(f"{MOTION}/flat?colour={k}", timeout=10.0))
                _check_error_reply(replies, "bad_selector")
        finally:
            session.close()
    lines = read_log(library_path, port).splitlines()
    assert sum("error bad_selector" in line for line in lines) == BURST, lines
    (summary,) = [line for line in lines if "more bad requests" in line]
    assert summary.endswith(f"not shown: bad_selector {2 * BURST}"), summary
    assert all(line.startswith("cairn serve: ") for line in lines if line.strip()), lines
