"""``cairn library list | show | export | import | rm`` through the ``cairn`` dispatcher; exit codes."""

from __future__ import annotations

import argparse
import dataclasses
import json

import pytest

from library import Library
from library.cli import main
from library.library_cli import list_entries
from library.motion import load_motion, motion_from_dict, motion_to_dict, save_motion


@pytest.fixture(scope="module")
def motion_file(tmp_path_factory):
    from planner.pipeline import effective_settings, plan
    from scenarios.reader import resolve_scenario

    flat = resolve_scenario("flat")
    path = tmp_path_factory.mktemp("motions") / "flat.json"
    save_motion(plan(flat, effective_settings(flat)).motion, path)
    return path


@pytest.fixture(scope="module")
def short_file(motion_file):
    """A motion that stops a third of the way: the validator refuses it (goal missed)."""
    document = motion_to_dict(load_motion(motion_file))
    samples = len(document["t"])
    for key, value in document.items():
        if isinstance(value, list) and len(value) == samples and key not in ("joint_names", "feet"):
            document[key] = value[: samples // 3]
    path = motion_file.parent / "short.json"
    save_motion(motion_from_dict(document), path)
    return path


@pytest.fixture
def library_path(tmp_path):
    return tmp_path / "library.sqlite3"


@pytest.fixture
def cairn(library_path, capsys):
    """Runs ``cairn library ...`` on the test's library; returns (exit code, stdout, stderr)."""

    def run(*arguments: str) -> tuple[int, str, str]:
        code = main(["library", *arguments, "--library", str(library_path)])
        captured = capsys.readouterr()
        return code, captured.out, captured.err

    return run


def test_list_of_an_empty_library(cairn):
    assert cairn("list") == (0, "the library is empty\n", "")


def test_import_then_list_shows_a_table(cairn, motion_file):
    code, out, _ = cairn("import", str(motion_file))
    assert code == 0 and out == "stored flat@1 (validated on scenario 'flat')\n"
    assert cairn("import", str(motion_file), "--scenario", "flat", "--name", "walk")[0] == 0
    code, out, _ = cairn("list")
    assert code == 0
    assert "2 stored motions" in out
    for header in ("name", "version", "scenario", "duration", "created (UTC)"):
        assert header in out
    duration = load_motion(motion_file).duration
    lines = [line for line in out.splitlines() if "flat" in line or "walk" in line]
    assert any("flat" in line and " 1 " in line and f"{duration:.2f} s" in line for line in lines)
    assert any("walk" in line and "flat" in line for line in lines)


def test_list_json_and_the_list_entries_hook(cairn, motion_file, library_path):
    cairn("import", str(motion_file))
    cairn("import", str(motion_file))
    code, out, _ = cairn("list", "--json")
    entries = json.loads(out)
    assert code == 0 and [e["reference"] for e in entries] == ["flat@1", "flat@2"]
    assert {"name", "version", "scenario", "duration_s", "created"} <= set(entries[0])
    assert list_entries(argparse.Namespace(library=str(library_path))) == entries


def test_show_prints_the_metadata_and_the_validation(cairn, motion_file):
    cairn("import", str(motion_file))
    code, out, _ = cairn("show", "flat")
    assert code == 0
    assert "motion flat@1" in out and "anymal_c" in out and "samples" in out
    assert "validation on scenario 'flat': VALID" in out
    assert "ok   com_margin" in out and "ok   goal" in out
    code, out, _ = cairn("show", "flat@1", "--json")
    metadata = json.loads(out)
    assert code == 0 and metadata["reference"] == "flat@1" and metadata["validation"]["valid"] is True


def test_a_motion_of_an_unknown_scenario_is_stored_unvalidated(cairn, motion_file, tmp_path):
    path = tmp_path / "elsewhere.json"
    save_motion(dataclasses.replace(load_motion(motion_file), scenario="elsewhere"), path)
    code, out, _ = cairn("import", str(path))
    assert code == 0
    assert (
        out
        == "stored flat@1 (not validated: no scenario given, and 'elsewhere' is not a packaged scenario)\n"
    )
    code, out, _ = cairn("show", "flat")
    assert code == 0 and "validation: not validated (no scenario given" in out and "unknown" in out


def test_export_writes_the_stored_motion(cairn, motion_file, tmp_path):
    cairn("import", str(motion_file))
    out_file = tmp_path / "out.json"
    code, out, _ = cairn("export", "flat@1", "-o", str(out_file))
    assert code == 0 and out == f"exported flat@1 to {out_file}\n"
    assert out_file.read_text(encoding="utf-8") == motion_file.read_text(encoding="utf-8")


def test_rm_removes_a_version_or_a_name(cairn, motion_file, library_path):
    for _ in range(3):
        cairn("import", str(motion_file))
    assert cairn("rm", "flat@2") == (0, "removed 1 entry: flat@2\n", "")
    assert cairn("rm", "flat") == (0, "removed 2 entries: flat\n", "")
    with Library(library_path) as library:
        assert library.list() == []


def test_an_invalid_motion_is_refused_with_exit_2_and_nothing_stored(cairn, short_file, library_path):
    code, out, err = cairn("import", str(short_file))
    assert code == 2 and out == ""
    assert "refused" in err and "FAIL goal" in err
    with Library(library_path) as library:
        assert library.list() == []


def test_an_unknown_motion_exits_2_listing_the_names(cairn, motion_file):
    cairn("import", str(motion_file))
    for arguments in (["show", "flta"], ["export", "flta", "-o", "x.json"], ["rm", "flta"]):
        code, _, err = cairn(*arguments)
        assert code == 2
        assert "no motion named 'flta'" in err and "did you mean 'flat'?" in err
    code, _, err = cairn("show", "flat@9")
    assert code == 2 and "no version 9 of motion 'flat'" in err


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["show", "a@0"], "out of range"),
        (["show", "a b"], "characters outside"),
        (["rm", "@3"], "the name is empty"),
        (["export", "a@x", "-o", "m.json"], "not a positive integer"),
        (["export", "flat", "-o", "m.txt"], "expected a .json file name"),
        (["export", "flat", "-o", "/no/such/folder/m.json"], "does not exist"),
        (["export", "flat"], "required"),
        (["show"], "required"),
        ([], "required"),
    ],
)
def test_bad_arguments_exit_2(cairn, arguments, message, capsys):
    with pytest.raises(SystemExit) as error:
        cairn(*arguments)
    assert error.value.code == 2
    assert message in capsys.readouterr().err


