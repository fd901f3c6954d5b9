"""Helpers for the zenoh service tests and benchmark: a real ``cairn serve`` in a subprocess.

Also the ``crouch`` primitive for two robots (ANYmal C and Go2): one name, two robots' motions, for the
tests of the library's robot-aware identity (store, command line, service, client).

Nothing here is mocked: :func:`start_service` runs ``python -m cairn serve`` with an explicit
loopback endpoint and a library file, :func:`wait_ready` polls the real client until the service's
liveliness token is visible, and :func:`stop_service` sends a signal and waits for the exit code.
The service's log (stderr) goes to a file next to the library, never to a pipe nobody reads.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from library.client import ServiceClient
from library.errors import RemoteInputError
from library.motion import motion_to_json
from library.service import free_loopback_port

READY_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 10.0


# -- one primitive for two robots: the same name, two robots' motions --------------------------------------


def crouch_text(robot: str = "anymal_c") -> str:
    """The packaged ``crouch`` primitive's TOML for ANYmal C, or for Go2 (its torso 0.28 m up, not 0.5 m)."""
    from scenarios.primitive_set import primitive_path

    text = primitive_path("crouch").read_text(encoding="utf-8")
    if robot == "anymal_c":
        return text
    if robot != "go2":
        raise ValueError(f"crouch_text: expected anymal_c or go2, got {robot!r}")
    start = "base = [0.0, 0.0, 0.5, 0.0]"
    assert text.count(start) == 2 and 'robot = "anymal_c"' in text, "the crouch primitive changed"
    return text.replace('robot = "anymal_c"', 'robot = "go2"').replace(start, "base = [0.0, 0.0, 0.28, 0.0]")


def crouch_scenario(robot: str = "anymal_c") -> Any:
    """The ``crouch`` scenario of :func:`crouch_text`, parsed (its text and content digest set)."""
    from scenarios.reader import parse_scenario

    return parse_scenario(crouch_text(robot), source=f"<crouch for {robot}>")


def crouch_plan(robot: str = "anymal_c") -> Any:
    """A real plan (``planner.pipeline.PlanResult``) of :func:`crouch_scenario` of a robot."""
    from planner.pipeline import effective_settings, plan

    scenario = crouch_scenario(robot)
    return plan(scenario, effective_settings(scenario))


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    return free_loopback_port()


def endpoint_of(port: int) -> str:
    """The zenoh loopback endpoint of a port."""
    return f"tcp/127.0.0.1:{port}"


def log_path_of(library_path: str | Path, port: int) -> Path:
    """Where :func:`start_service` writes the service's stderr."""
    library_path = Path(library_path)
    return library_path.with_name(f"{library_path.stem}.serve-{port}.log")


