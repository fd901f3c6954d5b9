"""The zenoh plan service: serves the motion library and plans on request (``cairn serve``).

Key expressions:

* ``cairn/library/motions``, selector parameter ``robot=ID`` optional (only that robot's): the list of entries
  (name, robot, version, scenario, duration, created, ...) as JSON.
* ``cairn/library/motion/<name>``, selector parameters ``robot=ID`` and ``version=N`` optional (separated by
  ``;``): the ``cairn.motion/1`` JSON, encoding ``application/json``. Without ``robot``, a name stored for
  one robot means that robot's; a name stored for several is ``ambiguous_motion`` (naming them), a name the
  robot asked for does not have is ``unknown_motion`` (naming the robots that have it). A robot id this
  cairn does not know is ``bad_selector``.
* ``cairn/planner/plan``: the query's payload is a scenario (TOML text), or the selector names a packaged
  scenario (``scenario=stepping_stones``); optional parameters ``seed``, ``planner``, ``time_limit``,
  ``timeout`` (how long the client waits [s]) and ``name``. The reply is the motion. The same scenario
  content with the same effective settings (seed included, the time limit not: the searches are bounded
  by work) is answered from the library, or from the last ``RECENT_PLANS`` plans kept in memory,
  without planning again.
* a liveliness token ``cairn/service/<zenoh id>`` while the service is up: clients take replies only from
  the session that holds it.

Every failure is a ``reply_err`` whose payload is JSON ``{"error": CODE, "message": TEXT, ...}`` (the codes:
``docs/service.md``). A plan's key includes the scenario's robot and its model (``library.planning``).

**Bounded work.** A plan request's work is bounded three ways: the scenario's size (``scenarios.reader``
limits, a payload of at most 1 MB), the planner's work budgets (settings within documented ranges), and
one wall-clock deadline: the request's ``time_limit`` (default ``default_time_limit``, at most
``max_time_limit``), and never past the client's ``timeout``. The plan runs in a worker process
(``library.plan_workers``) that is killed when the deadline passes or the service stops, so a plan can
always be stopped. A request still waiting when its client's timeout has passed is dropped unplanned.
A request the library (or the memory of recent plans) answers never waits for a planner.

**Writes are opt-in.** Plans are stored in the library only with ``allow_store`` (``cairn serve
--allow-store``); without it a plan request is planned and answered but stored nowhere but in memory,
and ``name=`` (storing under a chosen name) is refused with ``forbidden``.

Threads: zenoh calls the queryables' callbacks on its own threads; a callback only puts the query on a
queue and returns (it never blocks). Library queries, and the first part of plan requests (parsing,
settings, the cache), are answered by a small pool of threads; a plan that must be made waits in a
queue of at most ``plan_queue_size`` (more are answered ``busy``) for one of ``planner_workers``
dispatcher threads, each driving one worker process. The session is opened in
:meth:`PlanService.start`, in the process that serves, and closed explicitly in :meth:`PlanService.stop`.
"""

from __future__ import annotations

import collections
import contextlib
import json
import math
import queue
import socket
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from cairn.errors import CairnError, InputError
from library.errors import AmbiguousMotionError, MotionNotFoundError, ReferenceFormatError, ServiceError
from library.plan_workers import PlanCancelledError, PlanJob, WorkerPool
from library.planning import PlanRequest, fetch_plan, plan_request, store_plan
from library.service_log import ServiceLog
from library.service_names import (
    DEFAULT_LISTEN,
    DEFAULT_TIME_LIMIT_S,
    KEY_MOTION_PREFIX,
    KEY_MOTIONS,
    KEY_PLAN,
    KEY_SERVICE_PREFIX,
    LIMIT_CEILING_S,
    MAX_TIME_LIMIT_S,
    MIN_PLAN_S,
    PLANNER_READY,
)
from library.store import Library, check_name, format_reference
from robots.registry import robot_ids
from scenarios.limits import MAX_SCENARIO_BYTES
from scenarios.model import Scenario
from scenarios.reader import packaged_scenario_path, parse_scenario

