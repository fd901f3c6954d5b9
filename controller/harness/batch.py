"""The scenario batch runner: every scenario x controller x disturbance profile x seed, in parallel.

:func:`prepare_grid` takes each scenario's motion per seed from the library (planning and storing it once
when the library has none, through the ``cairn.planner`` entry point) and lists the runs. :func:`run_grid`
hands them to an :class:`Executor` (local worker processes, or a Dask distributed cluster), and each
worker (:func:`run_cell`) applies the profile's disturbances (drawn with the run's seed) to the scenario,
runs the motion in MuJoCo and writes its ``cairn.run/1`` report (a ``terrain_patch`` drawn under a foothold
takes the motion's touchdowns, :func:`library.motion.touchdown_footholds`). :func:`write_outputs` writes
``runs.csv``, ``summary.md`` and ``success.png``.

The same scenarios, profiles, controllers and seeds give the same runs and outcomes; only timings differ.
"""

from __future__ import annotations

import contextlib
import csv
import json
import multiprocessing
import signal
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from controller.errors import ControllerError, ControllerInputError
from controller.harness.failures import FailureKind
from controller.harness.report import RunReport
from controller.harness.sweep import sweep_chart, sweep_markdown, sweep_points
from scenarios.profiles import Profile, ProfileSuite

if TYPE_CHECKING:
    from library.motion import Motion
    from scenarios.model import Scenario

RUNS_CSV_COLUMNS = (
    "scenario",
    "controller",
    "profile",
    "seed",
    "motion",
    "success",
    "failure",
    "failure_detail",
    "sim_time_s",
    "wall_time_s",
    "real_time_factor",
    "goal_error_m",
    "base_position_rmse_m",
    "mpc_solve_p50_ms",
    "mpc_solve_p95_ms",
    "report",
)


@dataclass(frozen=True)
class Cell:
    """One run of the grid (everything a worker needs; picklable).

    Attributes:
        scenario: The scenario's name.
        scenario_text: Its TOML text.
        motion_reference: The library reference of the motion (``name@version``).
        motion_json: The motion (``cairn.motion/1``).
        controller: ``mpc`` or ``tracking``.
        profile: The disturbance profile (its templates and the robot its magnitudes are written for).
        seed: The run's seed (the plan's and the profile's draws).
        report_path: Where the worker writes the run report.
        wall_time_limit: The run's wall-time limit [s].
    """

    scenario: str
    scenario_text: str
    motion_reference: str
    motion_json: str
    controller: str
    profile: Profile
    seed: int
    report_path: str
    wall_time_limit: float

    @property
    def key(self) -> tuple[str, str, str, int]:
        """The cell's place in the grid: scenario, controller, profile, seed."""
        return (self.scenario, self.controller, self.profile.name, self.seed)


def cell_file_name(scenario: str, controller: str, profile: str, seed: int) -> str:
    """The report's file name of a cell."""
    return f"{scenario}__{controller}__{profile}__seed{seed}.json"


def run_cell(cell: Cell) -> dict[str, Any]:
    """Runs one cell and writes its report (the worker's function; it imports what it needs).

    Returns:
        The cell's row of ``runs.csv``.
    """
    from controller.harness.run import run_motion
    from library.motion import motion_from_json

    motion = motion_from_json(cell.motion_json)
    disturbed = disturbed_scenario(cell, motion)
    try:
        report = run_motion(disturbed, motion, cell.controller, wall_time_limit=cell.wall_time_limit).report
    except ControllerError as error:
        raise ControllerError(f"run {cell.key}: {error}") from error
    report = report.in_batch(cell.motion_reference, cell.profile.name, cell.seed)
    Path(cell.report_path).write_text(json.dumps(report.to_dict(), indent=1) + "\n")
    return row_of(cell, report)


