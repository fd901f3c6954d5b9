"""The service client without a running ``cairn serve``: argument checks, error mapping, timeouts.

The few tests that need a service use the real :class:`~library.service.PlanService` in this process,
on a free loopback port with a real (temporary) library and no planning backend; one of them serves a
library holding the ``crouch`` primitive of two robots (real plans).
"""

from __future__ import annotations

import json
import math
import time

import pytest

from cairn.errors import InputError
from library.client import ServiceClient, _motion_selector, _remote_error
from library.errors import (
    ReferenceFormatError,
    RemoteInputError,
    RemotePlanningError,
    ServiceError,
    ServiceUnavailableError,
)
from library.motion import motion_to_json
from library.service import PlanService, ServiceConfig
from library.store import Library
from robots.registry import robot_ids

from .service_helpers import crouch_plan, crouch_scenario, endpoint_of, free_port


@pytest.fixture(scope="module")
def lonely_client():
    """A client connecting to an endpoint where nothing listens."""
    with ServiceClient([endpoint_of(free_port())], timeout=0.5) as client:
        yield client


# -- construction ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "endpoint",
    ["127.0.0.1:7447", "tcp/", "http/127.0.0.1:80", "", "tcp", "TCP/127.0.0.1:7447"],
    ids=["no-protocol", "no-address", "unknown-protocol", "empty", "protocol-only", "upper-case"],
)
def test_bad_endpoint_is_an_input_error(endpoint):
    with pytest.raises(InputError, match="bad zenoh endpoint") as caught:
        ServiceClient([endpoint])
    assert caught.value.exit_code == 2


def test_endpoint_given_as_a_bare_string_is_refused():
    # A str is a sequence of one-character "endpoints": refused rather than half-understood.
    with pytest.raises(InputError):
        ServiceClient("tcp/127.0.0.1:7447")


@pytest.mark.parametrize("timeout", [0, -1.0, math.nan], ids=["zero", "negative", "nan"])
def test_non_positive_timeout_is_an_input_error(timeout):
    with pytest.raises(InputError, match="timeout must be positive") as caught:
        ServiceClient([endpoint_of(free_port())], timeout=timeout)
    assert caught.value.exit_code == 2


# -- argument checks before anything is sent -----------------------------------------------------------


def test_plan_needs_exactly_one_of_scenario_and_packaged(lonely_client, tmp_path):
    began = time.monotonic()
    with pytest.raises(InputError, match="not both"):
        lonely_client.plan()
    with pytest.raises(InputError, match="not both"):
        lonely_client.plan("scenario = 1\n", packaged="flat")
    with pytest.raises(InputError, match="no such scenario file"):
        lonely_client.plan(tmp_path / "missing.toml")
    with pytest.raises(InputError, match="no such scenario file"):
        lonely_client.plan("missing.toml")  # a str without a newline is a path
    assert time.monotonic() - began < 0.4, "the arguments must be checked before waiting for a service"


@pytest.mark.parametrize("reference", ["flat@0", "flat@x", "bad name", "", "flat@"])
def test_get_with_a_malformed_reference_fails_before_sending(lonely_client, reference):
    began = time.monotonic()
    with pytest.raises(ReferenceFormatError) as caught:
        lonely_client.get_json(reference)
    assert caught.value.exit_code == 2
    assert time.monotonic() - began < 0.4


def test_closed_client_refuses_calls_and_closes_twice():
    client = ServiceClient([endpoint_of(free_port())], timeout=0.5)
    client.close()
    client.close()
    with pytest.raises(ServiceError) as caught:
        client.list()
    assert caught.value.code == "closed"
    with ServiceClient([endpoint_of(free_port())], timeout=0.5) as client:
        pass
    with pytest.raises(ServiceError):
        client.services()


