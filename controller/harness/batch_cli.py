"""``cairn batch``: run scenarios x controllers x disturbance profiles x seeds and summarize them."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING

from controller.errors import ControllerInputError
from controller.options import CONTROLLERS
from library.cli_args import positive_seconds

if TYPE_CHECKING:  # the command line registers without the heavy modules; the command imports what it runs
    from rich.console import Console

    from controller.harness.batch import Executor
    from scenarios.model import Scenario
    from scenarios.profiles import Profile, ProfileSuite

DEFAULT_WALL_LIMIT_S = 900.0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``cairn batch`` to the command line.

    Args:
        subparsers: The ``cairn`` parser's subparsers.
    """
    parser = subparsers.add_parser(
        "batch",
        help="run scenarios x controllers x disturbance profiles x seeds and summarize them",
        description="Plan (or take from the library) each scenario once per seed, run every scenario x "
        "controller x disturbance profile x seed in parallel worker processes (or on a Dask cluster), and "
        "write one run report per run, runs.csv, summary.md and success.png to --out. Exit 0 when the grid "
        "ran (even if runs failed), 2 for bad input, 3 when a scenario cannot be planned.",
    )
    parser.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="scenario files or packaged names")
    parser.add_argument(
        "--controllers",
        type=_controllers,
        default=list(CONTROLLERS),
        metavar="LIST",
        help=f"comma-separated controllers (default {','.join(CONTROLLERS)})",
    )
    parser.add_argument(
        "--disturbances",
        type=Path,
        metavar="FILE.toml",
        help="a disturbance suite (cairn.disturbances/1); default: the packaged disturbances.toml",
    )
    parser.add_argument(
        "--profiles", type=_names, metavar="LIST", help="comma-separated profiles of the suite (default: all)"
    )
    parser.add_argument(
        "--seeds", type=_positive_int, default=1, metavar="N", help="seeds 0..N-1 (default 1)"
    )
    parser.add_argument(
        "--jobs", type=_positive_int, default=2, metavar="N", help="worker processes (default 2)"
    )
    parser.add_argument(
        "--out", type=Path, default=Path("batch"), metavar="DIR", help="output folder (default batch)"
    )
    parser.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        type=_scheduler,
        help="run on this Dask distributed scheduler",
    )
    parser.add_argument(
        "--library", metavar="PATH", help="the library file (default: CAIRN_LIBRARY or per-user)"
    )
    parser.add_argument(
        "--wall-limit",
        type=positive_seconds,
        default=DEFAULT_WALL_LIMIT_S,
        metavar="S",
        help=f"end a run as a timeout after S s of wall time (default {DEFAULT_WALL_LIMIT_S:g})",
    )
    parser.set_defaults(func=batch_command)


def _controllers(text: str) -> list[str]:
    names = _names(text)
    unknown = [n for n in names if n not in CONTROLLERS]
    if unknown:
        raise argparse.ArgumentTypeError(
            f"unknown controllers {unknown} (expected some of {', '.join(CONTROLLERS)})"
        )
    return names


