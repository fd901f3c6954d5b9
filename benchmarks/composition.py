"""Composition benchmark: composed maneuvers run by both controllers, against the composer's prediction.

Usage: python benchmarks/composition.py [--library PATH] [--only dance,course,gap,blend]

Plans the packaged primitives into a library (``cairn library add-primitives``, reused when stored) and one
extra motion for the gap case, then for each composition composes it (printing the junctions) and runs the
composed motion in MuJoCo with the MPC and with the set-point tracker (lockstep, no video):

* ``dance``: twelve pose and stepping primitives joined with ``none`` (the packaged ``dance``);
* ``course``: walk, turn_left, walk, side_right, crouch, turn_right, walk, every junction ``auto`` (the
  packaged ``course``); the issue's target: the MPC ends within 10 cm and 0.2 rad of the composed end pose;
* ``gap``: the primitive walk (0.5 m), then a 0.5 m walk planned from x = 0.6 m and kept where it was planned
  (``align = "world"``): a 10 cm discontinuity, joined ``auto``;
* ``blend``: the same with the second walk planned from x = 0.52 m: a 2 cm discontinuity, which passes with
  ``none``, so the controllers meet the jump itself.

Prints per composition and controller: success, the end pose's distance to the composed (predicted) end pose,
the torso and foot RMSE, the real-time factor, and the strategies taken. Timings depend on the machine.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

# Keep the benchmarks' folder off the import path (benchmarks/controller.py is named like a package).
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402

from controller.harness.composing import compose_file, fetch_motions  # noqa: E402
from controller.harness.run import run_motion  # noqa: E402
from library.store import Library  # noqa: E402
from planner.pipeline import effective_settings, plan  # noqa: E402
from robots.model import load_robot  # noqa: E402
from scenarios.composition import Composition, CompositionStep, resolve_composition  # noqa: E402
from scenarios.reader import parse_scenario, resolve_scenario  # noqa: E402

GOAL_POSITION_M = 0.10
GOAL_YAW_RAD = 0.2

GAP_STARTS_M = {"gap": 0.6, "blend": 0.52}
"""Where the second walk of each gap case starts [m] (the first ends at x = 0.5 m)."""

_GAP_WALK = """format = "cairn.scenario/1"
name = "walk_from_{cm:03d}"
description = "0.5 m forward from x = {x} m on flat ground, relative"
robot = "anymal_c"

[start]
base = [{x}, 0.0, 0.5, 0.0]

[goal]
base = [{x_goal}, 0.0, 0.5, 0.0]
position_tolerance = 0.03
yaw_tolerance = 0.05

[terrain]
ground_height = 0.0
ground_steppable = true

[planner]
final_stance = "nominal"

[task]
kind = "travel"
frame = "relative"
"""


def _library(path: Path, console: Console) -> None:
    """The primitives and the gap cases' extra walks in the library at ``path``."""
    done = subprocess.run(
        [sys.executable, "-m", "cairn", "library", "--library", str(path), "add-primitives"], check=False
    )
    if done.returncode != 0:
        raise SystemExit(f"add-primitives failed (exit code {done.returncode})")
    with Library(path) as store:
        for x in GAP_STARTS_M.values():
            name = _gap_walk_name(x)
            if name not in store.names():
                text = _GAP_WALK.format(cm=round(100 * x), x=x, x_goal=round(x + 0.5, 6))
                scenario = parse_scenario(text, source=f"<benchmark {name}>")
                result = plan(scenario, effective_settings(scenario))
                store.store(result.motion, scenario=scenario, report=result.report)
                console.print(f"planned {name} in {result.total_time_s:.1f} s")


def _gap_walk_name(x: float) -> str:
    return f"walk_from_{round(100 * x):03d}"


def _compositions(only: set[str]) -> list[Composition]:
    gaps = [
        Composition(
            name,
            "flat",
            (CompositionStep("walk"), CompositionStep(_gap_walk_name(x), transition="auto", align="world")),
        )
        for name, x in GAP_STARTS_M.items()
    ]
    chosen = [resolve_composition("dance"), resolve_composition("course"), *gaps]
    return [c for c in chosen if c.name in only]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--library", type=Path, help="the library (default: a temporary one)")
    parser.add_argument(
        "--only", default="dance,course,gap,blend", help="which compositions (comma-separated)"
    )
    args = parser.parse_args(argv)
    console = Console(highlight=False, width=150)
    with tempfile.TemporaryDirectory() as folder:
        path = args.library or Path(folder) / "library.sqlite3"
        _library(path, console)
        scenario = resolve_scenario("flat")
        robot = load_robot(scenario.robot)
        table = Table(title="composed maneuvers (lockstep, one process)")
        columns = ("composition", "controller", "success", "end - predicted", "torso / feet RMSE")
        for column in (*columns, "RTF", "strategies"):
            table.add_column(column)
        for composition in _compositions(set(args.only.split(","))):
            motions = fetch_motions([s.motion for s in composition.steps], library=path)
            composed = compose_file(composition, scenario, motions, robot=robot)
            taken = [j.strategy for j in composed.junctions]
            strategies = ", ".join(f"{taken.count(name)} {name}" for name in dict.fromkeys(taken))
            run_scenario = composed.goal_scenario(scenario, GOAL_POSITION_M, GOAL_YAW_RAD)
            for controller in ("mpc", "tracking"):
                report = run_motion(run_scenario, composed.motion, controller, robot=robot).report
                table.add_row(
                    composition.name,
                    controller,
                    "yes" if report.success else f"no: {report.failure_kind.value}",
                    f"{report.goal_error.position_m * 100:.1f} cm, {report.goal_error.yaw_rad:.3f} rad",
                    f"{report.tracking.base_position_rmse_m * 100:.2f} / "
                    f"{report.tracking.foot_position_rmse_m * 100:.2f} cm",
                    f"{report.real_time_factor:.2f}",
                    strategies,
                )
                outcome = "success" if report.success else report.failure_detail
                console.print(f"{composition.name} with {controller}: {outcome}")
    console.print(table)
    console.print(
        f"success: the torso ends within {GOAL_POSITION_M * 100:.0f} cm and {GOAL_YAW_RAD} rad of the "
        "composed end pose, no torso or foot contact off the steppable tops, no fall"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
