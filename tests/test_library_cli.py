"""``cairn library list | show | export | import | rm`` through the ``cairn`` dispatcher; exit codes."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cairn.cli import main
from library import Library
from library.library_commands import list_entries
from library.motion import load_motion, motion_from_dict, motion_to_dict, save_motion
from robots.registry import robot_ids

from .service_helpers import crouch_plan, crouch_text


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
    for header in ("name", "robot", "version", "scenario", "duration", "created (UTC)"):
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


def test_a_motion_of_an_unknown_scenario_is_refused_unless_unchecked(cairn, motion_file, tmp_path):
    path = tmp_path / "elsewhere.json"
    save_motion(dataclasses.replace(load_motion(motion_file), scenario="elsewhere"), path)
    code, out, err = cairn("import", str(path))
    assert code == 2 and out == ""
    assert err == (
        "cairn library: error: motion 'flat' cannot be validated: no scenario given, and 'elsewhere' is not "
        "a packaged scenario; give its scenario with --scenario FILE.toml (or a packaged scenario's name), "
        "or store it flagged unchecked with --unchecked\n"
    )
    assert cairn("list") == (0, "the library is empty\n", "")
    code, out, _ = cairn("import", str(path), "--unchecked")
    assert code == 0
    assert out == (
        "stored flat@1 (UNCHECKED, not validated: no scenario given, and 'elsewhere' is not a packaged "
        "scenario; cairn run refuses it without --allow-unchecked)\n"
    )
    code, out, _ = cairn("show", "flat")
    assert code == 0 and "validation: not validated (no scenario given" in out and "unknown" in out
    assert "motion flat@1 (UNCHECKED)" in out and "NO: not validated when stored (no scenario was" in out


def test_export_writes_the_stored_motion(cairn, motion_file, tmp_path):
    cairn("import", str(motion_file))
    out_file = tmp_path / "out.json"
    code, out, _ = cairn("export", "flat@1", "-o", str(out_file))
    assert code == 0 and out == f"exported flat@1 to {out_file}\n"
    assert out_file.read_text(encoding="utf-8") == motion_file.read_text(encoding="utf-8")


def test_rm_removes_the_latest_version_one_version_or_every_version(cairn, motion_file, library_path):
    for _ in range(4):
        cairn("import", str(motion_file))
    assert cairn("rm", "flat@2") == (0, "removed 1 entry of anymal_c: flat@2\n", "")
    assert cairn("rm", "flat") == (0, "removed 1 entry of anymal_c: flat@4 (flat now means flat@3)\n", "")
    code, _, err = cairn("rm", "flat@3", "--all")
    assert code == 2 and "expected a bare NAME, not NAME@VERSION" in err
    assert cairn("rm", "flat", "--all") == (0, "removed 2 entries of anymal_c: flat@1, flat@3\n", "")
    with Library(library_path) as library:
        assert library.list() == []
    cairn("import", str(motion_file))
    assert cairn("rm", "flat") == (
        0,
        "removed 1 entry of anymal_c: flat@5 (no version of flat is left)\n",
        "",
    )
    code, _, err = cairn("rm", "flat")
    assert code == 2 and "no motion named 'flat'" in err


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


# -- the checked flag --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def wild_file(motion_file):
    """A motion with a 50 rad joint and no provenance: the validator refuses it on its scenario, flat."""
    motion = load_motion(motion_file)
    joints = motion.joint_positions.copy()
    joints[:, 0] = 50.0
    path = motion_file.parent / "wild.json"
    save_motion(dataclasses.replace(motion, joint_positions=joints, provenance={}), path)
    return path


def test_a_motion_that_fails_validation_is_refused_unless_unchecked_and_then_flagged(
    cairn, motion_file, wild_file
):
    code, out, err = cairn("import", str(wild_file))
    assert code == 2 and out == ""
    first = err.splitlines()[0]
    assert first.startswith("cairn library: error: motion 'flat' refused: it is not statically stable")
    assert "joint_limits" in first and "add --unchecked" in first and "FAIL joint_limits" in err
    assert cairn("list", "--json")[1] == "[]\n"
    code, out, _ = cairn("import", str(wild_file), "--unchecked")
    assert code == 0 and out.startswith("stored flat@1 (UNCHECKED, INVALID on scenario 'flat', failed: ")
    assert cairn("import", str(motion_file))[0] == 0
    code, out, _ = cairn("list")
    assert code == 0 and "checked" in out
    rows = {line.split()[3]: line for line in out.splitlines() if line.count("flat") >= 2}
    assert " NO " in rows["1"] and " yes " in rows["2"]
    assert "1 unchecked (not found valid on their scenario when stored): cairn run refuses it" in out
    entries = json.loads(cairn("list", "--json")[1])
    assert [(e["reference"], e["checked"], e["validated"]) for e in entries] == [
        ("flat@1", False, True),
        ("flat@2", True, True),
    ]
    code, out, _ = cairn("show", "flat@1")
    assert "motion flat@1 (UNCHECKED)" in out and "NO: found invalid on its scenario" in out
    assert "validation on scenario 'flat': INVALID" in out and "FAIL joint_limits" in out
    metadata = json.loads(cairn("show", "flat@1", "--json")[1])
    assert metadata["checked"] is False and metadata["validation"]["valid"] is False
    assert json.loads(cairn("show", "flat", "--json")[1])["checked"] is True


# -- reading without creating or writing -------------------------------------------------------------------


def test_reading_commands_on_a_missing_library_create_nothing(tmp_path, capsys):
    path = tmp_path / "no" / "library.sqlite3"
    for arguments, code, expected in [
        (["list"], 0, "the library is empty\n"),
        (["list", "--json"], 0, "[]\n"),
        (["show", "flat"], 2, f"cairn library: error: no library at {path}: nothing was stored there yet"),
        (["export", "flat", "-o", str(tmp_path / "m.json")], 2, f"no library at {path}"),
        (["rm", "flat"], 2, f"no library at {path}"),
    ]:
        assert main(["library", *arguments, "--library", str(path)]) == code
        captured = capsys.readouterr()
        assert expected in (captured.out if code == 0 else captured.err)
    assert list(tmp_path.iterdir()) == []


def _read_only_run(path: Path, motion_file: Path, capsys) -> dict[str, tuple[int, str]]:
    """Runs every library command on ``path``; (exit code, output or error) per command."""
    results = {}
    for label, arguments in [
        ("list", ["list", "--json"]),
        ("show", ["show", "flat"]),
        ("export", ["export", "flat", "-o", str(motion_file.parent / "exported.json")]),
        ("import", ["import", str(motion_file)]),
        ("rm", ["rm", "flat"]),
    ]:
        code = main(["library", *arguments, "--library", str(path)])
        captured = capsys.readouterr()
        results[label] = (code, captured.out if code == 0 else captured.err)
    return results


def _check_read_only_results(results: dict[str, tuple[int, str]], path: Path, why: str) -> None:
    assert [e["reference"] for e in json.loads(results["list"][1])] == ["flat@1"]
    assert results["show"][0] == 0 and "motion flat@1" in results["show"][1]
    assert results["export"] == (0, f"exported flat@1 to {results['export'][1].split(' to ')[1]}")
    for write in ("import", "rm"):
        code, err = results[write]
        assert code == 2 and err.startswith(
            f"cairn library: error: the library at {path} is read-only ({why})"
        )
        assert "Traceback" not in err


def test_a_library_that_is_not_writable_can_be_read_but_not_written(
    cairn, motion_file, library_path, monkeypatch, capsys
):
    cairn("import", str(motion_file))
    before = library_path.read_bytes()
    why = f"its folder {library_path.parent} is not writable"
    monkeypatch.setattr("library.store._unwritable", lambda _: why)  # as root, permissions would not show
    _check_read_only_results(_read_only_run(library_path, motion_file, capsys), library_path, why)
    assert library_path.read_bytes() == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file permissions")
def test_a_library_in_a_read_only_folder_can_be_read_but_not_written(tmp_path, motion_file, capsys):
    folder = tmp_path / "shared"
    folder.mkdir()
    path = folder / "library.sqlite3"
    assert main(["library", "import", str(motion_file), "--library", str(path)]) == 0
    capsys.readouterr()
    folder.chmod(0o555)
    try:
        results = _read_only_run(path, motion_file, capsys)
    finally:
        folder.chmod(0o755)
    _check_read_only_results(results, path, f"its folder {folder} is not writable")


def _read_only_mounts() -> bool:
    """Whether this process may bind-mount a folder read-only in a new mount namespace (root on Linux)."""
    if shutil.which("unshare") is None or os.geteuid() != 0:
        return False
    probe = subprocess.run(
        ["unshare", "--mount", "sh", "-c", "mount --bind /tmp /tmp && mount -o remount,bind,ro /tmp"],
        capture_output=True,
    )
    return probe.returncode == 0


@pytest.mark.skipif(not _read_only_mounts(), reason="needs root and unshare to mount a folder read-only")
def test_a_library_on_a_read_only_file_system_is_listed_by_the_real_command(tmp_path, motion_file, capsys):
    """The real ``cairn`` on a read-only mount: SQLite cannot create the WAL index there, so the library is
    read as immutable; root cannot write there either."""
    folder = tmp_path / "mounted"
    folder.mkdir()
    path = folder / "library.sqlite3"
    assert main(["library", "import", str(motion_file), "--library", str(path)]) == 0
    capsys.readouterr()
    script = (
        f'mount --bind "{folder}" "{folder}" && mount -o remount,bind,ro "{folder}" && '
        f'"{sys.executable}" -m cairn library list --json --library "{path}"; echo "rc=$?"; '
        f'"{sys.executable}" -m cairn library rm flat --library "{path}"; echo "rc=$?"'
    )
    result = subprocess.run(["unshare", "--mount", "sh", "-c", script], capture_output=True, text=True)
    assert "Traceback" not in result.stderr
    listing, rest = result.stdout.split("rc=0\n")
    assert [e["reference"] for e in json.loads(listing)] == ["flat@1"] and rest == "rc=2\n"
    assert (
        f"the library at {path} is read-only (the file is not writable): cannot remove flat" in result.stderr
    )
    assert sorted(p.name for p in folder.iterdir()) == ["library.sqlite3"]


# -- bad input: exit 2 and one line, never a traceback -----------------------------------------------------


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("bad")
    (folder / "folder.json").mkdir()
    (folder / "not_json.json").write_text("{not json", encoding="utf-8")
    (folder / "latin1.json").write_bytes('{"name": "caf\xe9"}'.encode("latin-1"))
    return folder


BAD_INPUT = [
    (["import", "{bad}/missing.json"], "missing.json: no such file"),
    (["import", "{bad}/folder.json"], "folder.json: is a directory, expected a motion file"),
    (["import", "{bad}/not_json.json"], "not_json.json: not valid JSON"),
    (["import", "{bad}/latin1.json"], "latin1.json: not UTF-8 text"),
    (["import", "{motion}", "--name", "a b"], "bad motion name 'a b': it has characters outside"),
    (["import", "{motion}", "--name", ""], "bad motion name '': it is empty"),
    (["show", "flat@0"], "the version 0 is out of range 1 to 2^63-1"),
    (["show", "flat@-1"], "the version '-1' is not a positive integer"),
    (["export", "flat@99999999999999999999", "-o", "{bad}/m.json"], "out of range 1 to 2^63-1"),
    (["rm", ""], "bad motion reference '': it is empty"),
    (["show", "a/b"], "the name 'a/b' has characters outside"),
    (["export", "flat", "-o", "{bad}/folder.json"], "is a folder, expected a file name"),
    (["list", "--library", "{bad}"], "is a folder, expected a cairn library file"),
    (["show", "flat", "--library", "{bad}"], "is a folder, expected a cairn library file"),
    (["import", "{motion}", "--library", "{bad}"], "is a folder, expected a cairn library file"),
    (["rm", "flat", "--library", "{bad}"], "is a folder, expected a cairn library file"),
]


def _arguments(template: list[str], bad: Path, motion: Path) -> list[str]:
    return [part.format(bad=bad, motion=motion) for part in template]


@pytest.mark.parametrize(("template", "message"), BAD_INPUT, ids=[" ".join(a) for a, _ in BAD_INPUT])
def test_bad_input_exits_2_with_one_line(template, message, bad_files, motion_file, library_path, capsys):
    arguments = ["library", *_arguments(template, bad_files, motion_file), "--library", str(library_path)]
    if "--library" in template:
        arguments = arguments[:-2]
    try:
        code = main(arguments)
    except SystemExit as error:  # argparse: usage, then one error line
        code = error.code
    err = capsys.readouterr().err
    assert code == 2
    (line,) = [line for line in err.splitlines() if ": error: " in line]  # argparse adds a usage before it
    assert line.startswith("cairn library") and message in line
    assert not library_path.exists() or template[0] == "import"


@pytest.mark.parametrize(
    "template",
    [
        ["import", "{bad}/latin1.json"],
        ["import", "{bad}/folder.json"],
        ["show", "flat@0"],
        ["show", "flat", "--library", "{bad}"],
        ["show", "flat", "--library", "{bad}/missing.sqlite3"],
    ],
    ids=["non-utf8", "folder-json", "version-0", "folder-library", "missing-library"],
)
def test_the_real_command_prints_no_traceback(template, bad_files, motion_file, tmp_path):
    arguments = _arguments(template, bad_files, motion_file)
    if "--library" not in arguments:
        arguments += ["--library", str(tmp_path / "library.sqlite3")]
    result = subprocess.run(
        [sys.executable, "-m", "cairn", "library", *arguments], capture_output=True, text=True
    )
    assert result.returncode == 2 and result.stdout == ""
    assert "Traceback" not in result.stderr
    assert result.stderr.splitlines()[-1].startswith("cairn library")


# -- one name, two robots ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def crouch_files(tmp_path_factory) -> dict[str, tuple[Path, Path]]:
    """Per robot (ANYmal C, Go2): the crouch primitive's scenario file and a real plan of it."""
    folder = tmp_path_factory.mktemp("crouch")
    files = {}
    for robot in ("anymal_c", "go2"):
        scenario, motion = folder / f"crouch_{robot}.toml", folder / f"crouch_{robot}.json"
        scenario.write_text(crouch_text(robot), encoding="utf-8")
        save_motion(crouch_plan(robot).motion, motion)
        files[robot] = (scenario, motion)
    return files


