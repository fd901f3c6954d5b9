"""Helpers for the tests that signal real processes: a process's children, from ``/proc``."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid``."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def spawned(pid: int) -> list[int]:
    """``pid``'s children that multiprocessing spawned (pool workers, the MPC's solver process)."""
    found = []
    for child in children(pid):
        try:
            if "spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes().decode(errors="replace"):
                found.append(child)
        except OSError:
            continue
    return found


def alive(pids: list[int]) -> list[int]:
    """The processes of ``pids`` that still exist."""
    return [pid for pid in pids if Path(f"/proc/{pid}").exists()]


def wait_for_spawned(process: subprocess.Popen, count: int, timeout_s: float = 60.0) -> list[int]:
    """Waits until ``process`` has ``count`` spawned children; their pids."""
    deadline = time.monotonic() + timeout_s
    while len(found := spawned(process.pid)) < count:
        if time.monotonic() > deadline or process.poll() is not None:
            raise AssertionError(f"{count} spawned processes did not start (exit {process.poll()})")
        time.sleep(0.1)
    return found


def signal_and_wait(process: subprocess.Popen, signum: int, timeout_s: float = 10.0) -> tuple[int, float]:
    """Sends ``signum`` and waits: ``(exit code, seconds it took)``; kills it after ``timeout_s``."""
    process.send_signal(signum)
    began = time.monotonic()
    try:
        code = process.wait(timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        raise AssertionError(f"the process did not stop within {timeout_s:g} s of signal {signum}") from None
    return code, time.monotonic() - began
