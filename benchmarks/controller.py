"""Closed-loop benchmark: real-time factor of both controllers, solve times, where the time goes, realtime.

Usage: python benchmarks/controller.py [--scenario stepping_stones] [--no-realtime] [--latency-ms 30]

Plans the scenario (seed 0, about 3 s), then runs it in this process, no video:

* lockstep with the MPC and with the tracking controller: the real-time factor, the inverse dynamics'
  solve time p50/p95, the MPC iteration p50/p95 (MPC runs), and the shares of the loop's wall time spent in
  MuJoCo, Pinocchio, OSQP, building the inverse dynamics' QP, the controller and the harness (the rest);
* ``--realtime`` (paced to the wall clock, as ``cairn run --realtime``) with the MPC under a
  ``latency`` disturbance: the real-time factor and whether the loop kept up with the wall clock; the MPC
  solves beside the loop there (a child process), so also its handover time and skipped iterations.

Timings depend on the machine and on what else runs on it: compare runs on an idle core.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

# This file is named like the package it measures: keep its folder off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402

from controller.harness.report import RunReport  # noqa: E402
from controller.harness.run import run_motion  # noqa: E402
from planner.pipeline import effective_settings, plan  # noqa: E402
from scenarios.disturbances import Latency  # noqa: E402
from scenarios.reader import resolve_scenario  # noqa: E402

TARGET_RTF_MPC = 3.0
TARGET_ID_P95_MS = 0.5
TARGET_MPC_P50_MS = 3.0
TARGET_MPC_P95_MS = 5.0
TARGET_REALTIME_RTF = 1.0
REALTIME_RTF_SLACK = 0.005  # a paced loop ends a sleep's overshoot behind: 0.995 counts as keeping up


def _mark(ok: bool | None) -> str:
    if ok is None:
        return ""
    return "[green]ok[/]" if ok else "[red]miss[/]"


def _lockstep_table(scenario_name: str, reports: dict[str, RunReport]) -> Table:
    table = Table(title=f"closed loop on {scenario_name}, lockstep, no video")
    table.add_column("quantity")
    for name in reports:
        table.add_column(name, justify="right")
    table.add_column("target", justify="right")
    table.add_column("", justify="left")

    def row(label: str, values: list[str], target: str = "", ok: bool | None = None) -> None:
        table.add_row(label, *values, target, _mark(ok))

    mpc = reports.get("mpc")
    row(
        "success",
        [str(r.success) for r in reports.values()],
        "True",
        all(r.success for r in reports.values()),
    )
    row("failure", [r.failure_detail or "-" for r in reports.values()])
    row("simulated time", [f"{r.sim_time_s:.1f} s" for r in reports.values()])
    row("wall time", [f"{r.wall_time_s:.1f} s" for r in reports.values()])
    row(
        "real-time factor",
        [f"{r.real_time_factor or 0.0:.2f}" for r in reports.values()],
        f">= {TARGET_RTF_MPC:g} (mpc)",
        None if mpc is None else (mpc.real_time_factor or 0.0) >= TARGET_RTF_MPC,
    )
    ids = [r.timing.inverse_dynamics.solve_ms for r in reports.values()]
    row("inverse dynamics p50", [f"{s.p50:.3f} ms" for s in ids])
    row(
        "inverse dynamics p95",
        [f"{s.p95:.3f} ms" for s in ids],
        f"<= {TARGET_ID_P95_MS:g} ms",
        all(s.p95 <= TARGET_ID_P95_MS for s in ids),
    )
    mpcs = [r.timing.mpc for r in reports.values()]
    if any(m is not None for m in mpcs):
        row(
            "MPC iteration p50",
            [f"{m.solve_ms.p50:.2f} ms" if m else "-" for m in mpcs],
            f"<= {TARGET_MPC_P50_MS:g} ms",
            all(m.solve_ms.p50 <= TARGET_MPC_P50_MS for m in mpcs if m),
        )
        row(
            "MPC iteration p95",
            [f"{m.solve_ms.p95:.2f} ms" if m else "-" for m in mpcs],
            f"<= {TARGET_MPC_P95_MS:g} ms",
            all(m.solve_ms.p95 <= TARGET_MPC_P95_MS for m in mpcs if m),
        )
        row("MPC iterations / failed", [f"{m.iterations} / {m.failed_solves}" if m else "-" for m in mpcs])
    shares = [dict(r.timing.share_of_wall_time.items()) for r in reports.values()]
    for key in ("mujoco", "pinocchio", "osqp", "qp_build", "controller", "harness"):
        values = [s.get(key) for s in shares]
        row(f"share of wall time: {key}", [f"{v * 100:.1f} %" if v is not None else "-" for v in values])
    row(
        "torso position RMSE",
        [f"{r.tracking.base_position_rmse_m * 100:.2f} cm" for r in reports.values()],
        "<= 3 cm",
    )
    return table


def _realtime_table(scenario_name: str, latency_ms: float, report: RunReport) -> Table:
    pacing = report.timing.realtime
    table = Table(title=f"--realtime on {scenario_name}, MPC, {latency_ms:g} ms latency")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("target", justify="right")
    table.add_column("", justify="left")
    rtf = report.real_time_factor or 0.0
    table.add_row("success", str(report.success), "True", _mark(report.success))
    if report.failure_detail:
        table.add_row("failure", report.failure_detail, "", "")
    table.add_row(
        "real-time factor",
        f"{rtf:.3f}",
        f">= {TARGET_REALTIME_RTF:g} (paced: 1 at best)",
        _mark(rtf >= TARGET_REALTIME_RTF - REALTIME_RTF_SLACK),
    )
    if pacing is not None:
        table.add_row("kept up with the wall clock", str(pacing.kept_up), "True", _mark(pacing.kept_up))
        table.add_row("ticks behind the wall clock", str(pacing.late_ticks), "", "")
        table.add_row("largest lag", f"{pacing.max_lag_s * 1e3:.1f} ms", "", "")
        share = pacing.sleep_share
        table.add_row(
            "share of wall time waiting", f"{share * 100:.1f} %" if share is not None else "-", "", ""
        )
    mpc = report.timing.mpc
    if mpc is not None:
        table.add_row(
            "MPC iteration p50 / p95", f"{mpc.solve_ms.p50:.2f} / {mpc.solve_ms.p95:.2f} ms", "", ""
        )
        if mpc.asynchronous is not None:  # solved beside the loop, in a child process
            handover = mpc.asynchronous.handover_ms
            table.add_row("MPC handover p50 / p95", f"{handover.p50:.2f} / {handover.p95:.2f} ms", "", "")
            table.add_row("MPC iterations skipped", str(mpc.asynchronous.skipped_iterations), "", "")
    solve = report.timing.inverse_dynamics.solve_ms
    table.add_row("inverse dynamics p50 / p95", f"{solve.p50:.3f} / {solve.p95:.3f} ms", "", "")
    table.add_row("late touchdowns", str(report.late_touchdowns.count), "", "")
    return table


def main() -> None:
    """Runs the benchmark and prints the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="stepping_stones")
    parser.add_argument("--controllers", default="mpc,tracking", help="comma-separated, lockstep")
    parser.add_argument("--no-realtime", action="store_true", help="skip the --realtime run")
    parser.add_argument("--latency-ms", type=float, default=30.0, help="the realtime run's latency [ms]")
    args = parser.parse_args()
    console = Console(width=130)
    scenario = resolve_scenario(args.scenario)
    settings = effective_settings(scenario)
    motion = plan(scenario, settings).motion
    console.print(
        f"planned {scenario.name} (seed {getattr(settings, 'seed', 0)}): {motion.duration:.1f} s of motion"
    )
    reports: dict[str, RunReport] = {}
    for controller in [c.strip() for c in args.controllers.split(",") if c.strip()]:
        console.print(f"running {controller}, lockstep ...")
        reports[controller] = run_motion(scenario, motion, controller).report
    console.print(_lockstep_table(scenario.name, reports))
    if not args.no_realtime:
        delayed = dataclasses.replace(
            scenario, disturbances=(*scenario.disturbances, Latency(delay=args.latency_ms / 1e3))
        )
        console.print(f"running mpc, --realtime, {args.latency_ms:g} ms latency ...")
        report = run_motion(delayed, motion, "mpc", realtime=True).report
        console.print(_realtime_table(scenario.name, args.latency_ms, report))


if __name__ == "__main__":
    main()
