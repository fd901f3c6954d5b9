"""Tests of scenarios.cli through the ``cairn`` dispatcher (cairn.cli.main)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Callable
from importlib.metadata import entry_points
from pathlib import Path

import pytest

import scenarios.cli
from cairn import cli as dispatcher
from scenarios.cli import check_planner_settings, register
from scenarios.generator import generate
from scenarios.reader import load_scenario, packaged_scenario_names, parse_scenario
from scenarios.writer import scenario_to_toml

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


class _ScenariosEntry:
    """Stands in for the ``cairn.commands`` entry point of an installed package."""

    name = "scenarios"

    def load(self) -> Callable:
        return register


@pytest.fixture
def cairn(monkeypatch: pytest.MonkeyPatch) -> Callable[[list[str]], int]:
    """cairn.cli.main, with this package's subcommands even when cairn is not pip-installed."""
    if not any(e.name == "scenarios" for e in entry_points(group="cairn.commands")):
        monkeypatch.setattr(dispatcher, "entry_points", lambda group: [_ScenariosEntry()])
    return dispatcher.main


def test_check_packaged_name(cairn, capsys) -> None:
    assert cairn(["scenario", "check", "stepping_stones"]) == 0
    out = capsys.readouterr().out
    assert "stepping_stones" in out
    assert "12 boxes, 12 steppable" in out
    assert "x=3.3 y=0 z=0.5 m" in out
    assert "disturbances: none" in out


