"""Tests of scenarios.cli through the ``cairn`` dispatcher (library.cli.main)."""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import entry_points
from pathlib import Path

import pytest

import library.cli
from scenarios.cli import register
from scenarios.generator import generate
from scenarios.reader import load_scenario, packaged_scenario_names, parse_scenario
from scenarios.writer import scenario_to_toml


class _ScenariosEntry:
    """Stands in for the ``cairn.commands`` entry point of an installed package."""

    name = "scenarios"

    def load(self) -> Callable:
        return register


@pytest.fixture
def cairn(monkeypatch: pytest.MonkeyPatch) -> Callable[[list[str]], int]:
    """library.cli.main, with this package's subcommands even when cairn is not pip-installed."""
    if not any(e.name == "scenarios" for e in entry_points(group="cairn.commands")):
        monkeypatch.setattr(library.cli, "entry_points", lambda group: [_ScenariosEntry()])
    return library.cli.main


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
