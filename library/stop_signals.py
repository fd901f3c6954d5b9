"""SIGINT and SIGTERM taken by a long-lived command's main thread, whatever its threads' solvers do.

A handler set with ``signal.signal`` is a process-wide disposition, and C libraries change it: OSQP installs
its own SIGINT handler for every solve and restores the one it found afterwards, from one static slot, so two
threads solving at once can leave OSQP's handler installed for good, and every later Ctrl-C only ends an OSQP
solve. :class:`StopSignals` does not depend on the disposition: it blocks the two signals in the calling
thread before the command starts its threads (they inherit the block), so a signal sent to the process stays
pending until :meth:`StopSignals.wait` takes it with ``sigtimedwait``. Threads started before (OpenBLAS's, at
numpy's import) are covered by ``cairn.cli``, which blocks both signals before anything starts a thread
for the commands that use this (``takes_stop_signals``). A handler of its own stands behind the block.

multiprocessing's resource tracker unblocks both signals in the thread that starts it (on the first spawned
process), so it is started before the block.
"""

from __future__ import annotations

import signal
import threading
from multiprocessing import resource_tracker
from types import FrameType, TracebackType

from cairn.signals import STOP_SIGNALS  # the signals StopSignals takes (library.stop_signals.STOP_SIGNALS)


class StopSignals:
    """Blocks SIGINT and SIGTERM while the ``with`` block runs, for :meth:`wait` to take them.

    Enter it in the main thread before any thread is started; threads started inside inherit the block.
    """

    def __init__(self) -> None:
        self._previous_mask: set[signal.Signals] | None = None
        self._previous_handlers: dict[signal.Signals, object] = {}
        self._handled = threading.Event()
        self.received: signal.Signals | None = None

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is not threading.main_thread():
            raise RuntimeError("StopSignals must be entered in the main thread")
        resource_tracker.ensure_running()
        for signum in STOP_SIGNALS:
            self._previous_handlers[signum] = signal.signal(signum, self._handle)
        self._previous_mask = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if self._previous_mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, self._previous_mask)
            self._previous_mask = None
        for signum, handler in self._previous_handlers.items():
            signal.signal(signum, handler)
        self._previous_handlers.clear()

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        self.received = signal.Signals(signum)
        self._handled.set()

    def wait(self, timeout_s: float) -> signal.Signals | None:
        """Waits up to ``timeout_s`` [s] for a stop signal.

        Returns:
            The signal taken (also kept in :attr:`received`), or ``None`` when none came.
        """
        if self._handled.is_set():
            return self.received
        info = signal.sigtimedwait(STOP_SIGNALS, timeout_s)
        if info is not None:
            self.received = signal.Signals(info.si_signo)
        return self.received
