"""MPC benchmark: the real-time iteration's cost and the closed loop's real-time factor.

Usage: python benchmarks/mpc.py [--scenario stepping_stones] [--rate 50] [--payload KG]

Plans the scenario (seed 0) and runs it with the MPC in this process (lockstep, no video), with the
external-wrench observer in the loop (its estimate in the MPC's model and the inverse dynamics) and the
reference clock, as ``cairn run`` runs; ``--payload`` adds an unmodelled payload of that mass 10 cm behind
and above the torso's origin, so the estimate is not zero. Prints the MPC iteration (linearize, build,
solve, read) p50/p95, its parts' p50/p95, the share of the iteration spent in OSQP, the OSQP iterations,
the closed loop's real-time factor with the MPC at the given rate and the wrench estimated at the end. The
machine's other load shows in every time: compare runs back to back.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

# This file's folder holds controller.py: keep it off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402

from controller.control.mpc_problem import MpcSettings  # noqa: E402
from controller.harness.run import run_motion  # noqa: E402
from planner.pipeline import effective_settings, plan  # noqa: E402
from scenarios.disturbances import Payload  # noqa: E402
from scenarios.reader import resolve_scenario  # noqa: E402


def main() -> None:
    """Runs the benchmark and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="stepping_stones")
    parser.add_argument("--rate", type=float, default=50.0, help="MPC rate [Hz]")
    parser.add_argument(
        "--payload", type=float, default=0.0, help="an unmodelled payload [kg] (default none)"
    )
    args = parser.parse_args()
    scenario = resolve_scenario(args.scenario)
    motion = plan(scenario, effective_settings(scenario)).motion
    if args.payload > 0.0:
        scenario = dataclasses.replace(
            scenario, disturbances=(*scenario.disturbances, Payload(args.payload, (-0.1, 0.0, 0.1)))
        )
    settings = MpcSettings(rate_hz=args.rate)
    result = run_motion(scenario, motion, "mpc", mpc_settings=settings)
    stats = result.controller.stats
    report = result.report
    ms = lambda values, q: 1e3 * float(np.percentile(values, q))  # noqa: E731
    table = Table(
        title=f"MPC on {scenario.name}: {settings.intervals} intervals over {settings.horizon_s:g} s, "
        f"{settings.rate_hz:g} Hz (lockstep, no video)"
    )
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("target", justify="right")
    table.add_row("success", str(report.success), "True")
    table.add_row("MPC iterations", str(len(stats.iteration_s)), "")
    table.add_row("iteration p50", f"{ms(stats.iteration_s, 50):.2f} ms", "<= 3 ms")
    table.add_row("iteration p95", f"{ms(stats.iteration_s, 95):.2f} ms", "<= 5 ms")
    table.add_row("  linearize + build p50", f"{ms(stats.linearize_build_s, 50):.2f} ms", "")
    table.add_row("  linearize + build p95", f"{ms(stats.linearize_build_s, 95):.2f} ms", "")
    table.add_row("  OSQP p50", f"{ms(stats.osqp_s, 50):.2f} ms", "")
    table.add_row("  OSQP p95", f"{ms(stats.osqp_s, 95):.2f} ms", "")
    rest = np.asarray(stats.iteration_s) - np.asarray(stats.linearize_build_s) - np.asarray(stats.osqp_s)
    table.add_row("  reading the solution p50", f"{ms(rest, 50):.2f} ms", "")
    table.add_row(
        "share of the iteration in OSQP", f"{100 * sum(stats.osqp_s) / sum(stats.iteration_s):.0f} %", ""
    )
    table.add_row(
        "OSQP iterations p50 / p95 / max",
        f"{np.median(stats.osqp_iterations):.0f} / {np.percentile(stats.osqp_iterations, 95):.0f} / "
        f"{max(stats.osqp_iterations)}",
        "",
    )
    table.add_row("failed solves", str(stats.failed), "0")
    table.add_row("closed-loop real-time factor", f"{report.real_time_factor:.2f}", ">= 1")
    for key, share in report.timing.share_of_wall_time.items():
        table.add_row(f"share of loop wall time: {key}", f"{share * 100:.1f} %", "")
    table.add_row("torso position RMSE", f"{report.tracking.base_position_rmse_m * 100:.2f} cm", "")
    wrench = report.external_wrench
    if wrench is not None:
        force, torque = wrench.force_world, wrench.torque_world
        table.add_row(
            "external wrench estimated at the end",
            f"[{force[0]:.1f}, {force[1]:.1f}, {force[2]:.1f}] N, [{torque[0]:.1f}, {torque[1]:.1f}, "
            f"{torque[2]:.1f}] N m",
            f"{-9.81 * args.payload:.1f} N down" if args.payload > 0 else "",
        )
    Console(width=120).print(table)


if __name__ == "__main__":
    main()