def _names(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {text!r}")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"a name appears twice in {text!r}")
    return names


def _positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return int(text)


def _scheduler(text: str) -> str:
    host, _, port = text.removeprefix("tcp://").rpartition(":")
    if not text.startswith("tcp://") or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected tcp://HOST:PORT, got {text!r}")
    return text


def _read_scenario(name_or_path: str) -> tuple[Scenario, str]:
    """A packaged scenario or a file, with its TOML text (which the workers parse again)."""
    from scenarios.reader import packaged_scenario_names, packaged_scenario_path, parse_scenario

    path = Path(name_or_path)
    if path.suffix != ".toml" and name_or_path in packaged_scenario_names():
        path = packaged_scenario_path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        known = ", ".join(packaged_scenario_names())
        raise ControllerInputError(
            f"no scenario {name_or_path!r}: neither a readable file nor one of {known}"
        ) from error
    return parse_scenario(text, source=str(path)), text


def batch_command(args: argparse.Namespace) -> int:
    """Runs ``cairn batch``.

    Args:
        args: The parsed arguments.

    Returns:
        0 when the grid ran (bad input raises and maps to exit code 2).
    """
    from rich.console import Console

    from controller.harness.batch import DaskExecutor, LocalExecutor
    from scenarios.profiles import load_suite

    console = Console(highlight=False, stderr=True)
    suite = load_suite(args.disturbances)
    profiles = suite.select(args.profiles)
    scenarios = [_read_scenario(s) for s in args.scenarios]
    names = [scenario.name for scenario, _ in scenarios]
    if len(set(names)) != len(names):
        raise ControllerInputError(f"a scenario appears twice: {names}")
    seeds = list(range(args.seeds))
    out = args.out
    runs_dir = out / "runs"
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ControllerInputError(f"cannot create the output folder {out}: {error.strerror}") from error

    # Reach the workers first: a wrong --scheduler fails before anything is planned.
    executor: Executor = DaskExecutor(args.scheduler) if args.scheduler else LocalExecutor(args.jobs)
    interrupted = False
    try:
        return _plan_and_run(args, console, suite, profiles, scenarios, names, seeds, executor)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM (cairn.cli): the workers killed, exit 130
        interrupted = True
        console.print(f"interrupted: the running cells stopped; finished cells' reports in {runs_dir}")
        raise
    finally:
        executor.close(kill=interrupted)


def _plan_and_run(
    args: argparse.Namespace,
    console: Console,
    suite: ProfileSuite,
    profiles: tuple[Profile, ...],
    scenarios: list[tuple[Scenario, str]],
    names: list[str],
    seeds: list[int],
    executor: Executor,
) -> int:
    """Takes or plans the motions, runs the grid and writes the outputs."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from controller.harness.batch import batch_settings, grid_cells, run_grid, success_rates, write_outputs
    from library.planning import default_planner_backend, plan_or_fetch
    from library.store import Library

    out = args.out
    runs_dir = out / "runs"
    # One motion per scenario and seed, from the library or planned once.
    motions = {}
    backend = default_planner_backend()
    with Library(args.library) as library:
        for scenario, text in scenarios:
            name = scenario.name
            for seed in seeds:
                began = time.perf_counter()
                entry, cached = plan_or_fetch(library, backend, scenario, {"seed": seed})
                how = "from the library" if cached else f"planned in {time.perf_counter() - began:.1f} s"
                console.print(f"{name} seed {seed}: motion {entry.reference} ({how})")
                motions[(name, seed)] = (text, entry.reference, entry.motion_json)

    cells = grid_cells(motions, args.controllers, profiles, seeds, runs_dir, args.wall_limit)
    where = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{args.jobs} local worker processes"
    console.print(f"{len(cells)} runs on {where}")
    began = time.perf_counter()
    progress = Progress(
        TextColumn("[bold]batch"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[failed]} failed"),
        TimeElapsedColumn(),
        console=console,
    )
    failed = 0
    with progress:
        task = progress.add_task("batch", total=len(cells), failed=0)

        def on_result(row) -> None:
            nonlocal failed
            failed += 0 if row["success"] else 1
            progress.update(task, advance=1, failed=failed)

        rows = run_grid(cells, executor, on_result)
    settings = batch_settings(
        scenarios=names,
        controllers=args.controllers,
        profiles=[p.name for p in profiles],
        seeds=seeds,
        disturbances=str(args.disturbances or "packaged disturbances.toml"),
        executor=where,
        wall_time_s=round(time.perf_counter() - began, 1),
    )
    paths = write_outputs(out, rows, suite, settings)
    result = Console(highlight=False)
    for controller, per in success_rates(rows).items():
        ok, n = per["all"]
        result.print(f"{controller}: {ok}/{n} runs succeeded ({100 * ok / n:.0f} %)")
    result.print(f"reports in {runs_dir}; " + ", ".join(str(p) for p in paths.values()))
    return 0
