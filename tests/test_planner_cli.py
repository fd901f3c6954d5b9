"""``cairn plan`` and its exit codes: 0 valid, 2 bad input, 3 no plan."""

import json
from pathlib import Path

import pytest

from cairn.cli import main
from library.motion import load_motion
from library.service import free_loopback_port
from library.validator import validate_motion
from scenarios.reader import load_scenario

from .conftest import PLATFORM, SCENARIOS, scenario_text


@pytest.mark.slow
def test_plan_writes_a_valid_motion_and_a_plot(tmp_path, capsys):
    out, picture = tmp_path / "m.json", tmp_path / "m.png"
    code = main(
        ["plan", str(SCENARIOS / "flat.toml"), "--seed", "1", "--out", str(out), "--plot", str(picture)]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "min stability margin" in text and "steps" in text
    motion = load_motion(out)
    assert motion.provenance["seed"] == 1
    assert validate_motion(motion, load_scenario(SCENARIOS / "flat.toml")).valid
    assert picture.stat().st_size > 20_000


@pytest.mark.slow
def test_packaged_scenario_by_name(tmp_path):
    assert main(["plan", "flat", "--out", str(tmp_path / "m.json")]) == 0


@pytest.mark.slow
def test_no_plan_exits_3_naming_the_stage(tmp_path, capsys):
    path = tmp_path / "far.toml"
    path.write_text(scenario_text(boxes=PLATFORM, goal="[4.0, 0, 0.5, 0]"))
    assert main(["plan", str(path), "--time-limit", "2"]) == 3
    assert "stage 'pose_path'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["plan", "missing.toml"], "missing.toml"),
        (["plan", "flat", "--seed", "-1"], "non-negative integer"),
        (["plan", "flat", "--seed", "x"], "non-negative integer"),
        (["plan", "flat", "--planner", "prm"], "invalid choice"),
        (["plan", "flat", "--time-limit", "0"], "positive number"),
        (["plan", "flat", "--time-limit", "inf"], "positive number"),
        (["plan", "flat", "--out", "m.txt"], ".json"),
        (["plan", "flat", "--out", "/no/such/folder/m.json"], "does not exist"),
        (["plan", "flat", "--plot", "m.jpg"], ".png"),
        (["plan"], "required"),
    ],
)
def test_bad_arguments_exit_2(arguments, message, capsys):
    with pytest.raises(SystemExit) as error:
        code = main(arguments)
        raise SystemExit(code)
    assert error.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (scenario_text(boxes=PLATFORM).replace("anymal_c", "spot"), "unknown robot 'spot'"),
        (scenario_text(boxes=PLATFORM, extra="[planner]\nwings = 2\n"), "unknown planner setting 'wings'"),
        (scenario_text(boxes=PLATFORM, extra="[planner]\nstride = 'long'\n"), "expected a number"),
        ("format = 'cairn.scenario/9'\n", "cairn.scenario/9"),
        ("not toml [", "bad.toml"),
    ],
)
def test_bad_scenarios_exit_2(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["plan", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.slow
def test_validate_accepts_a_planned_motion_and_rejects_it_elsewhere(tmp_path, capsys):
    out = tmp_path / "m.json"
    assert main(["plan", "flat", "--out", str(out)]) == 0
    assert main(["validate", str(out), "flat"]) == 0
    assert main(["validate", str(out), "stepping_stones"]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_validate_rejects_a_malformed_motion(tmp_path):
    document = {"format": "cairn.motion/1"}
    path = tmp_path / "m.json"
    path.write_text(json.dumps(document))
    assert main(["validate", str(path), "flat"]) == 2


@pytest.mark.slow
def test_plan_stores_in_the_library_unless_asked_not_to(tmp_path, capsys):
    from library.store import Library

    path = tmp_path / "lib.sqlite3"
    assert main(["plan", "flat", "--library", str(path), "--name", "walk"]) == 0
    assert main(["plan", "flat", "--library", str(path), "--name", "walk", "--seed", "2"]) == 0
    assert main(["plan", "flat", "--library", str(path), "--no-store"]) == 0
    assert "stored as walk@2" in capsys.readouterr().out
    with Library(path) as library:
        assert [entry.reference for entry in library.list()] == ["walk@1", "walk@2"]
        assert library.get("walk@2").motion().provenance["seed"] == 2
        assert library.get("walk@1").plan_key is not None


def test_plan_on_a_service_that_is_not_running_exits_2(capsys):
    port = free_loopback_port()
    code = main(["plan", "flat", "--connect", f"tcp/127.0.0.1:{port}", "--timeout", "1"])
    assert code == 2
    assert "no cairn service answered" in capsys.readouterr().err


def test_bad_endpoint_and_name_exit_2(capsys):
    for arguments in (["plan", "flat", "--connect", "nowhere"], ["plan", "flat", "--name", "bad name"]):
        with pytest.raises(SystemExit) as error:
            main(arguments)
        assert error.value.code == 2


# -- the library: checked before planning, written to after the files -------------------------------------


def _never_plan(*_args, **_kwargs):
    raise AssertionError("planned although the library is unusable")


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda tmp: Path("/proc/cairn/library.sqlite3"), "/proc/cairn/library.sqlite3"),
        (
            lambda tmp: _write(tmp / "text.sqlite3", "not a database\n" * 300),
            "not a cairn library or corrupt",
        ),
        (lambda tmp: tmp, "is a folder, expected a cairn library file"),
    ],
    ids=["proc", "not-sqlite", "folder"],
)
def test_an_unusable_library_fails_before_planning(tmp_path, capsys, monkeypatch, make, message):
    monkeypatch.setattr("planner.plan_command._plan_local", _never_plan)
    out = tmp_path / "m.json"
    code = main(["plan", "flat", "--out", str(out), "--library", str(make(tmp_path))])
    err = capsys.readouterr().err
    assert code in (1, 2) and err.startswith("cairn plan: error: ") and err.count("\n") == 1
    assert message in err and "Traceback" not in err
    assert not out.exists()


