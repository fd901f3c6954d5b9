"""Planning benchmark: success rate, time per stage, margins, durations and steps per scenario set.

Usage: python benchmarks/plan.py [--seeds 10] [--generated 5]

Plans the reference scenario for seeds 0..N-1 and generated scenarios (stones, curved and overhead at
moderate difficulty, seeds 0..M-1) in this process, one after another, and prints a table. Times are
wall-clock on this machine; quote medians from one run.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from planner.errors import PlanningError
from planner.pipeline import STAGES, effective_settings, plan
from scenarios.generator import generate
from scenarios.reader import load_scenario

REFERENCE = Path(__file__).resolve().parent.parent / "scenarios" / "stepping_stones.toml"


def run_set(label: str, scenarios: list, console: Console) -> dict:
    """Plans every (scenario, seed) of a set and collects the numbers."""
    rows = []
    for scenario, seed in scenarios:
        settings = effective_settings(scenario, {"seed": seed})
        began = time.perf_counter()
        try:
            result = plan(scenario, settings)
        except PlanningError as error:
            rows.append({"ok": False, "stage": error.stage, "total": time.perf_counter() - began})
            console.print(f"  {label} {scenario.name} seed {seed}: failed in {error.stage}")
            continue
        rows.append(
            {
                "ok": True,
                "total": result.total_time_s,
                **result.stage_times_s,
                "margin": result.report.min_com_margin_m,
                "duration": result.motion.duration,
                "steps": len(result.sequence.steps),
            }
        )
        console.print(f"  {label} {scenario.name} seed {seed}: {result.total_time_s:.2f} s")
    return {"label": label, "rows": rows}


def _median_max(values: list[float], unit: str = "s", scale: float = 1.0) -> str:
    if not values:
        return "-"
    return f"{statistics.median(values) * scale:.2f} / {max(values) * scale:.2f} {unit}"


def main() -> None:
    """Runs the benchmark and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="seeds of the reference scenario")
    parser.add_argument("--generated", type=int, default=5, help="seeds per generated kind")
    args = parser.parse_args()
    console = Console(width=200)
    reference = load_scenario(REFERENCE)
    sets = [run_set("reference", [(reference, seed) for seed in range(args.seeds)], console)]
    for kind in ("stones", "curved", "overhead"):
        scenarios = [(generate(kind, seed, "moderate"), 0) for seed in range(args.generated)]
        sets.append(run_set(f"{kind} (moderate)", scenarios, console))
    table = Table(title="cairn plan benchmark (median / max)")
    for column in (
        "set",
        "success",
        *[f"{s} time" for s in STAGES],
        "total time",
        "min COM margin",
        "duration",
        "steps",
    ):
        table.add_column(column, justify="right")
    for entry in sets:
        rows = entry["rows"]
        ok = [row for row in rows if row["ok"]]
        table.add_row(
            entry["label"],
            f"{len(ok)}/{len(rows)}",
            *[_median_max([row[stage] for row in ok]) for stage in STAGES],
            _median_max([row["total"] for row in ok]),
            f"{min(row['margin'] for row in ok) * 100:.1f} cm" if ok else "-",
            _median_max([row["duration"] for row in ok]),
            _median_max([row["steps"] for row in ok], unit="", scale=1.0),
        )
    console.print(table)


if __name__ == "__main__":
    main()