def test_bad_files_exit_2(cairn, tmp_path):
    code, _, err = cairn("import", str(tmp_path / "missing.json"))
    assert code == 2 and "no such file" in err
    code, _, err = cairn("import", str(tmp_path / "missing.json"), "--scenario", "nowhere")
    assert code == 2 and "no packaged scenario named 'nowhere'" in err


def test_an_unusable_library_exits_1_naming_the_file(tmp_path, capsys):
    path = tmp_path / "not_a_library.sqlite3"
    path.write_text("hello\n" * 1000)
    assert main(["library", "list", "--library", str(path)]) == 1
    err = capsys.readouterr().err
    assert str(path) in err and "not a cairn library or corrupt" in err


def test_library_option_before_or_after_the_subcommand_and_the_environment(
    tmp_path, motion_file, monkeypatch, capsys
):
    first, second, from_env = (tmp_path / f"{name}.sqlite3" for name in ("first", "second", "env"))
    assert main(["library", "--library", str(first), "import", str(motion_file)]) == 0
    overridden = ["library", "--library", str(first), "import", str(motion_file), "--library", str(second)]
    assert main(overridden) == 0
    monkeypatch.setenv("CAIRN_LIBRARY", str(from_env))
    assert main(["library", "import", str(motion_file)]) == 0
    assert main(["library", "import", str(motion_file)]) == 0
    capsys.readouterr()
    for path, count in ((first, 1), (second, 1), (from_env, 2)):
        with Library(path) as library:
            assert len(library.list()) == count
