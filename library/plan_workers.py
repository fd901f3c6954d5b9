"""Planner worker processes for the plan service: one plan per process, killed when it must stop.

The service plans in separate processes (``multiprocessing`` with the ``spawn`` start method, so no
zenoh session or thread is inherited), so that

* a plan that overruns its deadline, or that the service must cancel (a shutdown), is stopped at once
  by killing its process, whatever the planner is doing (an OMPL or IPOPT call does not return early);
* one stuck plan cannot stall the others: each worker plans one request at a time, and the pool keeps
  ``size`` workers, starting a new one for each it killed.

A worker gets a :class:`PlanJob` (the scenario's TOML text and the effective settings), plans with the
``cairn.planner`` backend and sends back a :class:`PlanOutcome`: the motion's JSON with the validator's
report of it (the planner validates every plan), or the error. The workers never touch the library or
zenoh; the service stores what they return, with that report (the library does not validate it again).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

from library.errors import ServiceError
from library.stop_signals import STOP_SIGNALS
from library.validator import ValidationReport

_POLL_S = 0.02
"""How often a waiting request checks its deadline and the cancellation [s]."""
_JOIN_S = 1.0
"""How long a killed worker is waited for [s]."""
_READY = "ready"
"""A worker's first message: the planner is imported and warm."""
READY_TIMEOUT_S = 120.0
"""How long :meth:`WorkerPool.start` waits for its workers to be ready [s]."""


class PlanCancelledError(ServiceError):
    """The plan was stopped before it finished: its deadline passed, or the service is stopping."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(code, message)


@dataclass(frozen=True)
class PlanJob:
    """What a worker plans.

    Attributes:
        scenario_text: The scenario, TOML text.
        source: Where the scenario came from (for messages).
        settings: The effective planner settings by name (``PlannerBackend.settings``).
        name: The motion's name, or ``None`` for the scenario's.
    """

    scenario_text: str
    source: str
    settings: dict[str, Any]
    name: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.scenario_text, str) or not isinstance(self.settings, dict):
            raise TypeError("PlanJob expects the scenario's text and a settings dict")


@dataclass(frozen=True)
class PlanOutcome:
    """What a worker sends back.

    Attributes:
        motion_json: The planned motion's ``cairn.motion/1`` JSON, or ``None`` when planning failed.
        report: The validator's report of the motion on the job's scenario (a
            ``library.validator.ValidationReport``), with ``motion_json``; else ``None``.
        error_type: The exception's class name when planning failed.
        message: The error message ('' on success).
        stage: The planning stage that failed (``PlanningError``), else ``None``.
        reason: The planning error's reason, else ``None``.
        input_error: Whether the failure was bad input (exit code 2) rather than no plan.
        planning_s: Wall time of the plan in the worker [s].
    """

    motion_json: str | None
    report: ValidationReport | None = None
    error_type: str | None = None
    message: str = ""
    stage: str | None = None
    reason: str | None = None
    input_error: bool = False
    planning_s: float = 0.0

    def __post_init__(self) -> None:
        if (self.motion_json is None) == (self.error_type is None):
            raise ValueError("PlanOutcome holds either a motion or an error")
        if self.report is not None and (
            self.motion_json is None or not isinstance(self.report, ValidationReport)
        ):
            raise ValueError("PlanOutcome.report: expected the ValidationReport of its motion, or None")


def _worker_main(connection: Connection) -> None:
    """A worker's loop: receive a job, plan it, send the outcome; ``None`` or a closed pipe ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the service stops its workers itself
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)  # the service's block is inherited
    from cairn.errors import InputError
    from library.motion import motion_to_json
    from library.planning import default_planner_backend
    from scenarios.reader import parse_scenario

    backend = default_planner_backend()
    warm_up = getattr(backend, "warm_up", None)
    if callable(warm_up):
        warm_up()
    try:
        connection.send(_READY)
    except (BrokenPipeError, OSError):
        return
    while True:
        try:
            job = connection.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        began = time.perf_counter()
        try:
            if backend is None:
                raise RuntimeError("no planner backend is installed (the cairn.planner entry point)")
            scenario = parse_scenario(job.scenario_text, source=job.source)
            planned = backend.plan(scenario, job.settings, name=job.name)
            outcome = PlanOutcome(
                motion_to_json(planned.motion), report=planned.report, planning_s=time.perf_counter() - began
            )
        except Exception as error:  # the worker reports every failure and plans on
            outcome = PlanOutcome(
                None,
                error_type=type(error).__name__,
                message=str(error),
                stage=getattr(error, "stage", None),
                reason=getattr(error, "reason", None),
                input_error=isinstance(error, InputError),
                planning_s=time.perf_counter() - began,
            )
        try:
            connection.send(outcome)
        except (BrokenPipeError, OSError):
            return


