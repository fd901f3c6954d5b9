"""The plan service's bounds against the real ``cairn serve`` process: deadlines, abandoned requests,
workers, opt-in writes and an impostor peer.

Every service here is a subprocess on a free loopback port; clients and the impostor are real zenoh
sessions in this process.
"""

from __future__ import annotations

import json
import threading
import time

import pytest
import zenoh

from library.client import ServiceClient
from library.errors import RemoteInputError, RemotePlanningError, ServiceError
from library.motion import motion_to_json
from library.service import (
    KEY_MOTION_PREFIX,
    KEY_MOTIONS,
    KEY_PLAN,
    free_loopback_port,
    zenoh_config,
)
from library.store import Library

from .service_helpers import error_document, raw_session, read_log, service_process

pytestmark = pytest.mark.slow


def _port(endpoint: str) -> int:
    return int(endpoint.rsplit(":", 1)[1])


def test_without_allow_store_plans_are_answered_not_stored_and_name_is_forbidden(tmp_path):
    library_path = tmp_path / "library.sqlite3"
    with (
        service_process(library_path, extra_args=()) as (_, endpoint),
        ServiceClient([endpoint], timeout=60.0) as client,
    ):
        first = motion_to_json(client.plan(packaged="flat", seed=0))
        began = time.monotonic()
        again = motion_to_json(client.plan(packaged="flat", seed=0))
        assert again == first and time.monotonic() - began < 2.0  # from memory, not planned again
        assert client.list() == []
        with pytest.raises(RemoteInputError) as caught:
            client.plan(packaged="flat", seed=0, name="stepping_stones")
        assert caught.value.code == "forbidden" and "--allow-store" in str(caught.value)
    with Library(library_path) as library:
        assert library.list() == []


def test_time_limit_beyond_the_service_maximum_is_refused_naming_it(tmp_path):
    library_path = tmp_path / "library.sqlite3"
    with (
        service_process(library_path, extra_args=("--max-time-limit", "30")) as (_, endpoint),
        ServiceClient([endpoint], timeout=10.0) as client,
    ):
        for limit in (31.0, 1e300):
            with pytest.raises(RemoteInputError, match="at most 30 s"):
                client.plan(packaged="flat", time_limit=limit)


def test_a_plan_is_stopped_at_its_time_limit_and_says_so(tmp_path):
    with (
        service_process(tmp_path / "library.sqlite3") as (_, endpoint),
        ServiceClient([endpoint], timeout=30.0) as client,
    ):
        began = time.monotonic()
        with pytest.raises(ServiceError) as caught:
            client.plan(packaged="stepping_stones", seed=1, time_limit=0.5)
        took = time.monotonic() - began
        # Cut short by the planner's own cap, or, when a loaded machine starves the worker past the kill's
        # grace, its worker killed at the deadline: stopped and saying which, either way.
        assert caught.value.code in ("planning_failed", "timeout"), caught.value
        if caught.value.code == "planning_failed":
            assert isinstance(caught.value, RemotePlanningError)
            assert "wall-clock cap" in str(caught.value), caught.value
        else:
            assert "deadline passed" in str(caught.value), caught.value
        assert took < 0.5 + 2.0 + 5.0  # the cap, the kill's grace, and the round trips on a busy CI
        assert client.list() == []


def test_a_client_timeout_caps_the_plan_and_the_next_request_gets_the_worker(tmp_path):
    library_path = tmp_path / "library.sqlite3"
    with (
        service_process(library_path) as (_, endpoint),
        ServiceClient([endpoint], timeout=60.0) as client,
    ):
        with pytest.raises(ServiceError) as caught:
            client.plan(packaged="stepping_stones", seed=2, timeout=1.0)
        # Stopped by the service within the client's wait: cut short by the planner's own cap (fitted
        # to the client's timeout), or its worker killed at the deadline.
        assert caught.value.code in ("planning_failed", "timeout"), caught.value
        if caught.value.code == "planning_failed":
            assert "wall-clock cap" in str(caught.value)
        motion = client.plan(packaged="flat", seed=0, timeout=60.0)  # the worker is free again
        assert motion.name == "flat"