def test_a_read_only_library_fails_before_planning(tmp_path, capsys, monkeypatch):
    from library.store import Library

    path = tmp_path / "lib.sqlite3"
    Library(path).close()
    monkeypatch.setattr("library.store._unwritable", lambda _: f"its folder {tmp_path} is not writable")
    monkeypatch.setattr("planner.plan_command._plan_local", _never_plan)
    assert main(["plan", "flat", "--library", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"cairn plan: error: the library at {path} is read-only (its folder {tmp_path} is not writable): "
        "cannot store the plan\n"
    )


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.slow
def test_a_store_that_fails_after_planning_keeps_the_files_and_says_so(tmp_path, capsys, monkeypatch):
    from library.errors import StoreError
    from library.store import Library
    from planner import plan_command as cli

    plans = []
    original = cli._plan_local

    def plan_once(*args, **kwargs):  # one real plan, reused by the later commands
        if not plans:
            plans.append(original(*args, **kwargs))
        return plans[0]

    def full_disk(self, *_args, **_kwargs):
        raise StoreError("cannot store 'flat': database or disk is full", path=str(self.path))

    monkeypatch.setattr(cli, "_plan_local", plan_once)
    path, out, picture = tmp_path / "lib.sqlite3", tmp_path / "m.json", tmp_path / "m.png"
    with monkeypatch.context() as patch:
        patch.setattr(Library, "store", full_disk)
        code = main(["plan", "flat", "--library", str(path), "--out", str(out), "--plot", str(picture)])
        captured = capsys.readouterr()
        assert code == 1
        assert captured.err.endswith(  # after the planner's progress lines
            f"\ncairn plan: error: the plan is valid but was not stored: motion library {path}: cannot store "
            f"'flat': database or disk is full; the motion was written to {out}\n"
        )
        printed = "".join(captured.out.split())  # rich wraps long paths
        assert f"motionwrittento{out}" in printed and f"plotwrittento{picture}" in printed
        assert load_motion(out) == plans[0].motion and picture.stat().st_size > 20_000
        assert main(["plan", "flat", "--library", str(path)]) == 1
        assert capsys.readouterr().err.endswith(
            "; the motion was not kept (give --out FILE.json to write it)\n"
        )
    folder = tmp_path / "folder.json"
    folder.mkdir()
    assert main(["plan", "flat", "--library", str(path), "--out", str(folder)]) == 2
    captured = capsys.readouterr()
    assert "motionstoredasflat@1" in "".join(captured.out.split())
    (line,) = [line for line in captured.err.splitlines() if "error" in line]
    assert line.startswith(
        f"cairn plan: error: the plan is valid but its motion was not written: cannot write {folder}"
    )
    assert line.endswith("; it was stored as flat@1") and "Traceback" not in captured.err


@pytest.mark.slow
def test_plan_stores_the_planners_report_without_validating_again(tmp_path, capsys, monkeypatch):
    import dataclasses

    from library.store import Library
    from planner import plan_command as cli

    original = cli._plan_local

    def marked(*args, **kwargs):  # the real plan, its report marked: the store must keep this very report
        result = original(*args, **kwargs)
        return dataclasses.replace(result, report=dataclasses.replace(result.report, min_com_margin_m=0.0555))

    monkeypatch.setattr(cli, "_plan_local", marked)
    path, out = tmp_path / "lib.sqlite3", tmp_path / "m.json"
    assert main(["plan", "flat", "--library", str(path), "--out", str(out), "--name", "walk"]) == 0
    assert "motionstoredaswalk@1" in "".join(capsys.readouterr().out.split())  # rich wraps long paths
    with Library(path) as library:
        entry = library.get("walk@1")
        assert entry.checked and entry.validation["min_com_margin_m"] == 0.0555
        assert entry.scenario_text == load_scenario(SCENARIOS / "flat.toml").text
        assert entry.motion() == load_motion(out)


@pytest.mark.slow
def test_a_scenario_scaled_to_another_robot_is_planned_by_the_service_for_that_robot(tmp_path, capsys):
    from library.store import Library

    from .service_helpers import running_service

    library_path, out = tmp_path / "service.sqlite3", tmp_path / "m.json"
    with running_service(library_path) as endpoint:
        argv = ["plan", "flat", "--robot", "go2", "--connect", endpoint, "--timeout", "120"]
        assert main([*argv, "--out", str(out)]) == 0, capsys.readouterr().err
    motion = load_motion(out)
    assert motion.robot == "go2"
    with Library(library_path) as library:
        assert [(entry.robot, entry.reference) for entry in library.list()] == [("go2", "flat@1")]
