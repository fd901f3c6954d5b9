"""Closed-loop benchmark: real-time factor, inverse-dynamics solve times, where the time goes.

Usage: python benchmarks/controller.py [--scenario stepping_stones]

Plans the scenario (seed 0), runs it with the tracking controller in this process (lockstep, no
video) and prints the real-time factor, the inverse dynamics' solve time p50/p95 and the share of
the loop's wall time spent in MuJoCo, Pinocchio, OSQP, building the QP and the controller.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

# This file is named like the package it measures: keep its folder off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402

from controller.harness.run import run_motion  # noqa: E402
from planner.pipeline import effective_settings, plan  # noqa: E402
from scenarios.reader import resolve_scenario  # noqa: E402


def main() -> None:
    """Runs the benchmark and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="stepping_stones")
    args = parser.parse_args()
    scenario = resolve_scenario(args.scenario)
    motion = plan(scenario, effective_settings(scenario)).motion
    report = run_motion(scenario, motion, "tracking").report
    solve = report["timing"]["inverse_dynamics"]["solve_ms"]
    table = Table(title=f"closed loop on {scenario.name} (tracking controller, lockstep, no video)")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("target", justify="right")
    table.add_row("success", str(report["success"]), "True")
    table.add_row("simulated time", f"{report['sim_time_s']:.1f} s", "")
    table.add_row("real-time factor", f"{report['real_time_factor']:.2f}", ">= 1 (aim 3)")
    table.add_row("inverse dynamics p50", f"{solve['p50']:.3f} ms", "")
    table.add_row("inverse dynamics p95", f"{solve['p95']:.3f} ms", "<= 1 ms")
    for key, share in report["timing"]["share_of_wall_time"].items():
        table.add_row(f"share of wall time: {key}", f"{share * 100:.1f} %", "")
    table.add_row(
        "torso position RMSE", f"{report['tracking']['base_position_rmse_m'] * 100:.2f} cm", "<= 3 cm"
    )
    Console(width=120).print(table)


if __name__ == "__main__":
    main()