@pytest.fixture
def two_robots(cairn, crouch_files, motion_file):
    """The library with crouch@1 of ANYmal C, crouch@1 and crouch@2 of Go2, and flat@1 of ANYmal C."""
    for robot, times in (("anymal_c", 1), ("go2", 2)):
        scenario, motion = crouch_files[robot]
        for _ in range(times):
            code, out, err = cairn("import", str(motion), "--scenario", str(scenario))
            assert code == 0 and out.startswith("stored crouch@") and "validated" in out, err
    assert cairn("import", str(motion_file))[0] == 0
    return cairn


def test_list_shows_the_robot_and_filters_by_it(two_robots, library_path):
    cairn = two_robots
    code, out, _ = cairn("list")
    assert code == 0 and "4 stored motions" in out and "robot" in out
    cells = [line.split("│") for line in out.splitlines() if "crouch" in line or "│ flat" in line]
    rows = [[row[1].strip(), row[6].strip(), row[2].strip()] for row in cells]
    assert rows == [
        ["crouch", "anymal_c", "1"],
        ["crouch", "go2", "1"],
        ["crouch", "go2", "2"],
        ["flat", "anymal_c", "1"],
    ]
    code, out, _ = cairn("list", "--robot", "go2")
    assert code == 0 and "2 stored motions for go2" in out and "anymal_c" not in out
    entries = json.loads(cairn("list", "--json")[1])
    assert [(e["name"], e["robot"], e["version"]) for e in entries] == [
        ("crouch", "anymal_c", 1),
        ("crouch", "go2", 1),
        ("crouch", "go2", 2),
        ("flat", "anymal_c", 1),
    ]
    go2 = json.loads(cairn("list", "--robot", "go2", "--json")[1])
    assert [(e["reference"], e["robot"], e["frame"]) for e in go2] == [
        ("crouch@1", "go2", "relative"),
        ("crouch@2", "go2", "relative"),
    ]
    assert list_entries(argparse.Namespace(library=str(library_path), robot="go2")) == go2
    assert cairn("list", "--robot", "anymal_b") == (0, "the library has no motion for anymal_b\n", "")


