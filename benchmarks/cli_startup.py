"""Command-line start-up benchmark: how long ``cairn --help`` and each subcommand's ``--help`` take.

Usage: python benchmarks/cli_startup.py [--repeat 7] [--baseline PATH]

Each figure is the median wall time of ``--repeat`` fresh Python processes running ``cairn.cli.main`` on the
arguments (``python -c``: the interpreter's start, the entry points' scan, the subcommands' registration and
the help's printing; the console script's own wrapper adds a few ms). With ``--baseline PATH`` (a checkout of
another commit of cairn, e.g. ``git worktree add /tmp/base d52de3e``) the same commands run on that tree
too, alternating with this one, and the table adds the ratio. The target (issue 27) is 0.5 s for each.

Timings depend on the machine and on what else runs on it: compare runs of one invocation.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

# This file is named like the package it measures: keep its folder off the import path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402

TARGET_S = 0.5
"""The longest a help may take [s]."""
COMMANDS: tuple[tuple[str, ...], ...] = (
    ("--help",),
    ("plan", "--help"),
    ("run", "--help"),
    ("batch", "--help"),
    ("serve", "--help"),
    ("control", "--help"),
    ("library", "list", "--help"),
    ("scenario", "generate", "--help"),
    ("robots", "--help"),
)
"""The command lines measured."""
HERE = Path(__file__).resolve().parent.parent
"""This checkout's root."""


def _probe(tree: Path, argv: tuple[str, ...]) -> list[str]:
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); from cairn.cli import main; "
        "sys.exit(main(sys.argv[2:]))"
    )
    return [sys.executable, "-c", code, str(tree), *argv]


def _seconds(command: list[str]) -> float:
    began = time.perf_counter()
    subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True, timeout=120)
    return time.perf_counter() - began


def measure(trees: list[Path], repeat: int) -> dict[tuple[Path, tuple[str, ...]], float]:
    """The median wall time [s] of every command on every tree, the trees alternating run by run."""
    samples: dict[tuple[Path, tuple[str, ...]], list[float]] = {(t, c): [] for t in trees for c in COMMANDS}
    for _ in range(repeat):
        for argv in COMMANDS:
            for tree in trees:
                samples[(tree, argv)].append(_seconds(_probe(tree, argv)))
    return {key: statistics.median(values) for key, values in samples.items()}


def table(medians: dict[tuple[Path, tuple[str, ...]], float], baseline: Path | None, repeat: int) -> Table:
    """One row per command: this tree's median, the baseline's and the ratio, against the target."""
    out = Table(title=f"cairn start-up, median of {repeat} processes [s]")
    out.add_column("command")
    out.add_column("this tree", justify="right")
    if baseline is not None:
        out.add_column(f"baseline ({baseline.name})", justify="right")
        out.add_column("ratio", justify="right")
    out.add_column(f"target <= {TARGET_S:g} s")
    for argv in COMMANDS:
        now = medians[(HERE, argv)]
        row = [f"cairn {' '.join(argv)}", f"{now:.3f}"]
        if baseline is not None:
            before = medians[(baseline, argv)]
            row += [f"{before:.3f}", f"{now / before:.2f}"]
        row.append("met" if now <= TARGET_S else "NOT met")
        out.add_row(*row)
    return out


def main() -> None:
    """Runs the benchmark and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="processes per command and tree (default 7)")
    parser.add_argument("--baseline", type=Path, help="another cairn checkout to compare with")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat: expected a positive integer")
    baseline = None if args.baseline is None else args.baseline.resolve()
    if baseline is not None and not (baseline / "cairn" / "cli.py").is_file():
        parser.error(f"--baseline: {baseline} is not a cairn checkout (no cairn/cli.py)")
    trees = [HERE] if baseline is None else [HERE, baseline]
    console = Console(width=120)
    console.print(f"measuring {len(COMMANDS)} commands x {len(trees)} trees x {args.repeat} ...")
    console.print(table(measure(trees, args.repeat), baseline, args.repeat))


if __name__ == "__main__":
    main()
