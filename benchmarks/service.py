"""Service benchmark: get and list latency over loopback, cached plans, and a mixed load with abandoned plans.

Usage: python benchmarks/service.py [--gets 300] [--clients 4] [--gets-per-client 150] [--lists 200]
[--cached 20] [--load-clients 8] [--load-seconds 60]

Starts ``cairn serve`` on a temporary library in a subprocess (a free loopback port, scouting off),
plans the reference scenario ``stepping_stones`` once through the client (the reference motion), then
measures, each query a real zenoh round trip on an already-open session (the client checks the
service's liveliness once, not per call): ``get`` of the reference motion with one client and with
several concurrent client processes, ``list``, and a plan request the library already answers.
Then the load test: ``--load-clients`` client processes, each with its own session, for
``--load-seconds`` send a seeded mix of gets of the reference motion (60 %), lists (20 %), plan requests
the library answers (15 %) and plan requests for new seeds that they abandon at once (5 %: sent with
``timeout=0.3``, never awaited). Every answer is checked: a get or cached plan must be the reference
motion byte for byte, a list must hold the reference entry; anything else is *wrong*, no answer or an
error (``busy`` included) is *missing*. Prints a table with the targets (get p50 <= 5 ms, p99 <= 20 ms;
under load, no wrong or missing answers) and stops the service.
"""

from __future__ import annotations

import argparse
import hashlib
import multiprocessing
import random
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
from library.errors import ServiceError
from library.motion import motion_to_json
from library.service import KEY_PLAN, free_loopback_port, zenoh_config

REFERENCE = "stepping_stones"
SEED = 0
GET_P50_TARGET_MS = 5.0
GET_P99_TARGET_MS = 20.0
WARM_UP = 10


def _start_service(library_path: Path, endpoint: str, log_path: Path) -> subprocess.Popen:
    argv = ["serve", "--library", str(library_path), "--listen", endpoint, "--allow-store"]
    with log_path.open("wb") as log:
        return subprocess.Popen(
            [sys.executable, "-m", "cairn", *argv],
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


LOAD_MIX = (("get", 0.60), ("list", 0.20), ("plan_cached", 0.15), ("plan_abandoned", 0.05))
ABANDON_TIMEOUT_S = 0.3


def _load_client(
    endpoint: str, reference: str, expected_sha256: str, seconds: float, seed: int, barrier, results
) -> None:
    """One load client process: a seeded mix of queries for ``seconds``; every answer checked."""
    import zenoh

    rng = random.Random(seed)
    kinds, weights = zip(*LOAD_MIX, strict=True)
    name = reference.split("@")[0]
    times: dict[str, list[float]] = {kind: [] for kind in kinds}
    wrong: dict[str, int] = dict.fromkeys(kinds, 0)
    missing: dict[str, int] = dict.fromkeys(kinds, 0)
    problems: list[str] = []
    with ServiceClient([endpoint], timeout=10.0) as client:
        raw = zenoh.open(zenoh_config((), [endpoint], False))
        try:
            client.get_json(reference)
            barrier.wait(120)
            end = time.monotonic() + seconds
            count = 0
            while time.monotonic() < end:
                kind = rng.choices(kinds, weights)[0]
                count += 1
                began = time.perf_counter()
                try:
                    if kind == "get":
                        good = (
                            hashlib.sha256(client.get_json(reference).encode()).hexdigest() == expected_sha256
                        )
                    elif kind == "list":
                        good = any(entry["reference"] == reference for entry in client.list())
                    elif kind == "plan_cached":
                        text = motion_to_json(client.plan(packaged=name, seed=SEED))
                        good = hashlib.sha256(text.encode()).hexdigest() == expected_sha256
                    else:  # sent and left: the client is gone before the service could plan it
                        fresh = 1000 + seed * 100_000 + count
                        selector = f"{KEY_PLAN}?scenario=flat;seed={fresh};timeout={ABANDON_TIMEOUT_S}"
                        raw.get(selector, timeout=ABANDON_TIMEOUT_S)
                        good = True
                except ServiceError as error:
                    missing[kind] += 1
                    if len(problems) < 5:
                        problems.append(f"{kind}: {error}")
                    continue
                times[kind].append(time.perf_counter() - began)
                if not good:
                    wrong[kind] += 1
        finally:
            raw.close()
    results.put({"times": times, "wrong": wrong, "missing": missing, "problems": problems})


def _load(endpoint: str, reference: str, expected_sha256: str, clients: int, seconds: float) -> dict:
    context = multiprocessing.get_context("spawn")
    barrier = context.Barrier(clients)
    results = context.Queue()
    processes = [
        context.Process(
            target=_load_client, args=(endpoint, reference, expected_sha256, seconds, seed, barrier, results)
        )
        for seed in range(clients)
    ]
    for process in processes:
        process.start()
    try:
        parts = [results.get(timeout=seconds + 300) for _ in processes]
    finally:
        for process in processes:
            process.join(30)
            if process.is_alive():
                process.kill()
    merged: dict = {"times": {}, "wrong": {}, "missing": {}, "problems": []}
    for part in parts:
        for field_name in ("times", "wrong", "missing"):
            for kind, value in part[field_name].items():
                merged[field_name][kind] = (
                    merged[field_name].get(kind, [] if field_name == "times" else 0) + value
                )
        merged["problems"] += part["problems"]
    return merged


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
    parser.add_argument("--load-clients", type=int, default=8, help="client processes of the load test")
    parser.add_argument("--load-seconds", type=float, default=60.0, help="duration of the load test [s]")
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
            expected = hashlib.sha256(text.encode()).hexdigest()
            load = _load(endpoint, reference, expected, args.load_clients, args.load_seconds)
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
    load_table = Table(
        title=f"mixed load: {args.load_clients} client processes for {args.load_seconds:g} s "
        f"(abandoned plans sent with timeout={ABANDON_TIMEOUT_S} s)"
    )
    for column in ("query", "answered", "p50", "p99", "wrong", "missing", "target", "result"):
        load_table.add_column(column, justify="left" if column in ("query", "target") else "right")
    for kind, _ in LOAD_MIX:
        times = load["times"].get(kind, [])
        bad = load["wrong"].get(kind, 0) + (load["missing"].get(kind, 0) if kind != "plan_abandoned" else 0)
        if kind == "get":
            goal = f"p99 <= {GET_P99_TARGET_MS:g} ms, 0 wrong or missing"
            met = bool(times) and _ms(times, 99) <= GET_P99_TARGET_MS and bad == 0
        else:
            goal = "0 wrong or missing" if kind != "plan_abandoned" else "-"
            met = bad == 0
        load_table.add_row(
            kind,
            str(len(times)),
            f"{_ms(times, 50):.2f} ms" if times else "-",
            f"{_ms(times, 99):.2f} ms" if times else "-",
            str(load["wrong"].get(kind, 0)),
            str(load["missing"].get(kind, 0)),
            goal,
            ("[green]PASS[/green]" if met else "[red]MISS[/red]") if goal != "-" else "-",
        )
    console.print(load_table)
    for problem in load["problems"][:10]:
        console.print(f"  {problem}")
    planned = log.count("planned in")
    console.print(
        f"first plan of {REFERENCE} (seed {SEED}): {plan_s:.2f} s; plans the service ran: {planned}; "
        f"service exit code after SIGTERM: {exit_code}; abandoned plan requests dropped unplanned: "
        f"{log.count('waited past its client')}, stopped at their deadline: {log.count('deadline passed')}"
    )


if __name__ == "__main__":
    main()
