"""``library.stop_signals``: SIGINT and SIGTERM reach the waiting main thread while threads solve OSQP QPs.

Each case runs in a process of its own, as a command does: the signals are blocked before any thread starts.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from library.stop_signals import StopSignals

_WAITER = textwrap.dedent(
    """
    import signal, sys, threading
    import numpy as np, osqp
    from scipy import sparse
    from library.stop_signals import StopSignals

    def solve_until(stop):
        n = 200
        rng = np.random.default_rng(0)
        m = sparse.random(n, n, density=0.05, random_state=rng)
        cost = (m @ m.T + sparse.eye(n)).tocsc()
        rows = sparse.vstack([sparse.eye(n), sparse.random(n, n, density=0.05, random_state=rng)]).tocsc()
        solver = osqp.OSQP()
        solver.setup(cost, np.ones(n), rows, -np.ones(2 * n), np.ones(2 * n), verbose=False, eps_abs=1e-9)
        while not stop.is_set():
            solver.solve()
            solver.warm_start(x=np.zeros(n))

    stop = threading.Event()
    with StopSignals() as signals:
        if sys.argv[1] == "spawn":  # multiprocessing's first spawned process starts its resource tracker
            import multiprocessing
            child = multiprocessing.get_context("spawn").Process(target=int)
            child.start()
            child.join()
        threads = [threading.Thread(target=solve_until, args=(stop,)) for _ in range(2)]
        for thread in threads:
            thread.start()
        print("ready", flush=True)
        taken = None
        while taken is None:
            taken = signals.wait(0.05)
        stop.set()
        for thread in threads:
            thread.join()
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, set())
    print(f"took {taken.name}, blocked after: {sorted(s.name for s in mask)}", flush=True)
    """
)


@pytest.mark.parametrize("spawn", ["spawn", "no-spawn"])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_reaches_the_waiter_while_two_threads_solve_osqp(signum, spawn):
    # Two threads in OSQP at once can leave OSQP's own SIGINT handler installed for good: with a handler of
    # Python's, the signal would then only end a solve.
    process = subprocess.Popen(
        [sys.executable, "-c", _WAITER, spawn], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert process.stdout.readline().strip() == "ready", process.stderr.read()
        time.sleep(1.0)  # thousands of solves, two at a time
        process.send_signal(signum)
        out, err = process.communicate(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(10)
    assert process.returncode == 0, err
    assert out.strip() == f"took {signal.Signals(signum).name}, blocked after: []", (out, err)


_OSQP_TAKES_IT = textwrap.dedent(
    """
    import signal, sys, threading, time
    from controller.control.qp_solver import OsqpSolver, SolveStatus
    from tests.qp_helpers import slow_qp, unreachable_settings
    from library.stop_signals import StopSignals

    # A thread started before the block, as OpenBLAS's are at numpy's import: the kernel may hand it a
    # process's SIGINT, and while another thread solves, OSQP's handler is the one it runs.
    unblocked = threading.Thread(target=time.sleep, args=(60,), daemon=True)
    unblocked.start()
    statuses = []

    def solve_until(stop):
        qp = slow_qp(300, 0)
        solver = OsqpSolver(unreachable_settings(2000))
        while not stop.is_set():
            statuses.append(solver.solve(qp).status)  # a solve takes a tenth of a second or more

    stop = threading.Event()
    with StopSignals() as signals:
        solver = threading.Thread(target=solve_until, args=(stop,))
        solver.start()
        time.sleep(0.5)
        signal.pthread_kill(unblocked.ident, signal.SIGINT)
        deadline = time.monotonic() + 5.0
        taken = None
        while taken is None and time.monotonic() < deadline:
            taken = signals.wait(0.05)
        stop.set()
        solver.join(30)
    interrupted = SolveStatus.INTERRUPTED in statuses
    print(f"took {taken.name if taken else None}, OSQP took it: {interrupted}", flush=True)
    """
)


def test_a_sigint_osqp_takes_in_another_thread_reaches_the_waiter():
    root = Path(__file__).resolve().parents[1]  # the script imports tests.qp_helpers
    process = subprocess.run(
        [sys.executable, "-c", _OSQP_TAKES_IT], capture_output=True, text=True, timeout=60, cwd=root
    )
    assert process.returncode == 0, process.stderr
    last_line = process.stdout.strip().splitlines()[-1]  # OSQP prints "Solver interrupted" before it
    assert last_line == "took SIGINT, OSQP took it: True", (process.stdout, process.stderr)


def test_stop_signals_are_for_the_main_thread():
    errors: list[BaseException] = []

    def enter() -> None:
        try:
            with StopSignals():
                pass
        except RuntimeError as error:
            errors.append(error)

    thread = threading.Thread(target=enter)
    thread.start()
    thread.join(5)
    assert errors and "main thread" in str(errors[0])
