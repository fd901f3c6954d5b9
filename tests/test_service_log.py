"""``library.service_log``: bad requests rate-limited per interval, counted by code, every line whole."""

from __future__ import annotations

import threading

import pytest

from library.service_log import ServiceLog


class _Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_the_first_bad_requests_of_an_interval_are_written_and_the_rest_counted():
    lines, clock = [], _Clock()
    log = ServiceLog(lines.append, burst=3, interval_s=10.0, clock=clock)
    for k in range(8):
        log.bad_request("bad_selector" if k % 2 else "bad_scenario", f"error {k}")
    log.event("plan flat: planned in 1.00 s")  # events are never held back
    assert lines == ["error 0", "error 1", "error 2", "plan flat: planned in 1.00 s"]
    clock.now += 9.0
    log.flush()  # the interval is not over: nothing yet
    assert len(lines) == 4
    clock.now += 1.5
    log.flush()
    assert lines[4] == "5 more bad requests in the last 10 s, not shown: bad_scenario 2, bad_selector 3"
    log.bad_request("bad_selector", "error 8")  # a new interval: written again
    assert lines[5] == "error 8"
    log.bad_request("bad_selector", "error 9")
    log.bad_request("bad_selector", "error 10")
    log.bad_request("bad_selector", "error 11")
    log.close()  # at stop: the count now, whatever the interval
    assert lines[-1] == "1 more bad requests in the last 0 s, not shown: bad_selector 1"
    log.close()
    assert lines[-1].startswith("1 more")  # nothing held back: nothing more written


def test_lines_from_many_threads_are_never_interleaved():
    written, lock_held = [], threading.Lock()

    def write(line: str) -> None:
        if not lock_held.acquire(blocking=False):  # another write is under way: interleaved
            raise AssertionError("two writes at once")
        try:
            written.append(line)
        finally:
            lock_held.release()

    log = ServiceLog(write, burst=1000)

    def hammer(k: int) -> None:
        for i in range(200):
            (log.event if i % 2 else lambda line: log.bad_request("bad_request", line))(f"{k}:{i}")

    threads = [threading.Thread(target=hammer, args=(k,)) for k in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(written) == 1600 and len(set(written)) == 1600


@pytest.mark.parametrize(("burst", "interval"), [(-1, 10.0), (1.5, 10.0), (3, 0.0)])
def test_bad_settings_are_refused(burst, interval):
    with pytest.raises(ValueError, match=r"burst|interval_s"):
        ServiceLog(print, burst=burst, interval_s=interval)