def test_no_service_means_no_services_and_a_timely_unavailable_error(lonely_client):
    assert lonely_client.services(timeout=0.2) == []
    began = time.monotonic()
    with pytest.raises(ServiceUnavailableError) as caught:
        lonely_client.get_json("flat", timeout=0.3)
    elapsed = time.monotonic() - began
    assert 0.28 <= elapsed <= 1.5, elapsed
    assert isinstance(caught.value, InputError) and caught.value.exit_code == 2
    assert "within 0.3 s" in str(caught.value)


# -- mapping the service's error documents to exceptions -----------------------------------------------


@pytest.mark.parametrize(
    ("code", "cls", "exit_code"),
    [
        ("unknown_motion", RemoteInputError, 2),
        ("ambiguous_motion", RemoteInputError, 2),
        ("bad_selector", RemoteInputError, 2),
        ("bad_scenario", RemoteInputError, 2),
        ("bad_request", RemoteInputError, 2),
        ("planning_failed", RemotePlanningError, 3),
        ("busy", ServiceError, 1),
        ("timeout", ServiceError, 1),
        ("shutting_down", ServiceError, 1),
        ("planning_unavailable", ServiceError, 1),
        ("internal", ServiceError, 1),
        ("something_new", ServiceError, 1),
    ],
)
def test_remote_error_maps_codes_to_exceptions_and_exit_codes(code, cls, exit_code):
    error = _remote_error(json.dumps({"error": code, "message": "what went wrong", "stage": "s", "n": 3}))
    assert type(error) is cls
    assert error.code == code
    assert error.exit_code == exit_code
    assert isinstance(error, InputError) == (exit_code == 2)
    assert "what went wrong" in str(error) and code in str(error)
    assert error.details == {"stage": "s", "n": 3}


def test_planning_failed_keeps_the_stage_and_reason():
    error = _remote_error(
        json.dumps(
            {"error": "planning_failed", "message": "no path", "stage": "pose_path", "reason": "no foothold"}
        )
    )
    assert isinstance(error, RemotePlanningError)
    assert error.details == {"stage": "pose_path", "reason": "no foothold"}


@pytest.mark.parametrize(
    "text",
    ["not json", "", "[]", "null", "42", '"error"', '{"error": "busy"}', '{"message": "no code"}'],
    ids=["text", "empty", "list", "null", "number", "string", "no-message", "no-code"],
)
def test_unreadable_error_payload_is_an_internal_error(text):
    error = _remote_error(text)
    assert type(error) is ServiceError
    assert error.code == "internal" and error.exit_code == 1
    assert "unreadable" in str(error)


def test_unreadable_error_payload_is_quoted_briefly():
    error = _remote_error("x" * 10_000)
    assert len(str(error)) < 400


# -- against the real service class, in this process, without a planner --------------------------------


def test_service_without_a_planner_answers_planning_unavailable(tmp_path):
    port = free_port()
    library = Library(tmp_path / "library.sqlite3")
    service = PlanService(ServiceConfig(listen=(endpoint_of(port),)), backend=None, library=library)
    service.start()
    try:
        with ServiceClient([endpoint_of(port)], timeout=10.0) as client:
            assert client.services() == [service.id]
            assert client.list() == []
            with pytest.raises(ServiceError) as caught:
                client.plan(packaged="flat")
            assert type(caught.value) is ServiceError and caught.value.code == "planning_unavailable"
            with pytest.raises(RemoteInputError) as caught:
                client.get("flat")
            assert caught.value.code == "unknown_motion"
    finally:
        service.stop()
    assert library.closed