def test_a_flood_of_abandoned_plan_requests_never_makes_a_cached_request_busy(tmp_path):
    library_path = tmp_path / "library.sqlite3"
    extra = ("--allow-store", "--queue-size", "2")
    with service_process(library_path, extra_args=extra) as (_, endpoint):
        with ServiceClient([endpoint], timeout=60.0) as client:
            stored = motion_to_json(client.plan(packaged="flat", seed=0))
            raw = raw_session(endpoint)
            try:
                for seed in range(100, 120):  # sent and left: each says its client waits 0.3 s
                    raw.get(f"{KEY_PLAN}?scenario=flat;seed={seed};timeout=0.3", timeout=0.3)
                time.sleep(0.05)
                for _ in range(5):  # answered from the library while the queue is full
                    assert motion_to_json(client.plan(packaged="flat", seed=0, timeout=5.0)) == stored
                    assert len(client.list(timeout=5.0)) == 1
                time.sleep(3.0)  # the abandoned requests' timeouts pass; they are dropped, not planned
                fresh = client.plan(packaged="flat", seed=7, timeout=60.0)  # not busy
                assert fresh.provenance["seed"] == 7
            finally:
                raw.close()
        log = read_log(library_path, _port(endpoint))
        assert log.count("planned in") <= 4, log  # seed 0, seed 7, and at most the two started at once
        assert "for a planner, past its client's timeout" in log


def test_two_workers_plan_two_requests_at_once(tmp_path):
    library_path = tmp_path / "library.sqlite3"
    with service_process(library_path, extra_args=("--allow-store", "--workers", "2")) as (_, endpoint):
        finished: dict[str, float] = {}

        def plan(scenario: str, seed: int) -> None:
            with ServiceClient([endpoint], timeout=120.0) as client:
                client.plan(packaged=scenario, seed=seed)
                finished[scenario] = time.monotonic()

        long = threading.Thread(target=plan, args=("stepping_stones", 0))
        long.start()
        time.sleep(0.5)
        short = threading.Thread(target=plan, args=("flat", 0))
        short.start()
        short.join(120)
        long.join(120)
        assert set(finished) == {"stepping_stones", "flat"}
        assert finished["flat"] < finished["stepping_stones"], "the short plan waited for the long one"


def test_replies_from_an_impostor_peer_are_ignored(tmp_path):
    library_path = tmp_path / "library.sqlite3"
    with service_process(library_path) as (_, endpoint):
        with ServiceClient([endpoint], timeout=60.0) as client:
            genuine = motion_to_json(client.plan(packaged="flat", seed=0))
        # A stranger on the network: its own endpoint, which the clients also connect to.
        impostor_endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
        impostor = zenoh.open(zenoh_config([impostor_endpoint], [endpoint], False))
        forged = json.dumps({"format": "cairn.motion/1", "forged": True})
        declared = [
            impostor.declare_queryable(f"{KEY_MOTION_PREFIX}/**", lambda q: q.reply(q.key_expr, forged)),
            impostor.declare_queryable(KEY_MOTIONS, lambda q: q.reply(q.key_expr, "[]")),
        ]
        try:
            time.sleep(0.5)  # the impostor's queryables are known to the service's peer
            with ServiceClient([endpoint, impostor_endpoint], timeout=10.0) as client:
                fetched = [client.get_json("flat") for _ in range(10)]
                listed = client.list()
                assert client.ignored_replies >= 5  # the impostor answered (most of) them too
            assert fetched == [genuine] * 10
            assert [entry["reference"] for entry in listed] == ["flat@1"]
            # A plain zenoh get does see the impostor: the client's check is what keeps it out.
            raw = zenoh.open(zenoh_config((), [endpoint, impostor_endpoint], False))
            try:
                time.sleep(0.5)
                replies = list(
                    raw.get(
                        f"{KEY_MOTION_PREFIX}/flat",
                        timeout=5,
                        target=zenoh.QueryTarget.ALL,
                        consolidation=zenoh.ConsolidationMode.NONE,
                    )
                )
                assert forged in [r.ok.payload.to_string() for r in replies if r.ok is not None]
            finally:
                raw.close()
        finally:
            for item in declared:
                item.undeclare()
            impostor.close()


def test_malformed_numbers_in_plan_and_get_selectors_are_bad_selectors(tmp_path):
    with service_process(tmp_path / "library.sqlite3") as (_, endpoint):
        raw = raw_session(endpoint)
        try:
            for selector in (
                f"{KEY_PLAN}?scenario=flat;seed=²",
                f"{KEY_PLAN}?scenario=flat;seed=1234567890123",
                f"{KEY_PLAN}?scenario=flat;seed=-1",
                f"{KEY_PLAN}?scenario=flat;timeout=0",
                f"{KEY_PLAN}?scenario=flat;timeout=nan",
                f"{KEY_PLAN}?scenario=flat;timeout=1e9",
                f"{KEY_PLAN}?scenario=flat;time_limit=inf",
                f"{KEY_MOTION_PREFIX}/flat?version=²",
                f"{KEY_MOTION_PREFIX}/flat?version=99999999999999999999",
            ):
                replies = list(raw.get(selector, timeout=10))
                assert len(replies) == 1 and replies[0].err is not None, selector
                document = error_document(replies[0].err.payload.to_string())
                assert document["error"] == "bad_selector", (selector, document)
        finally:
            raw.close()
