"""A child process that solves the MPC's iterations beside a loop paced to wall time.

On a robot the MPC runs beside the whole-body controller: the 400 Hz loop never waits for OSQP. In
Python a thread does not give that (the loop and the MPC's Python serialise on the GIL; measured, a
worker thread made ``--realtime`` fall 14 s behind), so the iterations run in a child process:

* the child is *spawned*, not forked (the parent may hold a zenoh session and other threads): it builds
  its own solver from picklable inputs (the motion, the robot's id, the terrain, the settings) and says
  ``ready``, a few seconds after it starts; until then the loop solves in the loop;
* the loop takes each iteration's horizon (it reads the reference clock, which the loop advances) and
  sends it down a pipe (:meth:`MpcWorker.submit`);
* the child builds and solves the QP and sends back the solution and the iteration's timings
  (:class:`WorkerIteration`);
* the loop polls the pipe every tick (:meth:`MpcWorker.receive`) and goes on with the last solution
  meanwhile.

Only for loops paced to wall time: a lockstep run solves in the loop and is deterministic.
"""

from __future__ import annotations

import contextlib
import multiprocessing
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from controller.errors import ControllerError

_JOIN_TIMEOUT_S = 2.0


@dataclass(frozen=True)
class WorkerIteration:
    """One iteration solved in the child: the solution (``None`` unsolved) and its timings.

    Attributes:
        solution: The ``MpcSolution``, or ``None`` when OSQP did not solve the QP.
        status: OSQP's status.
        linearize_build_s: Linearizing and building [s].
        osqp_s: OSQP [s].
        osqp_iterations: OSQP's iterations.
        iteration_s: The whole iteration in the child [s].
    """

    solution: Any
    status: str
    linearize_build_s: float
    osqp_s: float
    osqp_iterations: int
    iteration_s: float


_READY = "ready"


def _serve(
    factory: Callable[..., Callable[[Any], WorkerIteration]], args: tuple, connection: Connection
) -> None:
    """The child: builds its solver, says ready, then a horizon in, an iteration (or the error) out."""
    try:
        try:
            solve = factory(*args)
        except ControllerError as error:
            connection.send(error)
            return
        connection.send(_READY)
        while True:
            horizon = connection.recv()
            if horizon is None:
                break
            try:
                connection.send(solve(horizon))
            except ControllerError as error:
                connection.send(error)
    except (EOFError, OSError):  # the parent is gone
        pass
    finally:
        connection.close()


class MpcWorker:
    """The child process of an asynchronous MPC (see the module docstring).

    Args:
        factory: A module-level function the child calls with ``args`` to build its solver: a function
            from a horizon to a :class:`WorkerIteration`. Both are pickled to the child.
        args: Its arguments.
    """

    def __init__(self, factory: Callable[..., Callable[[Any], WorkerIteration]], args: tuple) -> None:
        context = multiprocessing.get_context("spawn")
        self._connection, child = context.Pipe()
        self._process = context.Process(
            target=_serve, args=(factory, args, child), daemon=True, name="cairn-mpc"
        )
        self._process.start()
        child.close()
        self.ready = False
        """Whether the child has built its solver (until then the loop solves in the loop)."""
        self.busy = False
        """Whether an iteration was submitted and its answer not received yet."""

    def poll_ready(self, timeout_s: float = 0.0) -> bool:
        """Whether the child is ready, waiting at most ``timeout_s`` [s] for it to say so.

        Raises:
            ControllerError: The child's error building its solver, or the child is gone.
        """
        if not self.ready:
            try:
                if self._connection.poll(timeout_s):
                    answer = self._connection.recv()
                    if isinstance(answer, ControllerError):
                        raise answer
                    self.ready = answer == _READY
                elif not self._process.is_alive():
                    raise ControllerError("the MPC worker process died before it was ready")
            except (EOFError, OSError) as error:
                raise ControllerError(f"the MPC worker process is gone: {error}") from error
        return self.ready

    def submit(self, horizon: Any) -> None:
        """Sends a horizon to the child.

        Raises:
            ControllerError: When an iteration is still running, or the child is gone.
        """
        if self.busy or not self.ready:
            raise ControllerError("the MPC worker is not ready or still solving the previous iteration")
        try:
            self._connection.send(horizon)
        except OSError as error:
            raise ControllerError(f"the MPC worker process is gone: {error}") from error
        self.busy = True

    def receive(self) -> WorkerIteration | None:
        """The submitted iteration if it is done (never waits), else ``None``.

        Raises:
            ControllerError: The child's controller error, or the child is gone.
        """
        if not self.busy:
            return None
        try:
            if not self._connection.poll():
                if not self._process.is_alive():
                    raise ControllerError("the MPC worker process died")
                return None
            answer = self._connection.recv()
        except (EOFError, OSError) as error:
            raise ControllerError(f"the MPC worker process is gone: {error}") from error
        self.busy = False
        if isinstance(answer, ControllerError):
            raise answer
        return answer

    def wait(self) -> WorkerIteration | None:
        """The submitted iteration, waiting for it (``None`` when none is running).

        Raises:
            ControllerError: As :meth:`receive`.
        """
        if self.busy:
            try:
                self._connection.poll(None)
            except (EOFError, OSError) as error:
                raise ControllerError(f"the MPC worker process is gone: {error}") from error
        return self.receive()

    def close(self) -> None:
        """Stops the child (it finishes the iteration it is solving, if any); idempotent."""
        if self._process is None:
            return
        with contextlib.suppress(OSError):  # the child may be gone already
            self._connection.send(None)
        self._process.join(_JOIN_TIMEOUT_S)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(_JOIN_TIMEOUT_S)
        self._connection.close()
        self._process = None
        self.busy = False
