"""The zenoh plan service: serves the motion library and plans on request (``cairn serve``).

Key expressions:

* ``cairn/library/motions``: the list of entries (name, version, scenario, duration, created, ...) as JSON.
* ``cairn/library/motion/<name>``, selector parameter ``version=N`` optional: the ``cairn.motion/1``
  JSON, encoding ``application/json``.
* ``cairn/planner/plan``: the query's payload is a scenario (TOML text), or the selector names a packaged
  scenario (``scenario=stepping_stones``); optional parameters ``seed``, ``planner``, ``time_limit`` and
  ``name``. The reply is the stored motion. The same scenario content with the same effective settings
  (seed included) is answered from the library without planning again.
* a liveliness token ``cairn/service/<id>`` while the service is up.

Every failure is a ``reply_err`` whose payload is JSON ``{"error": CODE, "message": TEXT, ...}``.

Threads: zenoh calls the queryables' callbacks on its own threads; a callback only puts the query on a
queue and returns (it never blocks). Library queries are answered by a small pool of threads; plan
requests by one planning worker, in the order they came, at most ``plan_queue_size`` waiting (more
are answered ``busy``). The session is opened in :meth:`PlanService.start`, in the process that serves
(after any fork), and closed explicitly in :meth:`PlanService.stop`.
"""

from __future__ import annotations

import contextlib
import json
import math
import queue
import socket
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import zenoh

from library.errors import MotionNotFoundError, ReferenceFormatError, ServiceError
from library.planning import plan_or_fetch
from library.store import Library, check_name, format_reference
from scenarios.errors import CairnError, InputError
from scenarios.reader import packaged_scenario_path, parse_scenario

KEY_MOTIONS = "cairn/library/motions"
KEY_MOTION_PREFIX = "cairn/library/motion"
KEY_PLAN = "cairn/planner/plan"
KEY_SERVICE_PREFIX = "cairn/service"
DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
JSON = zenoh.Encoding.APPLICATION_JSON
_PLAN_PARAMETERS = frozenset({"scenario", "seed", "planner", "time_limit", "name"})
_MAX_SCENARIO_BYTES = 1_000_000


class RequestError(CairnError):
    """A request the service answers with ``reply_err``: its code and message."""

    def __init__(self, code: str, message: str, **details: Any) -> None:
        self.code = code
        self.details = details
        super().__init__(message)

    def document(self) -> dict[str, Any]:
        """The error's JSON document."""
        return {"error": self.code, "message": str(self), **self.details}


@dataclass(frozen=True)
class ServiceConfig:
    """How ``cairn serve`` runs.

    Attributes:
        library_path: The library file (``None``: ``CAIRN_LIBRARY`` or the per-user default).
        listen: zenoh endpoints to listen on.
        connect: zenoh endpoints (routers, peers) to connect to.
        scouting: Whether multicast scouting is on (off unless asked for).
        plan_queue_size: Plan requests that may wait; more are answered ``busy``.
        library_threads: Threads answering list and get queries.
    """

    library_path: str | None = None
    listen: tuple[str, ...] = (DEFAULT_LISTEN,)
    connect: tuple[str, ...] = ()
    scouting: bool = False
    plan_queue_size: int = 16
    library_threads: int = 2

    def __post_init__(self) -> None:
        for endpoint in (*self.listen, *self.connect):
            check_endpoint(endpoint)
        if self.plan_queue_size < 1 or self.library_threads < 1:
            raise InputError("plan_queue_size and library_threads must be positive")


