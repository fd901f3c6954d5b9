"""``cairn demo``: the whole chain on the reference scenario, as separate processes.

1. plan ``stepping_stones`` into the library (or reuse the stored plan of the same scenario and seed);
2. start ``cairn serve`` on that library as a separate process;
3. run ``cairn run ... --motion stepping_stones --connect ...`` as another process, which fetches the
   motion over zenoh, executes it in MuJoCo and writes the report, a video and a plot;
4. print the report, stop the service, exit 0 when the run succeeded.

``cairn demo --dance`` runs the composer's chain instead: the packaged primitives planned into the library
(``cairn library add-primitives``, reused when stored), ``cairn serve``, then ``cairn compose dance`` (the
junction table and the composition's plot) and ``cairn run flat --composition dance --connect ...``, which
fetches the twelve primitives over zenoh, composes them onto the robot's start and executes the dance with
the MPC (report, video and the composition's plot: the composed trajectory against the executed one).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from cairn.errors import CairnError
from robots.cli import robot_id

if TYPE_CHECKING:  # the command line registers without the heavy modules; the command imports what it runs
    from rich.console import Console


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn demo`` to the command line."""
    parser = subparsers.add_parser(
        "demo",
        help="plan, serve and execute the reference stepping-stone scenario end to end",
        description="Plan the reference scenario (or reuse the stored plan), start cairn serve, run the "
        "controller as another process that fetches the motion over zenoh, and write the report, video and "
        "plot into a folder.",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("cairn-demo"), help="output folder (default cairn-demo)"
    )
    parser.add_argument(
        "--library", metavar="PATH", help="the library file (default: CAIRN_LIBRARY or per-user)"
    )
    parser.add_argument("--no-video", action="store_true", help="skip the video (faster)")
    parser.add_argument(
        "--robot",
        type=robot_id,
        metavar="ID",
        help="the robot (default anymal_c): the scenario and the primitives scaled to it (cairn robots)",
    )
    parser.add_argument(
        "--dance",
        action="store_true",
        help="the composer's demo: twelve library primitives composed into a dance and run with the MPC",
    )
    parser.set_defaults(func=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    """Runs the demo; returns the run's exit code (0 on success)."""
    from rich.console import Console

    from library.service import free_loopback_port

    console = Console(highlight=False)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    if args.library:
        env["CAIRN_LIBRARY"] = str(Path(args.library).resolve())
    cairn = [sys.executable, "-m", "cairn"]
    robot = ["--robot", args.robot] if args.robot else []
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    stages = _Stages()
    if args.dance:
        console.rule("1. plan the primitives into the library (reused when already stored)")
        with stages.stage("plan the primitives"):
            added = subprocess.run([*cairn, "library", "add-primitives", *robot], env=env, check=False)
        if added.returncode != 0:
            raise CairnError(f"planning the primitives failed (exit code {added.returncode})")
    else:
        console.rule("1. plan the reference scenario (reused when already stored)")
    # The service's log goes to a file: a pipe nobody reads would block it once full.
    service_log = (out / "service.log").open("w", encoding="utf-8")
    service = subprocess.Popen(
        [*cairn, "serve", "--listen", endpoint, "--allow-store"], env=env, stderr=service_log, text=True
    )
    try:
        if args.dance:
            return _dance(console, cairn, robot, endpoint, env, out, not args.no_video, stages)
        with stages.stage("plan (the service started beside it)"):
            planned = subprocess.run(
                [
                    *cairn,
                    "plan",
                    "stepping_stones",
                    *robot,
                    "--connect",
                    endpoint,
                    "--timeout",
                    "600",
                    "--out",
                    str(out / "stepping_stones.json"),
                    "--plot",
                    str(out / "plan.png"),
                ],
                env=env,
                check=False,
            )
        if planned.returncode != 0:
            raise CairnError(f"planning failed (exit code {planned.returncode})")
        console.rule("2. the controller process fetches the motion over zenoh and runs it in MuJoCo")
        command = _run_command(
            cairn, "stepping_stones", [*robot, "--motion", "stepping_stones"], endpoint, out
        )
        if not args.no_video:
            command += ["--video", str(out / "run.mp4")]
        return _run_and_report(console, command, env, out, 3, stages)
    finally:
        service.send_signal(signal.SIGTERM)
        try:
            service.wait(timeout=30)
        except subprocess.TimeoutExpired:
            service.kill()
        service_log.close()


class _Stages:
    """How long each stage of the demo took [s], for the summary at its end."""

    def __init__(self) -> None:
        self.seconds: list[tuple[str, float]] = []

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        began = time.perf_counter()
        try:
            yield
        finally:
            self.seconds.append((name, time.perf_counter() - began))

    def summary(self, loop_s: float | None) -> str:
        """One line: each stage's time, and the closed loop's own share of the run's.

        The rest of the run is the process's start, fetching the motion, the plot and the video's encoding.
        """
        parts = [f"{name} {seconds:.1f} s" for name, seconds in self.seconds]
        loop = "" if loop_s is None else f" (the closed loop {loop_s:.1f} s of it)"
        return "stages: " + ", ".join(parts) + loop


def _run_and_report(
    console: Console, command: list[str], env: dict[str, str], out: Path, step: int, stages: _Stages
) -> int:
    """Runs ``cairn run ...`` as a process, prints its report (step ``step`` of the demo); its exit code."""
    with stages.stage("run (the motion fetched, simulated, plotted, filmed)"):
        run = subprocess.run(command, env=env, check=False)
    console.rule(f"{step}. report ({stages.seconds[-1][1]:.0f} s)")
    report_path = out / "report.json"
    loop_s = None
    if report_path.is_file():
        report = json.loads(report_path.read_text())
        loop_s = report.get("wall_time_s")
        junctions = report.pop("composition", {}).get("junctions", [])
        console.print_json(json.dumps(report))
        if junctions:  # cairn run printed their table; the report's "composition" holds them in full
            taken = ", ".join(f"{j['index']}: {j['strategy']}" for j in junctions)
            console.print(f"composition: {len(junctions)} junctions ({taken})")
    console.print(f"outputs in {out.resolve()}: {', '.join(sorted(p.name for p in out.iterdir()))}")
    console.print(stages.summary(loop_s))
    return run.returncode


def _dance(
    console: Console,
    cairn: list[str],
    robot: list[str],
    endpoint: str,
    env: dict[str, str],
    out: Path,
    video: bool,
    stages: _Stages,
) -> int:
    """The dance: composed from the service's library, then run with the MPC as another process."""
    console.rule("2. compose the dance: each junction evaluated with one MPC iteration")
    with stages.stage("compose"):
        composed = subprocess.run(
            [*cairn, "compose", "dance", *robot, "--connect", endpoint, "--plot", str(out / "composed.png")],
            env=env,
            check=False,
        )
    if composed.returncode != 0:
        raise CairnError(f"composing the dance failed (exit code {composed.returncode})")
    console.rule("3. the controller process fetches the primitives over zenoh, composes and runs the dance")
    command = _run_command(cairn, "flat", [*robot, "--composition", "dance"], endpoint, out)
    if video:
        command += ["--video", str(out / "run.mp4")]
    return _run_and_report(console, command, env, out, 4, stages)


def _run_command(cairn: list[str], scenario: str, source: list[str], endpoint: str, out: Path) -> list[str]:
    """``cairn run SCENARIO SOURCE... --connect ENDPOINT`` writing its report and plot into ``out``."""
    report, plot = str(out / "report.json"), str(out / "run.png")
    return [*cairn, "run", scenario, *source, "--connect", endpoint, "--report", report, "--plot", plot]
