"""Service benchmark: get and list latency over loopback, and the time a cached plan request takes.

Usage: python benchmarks/service.py [--gets 300] [--clients 4] [--gets-per-client 150] [--lists 200]
[--cached 20]

Starts ``cairn serve`` on a temporary library in a subprocess (a free loopback port, scouting off),
plans the reference scenario ``stepping_stones`` once through the client (the reference motion), then
measures, each query a real zenoh round trip on an already-open session (the client checks the
service's liveliness once, not per call): ``get`` of the reference motion with one client and with
several concurrent client processes, ``list``, and a plan request the library already answers.
Prints a table with the targets (get p50 <= 5 ms, p99 <= 20 ms) and stops the service.
"""

from __future__ import annotations

import argparse
import multiprocessing
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from library.client import ServiceClient
from library.motion import motion_to_json
from library.service import free_loopback_port

REFERENCE = "stepping_stones"
SEED = 0
GET_P50_TARGET_MS = 5.0
GET_P99_TARGET_MS = 20.0
WARM_UP = 10


def _start_service(library_path: Path, endpoint: str, log_path: Path) -> subprocess.Popen:
    argv = ["serve", "--library", str(library_path), "--listen", endpoint]
    with log_path.open("wb") as log:
        return subprocess.Popen(
            [sys.executable, "-m", "library.cli", *argv],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=log,
        )


def _wait_ready(process: subprocess.Popen, client: ServiceClient, timeout: float = 30.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise SystemExit(f"cairn serve exited with {process.returncode}")
        ids = client.services(timeout=0.5)
        if ids:
            return ids[0]
        time.sleep(0.05)
    raise SystemExit(f"cairn serve was not ready within {timeout:g} s")


def _timed(call, count: int) -> list[float]:
    for _ in range(WARM_UP):
        call()
    times = []
    for _ in range(count):
        began = time.perf_counter()
        call()
        times.append(time.perf_counter() - began)
    return times


def _get_client(endpoint: str, reference: str, count: int, expected_size: int, barrier, results) -> None:
    """One of the concurrent client processes: its own session, ``count`` gets after the barrier."""
    with ServiceClient([endpoint], timeout=30.0) as client:
        for _ in range(WARM_UP):
            client.get_json(reference)
        barrier.wait(60)
        times = []
        for _ in range(count):
            began = time.perf_counter()
            text = client.get_json(reference)
            times.append(time.perf_counter() - began)
            if len(text) != expected_size:
                raise RuntimeError("a get answered another motion")
    results.put(times)


def _concurrent_gets(endpoint: str, reference: str, clients: int, count: int, size: int) -> list[float]:
    context = multiprocessing.get_context("spawn")
    barrier = context.Barrier(clients)
    results = context.Queue()
    processes = [
        context.Process(target=_get_client, args=(endpoint, reference, count, size, barrier, results))
        for _ in range(clients)
    ]
    for process in processes:
        process.start()
    try:
        times = [t for _ in processes for t in results.get(timeout=300)]
    finally:
        for process in processes:
            process.join(30)
            if process.is_alive():
                process.kill()
    return times


def _ms(times: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(times) * 1000.0, q))


def main() -> None:
    """Runs the benchmark and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gets", type=int, default=300, help="gets with one client")
    parser.add_argument("--clients", type=int, default=4, help="concurrent client processes")
    parser.add_argument("--gets-per-client", type=int, default=150, help="gets per concurrent client")
    parser.add_argument("--lists", type=int, default=200, help="list queries")
    parser.add_argument("--cached", type=int, default=20, help="cached plan requests")
    args = parser.parse_args()
    console = Console(width=160)

    with tempfile.TemporaryDirectory(prefix="cairn-bench-") as folder:
        library_path = Path(folder) / "library.sqlite3"
        endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
        service = _start_service(library_path, endpoint, Path(folder) / "serve.log")
        try:
            with ServiceClient([endpoint], timeout=120.0) as client:
                service_id = _wait_ready(service, client)
                console.print(f"service {service_id} at {endpoint}, library {library_path}")
                began = time.perf_counter()
                motion = client.plan(packaged=REFERENCE, seed=SEED)
                plan_s = time.perf_counter() - began
                reference = f"{motion.name}@1"
                text = client.get_json(reference)
                if text != motion_to_json(motion):
                    raise SystemExit("the stored reference motion differs from the planned one")
                console.print(
                    f"reference motion {reference}: planned in {plan_s:.2f} s, "
                    f"{len(text) / 1e3:.0f} kB JSON, {motion.duration:.1f} s of motion"
                )
                one = _timed(lambda: client.get_json(reference), args.gets)
                lists = _timed(client.list, args.lists)
                cached = _timed(lambda: client.plan(packaged=REFERENCE, seed=SEED), args.cached)
                if len(client.list()) != 1:
                    raise SystemExit("a cached plan request stored a new entry")
            many = _concurrent_gets(endpoint, reference, args.clients, args.gets_per_client, len(text))
        finally:
            service.send_signal(signal.SIGTERM)
            try:
                exit_code = service.wait(20)
            except subprocess.TimeoutExpired:
                service.kill()
                exit_code = service.wait(10)
        log = (Path(folder) / "serve.log").read_text(encoding="utf-8", errors="replace")

    table = Table(title=f"cairn serve over loopback (reference motion {reference}, {len(text) / 1e3:.0f} kB)")
    for column in ("query", "clients", "n", "p50", "p99", "target", "result"):
        table.add_column(column, justify="left" if column in ("query", "target") else "right")

    def verdict(times: list[float]) -> str:
        ok = _ms(times, 50) <= GET_P50_TARGET_MS and _ms(times, 99) <= GET_P99_TARGET_MS
        return "[green]PASS[/green]" if ok else "[red]MISS[/red]"

    target = f"p50 <= {GET_P50_TARGET_MS:g} ms, p99 <= {GET_P99_TARGET_MS:g} ms"
    rows = [
        ("get reference motion", 1, one, target, verdict(one)),
        ("get reference motion", args.clients, many, target, verdict(many)),
        ("list", 1, lists, "-", "-"),
        ("plan (cached)", 1, cached, "-", "-"),
    ]
    for query, clients, times, goal, result in rows:
        table.add_row(
            query,
            str(clients),
            str(len(times)),
            f"{_ms(times, 50):.2f} ms",
            f"{_ms(times, 99):.2f} ms",
            goal,
            result,
        )
    console.print(table)
    planned = log.count("planned in")
    console.print(
        f"first plan of {REFERENCE} (seed {SEED}): {plan_s:.2f} s; plans the service ran: {planned}; "
        f"service exit code after SIGTERM: {exit_code}"
    )


if __name__ == "__main__":
    main()
