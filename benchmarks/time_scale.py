"""How much faster than planned can each controller walk the reference course? (issue 14)

Usage: python benchmarks/time_scale.py [--seeds N] [--factors 1,1.5,2,2.5,3,3.5,4]
                                       [--controllers mpc,tracking] [--jobs N] [--library PATH] [--out DIR]

Plans the reference scenario (``scenarios/stepping_stones.toml``) once per seed (or takes the plans from the
library), then runs every seed's motion executed ``factor`` times faster than planned (the ``time_scale``
disturbance: the motion's time axis divided by the factor, its contact schedule with it) with each
controller, in parallel worker processes (``cairn batch``'s grid). Prints per factor and controller: how
many runs reached the goal, the median time the motion took (the planned duration over the factor, plus
what the reference clock waited), the median torso RMSE and the reference clock's median lag; then, per
controller, the fastest factor at which at least 90 % of the runs reached the goal. The reports go to
``--out`` (default ``benchmarks/out/time_scale``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

# Keep the benchmarks' folder off the import path (benchmarks/controller.py is named like a package).
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from rich.console import Console  # noqa: E402
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn  # noqa: E402
from rich.table import Table  # noqa: E402

from controller.harness.batch import LocalExecutor, grid_cells, run_grid  # noqa: E402
from controller.harness.report import RunReport  # noqa: E402
from controller.options import CONTROLLERS  # noqa: E402
from library.planning import default_planner_backend, plan_or_fetch  # noqa: E402
from library.store import Library  # noqa: E402
from scenarios.profiles import Profile  # noqa: E402
from scenarios.reader import packaged_scenario_path, parse_scenario  # noqa: E402

REFERENCE = "stepping_stones"
SUCCESS_TARGET = 0.9
DEFAULT_FACTORS = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)
MAX_FACTOR = 4.0
"""The ``time_scale`` disturbance's largest factor (``scenarios/disturbances.py``)."""


def _factors(text: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from error
    if not values or any(not (1.0 <= v <= MAX_FACTOR) for v in values):
        raise argparse.ArgumentTypeError(f"expected factors in [1, {MAX_FACTOR:g}], got {text!r}")
    return sorted(set(values))


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def _profile(factor: float) -> Profile:
    label = f"{factor:g}".replace(".", "_")
    return Profile(
        f"time_scale_{label}",
        f"the motion executed {factor:g} times faster than planned",
        ({"kind": "time_scale", "factor": factor},),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=_positive, default=3, help="plans 0..N-1 (default 3)")
    parser.add_argument("--factors", type=_factors, default=list(DEFAULT_FACTORS), help="time-scale factors")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS), help="comma-separated controllers")
    parser.add_argument("--jobs", type=_positive, default=2, help="worker processes (default 2)")
    parser.add_argument("--library", type=Path, default=None, help="the library file (default: per-user)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/out/time_scale"), help="report folder")
    args = parser.parse_args(argv)
    controllers = [c for c in args.controllers.split(",") if c]
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        parser.error(f"unknown controllers {unknown} (expected {', '.join(CONTROLLERS)})")
    console = Console(width=160)
    path = packaged_scenario_path(REFERENCE)
    text = path.read_text()
    scenario = parse_scenario(text, source=str(path))
    motions, durations = {}, {}
    with Library(args.library) as library:
        backend = default_planner_backend()
        for seed in range(args.seeds):
            entry, cached = plan_or_fetch(library, backend, scenario, {"seed": seed})
            console.print(f"seed {seed}: {entry.reference} ({'library' if cached else 'planned'})")
            motions[(scenario.name, seed)] = (text, entry.reference, entry.motion_json)
            durations[seed] = float(json.loads(entry.motion_json)["t"][-1])
    runs = args.out / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    profiles = [_profile(f) for f in args.factors]
    cells = grid_cells(motions, controllers, profiles, range(args.seeds), runs, 900.0)
    executor = LocalExecutor(args.jobs)
    began = time.perf_counter()
    progress = Progress(
        TextColumn("[bold]time scale"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
    )
    try:
        with progress:
            task = progress.add_task("runs", total=len(cells))
            run_grid(cells, executor, on_result=lambda _row: progress.update(task, advance=1))
    finally:
        executor.close()
    reports = {
        cell.key: RunReport.from_dict(json.loads(Path(cell.report_path).read_text())) for cell in cells
    }
    table = Table(
        title=f"{REFERENCE}, {args.seeds} plans, {len(cells)} runs in {time.perf_counter() - began:.0f} s"
    )
    table.add_column("factor")
    table.add_column("planned crossing [s]")
    for controller in controllers:
        for heading in ("goal", "crossing [s]", "torso RMSE [cm]", "clock lag [s]"):
            table.add_column(f"{controller} {heading}")
    fastest: dict[str, float | None] = {c: None for c in controllers}
    for factor, profile in zip(args.factors, profiles, strict=True):
        planned = statistics.median(durations[s] / factor for s in range(args.seeds))
        row = [f"{factor:g}", f"{planned:.1f}"]
        for controller in controllers:
            got = [reports[(scenario.name, controller, profile.name, s)] for s in range(args.seeds)]
            wins = sum(r.success for r in got)
            lags = [0.0 if r.reference_clock is None else r.reference_clock.final_lag_s for r in got]
            crossing = [durations[s] / factor + lag for s, lag in enumerate(lags)]
            row += [
                f"{wins}/{len(got)}",
                f"{statistics.median(crossing):.1f}",
                f"{100 * statistics.median(r.tracking.base_position_rmse_m for r in got):.2f}",
                f"{statistics.median(lags):.2f}",
            ]
            if wins >= SUCCESS_TARGET * len(got):
                fastest[controller] = factor
        table.add_row(*row)
    console.print(table)
    for controller in controllers:
        factor = fastest[controller]
        console.print(
            f"{controller}: fastest factor with >= {SUCCESS_TARGET:.0%} of the runs at the goal: "
            + ("none" if factor is None else f"{factor:g}")
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