def disturbed_scenario(cell: Cell, motion: Motion) -> Scenario:
    """The cell's scenario with its profile drawn for its seed and motion (scaled to the scenario's robot)."""
    from library.motion import touchdown_footholds
    from scenarios.profiles import apply_profile
    from scenarios.reader import parse_scenario

    scenario = parse_scenario(cell.scenario_text, source=f"<{cell.scenario}>")
    return apply_profile(scenario, cell.profile, cell.seed, motion.duration, touchdown_footholds(motion))


def row_of(cell: Cell, report: RunReport) -> dict[str, Any]:
    """The ``runs.csv`` row of a cell's report."""
    mpc = report.timing.mpc
    return {
        "scenario": cell.scenario,
        "controller": cell.controller,
        "profile": cell.profile.name,
        "seed": cell.seed,
        "motion": cell.motion_reference,
        "success": report.success,
        "failure": "" if report.failure is None else report.failure.kind.value,
        "failure_detail": report.failure_detail or "",
        "sim_time_s": report.sim_time_s,
        "wall_time_s": report.wall_time_s,
        "real_time_factor": report.real_time_factor,
        "goal_error_m": report.goal_error.position_m,
        "base_position_rmse_m": report.tracking.base_position_rmse_m,
        "mpc_solve_p50_ms": "" if mpc is None else mpc.solve_ms.p50,
        "mpc_solve_p95_ms": "" if mpc is None else mpc.solve_ms.p95,
        "report": Path(cell.report_path).name,
    }


class Executor(Protocol):
    """Where the cells run: :class:`LocalExecutor` or :class:`DaskExecutor`."""

    def run(self, fn: Callable[[Cell], dict[str, Any]], cells: list[Cell]) -> Iterator[dict[str, Any]]:
        """Runs ``fn`` on every cell, yielding the results as they finish (in any order)."""
        ...

    def close(self, kill: bool = False) -> None:
        """Releases the workers; ``kill``: stops the cells still running (the batch was interrupted)."""
        ...


