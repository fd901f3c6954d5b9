"""Shows a failed run of a ``cairn batch`` grid: re-runs it and draws its plot and two video frames.

Usage: python benchmarks/gap_failures.py BATCH_DIR [--library PATH] [--out DIR] [--controllers mpc,tracking]
                                         [--width 480]

For each controller, takes the first failed run of the grid (scenario, profile and seed order), rebuilds
its scenario with the disturbances the report recorded (the drawn ones), fetches the motion from the
library by the reference the report names, and runs it again (lockstep, so the same failure at the same
time: the script checks it). Writes ``<controller>_<scenario>_<profile>_seed<k>_plot.png`` (the planned
against the executed trajectories) and ``..._frames.png`` (the tracking camera 1 s before the failure and
a control tick before it) to ``--out`` (default ``benchmarks/out/gap_failures``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")
# Keep the benchmarks' folder off the import path (benchmarks/controller.py is named like a package).
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import imageio.v2 as imageio  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from controller.harness.plot import plot_run  # noqa: E402
from controller.harness.report import RunReport  # noqa: E402
from controller.harness.run import run_motion  # noqa: E402
from library.store import Library  # noqa: E402
from scenarios.reader import resolve_scenario  # noqa: E402


def _first_failures(runs: Path, controllers: list[str]) -> dict[str, RunReport]:
    found: dict[str, RunReport] = {}
    for path in sorted(runs.glob("*.json")):
        report = RunReport.from_dict(json.loads(path.read_text()))
        if not report.success and report.controller in controllers and report.controller not in found:
            found[report.controller] = report
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("batch", type=Path, help="a cairn batch --out folder")
    parser.add_argument("--library", type=Path, default=None, help="the library the batch used")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/out/gap_failures"))
    parser.add_argument("--controllers", default="mpc,tracking")
    parser.add_argument("--width", type=int, default=480, help="frame width [pixels] (height 3/4 of it)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    failures = _first_failures(args.batch / "runs", args.controllers.split(","))
    if not failures:
        print("no failed run in the grid")
        return 0
    with Library(args.library) as library:
        for controller, report in failures.items():
            scenario = resolve_scenario(report.scenario)
            scenario = dataclasses.replace(
                scenario, disturbances=report.disturbances, text=None, content_sha256=""
            )
            motion = library.get(report.motions[0]).motion()
            failed_at = float(report.failure.time_s)
            # The failing tick ends the run before the tick callback: the last frame is a tick before it.
            wanted = [max(failed_at - 1.0, 0.0), max(failed_at - 0.005, 0.0)]
            frames: list[np.ndarray] = []
            holder: dict[str, mujoco.Renderer] = {}

            def on_tick(sim, _wall, wanted=wanted, frames=frames, holder=holder) -> None:
                if not wanted or sim.time + 1e-9 < wanted[0]:
                    return
                if "renderer" not in holder:
                    holder["renderer"] = mujoco.Renderer(
                        sim.world.mjmodel, height=args.width * 3 // 4, width=args.width
                    )
                renderer = holder["renderer"]
                renderer.update_scene(sim.data, camera=sim.world.camera_name)
                frames.append(renderer.render().copy())
                wanted.pop(0)

            result = run_motion(scenario, motion, controller, on_tick=on_tick)
            if "renderer" in holder:
                holder["renderer"].close()
            again = result.report
            same = again.failure_kind is report.failure_kind and abs(again.failure.time_s - failed_at) < 1e-6
            batch = report.batch
            stem = f"{controller}_{report.scenario}_{batch.profile}_seed{batch.seed}"
            plot = plot_run(
                motion,
                result.record,
                scenario,
                args.out / f"{stem}_plot.png",
                result.controller if controller == "mpc" else None,
            )
            print(
                f"{controller}: {report.scenario} / {batch.profile} / seed {batch.seed}: "
                f"{report.failure_detail}"
            )
            print(f"  re-run: {again.failure_detail} ({'the same' if same else 'NOT the same'})")
            print(f"  {plot}")
            if frames:
                strip = np.concatenate(frames, axis=1)
                path = args.out / f"{stem}_frames.png"
                imageio.imwrite(path, strip)
                print(f"  {path} (t = {', '.join(f'{t:.2f}' for t in (failed_at - 1.0, failed_at))} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