def check_endpoint(endpoint: str) -> str:
    """Checks a zenoh endpoint such as ``tcp/127.0.0.1:7447``.

    Raises:
        InputError: When it is not ``PROTOCOL/ADDRESS`` with a known protocol.
    """
    protocol, _, address = str(endpoint).partition("/")
    if protocol not in ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream") or not address:
        raise InputError(
            f"bad zenoh endpoint {endpoint!r} (expected PROTOCOL/ADDRESS, e.g. tcp/127.0.0.1:7447)"
        )
    return endpoint


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now (bound to port 0, then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def zenoh_config(
    listen: Sequence[str], connect: Sequence[str], scouting: bool, mode: str = "peer"
) -> zenoh.Config:
    """A zenoh configuration with explicit endpoints, multicast scouting as asked.

    Args:
        listen: Endpoints to listen on.
        connect: Endpoints to connect to (retried in the background when not yet reachable).
        scouting: Multicast scouting on or off.
        mode: ``peer`` or ``client``.

    Returns:
        The configuration.
    """
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", json.dumps(bool(scouting)))
    config.insert_json5("connect/exit_on_failure", "false")
    config.insert_json5("connect/timeout_ms", "200")
    config.insert_json5(
        "connect/retry", '{"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}'
    )
    return config


def _parameters(query: zenoh.Query) -> dict[str, str]:
    return {str(key): str(value) for key, value in query.parameters}


@dataclass
class _PlanRequest:
    query: zenoh.Query
    received: float = field(default_factory=time.monotonic)


class PlanService:
    """The running service: a zenoh session, its queryables, a token and the worker threads."""

    def __init__(
        self, config: ServiceConfig, backend: Any | None = None, library: Library | None = None
    ) -> None:
        self.config = config
        self.backend = backend
        self.library = library if library is not None else Library(config.library_path)
        self.id = uuid.uuid4().hex[:12]
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []
        self._library_queue: queue.Queue = queue.Queue()
        self._plan_queue: queue.Queue = queue.Queue(maxsize=config.plan_queue_size)
        self._threads: list[threading.Thread] = []
        self._accepting = threading.Event()
        self.log: Callable[[str], None] = lambda message: None

    # -- life cycle -------------------------------------------------------------------------------------

    def start(self) -> None:
        """Opens the session and declares the queryables and the liveliness token.

        Raises:
            ServiceError: When zenoh cannot open the session (e.g. the listen endpoint is taken).
        """
        try:
            self._session = zenoh.open(
                zenoh_config(self.config.listen, self.config.connect, self.config.scouting)
            )
        except zenoh.ZError as error:
            raise ServiceError("unavailable", f"cannot open a zenoh session: {error}") from error
        self._accepting.set()
        for i in range(self.config.library_threads):
            self._spawn(f"cairn-library-{i}", self._library_worker)
        self._spawn("cairn-planner", self._plan_worker)
        session = self._session
        self._declared = [
            session.declare_queryable(KEY_MOTIONS, self._enqueue_library),
            session.declare_queryable(f"{KEY_MOTION_PREFIX}/**", self._enqueue_library),
            session.declare_queryable(KEY_PLAN, self._enqueue_plan),
            session.liveliness().declare_token(f"{KEY_SERVICE_PREFIX}/{self.id}"),
        ]

    def stop(self, timeout: float = 30.0) -> None:
        """Stops: rejects waiting plan requests, finishes what is in flight, closes the session.

        While the plan in flight finishes, list and get queries are still answered and new plan
        requests are answered ``shutting_down``; then the queryables and the token are undeclared, the
        library workers answer what they hold, and the session is closed.

        Args:
            timeout: How long to wait for in-flight work [s].
        """
        self._accepting.clear()
        while True:
            try:
                request = self._plan_queue.get_nowait()
            except queue.Empty:
                break
            self._reply_error(request.query, RequestError("shutting_down", "the service is shutting down"))
            self._plan_queue.task_done()
        deadline = time.monotonic() + timeout
        planners = [thread for thread in self._threads if thread.name == "cairn-planner"]
        self._plan_queue.put(None)
        for thread in planners:
            thread.join(max(0.0, deadline - time.monotonic()))
        for declared in reversed(self._declared):
            declared.undeclare()
        self._declared = []
        for _ in range(self.config.library_threads):
            self._library_queue.put(None)
        for thread in self._threads:
            thread.join(max(0.0, deadline - time.monotonic()))
        if self._session is not None:
            self._session.close()
            self._session = None
        self.library.close()

    def _spawn(self, name: str, target: Callable[[], None]) -> None:
        thread = threading.Thread(target=target, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)

    # -- zenoh callbacks: never block ----------------------------------------------------------------------

    def _enqueue_library(self, query: zenoh.Query) -> None:
        self._library_queue.put_nowait(query)

    def _enqueue_plan(self, query: zenoh.Query) -> None:
        if not self._accepting.is_set():
            self._library_queue.put_nowait(
                ("reject", query, RequestError("shutting_down", "the service is stopping"))
            )
            return
        try:
            self._plan_queue.put_nowait(_PlanRequest(query))
        except queue.Full:
            busy = RequestError(
                "busy", f"{self.config.plan_queue_size} plan requests are waiting; try again later"
            )
            self._library_queue.put_nowait(("reject", query, busy))

    # -- workers ---------------------------------------------------------------------------------------------

    def _library_worker(self) -> None:
        while True:
            item = self._library_queue.get()
            if item is None:
                return
            if isinstance(item, tuple):
                _, query, error = item
                self._reply_error(query, error)
                continue
            self._answer(item, self._library_answer)

    def _plan_worker(self) -> None:
        while True:
            request = self._plan_queue.get()
            if request is None:
                return
            try:
                self._answer(request.query, self._plan_answer)
            finally:
                self._plan_queue.task_done()

    def _answer(self, query: zenoh.Query, work: Callable[[zenoh.Query], str]) -> None:
        try:
            payload = work(query)
            query.reply(query.key_expr, payload, encoding=JSON)
        except RequestError as error:
            self._reply_error(query, error)
        except MotionNotFoundError as error:
            self._reply_error(query, RequestError("unknown_motion", str(error)))
        except InputError as error:
            self._reply_error(query, RequestError("bad_request", str(error)))
        except CairnError as error:
            code = "planning_failed" if getattr(error, "stage", None) else "internal"
            details = {"stage": error.stage, "reason": error.reason} if code == "planning_failed" else {}
            self._reply_error(query, RequestError(code, str(error), **details))
        except Exception as error:  # the service must answer, and survive, any query
            self._reply_error(query, RequestError("internal", f"{type(error).__name__}: {error}"))
        finally:
            query.drop()

    def _reply_error(self, query: zenoh.Query, error: RequestError) -> None:
        with contextlib.suppress(zenoh.ZError):  # the querier is gone (timed out): nothing to answer
            query.reply_err(json.dumps(error.document()), encoding=JSON)
        self.log(f"error {error.code}: {error}")

    # -- answers --------------------------------------------------------------------------------------------

    def _library_answer(self, query: zenoh.Query) -> str:
        key = str(query.key_expr)
        parameters = _parameters(query)
        if key == KEY_MOTIONS:
            if parameters:
                raise RequestError(
                    "bad_selector", f"{KEY_MOTIONS} takes no parameters, got {sorted(parameters)}"
                )
            return json.dumps([entry.to_dict() for entry in self.library.list()])
        prefix = KEY_MOTION_PREFIX + "/"
        name = key[len(prefix) :] if key.startswith(prefix) else ""
        if not name or "/" in name:
            raise RequestError("bad_selector", f"expected {KEY_MOTION_PREFIX}/<name>, got {key!r}")
        unknown = sorted(set(parameters) - {"version"})
        if unknown:
            raise RequestError("bad_selector", f"unknown parameters {unknown} (expected only version=N)")
        try:
            check_name(name)
        except ReferenceFormatError as error:
            raise RequestError("bad_selector", str(error)) from error
        version = None
        if "version" in parameters:
            text = parameters["version"]
            if not text.isdigit() or int(text) < 1:
                raise RequestError("bad_selector", f"version must be a positive integer, got {text!r}")
            version = int(text)
        return self.library.get(format_reference(name, version)).motion_json

    def _plan_answer(self, query: zenoh.Query) -> str:
        if self.backend is None:
            raise RequestError("planning_unavailable", "no planner backend is installed (cairn.planner)")
        parameters = _parameters(query)
        unknown = sorted(set(parameters) - _PLAN_PARAMETERS)
        if unknown:
            raise RequestError(
                "bad_selector", f"unknown parameters {unknown} (expected {sorted(_PLAN_PARAMETERS)})"
            )
        scenario, text = self._request_scenario(query, parameters)
        overrides: dict[str, Any] = {}
        if "seed" in parameters:
            if not parameters["seed"].isdigit():
                raise RequestError(
                    "bad_selector", f"seed must be a non-negative integer, got {parameters['seed']!r}"
                )
            overrides["seed"] = int(parameters["seed"])
        if "time_limit" in parameters:
            try:
                limit = float(parameters["time_limit"])
            except ValueError:
                limit = math.nan
            if not math.isfinite(limit) or limit <= 0:
                raise RequestError(
                    "bad_selector", f"time_limit must be a positive number, got {parameters['time_limit']!r}"
                )
            overrides["time_limit"] = limit
        if "planner" in parameters:
            overrides["planner"] = parameters["planner"]
        name = parameters.get("name")
        if name is not None:
            try:
                check_name(name)
            except ReferenceFormatError as error:
                raise RequestError("bad_selector", str(error)) from error
        began = time.perf_counter()
        try:
            entry, cached = plan_or_fetch(self.library, self.backend, scenario, text, overrides, name)
        except InputError as error:
            raise RequestError("bad_selector", str(error)) from error
        if cached:
            self.log(f"plan {scenario.name}: answered from the library ({entry.reference})")
        else:
            took = time.perf_counter() - began
            self.log(f"plan {scenario.name}: planned in {took:.2f} s, stored {entry.reference}")
        return entry.motion_json

    def _request_scenario(self, query: zenoh.Query, parameters: dict[str, str]):
        payload = query.payload
        has_payload = payload is not None and len(payload.to_bytes()) > 0
        if has_payload == ("scenario" in parameters):
            raise RequestError(
                "bad_selector",
                "expected either a scenario (TOML text) as payload or scenario=NAME, not both or neither",
            )
        if has_payload:
            data = payload.to_bytes()
            if len(data) > _MAX_SCENARIO_BYTES:
                raise RequestError(
                    "bad_scenario", f"the scenario is {len(data)} bytes (at most {_MAX_SCENARIO_BYTES})"
                )
            try:
                text = data.decode("utf-8")
            except UnicodeDecodeError as error:
                raise RequestError("bad_scenario", "the scenario payload is not UTF-8 text") from error
            source = "<query payload>"
        else:
            try:
                path = packaged_scenario_path(parameters["scenario"])
            except InputError as error:
                raise RequestError("bad_selector", str(error)) from error
            text = path.read_text(encoding="utf-8")
            source = str(path)
        try:
            return parse_scenario(text, source=source), text
        except InputError as error:
            raise RequestError("bad_scenario", str(error)) from error
