"""The service's log: one line per event, never two threads' lines run together, bad requests rate-limited.

A service under a flood of bad requests would otherwise write a line for each (11,754 lines in 60 s under
the hostile load of issue 28). :class:`ServiceLog` writes the first ``burst`` bad requests of each
``interval_s`` in full, counts the rest by error code, and writes the count as one line when the interval
is over (at the next event or :meth:`ServiceLog.flush`, which the service's threads call when idle and at
stop). Other events are always written.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable

BURST = 10
"""Bad requests written in full per interval."""
INTERVAL_S = 10.0
"""The rate limit's interval [s]."""


class ServiceLog:
    """A thread-safe, rate-limited line log over ``write`` (one call per line, under a lock).

    Args:
        write: Writes one line (without its newline), e.g. to stderr.
        burst: Bad requests written in full per interval, >= 0.
        interval_s: The interval [s], > 0.
        clock: The monotonic clock [s] (a test's, or ``time.monotonic``).
    """

    def __init__(
        self,
        write: Callable[[str], None],
        burst: int = BURST,
        interval_s: float = INTERVAL_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not (isinstance(burst, int) and burst >= 0):
            raise ValueError(f"burst: expected an integer >= 0, got {burst!r}")
        if not interval_s > 0.0:
            raise ValueError(f"interval_s: expected > 0 s, got {interval_s!r}")
        self._write, self._burst, self._interval, self._clock = write, burst, float(interval_s), clock
        self._lock = threading.Lock()
        self._began = clock()
        self._written = 0
        self._held: collections.Counter[str] = collections.Counter()

    def event(self, line: str) -> None:
        """Writes a line (an event: a plan, a store, the start)."""
        with self._lock:
            self._roll()
            self._write(line)

    def bad_request(self, code: str, line: str) -> None:
        """Writes a bad request's line, or counts it under ``code`` when this interval's burst is spent."""
        with self._lock:
            self._roll()
            if self._written < self._burst:
                self._written += 1
                self._write(line)
            else:
                self._held[code] += 1

    def flush(self) -> None:
        """Writes the count of the bad requests held back, when the interval is over."""
        with self._lock:
            self._roll()

    def close(self) -> None:
        """Writes the count held back now, whatever the interval."""
        with self._lock:
            self._summary(self._clock())

    def _roll(self) -> None:
        now = self._clock()
        if now - self._began >= self._interval:
            self._summary(now)

    def _summary(self, now: float) -> None:
        if self._held:
            counts = ", ".join(f"{code} {n}" for code, n in sorted(self._held.items()))
            total = sum(self._held.values())
            seconds = now - self._began
            self._write(f"{total} more bad requests in the last {seconds:.0f} s, not shown: {counts}")
        self._began, self._written = now, 0
        self._held.clear()
