"""The command line registers every subcommand without the heavy modules: ``cairn --help`` and
``cairn CMD --help`` never import CasADi, Pinocchio, OMPL, coal, MuJoCo, OSQP, zenoh, NumPy or rich."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys

import pytest

HEAVY = (
    "casadi",
    "pinocchio",
    "ompl",
    "coal",
    "mujoco",
    "osqp",
    "zenoh",
    "numpy",
    "scipy",
    "matplotlib",
    "rich",
)

_PROBE = """
import contextlib, io, json, sys
from cairn.cli import build_parser
parser = build_parser()
argv = json.loads(sys.argv[1])
if argv:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
        parser.parse_args(argv)
print(json.dumps(sorted({name.split(".")[0] for name in sys.modules})))
"""


def _imported(argv: list[str]) -> set[str]:
    done = subprocess.run(
        [sys.executable, "-c", _PROBE, json.dumps(argv)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return set(json.loads(done.stdout.strip().splitlines()[-1]))


def _subcommands() -> list[list[str]]:
    from cairn.cli import build_parser

    parser = build_parser()
    (action,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    out = []
    for name, sub in action.choices.items():
        nested = [a for a in sub._actions if a.__class__.__name__ == "_SubParsersAction"]
        out += [[name, child] for child in nested[0].choices] if nested else [[name]]
    return out


def test_registering_every_subcommand_imports_no_heavy_module():
    heavy = _imported([]) & set(HEAVY)
    assert not heavy, f"cairn's command line imports {sorted(heavy)} while it registers"


@pytest.mark.parametrize("command", _subcommands(), ids=" ".join)
def test_a_subcommands_help_imports_no_heavy_module(command):
    heavy = _imported([*command, "--help"]) & set(HEAVY)
    assert not heavy, f"cairn {' '.join(command)} --help imports {sorted(heavy)}"


def test_the_probe_sees_a_heavy_import():
    """The probe is not blind: a command that runs (``cairn robots``) does import NumPy and Pinocchio."""
    probe = _PROBE.replace("parser.parse_args(argv)", "args = parser.parse_args(argv); args.func(args)")
    done = subprocess.run(
        [sys.executable, "-c", probe, json.dumps(["robots", "--json"])],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert {"numpy", "pinocchio"} <= set(json.loads(done.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("argv", [["--help"], ["control", "--help"], ["serve", "--bogus"], ["robots"]])
def test_the_command_line_gives_its_caller_the_signal_mask_back(argv):
    import signal

    from cairn.cli import main

    before = signal.pthread_sigmask(signal.SIG_BLOCK, set())
    with contextlib.suppress(SystemExit):
        main(argv)
    assert signal.pthread_sigmask(signal.SIG_BLOCK, set()) == before