def start_service(
    library_path: str | Path, port: int, extra_args: tuple[str, ...] = ("--allow-store",)
) -> subprocess.Popen:
    """Starts ``cairn serve --library PATH --listen tcp/127.0.0.1:PORT EXTRA...`` (does not wait for it).

    Args:
        library_path: The library file.
        port: The loopback port to listen on.
        extra_args: More ``cairn serve`` options; storing plans is on unless they leave it out.

    Returns:
        The process; its stderr is in :func:`log_path_of`.
    """
    log = log_path_of(library_path, port).open("ab")
    try:
        return subprocess.Popen(
            [
                sys.executable,
                "-m",
                "cairn",
                "serve",
                "--library",
                str(library_path),
                "--listen",
                endpoint_of(port),
                *extra_args,
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=log,
        )
    finally:
        log.close()


def read_log(library_path: str | Path, port: int) -> str:
    """The service's stderr so far."""
    path = log_path_of(library_path, port)
    return path.read_text(encoding="utf-8", errors="replace") if path.exists() else ""


def wait_ready(process: subprocess.Popen, endpoint: str, timeout: float = READY_TIMEOUT_S) -> str:
    """Waits until the service's liveliness token is visible from a fresh client.

    Returns:
        The service id.

    Raises:
        AssertionError: When the process exits or no token appears within ``timeout``.
    """
    deadline = time.monotonic() + timeout
    with ServiceClient([endpoint], timeout=1.0) as client:
        while time.monotonic() < deadline:
            if process.poll() is not None:
                raise AssertionError(f"cairn serve exited with {process.returncode} before it was ready")
            ids = client.services(timeout=0.5)
            if ids:
                return ids[0]
            time.sleep(0.05)
    raise AssertionError(f"cairn serve at {endpoint} was not ready within {timeout:g} s")


def stop_service(
    process: subprocess.Popen, signum: int = signal.SIGTERM, timeout: float = STOP_TIMEOUT_S
) -> int | None:
    """Signals the service and waits for it; kills it when it does not stop in time.

    Returns:
        Its exit code, or ``None`` when it had to be killed.
    """
    if process.poll() is not None:
        return process.returncode
    process.send_signal(signum)
    try:
        return process.wait(timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(timeout)
        return None


def kill_service(process: subprocess.Popen) -> None:
    """SIGKILLs the service (when still running) and reaps it."""
    if process.poll() is None:
        process.kill()
    process.wait(STOP_TIMEOUT_S)


@contextlib.contextmanager
def service_process(
    library_path: str | Path, port: int | None = None, extra_args: tuple[str, ...] = ("--allow-store",)
) -> Iterator[tuple[subprocess.Popen, str]]:
    """A ready ``cairn serve`` subprocess: yields ``(process, endpoint)``; always stopped at exit.

    The caller may stop or kill the process itself; otherwise it is stopped with SIGTERM at exit and,
    when the body succeeded, its exit code must be 0.
    """
    port = free_port() if port is None else port
    process = start_service(library_path, port, extra_args)
    endpoint = endpoint_of(port)
    try:
        wait_ready(process, endpoint)
    except BaseException:
        kill_service(process)
        raise
    try:
        yield process, endpoint
    except BaseException:
        if stop_service(process) is None:
            kill_service(process)
        raise
    already_stopped = process.poll() is not None
    code = stop_service(process)
    if not already_stopped:
        assert code == 0, (
            f"cairn serve did not stop cleanly on SIGTERM (exit {code}):\n{read_log(library_path, port)}"
        )


@contextlib.contextmanager
def running_service(
    library_path: str | Path, port: int | None = None, extra_args: tuple[str, ...] = ("--allow-store",)
) -> Iterator[str]:
    """A ready ``cairn serve`` on ``port`` (a free one when ``None``): yields its endpoint.

    At exit the service is stopped with SIGTERM; when the body succeeded it must exit 0 within 10 s.
    """
    with service_process(library_path, port, extra_args) as (_, endpoint):
        yield endpoint


def sha256(text: str) -> str:
    """The sha256 hex digest of a text (UTF-8), as the library's ``motion_sha256``."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def error_document(text: str) -> dict[str, Any]:
    """Parses a ``reply_err`` payload, which must be a JSON object with ``error`` and ``message``."""
    document = json.loads(text)
    assert isinstance(document, dict), document
    assert isinstance(document.get("error"), str) and isinstance(document.get("message"), str), document
    return document


# -- the robustness clients (run in spawned child processes: importable, top level) ----------------------

QUERY_KINDS = ("list", "get", "get_unknown", "get_bad_version", "get_missing_version", "plan_cached")


def mixed_queries(
    endpoint: str,
    count: int,
    offset: int,
    expected_sha256: str,
    plan_seed: int,
    barrier: Any,
) -> dict[str, Any]:
    """Sends ``count`` mixed queries (cycling through :data:`QUERY_KINDS`) and checks every answer.

    Opens its own client and raw zenoh session in this process, waits at ``barrier`` so that all the
    clients start at once, and returns ``{"ok": {kind: n}, "failures": [text, ...], "sent": {kind: n}}``.
    """
    import zenoh

    from library.service import zenoh_config

    ok = dict.fromkeys(QUERY_KINDS, 0)
    sent = dict.fromkeys(QUERY_KINDS, 0)
    failures: list[str] = []
    session = zenoh.open(zenoh_config((), [endpoint], False))
    try:
        with ServiceClient([endpoint], timeout=20.0) as client:
            client.services()
            barrier.wait(60)
            for i in range(count):
                kind = QUERY_KINDS[(i + offset) % len(QUERY_KINDS)]
                sent[kind] += 1
                try:
                    if _one_query(kind, client, session, expected_sha256, plan_seed):
                        ok[kind] += 1
                    else:
                        failures.append(f"{kind} #{i}: wrong answer")
                except Exception as error:
                    failures.append(f"{kind} #{i}: {type(error).__name__}: {error}")
    finally:
        session.close()
    return {"ok": ok, "sent": sent, "failures": failures}


def client_process(results: Any, index: int, *args: Any) -> None:
    """A spawned client process: runs :func:`mixed_queries` and puts ``(index, result)`` on ``results``."""
    try:
        results.put((index, mixed_queries(*args)))
    except BaseException as error:
        results.put((index, {"crashed": f"{type(error).__name__}: {error}"}))


def _one_query(kind: str, client: ServiceClient, session: Any, expected_sha256: str, plan_seed: int) -> bool:
    if kind == "list":
        entries = client.list()
        return [(e["name"], e["version"], e["motion_sha256"]) for e in entries] == [
            ("flat", 1, expected_sha256)
        ]
    if kind == "get":
        return sha256(client.get_json("flat")) == expected_sha256
    if kind == "plan_cached":
        motion = client.plan(packaged="flat", seed=plan_seed, timeout=20.0)
        return sha256(motion_to_json(motion)) == expected_sha256
    if kind == "get_unknown":
        try:
            client.get_json("no_such_motion")
        except RemoteInputError as error:
            return error.code == "unknown_motion"
        return False
    if kind == "get_missing_version":
        try:
            client.get_json("flat@99")
        except RemoteInputError as error:
            return error.code == "unknown_motion"
        return False
    if kind == "get_bad_version":  # the client refuses flat@0 itself: send it raw
        replies = list(session.get("cairn/library/motion/flat?version=0", timeout=20.0))
        return (
            len(replies) == 1
            and replies[0].err is not None
            and error_document(replies[0].err.payload.to_string())["error"] == "bad_selector"
        )
    raise ValueError(kind)


def raw_session(endpoint: str, timeout: float = READY_TIMEOUT_S) -> Any:
    """A plain zenoh session connected to ``endpoint``, once it sees a service's liveliness token.

    The caller closes it.
    """
    import zenoh

    from library.service import KEY_SERVICE_PREFIX, zenoh_config

    session = zenoh.open(zenoh_config((), [endpoint], False))
    deadline = time.monotonic() + timeout
    while not any(r.ok is not None for r in session.liveliness().get(f"{KEY_SERVICE_PREFIX}/*")):
        if time.monotonic() > deadline:
            session.close()
            raise AssertionError("the raw session never saw the service")
        time.sleep(0.05)
    return session