def _worker_ignores_sigint() -> None:
    """A worker's initializer: Ctrl-C reaches the whole process group, and the batch stops its workers."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalExecutor:
    """Worker processes on this machine (spawned: each starts clean).

    They ignore SIGINT: the batch takes it and kills them (:meth:`close` with ``kill``).
    """

    def __init__(self, jobs: int) -> None:
        if jobs < 1:
            raise ControllerInputError(f"--jobs must be >= 1, got {jobs}")
        self.jobs = jobs
        self._pool = ProcessPoolExecutor(
            max_workers=jobs,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_ignores_sigint,
        )

    def run(self, fn: Callable[[Cell], dict[str, Any]], cells: list[Cell]) -> Iterator[dict[str, Any]]:
        """Runs the cells in the worker processes."""
        futures = [self._pool.submit(fn, cell) for cell in cells]
        for future in as_completed(futures):
            yield future.result()

    def close(self, kill: bool = False) -> None:
        """Shuts the pool down: after the running cells, or at once, killing the workers (``kill``)."""
        if kill:
            # ProcessPoolExecutor has no public way to stop a running task before Python 3.14.
            for process in list(getattr(self._pool, "_processes", {}).values()):
                with contextlib.suppress(OSError):
                    process.kill()
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """The workers of a Dask distributed cluster (``--scheduler tcp://HOST:PORT``)."""

    def __init__(self, address: str, timeout_s: float = 10.0) -> None:
        try:
            from distributed import Client
        except ImportError as error:  # pragma: no cover - a dependency of cairn
            raise ControllerInputError("--scheduler needs the 'distributed' package") from error
        try:
            self._client = Client(address, timeout=timeout_s)
        except (OSError, TimeoutError) as error:
            raise ControllerInputError(f"cannot reach the Dask scheduler at {address}: {error}") from error
        self._futures: list[Any] = []

    def run(self, fn: Callable[[Cell], dict[str, Any]], cells: list[Cell]) -> Iterator[dict[str, Any]]:
        """Submits the cells to the cluster (one task each, never cached: ``pure=False``)."""
        from distributed import as_completed as dask_as_completed

        futures = [
            self._client.submit(fn, cell, pure=False, key=f"cairn-run-{i}") for i, cell in enumerate(cells)
        ]
        self._futures = futures
        for future in dask_as_completed(futures):
            yield future.result()

    def close(self, kill: bool = False) -> None:
        """Cancels this batch's tasks when ``kill``; disconnects from the scheduler (it keeps running)."""
        if kill:
            with contextlib.suppress(Exception):  # the scheduler may be gone: nothing left to cancel
                self._client.cancel(list(self._futures))
        self._client.close()


def grid_cells(
    motions: dict[tuple[str, int], tuple[str, str, str]],
    controllers: Iterable[str],
    profiles: Iterable[Profile],
    seeds: Iterable[int],
    runs_dir: Path,
    wall_time_limit: float,
) -> list[Cell]:
    """The grid's cells in a fixed order (scenario, controller, profile, seed).

    Args:
        motions: Per ``(scenario name, seed)``: ``(scenario text, motion reference, motion JSON)``.
        controllers: The controllers.
        profiles: The disturbance profiles.
        seeds: The seeds.
        runs_dir: Where the reports go.
        wall_time_limit: Each run's wall-time limit [s].
    """
    controllers, profiles, seeds = list(controllers), list(profiles), list(seeds)
    scenarios = list(dict.fromkeys(name for name, _ in motions))
    cells = []
    for scenario in scenarios:
        for controller in controllers:
            for profile in profiles:
                for seed in seeds:
                    text, reference, motion_json = motions[(scenario, seed)]
                    cells.append(
                        Cell(
                            scenario,
                            text,
                            reference,
                            motion_json,
                            controller,
                            profile,
                            seed,
                            str(runs_dir / cell_file_name(scenario, controller, profile.name, seed)),
                            wall_time_limit,
                        )
                    )
    return cells


def run_grid(
    cells: list[Cell],
    executor: Executor,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Runs every cell on the executor.

    Args:
        cells: The cells.
        executor: Where they run.
        on_result: Called with each row as it arrives (progress).

    Returns:
        The rows in the cells' order.
    """
    order = {cell.key: i for i, cell in enumerate(cells)}
    rows: list[dict[str, Any] | None] = [None] * len(cells)
    for row in executor.run(run_cell, cells):
        rows[order[(row["scenario"], row["controller"], row["profile"], row["seed"])]] = row
        if on_result is not None:
            on_result(row)
    return [row for row in rows if row is not None]


def success_rates(rows: list[dict[str, Any]]) -> dict[str, dict[str, tuple[int, int]]]:
    """Per controller, per profile (and ``"all"``): ``(successes, runs)``."""
    out: dict[str, dict[str, tuple[int, int]]] = {}
    for row in rows:
        per = out.setdefault(row["controller"], {})
        for key in (row["profile"], "all"):
            ok, n = per.get(key, (0, 0))
            per[key] = (ok + int(bool(row["success"])), n + 1)
    return out


def write_outputs(
    out_dir: Path,
    rows: list[dict[str, Any]],
    suite: ProfileSuite | None,
    settings: dict[str, Any],
) -> dict[str, Path]:
    """Writes ``runs.csv``, ``summary.md``, ``success.png`` and, for a push sweep, ``sweep.png``.

    Args:
        out_dir: The output folder.
        rows: The rows in grid order.
        suite: The disturbance suite (for the profiles' descriptions), or ``None``.
        settings: The batch's settings, recorded in the summary.

    Returns:
        The written files by kind.
    """
    paths = {"csv": out_dir / "runs.csv", "summary": out_dir / "summary.md", "chart": out_dir / "success.png"}
    with paths["csv"].open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=RUNS_CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    paths["summary"].write_text(summary_markdown(rows, suite, settings))
    _chart(rows, paths["chart"])
    if sweep_chart(rows, sweep_points(suite), out_dir / "sweep.png"):
        paths["sweep"] = out_dir / "sweep.png"
    return paths


def summary_markdown(rows: list[dict[str, Any]], suite: ProfileSuite | None, settings: dict[str, Any]) -> str:
    """The batch's summary: success rates per controller and profile, failure kinds, timings."""
    rates = success_rates(rows)
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    profiles = list(dict.fromkeys(r["profile"] for r in rows))
    lines = ["# cairn batch summary", ""]
    lines += [f"- {key}: {value}" for key, value in settings.items()]
    lines += ["", "## Success rate", ""]
    lines.append("| profile | " + " | ".join(controllers) + " |")
    lines.append("|---|" + "---|" * len(controllers))
    for profile in [*profiles, "all"]:
        cells = []
        for controller in controllers:
            ok, n = rates.get(controller, {}).get(profile, (0, 0))
            cells.append(f"{ok}/{n} ({100 * ok / n:.0f} %)" if n else "-")
        name = "**all**" if profile == "all" else profile
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "## Failures", ""]
    lines.append("| controller | " + " | ".join(_FAILURES) + " |")
    lines.append("|---|" + "---|" * len(_FAILURES))
    for controller in controllers:
        counts = [
            sum(1 for r in rows if r["controller"] == controller and r["failure"] == f) for f in _FAILURES
        ]
        lines.append(f"| {controller} | " + " | ".join(str(c) for c in counts) + " |")
    failed = [r for r in rows if not r["success"]]
    if failed:
        lines += ["", "Failed runs:", ""]
        lines += [
            f"- {r['scenario']} / {r['controller']} / {r['profile']} / seed {r['seed']}: "
            f"{r['failure']} ({r['failure_detail']})"
            for r in failed
        ]
    lines += ["", "## Timings (medians over runs)", ""]
    lines.append("| controller | runs | wall time [s] | real-time factor | MPC iteration p50 / p95 [ms] |")
    lines.append("|---|---|---|---|---|")
    for controller in controllers:
        mine = [r for r in rows if r["controller"] == controller]
        mpc50 = [float(r["mpc_solve_p50_ms"]) for r in mine if r["mpc_solve_p50_ms"] != ""]
        mpc95 = [float(r["mpc_solve_p95_ms"]) for r in mine if r["mpc_solve_p95_ms"] != ""]
        mpc = f"{np.median(mpc50):.2f} / {np.median(mpc95):.2f}" if mpc50 else "-"
        lines.append(
            f"| {controller} | {len(mine)} | {np.median([r['wall_time_s'] for r in mine]):.1f} | "
            f"{np.median([r['real_time_factor'] or 0 for r in mine]):.2f} | {mpc} |"
        )
    lines += sweep_markdown(rows, sweep_points(suite))
    if suite is not None:
        lines += ["", "## Profiles", ""]
        lines += [f"- `{p.name}`: {p.description}" for p in suite.profiles if p.name in profiles]
    return "\n".join(lines) + "\n"


_FAILURES = tuple(kind.value for kind in FailureKind)  # the summary's columns, in FailureKind's order


def _chart(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rates = success_rates(rows)
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    profiles = [*dict.fromkeys(r["profile"] for r in rows), "all"]
    width = 0.8 / max(len(controllers), 1)
    fig, axis = plt.subplots(figsize=(max(6.0, 0.6 * len(profiles) + 2), 4.5), constrained_layout=True)
    for j, controller in enumerate(controllers):
        values = []
        for profile in profiles:
            ok, n = rates[controller].get(profile, (0, 0))
            values.append(100.0 * ok / n if n else 0.0)
        axis.bar(
            np.arange(len(profiles)) + (j - (len(controllers) - 1) / 2) * width,
            values,
            width,
            label=controller,
        )
    axis.set_xticks(np.arange(len(profiles)), profiles, rotation=60, ha="right", fontsize=8)
    axis.set_ylabel("success [%]")
    axis.set_ylim(0, 105)
    axis.set_title("success rate per disturbance profile")
    axis.legend()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def batch_settings(**values: Any) -> dict[str, Any]:
    """The batch's settings as recorded in ``summary.md`` (lists joined)."""
    return {k: ", ".join(map(str, v)) if isinstance(v, list | tuple) else v for k, v in values.items()}