def test_show_export_and_rm_of_a_name_of_two_robots_need_the_robot(two_robots, crouch_files, tmp_path):
    cairn = two_robots
    out_file = tmp_path / "out.json"
    for arguments in (
        ["show", "crouch"],
        ["show", "crouch@1"],
        ["export", "crouch", "-o", str(out_file)],
        ["rm", "crouch"],
        ["rm", "crouch", "--all"],
    ):
        code, out, err = cairn(*arguments)
        assert code == 2 and out == "", arguments
        assert err == (
            f"cairn library: error: motion {arguments[1]!r} is ambiguous: its name is stored for 2 robots in "
            f"the library {tmp_path / 'library.sqlite3'} (anymal_c, go2); give the robot with --robot ID, "
            "one of anymal_c, go2\n"
        ), err
    assert not out_file.exists() and len(json.loads(cairn("list", "--json")[1])) == 4
    code, out, _ = cairn("show", "crouch", "--robot", "go2", "--json")
    metadata = json.loads(out)
    assert code == 0 and (metadata["reference"], metadata["robot"]) == ("crouch@2", "go2")
    code, out, _ = cairn("show", "crouch@1", "--robot", "anymal_c")
    assert code == 0 and "motion crouch@1" in out and "anymal_c" in out
    code, out, _ = cairn("export", "crouch@1", "--robot", "go2", "-o", str(out_file))
    assert code == 0 and out == f"exported crouch@1 to {out_file}\n"
    assert out_file.read_text(encoding="utf-8") == crouch_files["go2"][1].read_text(encoding="utf-8")
    removed = "removed 1 entry of go2: crouch@2 (crouch now means crouch@1)\n"
    assert cairn("rm", "crouch", "--robot", "go2") == (0, removed, "")
    code, _, err = cairn("show", "flat", "--robot", "go2")
    assert (
        code == 2
        and "unknown motion 'flat' for robot 'go2'" in err
        and "stored for robot anymal_c only" in err
    )
    assert cairn("rm", "crouch", "--robot", "go2", "--all") == (0, "removed 1 entry of go2: crouch@1\n", "")
    code, out, _ = cairn("show", "crouch", "--json")  # now a name of one robot: no robot needed
    assert code == 0 and json.loads(out)["robot"] == "anymal_c"


