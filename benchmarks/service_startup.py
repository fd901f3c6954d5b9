"""Service start-up benchmark: how soon ``cairn serve`` answers ``list``, and when its planner is ready.

Usage: python benchmarks/service_startup.py [--repeat 5] [--baseline PATH]

Each repeat starts ``cairn serve`` (``python -c`` running ``cairn.cli.main``, a fresh library, a free
loopback port, one planner worker) and measures, from the process's start: when a ``list`` query is first
answered (a client that keeps asking, each try with a 0.2 s timeout), and when the service's planner token
``cairn/service/<id>/planner`` is first seen (a tree without that token gives "-"); then it stops the
service. With ``--baseline PATH`` (a checkout of another commit) the same runs alternate on that tree. The
table gives the medians; the target (issue 27) is ``list`` within 1.5 s.

Timings depend on the machine and on what else runs on it: compare runs of one invocation.
"""

from __future__ import annotations

import argparse
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# This file is named like the package it measures: keep its folder off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402

from library.client import ServiceClient  # noqa: E402
from library.errors import ServiceError  # noqa: E402
from library.service import free_loopback_port, zenoh_config  # noqa: E402
from library.service_names import KEY_SERVICE_PREFIX, PLANNER_READY  # noqa: E402

TARGET_LIST_S = 1.5
"""The latest a started service may first answer ``list`` [s]."""
GIVE_UP_S = 60.0
"""How long one start is watched at most [s]."""
HERE = Path(__file__).resolve().parent.parent
"""This checkout's root."""


def _serve(tree: Path, library: Path, endpoint: str) -> subprocess.Popen:
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); from cairn.cli import main; "
        "sys.exit(main(sys.argv[2:]))"
    )
    argv = ["serve", "--library", str(library), "--listen", endpoint, "--workers", "1"]
    return subprocess.Popen(
        [sys.executable, "-c", code, str(tree), *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )


def _planner_seen(endpoint: str) -> bool:
    import zenoh

    session = zenoh.open(zenoh_config((), (endpoint,), False))
    try:
        replies = session.liveliness().get(f"{KEY_SERVICE_PREFIX}/*/{PLANNER_READY}", timeout=0.2)
        return any(reply.ok is not None for reply in replies)
    finally:
        session.close()


def one_start(tree: Path) -> tuple[float | None, float | None]:
    """Seconds from the start to the first answered ``list`` and to the planner token (``None``: unseen)."""
    with tempfile.TemporaryDirectory() as folder:
        endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
        began = time.perf_counter()
        process = _serve(tree, Path(folder) / "library.sqlite3", endpoint)
        listed = planner = None
        try:
            while time.perf_counter() - began < GIVE_UP_S and process.poll() is None:
                if listed is None:
                    try:
                        with ServiceClient([endpoint], timeout=0.2) as client:
                            client.list()
                        listed = time.perf_counter() - began
                    except ServiceError:
                        continue
                if _planner_seen(endpoint):
                    planner = time.perf_counter() - began
                    break
                if time.perf_counter() - began > listed + 20.0:  # a tree without the token
                    break
        finally:
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(15.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        return listed, planner


def _median(values: list[float | None]) -> str:
    seen = [v for v in values if v is not None]
    return "-" if len(seen) < len(values) else f"{statistics.median(seen):.2f}"


def main() -> None:
    """Runs the benchmark and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="starts per tree (default 5)")
    parser.add_argument("--baseline", type=Path, help="another cairn checkout to compare with")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat: expected a positive integer")
    baseline = None if args.baseline is None else args.baseline.resolve()
    if baseline is not None and not (baseline / "cairn" / "cli.py").is_file():
        parser.error(f"--baseline: {baseline} is not a cairn checkout (no cairn/cli.py)")
    trees = [HERE] if baseline is None else [HERE, baseline]
    console = Console(width=120)
    samples: dict[Path, list[tuple[float | None, float | None]]] = {tree: [] for tree in trees}
    for k in range(args.repeat):
        for tree in trees:
            samples[tree].append(one_start(tree))
            console.print(f"start {k + 1}/{args.repeat} of {tree.name}: {samples[tree][-1]}")
    table = Table(title=f"cairn serve start-up, median of {args.repeat} starts [s]")
    for column in ("tree", "list answered", f"target <= {TARGET_LIST_S:g} s", "planner token"):
        table.add_column(column, justify="left" if column == "tree" else "right")
    for tree in trees:
        listed = [s[0] for s in samples[tree]]
        median = _median(listed)
        ok = median != "-" and float(median) <= TARGET_LIST_S
        name = "this tree" if tree == HERE else f"baseline ({tree.name})"
        table.add_row(name, median, "met" if ok else "NOT met", _median([s[1] for s in samples[tree]]))
    console.print(table)


if __name__ == "__main__":
    main()