def test_check_path(cairn, capsys, tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(scenario_to_toml(generate("overhead", 1, "hard")), encoding="utf-8")
    assert cairn(["scenario", "check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "4 boxes, 1 steppable" in out and str(path) in out


def test_check_bad_file_exits_2(cairn, capsys, tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    text = scenario_to_toml(generate("stones", 1)).replace('robot = "anymal_c"', 'robot = "spot"')
    path.write_text(text, encoding="utf-8")
    assert cairn(["scenario", "check", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "robot" in err and "anymal_c" in err


def test_check_unknown_name_exits_2(cairn, capsys) -> None:
    assert cairn(["scenario", "check", "moon_walk"]) == 2
    assert "stepping_stones" in capsys.readouterr().err


def test_list(cairn, capsys) -> None:
    assert cairn(["scenario", "list"]) == 0
    assert capsys.readouterr().out.split() == packaged_scenario_names()


def test_generate_to_stdout(cairn, capsys) -> None:
    assert cairn(["scenario", "generate", "curved", "--seed", "4", "--difficulty", "hard"]) == 0
    out = capsys.readouterr().out
    assert parse_scenario(out) == generate("curved", 4, "hard")
    assert cairn(["scenario", "generate", "curved", "--seed", "4", "--difficulty", "hard"]) == 0
    assert capsys.readouterr().out == out


def test_generate_to_file(cairn, tmp_path: Path) -> None:
    path = tmp_path / "out.toml"
    assert cairn(["scenario", "generate", "stones", "--seed", "2", "--out", str(path)]) == 0
    assert load_scenario(path) == generate("stones", 2, "moderate")


def test_generate_bad_seed_exits_2(cairn, capsys) -> None:
    assert cairn(["scenario", "generate", "stones", "--seed", "-1"]) == 2
    assert "seed" in capsys.readouterr().err


def test_generate_unwritable_out_exits_2(cairn, tmp_path: Path) -> None:
    assert cairn(["scenario", "generate", "stones", "--seed", "1", "--out", str(tmp_path)]) == 2


def test_usage_errors_exit_2(cairn) -> None:
    for argv in (
        ["scenario", "generate", "spiral", "--seed", "1"],
        ["scenario", "generate", "stones"],
        ["scenario"],
    ):
        with pytest.raises(SystemExit) as caught:
            cairn(argv)
        assert caught.value.code == 2


# ---------------------------------------------------------------------------------------------------------
# Hostile and careless scenarios through the real command: exit 2, one line, no traceback, quickly.

_REFERENCE = (SCENARIOS / "stepping_stones.toml").read_text(encoding="utf-8")
_GOAL = "base = [3.3, 0, 0.5, 0]"


def _reference(old: str, new: str) -> str:
    assert _REFERENCE.count(old) == 1, old
    return _REFERENCE.replace(old, new)


def _many_boxes(count: int) -> str:
    boxes = "".join(
        f"\n[[terrain.boxes]]\ncenter = [{10 + i * 0.01:.2f}, 5, -0.15]\nsize = [0.01, 0.01, 0.3]\n"
        for i in range(count)
    )
    return _REFERENCE + boxes


# name -> (the scenario's text, fragments of the one-line error)
BAD_SCENARIOS = {
    "bigint400": (
        _reference(_GOAL, "base = [3.3, 0, 0.5, " + "9" * 400 + "]"),
        ["goal.base[3]", "400 digits"],
    ),
    "bigint5000": (
        _reference(_GOAL, "base = [3.3, 0, 0.5, " + "9" * 5000 + "]"),
        ["goal.base", "5000 digits"],
    ),
    "deep": (
        _reference('name = "stepping_stones"', 'name = "x"\ndeep = ' + "[" * 5000 + "]" * 5000),
        ["64 deep"],
    ),
    "dotted": (_REFERENCE + "a" + ".a" * 40000 + " = 1\n", ["dotted key of more than 64 parts"]),
    "yaw_nan": (_reference(_GOAL, "base = [3.3, 0, 0.5, nan]"), ["goal.base[3]", "finite"]),
    "far": (_reference(_GOAL, "base = [1e300, 0, 0.5, 0]"), ["goal.base[0]", "[-1000, 1000] m"]),
    "boxes": (_many_boxes(2000), ["terrain.boxes", "at most 2000 boxes"]),
    "box_size": (_reference("size = [1.4, 1.2, 0.3]", "size = [1.4, 1e9, 0.3]"), ["size[1]", "(0, 100] m"]),
    "huge_file": (_REFERENCE + "#" * 1_000_000 + "\n", ["larger than 1000000 bytes"]),
    "sample_dt": (_REFERENCE + "\n[planner]\nsample_dt = 1e-9\n", ["sample_dt", "[0.005, 0.05] s"]),
    "time_limit": (_REFERENCE + "\n[planner]\ntime_limit = 1e9\n", ["time_limit", "(0, 3600] s"]),
    "bool_setting": (_REFERENCE + "\n[planner]\nstride = true\n", ["stride", "expected a number"]),
    "push": (
        _REFERENCE + '\n[[disturbances]]\nkind = "push"\nat = 1.0\nduration = 0.1\nforce = [0, 1e300, 0]\n',
        ["disturbances[0].force[1]", "[-10000, 10000] N"],
    ),
}


def run_cairn(*argv: str, cwd: Path, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """The real ``cairn`` command (``cairn.cli``) in a subprocess, with a library of its own."""
    env = {**os.environ, "CAIRN_LIBRARY": str(cwd / "library.sqlite3")}
    return subprocess.run(
        [sys.executable, "-m", "cairn", *argv],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def assert_one_line_error(result: subprocess.CompletedProcess, command: str, fragments: list[str]) -> None:
    """Exit 2, one line on stderr ``cairn <command>: error: ...`` with every fragment, no traceback."""
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    assert result.returncode == 2, result.stderr[-2000:]
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr[-2000:]
    assert lines[0].startswith(f"cairn {command}: error: "), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


@pytest.mark.parametrize("name", sorted(BAD_SCENARIOS))
def test_scenario_check_refuses_a_bad_scenario_in_one_line(tmp_path: Path, name: str) -> None:
    text, fragments = BAD_SCENARIOS[name]
    (tmp_path / f"{name}.toml").write_text(text, encoding="utf-8")
    began = time.perf_counter()
    result = run_cairn("scenario", "check", f"{name}.toml", cwd=tmp_path)
    assert_one_line_error(result, "scenario", [f"{name}.toml: ", *fragments])
    assert time.perf_counter() - began < 30.0


@pytest.mark.parametrize("name", sorted(BAD_SCENARIOS))
def test_plan_refuses_a_bad_scenario_in_one_line_before_planning(
    cairn, capsys, monkeypatch: pytest.MonkeyPatch, tmp_path: Path, name: str
) -> None:
    # In this process (the dispatcher and the installed subcommands), so that the planner is imported once.
    text, fragments = BAD_SCENARIOS[name]
    (tmp_path / f"{name}.toml").write_text(text, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("CAIRN_LIBRARY", str(tmp_path / "library.sqlite3"))
    code = cairn(["plan", f"{name}.toml", "--no-store"])
    err = capsys.readouterr().err
    result = subprocess.CompletedProcess(["cairn", "plan"], code, "", err)
    assert_one_line_error(result, "plan", [f"{name}.toml: ", *fragments])
    assert not (tmp_path / "library.sqlite3").exists()


def test_check_normalises_a_huge_yaw(cairn, capsys, tmp_path: Path) -> None:
    path = tmp_path / "yaw.toml"
    path.write_text(_reference(_GOAL, "base = [3.3, 0, 0.5, 1e12]"), encoding="utf-8")
    assert cairn(["scenario", "check", str(path)]) == 0
    yaw = math.atan2(math.sin(1e12), math.cos(1e12))
    assert f"yaw={yaw:g} rad" in capsys.readouterr().out


def test_check_checks_the_planner_table(cairn, capsys, tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(_REFERENCE + "\n[planner]\nsample_dt = 0.02\nseed = 3\n", encoding="utf-8")
    assert cairn(["scenario", "check", str(path)]) == 0
    assert "'sample_dt': 0.02" in capsys.readouterr().out
    path.write_text(_REFERENCE + "\n[planner]\nsampel_dt = 0.02\n", encoding="utf-8")
    assert cairn(["scenario", "check", str(path)]) == 2
    assert "unknown planner setting 'sampel_dt'" in capsys.readouterr().err


def test_check_planner_settings_is_skipped_without_a_table_or_a_planner(monkeypatch) -> None:
    scenario = load_scenario(SCENARIOS / "stepping_stones.toml")
    assert check_planner_settings(scenario) is False
    with_table = parse_scenario(_REFERENCE + "\n[planner]\nsample_dt = 1e-9\n")
    monkeypatch.setattr(scenarios.cli, "entry_points", lambda group: [])
    assert check_planner_settings(with_table) is False