# -- the robot of a motion --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("arguments", "selector"),
    [
        (("flat", None, None), "cairn/library/motion/flat"),
        (("flat@3", None, None), "cairn/library/motion/flat?version=3"),
        (("flat", 2, None), "cairn/library/motion/flat?version=2"),
        (("flat", None, "go2"), "cairn/library/motion/flat?robot=go2"),
        (("flat", 2, "go2"), "cairn/library/motion/flat?robot=go2;version=2"),
        (("flat@7", None, "anymal_c"), "cairn/library/motion/flat?robot=anymal_c;version=7"),
    ],
)
def test_the_motion_selector_separates_its_parameters_with_semicolons(arguments, selector):
    assert _motion_selector(*arguments) == selector


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (("flat@1", 2, None), "the version is given twice"),
        (("flat", 0, None), "the version 0 is out of range"),
        (("flat", -1, None), "not a positive integer"),
        (("flat", True, None), "bad version True"),
        (("flat", "2", None), "bad version '2'"),
        (("flat", None, "a b"), "bad robot id 'a b'"),
        (("flat", None, "go2;version=1"), "bad robot id"),
        (("flat", None, ""), "bad robot id"),
    ],
)
def test_a_bad_version_or_robot_fails_before_sending(lonely_client, arguments, message):
    began = time.monotonic()
    for call in (lonely_client.get_json, lonely_client.get):
        with pytest.raises(ReferenceFormatError, match=message) as caught:
            call(*arguments)
        assert caught.value.exit_code == 2
    with pytest.raises(ReferenceFormatError, match="bad robot id"):
        lonely_client.list(robot="no such/robot")
    assert time.monotonic() - began < 0.4


@pytest.fixture(scope="module")
def crouch_library(tmp_path_factory):
    """A library holding crouch@1 of ANYmal C, crouch@1 and crouch@2 of Go2: ``(path, {robot: json})``."""
    path = tmp_path_factory.mktemp("client") / "library.sqlite3"
    latest = {}
    with Library(path) as library:
        for robot, times in (("anymal_c", 1), ("go2", 2)):
            scenario, planned = crouch_scenario(robot), crouch_plan(robot)
            for _ in range(times):
                latest[robot] = library.store(planned.motion, scenario, report=planned.report).motion_json
    return path, latest


def test_list_and_get_name_the_robot_on_a_library_of_two_robots(crouch_library):
    path, latest = crouch_library
    port = free_port()
    service = PlanService(ServiceConfig(listen=(endpoint_of(port),)), backend=None, library=Library(path))
    service.start()
    try:
        with ServiceClient([endpoint_of(port)], timeout=10.0) as client:
            listed = [(e["name"], e["robot"], e["version"]) for e in client.list()]
            assert listed == [("crouch", "anymal_c", 1), ("crouch", "go2", 1), ("crouch", "go2", 2)]
            assert [e["reference"] for e in client.list(robot="go2")] == ["crouch@1", "crouch@2"]
            assert client.list(robot="anymal_b") == []
            with pytest.raises(RemoteInputError) as caught:
                client.list(robot="spot")
            assert caught.value.code == "bad_selector" and "unknown robot 'spot'" in str(caught.value)
            assert ", ".join(robot_ids()) in str(caught.value)

            assert client.get_json("crouch", robot="go2") == latest["go2"]
            assert client.get_json("crouch", robot="anymal_c") == latest["anymal_c"]
            assert client.get_json("crouch@2", robot="go2") == latest["go2"]
            assert motion_to_json(client.get("crouch", 1, "anymal_c")) == latest["anymal_c"]
            assert client.get("crouch", version=1, robot="go2").robot == "go2"
            for reference in ("crouch", "crouch@1"):
                with pytest.raises(RemoteInputError) as caught:
                    client.get(reference)
                error = caught.value
                assert error.code == "ambiguous_motion" and error.exit_code == 2
                assert error.details == {"robots": ["anymal_c", "go2"]}
                assert "stored for 2 robots" in str(error) and "add robot=ID to the selector" in str(error)
            with pytest.raises(RemoteInputError) as caught:
                client.get("crouch", robot="anymal_b")
            assert caught.value.code == "unknown_motion" and caught.value.details == {
                "robots": ["anymal_c", "go2"]
            }
            assert "unknown motion 'crouch' for robot 'anymal_b'" in str(caught.value)
            with pytest.raises(RemoteInputError) as caught:
                client.get("crouch", robot="spot")
            assert caught.value.code == "bad_selector"
    finally:
        service.stop()