JSON = zenoh.Encoding.APPLICATION_JSON
_PLAN_PARAMETERS = frozenset({"scenario", "seed", "planner", "time_limit", "timeout", "name"})
_MOTION_PARAMETERS = frozenset({"robot", "version"})
_MAX_SCENARIO_BYTES = MAX_SCENARIO_BYTES
_MAX_DIGITS = 12  # of a seed or version in a selector
_IDLE_FLUSH_S = 1.0  # how often an idle library thread writes the count of bad requests held back [s]
KILL_GRACE_S = 2.0
"""How long past its time limit a plan may run before its worker is killed [s]: the planner stops itself
at its time limit (and says so); the kill is the backstop."""
REPLY_MARGIN_S = 0.5
"""Time kept from the client's timeout for the reply to reach it [s]."""
RECENT_PLANS = 64
"""Plans kept in memory when the service does not store (``allow_store`` off)."""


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
        listen: zenoh endpoints to listen on (``None``: the zenoh config file's, else ``DEFAULT_LISTEN``).
        connect: zenoh endpoints (routers, peers) to connect to.
        scouting: Whether multicast scouting is on (off unless asked for).
        plan_queue_size: Plan requests that may wait for a planner; more are answered ``busy``.
        library_threads: Threads answering list and get queries and preparing plan requests.
        planner_workers: Planner processes, each planning one request at a time (1 to 16).
        allow_store: Whether plans are stored in the library and ``name=`` is allowed.
        default_time_limit: The wall-clock cap of a request without ``time_limit`` [s].
        max_time_limit: The largest ``time_limit`` accepted [s] (at most ``LIMIT_CEILING_S``).
        zenoh_config_path: A zenoh configuration file (JSON5: TLS, access control, ...) to start from;
            ``listen``, ``connect`` and ``scouting`` are applied over it when given.
    """

    library_path: str | None = None
    listen: tuple[str, ...] | None = (DEFAULT_LISTEN,)
    connect: tuple[str, ...] = ()
    scouting: bool = False
    plan_queue_size: int = 16
    library_threads: int = 2
    planner_workers: int = 1
    allow_store: bool = False
    default_time_limit: float = DEFAULT_TIME_LIMIT_S
    max_time_limit: float = MAX_TIME_LIMIT_S
    zenoh_config_path: str | None = None

    def __post_init__(self) -> None:
        for endpoint in (*(self.listen or ()), *self.connect):
            check_endpoint(endpoint)
        for name, value, high in (
            ("plan_queue_size", self.plan_queue_size, 1024),
            ("library_threads", self.library_threads, 64),
            ("planner_workers", self.planner_workers, 16),
        ):
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= high:
                raise InputError(f"{name} must be an integer in 1..{high}, got {value!r}")
        for name, value in (
            ("default_time_limit", self.default_time_limit),
            ("max_time_limit", self.max_time_limit),
        ):
            if (
                not isinstance(value, (int, float))
                or isinstance(value, bool)
                or not MIN_PLAN_S <= value <= LIMIT_CEILING_S
            ):
                raise InputError(
                    f"{name} must be a number of seconds in [{MIN_PLAN_S:g}, {LIMIT_CEILING_S:g}], "
                    f"got {value!r}"
                )
        if self.default_time_limit > self.max_time_limit:
            raise InputError(
                f"default_time_limit ({self.default_time_limit:g} s) must not exceed max_time_limit "
                f"({self.max_time_limit:g} s)"
            )
        if self.zenoh_config_path is not None and not Path(self.zenoh_config_path).is_file():
            raise InputError(f"no such zenoh configuration file: {self.zenoh_config_path}")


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
    listen: Sequence[str] | None,
    connect: Sequence[str],
    scouting: bool,
    mode: str = "peer",
    base_path: str | Path | None = None,
) -> zenoh.Config:
    """A zenoh configuration with explicit endpoints, multicast scouting as asked.

    Args:
        listen: Endpoints to listen on; ``None`` keeps the base file's (none without one).
        connect: Endpoints to connect to (retried in the background when not yet reachable); with a
            base file, an empty list keeps the file's.
        scouting: Multicast scouting on or off.
        mode: ``peer`` or ``client``.
        base_path: A zenoh configuration file (JSON5) to start from: TLS, access control, ...

    Returns:
        The configuration.

    Raises:
        InputError: When the base file cannot be read as a zenoh configuration.
    """
    if base_path is not None:
        try:
            config = zenoh.Config.from_file(str(base_path))
        except (zenoh.ZError, OSError, ValueError) as error:
            raise InputError(f"bad zenoh configuration file {base_path}: {error}") from error
    else:
        config = zenoh.Config()
        config.insert_json5("mode", json.dumps(mode))
    if listen is not None or base_path is None:
        config.insert_json5("listen/endpoints", json.dumps(list(listen or ())))
    if connect or base_path is None:
        config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", json.dumps(bool(scouting)))
    config.insert_json5("connect/exit_on_failure", "false")
    config.insert_json5("connect/timeout_ms", "200")
    config.insert_json5(
        "connect/retry", '{"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}'
    )
    return config


def selector_parameters(query: zenoh.Query) -> dict[str, str]:
    """A query's selector parameters by name.

    Raises:
        RequestError: Code ``bad_selector`` when a parameter is given twice (``seed=0;seed=1``: which one
            was meant is not for the service to guess).
    """
    parameters: dict[str, str] = {}
    for key, value in query.parameters:
        name = str(key)
        if name in parameters:
            raise RequestError(
                "bad_selector", f"parameter {name[:64]!r} is given twice in the selector; give each once"
            )
        parameters[name] = str(value)
    return parameters


def _count(text: str, what: str) -> int:
    """A non-negative decimal integer of a selector (ASCII digits only, at most ``_MAX_DIGITS``)."""
    if not (text.isascii() and text.isdigit()) or len(text) > _MAX_DIGITS:
        raise RequestError(
            "bad_selector",
            f"{what} must be a non-negative integer of at most {_MAX_DIGITS} digits, got {text[:40]!r}",
        )
    return int(text)


def _robot(text: str) -> str:
    """A robot id of a selector: one this cairn knows (``robots.registry.robot_ids``)."""
    known = robot_ids()
    if text not in known:
        hint = "; selector parameters are separated by ';'" if "&" in text else ""
        raise RequestError(
            "bad_selector", f"unknown robot {text[:64]!r} (expected one of {', '.join(known)}){hint}"
        )
    return text


def _seconds(text: str, what: str, high: float, low: float = 0.0) -> float:
    """A positive, finite number of seconds of a selector, at least ``low`` and at most ``high``."""
    try:
        value = float(text) if text.isascii() and len(text) <= 32 else math.nan
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value <= 0:
        raise RequestError("bad_selector", f"{what} must be a positive number of seconds, got {text[:40]!r}")
    if value < low:
        raise RequestError(
            "bad_selector", f"{what} must be at least {low:g} s (the least a plan takes), got {text[:40]!r}"
        )
    if value > high:
        raise RequestError(
            "bad_selector", f"{what} must be at most {high:g} s on this service, got {text[:40]!r}"
        )
    return value


@dataclass
class _PlanTask:
    """A plan request that must be planned: prepared, waiting for a planner."""

    query: zenoh.Query
    request: PlanRequest
    """The scenario (parsed, with its text), the effective settings, the name and the cache key."""
    job: PlanJob
    deadline: float
    """When the worker is killed (``time.monotonic()``)."""
    client_deadline: float | None
    """When the client stops waiting, if it said so."""
    received: float = field(default_factory=time.monotonic)


class PlanService:
    """The running service: a zenoh session, its queryables, a token, threads and planner processes."""

    def __init__(
        self, config: ServiceConfig, backend: Any | None = None, library: Library | None = None
    ) -> None:
        self.config = config
        self.backend = backend
        self.library = library if library is not None else Library(config.library_path)
        if config.allow_store:
            self.library.check_writable("store plans (--allow-store)")  # served read-only otherwise
        self.id = ""
        self._session: zenoh.Session | None = None
        self._declared: list[Any] = []
        self._declare_lock = threading.Lock()
        self._library_queue: queue.Queue = queue.Queue()
        self._plan_queue: queue.Queue = queue.Queue(maxsize=config.plan_queue_size)
        self._threads: list[threading.Thread] = []
        self._accepting = threading.Event()
        self._stopping = threading.Event()
        self._pool = WorkerPool(config.planner_workers) if backend is not None else None
        self._recent: collections.OrderedDict[str, str] = collections.OrderedDict()
        self._recent_lock = threading.Lock()
        self.dropped = 0
        """Plan requests dropped unplanned because their client's timeout had passed."""
        self.log: Callable[[str], None] = lambda message: None
        """Writes one line of the service's log (``cairn serve`` sets it); called under one lock."""
        self._log = ServiceLog(lambda line: self.log(line))

    # -- life cycle -------------------------------------------------------------------------------------

    def start(self) -> None:
        """Launches the planner processes, opens the session, declares the queryables and the token.

        It does not wait for the planner processes (each imports the planner, seconds): ``list`` and
        ``get`` are answered at once, a plan request that comes first waits for a worker within its
        deadline, and the token ``cairn/service/<id>/planner`` says when every worker is ready.

        Raises:
            ServiceError: When zenoh cannot open the session (e.g. the listen endpoint is taken).
            InputError: When the zenoh configuration file is bad.
        """
        config = zenoh_config(
            self.config.listen,
            self.config.connect,
            self.config.scouting,
            base_path=self.config.zenoh_config_path,
        )
        if self._pool is not None:
            self._pool.launch()
        try:
            self._session = zenoh.open(config)
        except zenoh.ZError as error:
            if self._pool is not None:
                self._pool.stop()
            raise ServiceError("unavailable", f"cannot open a zenoh session: {error}") from error
        self.id = str(self._session.zid())
        self._accepting.set()
        for i in range(self.config.library_threads):
            self._spawn(f"cairn-library-{i}", self._library_worker)
        for i in range(self.config.planner_workers):
            self._spawn(f"cairn-planner-{i}", self._plan_worker)
        session = self._session
        self._declared = [
            session.declare_queryable(KEY_MOTIONS, self._enqueue),
            session.declare_queryable(f"{KEY_MOTION_PREFIX}/**", self._enqueue),
            session.declare_queryable(KEY_PLAN, self._enqueue),
            session.liveliness().declare_token(f"{KEY_SERVICE_PREFIX}/{self.id}"),
        ]
        if self._pool is not None:
            self._spawn("cairn-planner-ready", self._announce_planner)
            if callable(getattr(self.backend, "warm_up", None)):
                self._spawn("cairn-backend-warm-up", self._warm_up_backend)

    def _warm_up_backend(self) -> None:
        """Imports the backend's modules now (a thread): the first plan request's cache key is then quick."""
        try:
            self.backend.warm_up()  # type: ignore[union-attr]
        except Exception as error:  # a plan request that needs the backend reports the failure itself
            self._log.event(f"the planner backend's warm-up failed: {type(error).__name__}: {error}")

    def _announce_planner(self) -> None:
        """Declares ``cairn/service/<id>/planner`` once every planner worker is ready (a thread)."""
        began = time.monotonic()
        try:
            self._pool.wait_ready(self._stopping)  # type: ignore[union-attr]
        except PlanCancelledError as error:
            self._log.event(f"{error}; plan requests wait for a worker within their deadlines")
            return
        with self._declare_lock:
            if self._stopping.is_set() or self._session is None:
                return
            token = self._session.liveliness().declare_token(
                f"{KEY_SERVICE_PREFIX}/{self.id}/{PLANNER_READY}"
            )
            self._declared.append(token)
        self._log.event(
            f"{self.config.planner_workers} planner worker(s) ready after {time.monotonic() - began:.1f} s"
        )

    def stop(self, timeout: float = 1.5) -> None:
        """Stops within about ``timeout``: cancels the plans in flight, answers what waits, closes.

        Plans in flight are stopped (their worker processes killed) and answered ``shutting_down``, as
        are the requests still waiting; list and get queries already received are answered; then the
        queryables and the token are undeclared and the session is closed. The library is never left
        half-written: a worker never writes to it, and a store in progress finishes (a transaction).

        Args:
            timeout: How long to wait for the threads [s].
        """
        self._accepting.clear()
        self._stopping.set()
        if self._pool is not None:
            self._pool.stop()
        deadline = time.monotonic() + timeout
        for _ in range(self.config.planner_workers):
            self._put_stop(self._plan_queue)
        for thread in self._threads:
            if thread.name.startswith("cairn-planner"):
                thread.join(max(0.0, deadline - time.monotonic()))
        self._reject_waiting()
        with self._declare_lock:
            declared_now, self._declared = self._declared, []
        for declared in reversed(declared_now):
            with contextlib.suppress(zenoh.ZError):
                declared.undeclare()
        for _ in range(self.config.library_threads):
            self._library_queue.put(None)
        for thread in self._threads:
            thread.join(max(0.0, deadline - time.monotonic()))
        self._reject_waiting()
        if self._session is not None:
            self._session.close()
            self._session = None
        self.library.close()
        self._log.close()

    def _put_stop(self, target: queue.Queue) -> None:
        while True:
            try:
                target.put_nowait(None)
                return
            except queue.Full:
                self._reject_waiting()

    def _reject_waiting(self) -> None:
        while True:
            try:
                task = self._plan_queue.get_nowait()
            except queue.Empty:
                return
            if task is not None:
                self._finish(task.query, RequestError("shutting_down", "the service is shutting down"))
            else:
                with contextlib.suppress(queue.Full):
                    self._plan_queue.put_nowait(None)
                return

    def _spawn(self, name: str, target: Callable[[], None]) -> None:
        thread = threading.Thread(target=target, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)

    # -- zenoh callbacks: never block ----------------------------------------------------------------------

    def _enqueue(self, query: zenoh.Query) -> None:
        self._library_queue.put_nowait(query)

    # -- workers ---------------------------------------------------------------------------------------------

    def _library_worker(self) -> None:
        while True:
            try:
                query = self._library_queue.get(timeout=_IDLE_FLUSH_S)
            except queue.Empty:
                self._log.flush()  # the count of bad requests held back, once their interval is over
                continue
            if query is None:
                return
            if str(query.key_expr) == KEY_PLAN:
                self._prepare_plan(query)
            else:
                self._answer(query, self._library_answer)

    def _plan_worker(self) -> None:
        while True:
            task = self._plan_queue.get()
            if task is None:
                return
            self._run_plan(task)

    def _answer(self, query: zenoh.Query, work: Callable[[zenoh.Query], str]) -> None:
        try:
            payload = work(query)
        except Exception as error:  # the service must answer, and survive, any query
            self._finish(query, _as_request_error(error))
            return
        self._finish(query, payload)

    def _finish(self, query: zenoh.Query, answer: str | RequestError) -> None:
        """Replies (an error as ``reply_err``) and drops the query; a gone querier is not an error."""
        try:
            with contextlib.suppress(zenoh.ZError):  # the querier is gone (timed out): nothing to answer
                if isinstance(answer, RequestError):
                    query.reply_err(json.dumps(answer.document()), encoding=JSON)
                    self._log.bad_request(answer.code, f"error {answer.code}: {answer}")
                else:
                    query.reply(query.key_expr, answer, encoding=JSON)
        finally:
            with contextlib.suppress(zenoh.ZError):
                query.drop()

    # -- answers --------------------------------------------------------------------------------------------

    def _library_answer(self, query: zenoh.Query) -> str:
        key = str(query.key_expr)
        parameters = selector_parameters(query)
        if key == KEY_MOTIONS:
            unknown = sorted(set(parameters) - {"robot"})
            if unknown:
                raise RequestError(
                    "bad_selector", f"{KEY_MOTIONS} takes only robot=ID, got parameters {unknown[:10]}"
                )
            robot = _robot(parameters["robot"]) if "robot" in parameters else None
            return json.dumps([entry.to_dict() for entry in self.library.list(robot)])
        prefix = KEY_MOTION_PREFIX + "/"
        name = key[len(prefix) :] if key.startswith(prefix) else ""
        if not name or "/" in name:
            raise RequestError("bad_selector", f"expected {KEY_MOTION_PREFIX}/<name>, got {key[:200]!r}")
        unknown = sorted(set(parameters) - _MOTION_PARAMETERS)
        if unknown:
            raise RequestError(
                "bad_selector",
                f"unknown parameters {unknown[:10]} (expected only robot=ID and version=N, separated by ';')",
            )
        try:
            check_name(name)
        except ReferenceFormatError as error:
            raise RequestError("bad_selector", str(error)) from error
        version = None
        if "version" in parameters:
            version = _count(parameters["version"], "version")
            if version < 1:
                raise RequestError("bad_selector", f"version must be a positive integer, got {version}")
        robot = _robot(parameters["robot"]) if "robot" in parameters else None
        reference = format_reference(name, version)
        try:
            return self.library.get(reference, robot=robot).motion_json
        except AmbiguousMotionError as error:
            hint = f"add robot=ID to the selector ({KEY_MOTION_PREFIX}/{name}?robot=ID)"
            ambiguous = AmbiguousMotionError(reference, error.robots, where=error.where, hint=hint)
            raise RequestError("ambiguous_motion", str(ambiguous), robots=list(error.robots)) from error

    def _prepare_plan(self, query: zenoh.Query) -> None:
        """The first part of a plan request, on a library thread: check, then answer from a cache or queue."""
        received = time.monotonic()
        if not self._accepting.is_set():
            self._finish(query, RequestError("shutting_down", "the service is stopping"))
            return
        try:
            task = self._plan_task(query, received)
            if isinstance(task, str):
                self._finish(query, task)
                return
        except Exception as error:
            self._finish(query, _as_request_error(error))
            return
        try:
            self._plan_queue.put_nowait(task)
        except queue.Full:
            busy = RequestError(
                "busy", f"{self.config.plan_queue_size} plan requests are waiting; try again later"
            )
            self._finish(query, busy)

    def _plan_task(self, query: zenoh.Query, received: float) -> _PlanTask | str:
        """The request's plan task, or the motion JSON when a cache already has it."""
        if self.backend is None or self._pool is None:
            raise RequestError("planning_unavailable", "no planner backend is installed (cairn.planner)")
        parameters = selector_parameters(query)
        unknown = sorted(set(parameters) - _PLAN_PARAMETERS)
        if unknown:
            raise RequestError(
                "bad_selector", f"unknown parameters {unknown[:10]} (expected {sorted(_PLAN_PARAMETERS)})"
            )
        overrides: dict[str, Any] = {}
        if "seed" in parameters:
            overrides["seed"] = _count(parameters["seed"], "seed")
        limit = self.config.default_time_limit
        if "time_limit" in parameters:
            limit = _seconds(parameters["time_limit"], "time_limit", self.config.max_time_limit, MIN_PLAN_S)
        wait = None
        if "timeout" in parameters:
            wait = _seconds(parameters["timeout"], "timeout", LIMIT_CEILING_S)
        if "planner" in parameters:
            overrides["planner"] = parameters["planner"][:64]
        name = parameters.get("name")
        if name is not None:
            if not self.config.allow_store:
                raise RequestError(
                    "forbidden",
                    "this service does not store plans, so name= is refused (start it with --allow-store)",
                )
            try:
                check_name(name)
            except ReferenceFormatError as error:
                raise RequestError("bad_selector", str(error)) from error
        scenario = self._request_scenario(query, parameters)
        try:
            self.backend.settings(scenario, {})  # the scenario's own [planner] table
        except InputError as error:
            raise RequestError("bad_scenario", str(error)) from error
        try:
            request = plan_request(self.backend, scenario, {**overrides, "time_limit": limit}, name)
        except InputError as error:
            raise RequestError("bad_selector", str(error)) from error
        cached = self._cached(request)
        if cached is not None:
            self._log.event(f"plan {scenario.name}: answered from {cached[1]}")
            return cached[0]
        # The plan's deadline: its time limit (plus the kill's grace), and never past the client's wait.
        deadline = received + limit + KILL_GRACE_S
        client_deadline = None if wait is None else received + wait
        if client_deadline is not None:
            deadline = min(deadline, client_deadline)
        job = PlanJob(scenario.text, scenario.source, request.settings, name)  # parsed from text: never None
        return _PlanTask(query, request, job, deadline, client_deadline, received)

    def _cached(self, request: PlanRequest) -> tuple[str, str] | None:
        """The motion JSON of a plan made before, and where it was found (the library, or memory)."""
        entry = fetch_plan(self.library, request)
        if entry is not None:
            return entry.motion_json, f"the library ({entry.reference})"
        if request.name is None:
            with self._recent_lock:
                if request.key in self._recent:
                    self._recent.move_to_end(request.key)
                    return self._recent[request.key], "memory"
        return None

    def _run_plan(self, task: _PlanTask) -> None:
        """Plans a task on a worker process, stores (or remembers) the motion and answers."""
        now = time.monotonic()
        limit = float(task.job.settings.get("time_limit", self.config.default_time_limit))
        if task.client_deadline is not None:
            limit = min(limit, task.client_deadline - now - REPLY_MARGIN_S)
        if limit < MIN_PLAN_S:  # only the client's wait can leave so little: time_limit >= MIN_PLAN_S
            self.dropped += 1
            message = (
                f"the request waited {now - task.received:.1f} s for a planner, past its client's timeout "
                f"less {REPLY_MARGIN_S:g} s for the reply and {MIN_PLAN_S:g} s for the plan: not planned"
            )
            self._finish(task.query, RequestError("timeout", message))
            return
        try:
            cached = self._cached(task.request)  # a request before this one may have planned it
            if cached is not None:
                self._log.event(f"plan {task.request.scenario.name}: answered from {cached[1]}")
                self._finish(task.query, cached[0])
                return
            settings = {**task.job.settings, "time_limit": limit}
            job = PlanJob(task.job.scenario_text, task.job.source, settings, task.job.name)
            deadline = min(task.deadline, now + limit + KILL_GRACE_S)
            outcome = self._pool.run(job, deadline, self._stopping)
            if outcome.motion_json is None:
                raise _outcome_error(outcome)
            answer = self._keep(task, outcome.motion_json, outcome.report)
            self._log.event(f"plan {task.request.scenario.name}: planned in {outcome.planning_s:.2f} s")
        except Exception as error:
            self._finish(task.query, _as_request_error(error))
            return
        self._finish(task.query, answer)

    def _keep(self, task: _PlanTask, motion_json: str, report: Any) -> str:
        """Stores the plan (``allow_store``) or remembers it in memory; returns the JSON to answer.

        The worker's validation report of the motion goes to the store, which does not validate it again.
        """
        if not self.config.allow_store:
            with self._recent_lock:
                self._recent[task.request.key] = motion_json
                while len(self._recent) > RECENT_PLANS:
                    self._recent.popitem(last=False)
            return motion_json
        entry = store_plan(self.library, task.request, motion_json, report)
        self._log.event(f"plan {task.request.scenario.name}: stored {entry.reference}")
        return entry.motion_json

    def _request_scenario(self, query: zenoh.Query, parameters: dict[str, str]) -> Scenario:
        """The request's scenario, parsed from the payload or the packaged file (it keeps its text)."""
        payload = query.payload
        data = payload.to_bytes() if payload is not None else b""
        if bool(data) == ("scenario" in parameters):
            raise RequestError(
                "bad_selector",
                "expected either a scenario (TOML text) as payload or scenario=NAME, not both or neither",
            )
        if data:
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
            return parse_scenario(text, source=source)
        except InputError as error:
            raise RequestError("bad_scenario", str(error)) from error


def _outcome_error(outcome: Any) -> RequestError:
    """The request error of a failed plan outcome."""
    if outcome.stage is not None:
        return RequestError(
            "planning_failed", outcome.message, stage=outcome.stage, reason=outcome.reason or outcome.message
        )
    if outcome.input_error:
        return RequestError("bad_scenario", outcome.message)
    return RequestError("internal", f"{outcome.error_type}: {outcome.message}")


def _as_request_error(error: BaseException) -> RequestError:
    """The reply of an exception raised while answering."""
    if isinstance(error, RequestError):
        return error
    if isinstance(error, PlanCancelledError):
        return RequestError(
            "timeout" if error.code == "deadline" else error.code, str(error).split(": ", 1)[-1]
        )
    if isinstance(error, MotionNotFoundError):
        if error.robots:
            return RequestError("unknown_motion", str(error), robots=list(error.robots))
        return RequestError("unknown_motion", str(error))
    if isinstance(error, AmbiguousMotionError):
        return RequestError("ambiguous_motion", str(error), robots=list(error.robots))
    if isinstance(error, InputError):
        return RequestError("bad_request", str(error))
    if isinstance(error, CairnError):
        if getattr(error, "stage", None):
            return RequestError("planning_failed", str(error), stage=error.stage, reason=error.reason)
        return RequestError("internal", str(error))
    if isinstance(error, RecursionError | MemoryError | OverflowError | ValueError):
        return RequestError("bad_request", f"the request could not be read: {type(error).__name__}")
    return RequestError("internal", f"{type(error).__name__}: {error}")
