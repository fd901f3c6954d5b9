"""``cairn plan`` and its exit codes: 0 valid, 2 bad input, 3 no plan."""

import json

import pytest

from library.cli import main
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