@dataclass
class _Worker:
    process: Any
    connection: Connection
    busy: bool = False
    ready: bool = False
    started: float = field(default_factory=time.monotonic)
    handshake: threading.Lock = field(default_factory=threading.Lock)
    """Held by whoever reads the ready message (the pool's watcher, or a run that took the worker)."""

    def wait_ready(self, deadline: float, cancelled: threading.Event) -> bool:
        """Waits for the worker's ready message until ``deadline``; whether it came."""
        while not self.ready:
            if cancelled.is_set() or time.monotonic() >= deadline:
                return False
            with self.handshake:
                if self.ready:
                    break
                try:
                    if self.connection.poll(_POLL_S):
                        self.ready = self.connection.recv() == _READY
                        if not self.ready:
                            return False
                except (EOFError, OSError):
                    return False
        return True


class WorkerPool:
    """``size`` planner processes; :meth:`run` plans one job on an idle one, within a deadline.

    Thread-safe: several service threads may call :meth:`run` at once (at most ``size`` plan at a
    time; the others wait for a worker, within their deadlines).
    """

    def __init__(self, size: int, start_method: str = "spawn") -> None:
        if not isinstance(size, int) or isinstance(size, bool) or not 1 <= size <= 64:
            raise ValueError(f"a worker pool has 1 to 64 workers, got {size!r}")
        self.size = size
        self._context = multiprocessing.get_context(start_method)
        self._workers: list[_Worker] = []
        self._lock = threading.Condition()
        self._closed = False
        self.killed = 0
        """How many workers were killed (deadlines passed, cancellations)."""

    def launch(self) -> None:
        """Starts the workers without waiting for them (each imports the planner, a few seconds)."""
        with self._lock:
            while len(self._workers) < self.size:
                self._workers.append(self._spawn())

    def wait_ready(self, cancelled: threading.Event | None = None) -> None:
        """Waits until every worker has imported the planner, at most ``READY_TIMEOUT_S``.

        A run that arrives meanwhile takes an idle worker and waits for it itself, within its deadline.

        Raises:
            PlanCancelledError: Code ``internal`` when a worker is not ready within ``READY_TIMEOUT_S``
                (nothing when ``cancelled`` is set meanwhile).
        """
        cancelled = cancelled or threading.Event()
        with self._lock:
            workers = list(self._workers)
        deadline = time.monotonic() + READY_TIMEOUT_S
        for worker in workers:
            if not worker.wait_ready(deadline, cancelled) and not cancelled.is_set():
                raise PlanCancelledError(
                    "internal", f"a planner worker was not ready within {READY_TIMEOUT_S:g} s"
                )

    def start(self, cancelled: threading.Event | None = None) -> None:
        """Starts the workers and waits until each has imported the planner.

        :meth:`launch`, then :meth:`wait_ready`.

        Raises:
            PlanCancelledError: Code ``internal`` when a worker is not ready within ``READY_TIMEOUT_S``.
        """
        self.launch()
        self.wait_ready(cancelled)

    def _spawn(self) -> _Worker:
        parent, child = self._context.Pipe(duplex=True)
        process = self._context.Process(target=_worker_main, args=(child,), name="cairn-plan-worker")
        process.daemon = True
        process.start()
        child.close()
        return _Worker(process, parent)

    def run(
        self,
        job: PlanJob,
        deadline: float,
        cancelled: threading.Event,
        on_start: Callable[[], None] | None = None,
    ) -> PlanOutcome:
        """Plans ``job`` on an idle worker and returns its outcome.

        Args:
            job: The job.
            deadline: ``time.monotonic()`` by which the outcome must be there; the worker is killed then.
            cancelled: When set, the wait ends and the worker is killed.
            on_start: Called when a worker has taken the job.

        Returns:
            The outcome.

        Raises:
            PlanCancelledError: Code ``deadline`` when the deadline passed (waiting for a worker or
                planning), ``shutting_down`` when cancelled, ``internal`` when the worker died.
        """
        worker = self._acquire(deadline, cancelled)
        try:
            if not worker.wait_ready(deadline, cancelled):  # a new worker still importing the planner
                if cancelled.is_set():
                    raise PlanCancelledError("shutting_down", "the service is stopping")
                raise PlanCancelledError("deadline", "no planner worker became ready before the deadline")
            try:
                worker.connection.send(job)
            except (BrokenPipeError, OSError) as error:
                self._replace(worker)
                raise PlanCancelledError("internal", f"the planner worker is gone: {error}") from error
            if on_start is not None:
                on_start()
            while True:
                if cancelled.is_set():
                    self._replace(worker)
                    raise PlanCancelledError(
                        "shutting_down", "the service is stopping: the plan was cancelled"
                    )
                if time.monotonic() >= deadline:
                    self._replace(worker)
                    raise PlanCancelledError("deadline", "the plan's deadline passed: it was stopped")
                try:
                    if worker.connection.poll(_POLL_S):
                        return worker.connection.recv()
                except (EOFError, OSError) as error:
                    code = worker.process.exitcode
                    self._replace(worker)
                    if cancelled.is_set():
                        raise PlanCancelledError(
                            "shutting_down", "the service is stopping: the plan was cancelled"
                        ) from error
                    raise PlanCancelledError(
                        "internal", f"the planner worker died (exit code {code}) while planning"
                    ) from error
        finally:
            self._release(worker)

    def _acquire(self, deadline: float, cancelled: threading.Event) -> _Worker:
        with self._lock:
            while True:
                if self._closed or cancelled.is_set():
                    raise PlanCancelledError("shutting_down", "the service is stopping")
                for worker in self._workers:
                    if not worker.busy:
                        worker.busy = True
                        return worker
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise PlanCancelledError("deadline", "no planner worker became free before the deadline")
                self._lock.wait(min(remaining, 0.1))

    def _release(self, worker: _Worker) -> None:
        with self._lock:
            worker.busy = False
            self._lock.notify_all()

    def _replace(self, worker: _Worker) -> None:
        """Kills a worker and puts a new one in its place (unless the pool is closed)."""
        self._kill(worker)
        with self._lock:
            self.killed += 1
            if worker in self._workers:
                index = self._workers.index(worker)
                if self._closed:
                    self._workers.pop(index)
                else:
                    self._workers[index] = self._spawn()  # idle: the run that killed the old one ends
            self._lock.notify_all()

    @staticmethod
    def _kill(worker: _Worker) -> None:
        with contextlib.suppress(OSError, ValueError):
            worker.process.kill()
        worker.process.join(_JOIN_S)
        with contextlib.suppress(OSError):
            worker.connection.close()

    def stop(self) -> None:
        """Kills every worker at once (a plan in flight is lost; its request is answered by its caller)."""
        with self._lock:
            self._closed = True
            workers, self._workers = self._workers, []
            self._lock.notify_all()
        for worker in workers:
            if not worker.busy:
                with contextlib.suppress(OSError, BrokenPipeError):
                    worker.connection.send(None)
        for worker in workers:
            self._kill(worker)

    def alive(self) -> int:
        """How many workers are running."""
        with self._lock:
            return sum(1 for worker in self._workers if worker.process.is_alive())