def test_import_takes_the_robot_from_the_motion_and_refuses_another_robots_scenario(cairn, crouch_files):
    go2_scenario, go2_motion = crouch_files["go2"]
    anymal_scenario, _ = crouch_files["anymal_c"]
    code, out, err = cairn("import", str(go2_motion), "--scenario", str(anymal_scenario))
    assert code == 2 and out == ""
    assert "motion 'crouch' is for robot 'go2', but scenario 'crouch' is for robot 'anymal_c'" in err
    code, _, err = cairn("import", str(go2_motion), "--scenario", str(anymal_scenario), "--unchecked")
    assert code == 2 and "is for robot 'go2'" in err
    assert cairn("import", str(go2_motion), "--scenario", str(go2_scenario))[0] == 0
    assert [(e["reference"], e["robot"]) for e in json.loads(cairn("list", "--json")[1])] == [
        ("crouch@1", "go2")
    ]


@pytest.mark.parametrize(
    "subcommand",
    [["list"], ["show", "flat"], ["export", "flat", "-o", "m.json"], ["rm", "flat"], ["add-primitives"]],
    ids=["list", "show", "export", "rm", "add-primitives"],
)
def test_an_unknown_robot_exits_2_naming_the_known_ones(cairn, subcommand, capsys):
    with pytest.raises(SystemExit) as error:
        cairn(*subcommand, "--robot", "spot")
    assert error.value.code == 2
    (line,) = [line for line in capsys.readouterr().err.splitlines() if ": error: " in line]
    assert f"unknown robot 'spot' (expected one of {', '.join(robot_ids())})" in line
