"""``cairn validate``: exit codes 0 (valid), 1 (invalid) and 2 (bad input) through the real dispatcher."""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import library.cli
from cairn import cli as dispatcher
from library import validate_cli
from library.motion import Motion, motion_to_json, save_motion
from robots.model import load_robot

SCENARIO_TOML = """\
format = "cairn.scenario/1"
name = "stand"
description = "Stand still on a platform"
robot = "anymal_c"

[start]
base = [0, 0, 0.54, 0]

[goal]
base = [{goal_x}, 0, 0.54, 0]
position_tolerance = 0.05
yaw_tolerance = 0.1

[terrain]
ground_height = -0.6
ground_steppable = false

[[terrain.boxes]]
center = [0.0, 0.0, -0.15]
size = [1.2, 1.0, 0.3]
"""


class _Entry:
    name = "library"

    @staticmethod
    def load():
        return library.cli.register


@pytest.fixture
def cairn(monkeypatch, capsys):
    """Runs ``cairn.cli.main`` with the library's subcommands registered (no installed entry points)."""
    monkeypatch.setattr(
        dispatcher, "entry_points", lambda group: [_Entry()] if group == "cairn.commands" else []
    )

    def run(*argv):
        code = dispatcher.main([str(a) for a in argv])
        out, err = capsys.readouterr()
        return code, out, err

    return run


def _standing_motion(n=50):
    """The standing posture, the base at the height that puts the feet 7.5 mm above z = 0 (sphere on top)."""
    robot = load_robot("anymal_c")
    base = np.array([0.0, 0.0, 0.0075 - robot.standing_foot_positions_base[0, 2]])
    quaternion = np.array([0.0, 0.0, 0.0, 1.0])
    feet = robot.foot_positions(robot.configuration(base, quaternion, robot.standing_joint_positions))
    return Motion(
        name="stand",
        robot="anymal_c",
        scenario="stand",
        joint_names=robot.joint_names,
        feet=robot.foot_names,
        t=np.arange(n) * 0.04,
        base_position=np.tile(base, (n, 1)),
        base_orientation=np.tile(quaternion, (n, 1)),
        joint_positions=np.tile(robot.standing_joint_positions, (n, 1)),
        contact=np.ones((n, 4), dtype=bool),
        foot_positions=np.tile(feet, (n, 1, 1)),
    )


@pytest.fixture
def files(tmp_path):
    motion = save_motion(_standing_motion(), tmp_path / "stand.json")
    near = tmp_path / "near.toml"
    near.write_text(SCENARIO_TOML.format(goal_x=0.0))
    far = tmp_path / "far.toml"
    far.write_text(SCENARIO_TOML.format(goal_x=1.0))
    return motion, near, far, tmp_path


def test_valid_motion_exits_0(cairn, files):
    motion, near, _, _ = files
    code, out, _ = cairn("validate", motion, near)
    assert code == 0
    assert "VALID" in out and "INVALID" not in out


def test_invalid_motion_exits_1_and_names_the_failing_check(cairn, files):
    motion, _, far, _ = files
    code, out, _ = cairn("validate", motion, far)
    assert code == 1
    assert "INVALID" in out and "FAIL goal" in out and "49 (t=1.960 s)" in out


def test_json_output(cairn, files):
    motion, near, far, _ = files
    code, out, _ = cairn("validate", motion, near, "--json")
    assert code == 0
    report = json.loads(out)
    assert report["valid"] is True and report["n_samples"] == 50
    assert [c["name"] for c in report["checks"]][:3] == ["robot", "foot_positions", "support"]
    code, out, _ = cairn("validate", "--json", motion, far)
    assert code == 1
    goal = next(c for c in json.loads(out)["checks"] if c["name"] == "goal")
    assert goal["passed"] is False and goal["failing_samples"] == [49]


def test_packaged_scenario_by_name(cairn, files):
    motion, *_ = files
    code, out, _ = cairn("validate", motion, "stepping_stones")
    assert code == 1  # not the stepping-stones start height, nor its goal
    assert "FAIL start" in out and "FAIL goal" in out


def test_missing_motion_file_exits_2(cairn, files):
    _, near, _, tmp_path = files
    code, out, err = cairn("validate", tmp_path / "absent.json", near)
    assert code == 2
    assert "no such file" in err and "absent.json" in err and out == ""


def test_malformed_motion_json_exits_2(cairn, files):
    _, near, _, tmp_path = files
    broken = tmp_path / "broken.json"
    broken.write_text('{"format": "cairn.motion/1", "t": [0.0, ')
    code, _, err = cairn("validate", broken, near)
    assert code == 2 and "not valid JSON" in err
    wrong = tmp_path / "wrong.json"
    document = json.loads(motion_to_json(_standing_motion()))
    document["contact"][3][0] = "yes"
    wrong.write_text(json.dumps(document))
    code, _, err = cairn("validate", wrong, near)
    assert code == 2 and "contact[3][0]" in err


def test_missing_or_malformed_scenario_exits_2(cairn, files):
    motion, _, _, tmp_path = files
    code, _, err = cairn("validate", motion, tmp_path / "absent.toml")
    assert code == 2 and "absent.toml" in err
    bad = tmp_path / "bad.toml"
    bad.write_text(SCENARIO_TOML.format(goal_x=0.0).replace("cairn.scenario/1", "cairn.scenario/9"))
    code, _, err = cairn("validate", motion, bad)
    assert code == 2 and "format" in err
    code, _, err = cairn("validate", motion, "no_such_scenario")
    assert code == 2 and "no_such_scenario" in err


def test_missing_argument_is_a_usage_error(cairn):
    with pytest.raises(SystemExit) as exit_info:
        cairn("validate", "only_one.json")
    assert exit_info.value.code == 2


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_terminal_output_is_a_table(files):
    motion, _, far, _ = files
    out = _Terminal()
    args = argparse.Namespace(motion=str(motion), scenario=str(far), json=False)
    assert validate_cli.run_validate(args, out) == 1
    text = out.getvalue()
    assert "INVALID" in text and "torso_collision" in text and "49 (t=1.960 s)" in text


# ---------------------------------------------------------------------------------------------------------
# Hostile and careless motions and scenarios: exit 2 with one line naming the file, never a traceback.


def _motion_text(mutate=None) -> str:
    document = json.loads(motion_to_json(_standing_motion()))
    if mutate is not None:
        mutate(document)
    return json.dumps(document)


def _set_t1(value):
    def mutate(document):
        document["t"][1] = value

    return mutate


def _set_foot(value):
    def mutate(document):
        document["foot_positions"][7][0] = value

    return mutate


# name -> (the motion file's text, fragments of the error)
BAD_MOTIONS = {
    "deep": (
        _motion_text()[:-1] + ', "x": ' + "[" * 5000 + "]" * 5000 + "}",
        ["line 1", "nested more than 64"],
    ),
    "deep_objects": (
        _motion_text()[:-1] + ', "x": ' + '{"a": ' * 5000 + "1" + "}" * 5001,
        ["nested more than 64"],
    ),
    "digits5000": (_motion_text().replace('"t": [0.0, 0.04', '"t": [0.0, ' + "9" * 5000, 1), ["5000 digits"]),
    "digits400": (_motion_text(_set_t1(10**399)), ["t[1]", "400 digits", "finite"]),
    "huge_value": (_motion_text(_set_foot([1e300, 0.0, 0.0])), ["foot_positions[7][0][0]", "within +-1e+06"]),
    "samples": (
        _motion_text(lambda d: d.update(t=[0.0] * 200_001)),
        ["t: has 200001 samples", "at most 200000"],
    ),
}


def _bad_scenarios() -> dict[str, tuple[str, list[str]]]:
    text = SCENARIO_TOML.format(goal_x=0.0)
    goal = "base = [0.0, 0, 0.54, 0]"
    boxes = "".join(
        f"\n[[terrain.boxes]]\ncenter = [5, {i * 0.01:.2f}, -0.1]\nsize = [0.01, 0.01, 0.2]\n"
        for i in range(2000)
    )
    return {
        "bigint400": (
            text.replace(goal, "base = [0.0, 0, 0.54, " + "9" * 400 + "]"),
            ["goal.base[3]", "400 digits"],
        ),
        "bigint5000": (
            text.replace(goal, "base = [0.0, 0, 0.54, " + "9" * 5000 + "]"),
            ["goal.base", "5000 digits"],
        ),
        "deep": (text + "deep = " + "[" * 5000 + "]" * 5000 + "\n", ["64 deep"]),
        "far": (text.replace(goal, "base = [1e300, 0, 0.54, 0]"), ["goal.base[0]", "[-1000, 1000] m"]),
        "boxes": (text + boxes, ["terrain.boxes", "at most 2000 boxes"]),
        "huge_file": (text + "#" * 1_000_000 + "\n", ["larger than 1000000 bytes"]),
    }


def _one_line(err: str, command: str, fragments: list[str]) -> None:
    assert "Traceback" not in err, err[-2000:]
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err[-2000:]
    assert lines[0].startswith(f"cairn {command}: error: "), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


@pytest.mark.parametrize("name", sorted(BAD_MOTIONS))
def test_validate_and_import_refuse_a_bad_motion_in_one_line(cairn, files, monkeypatch, name):
    _, near, _, tmp_path = files
    text, fragments = BAD_MOTIONS[name]
    path = tmp_path / f"{name}.json"
    path.write_text(text, encoding="utf-8")
    monkeypatch.setenv("CAIRN_LIBRARY", str(tmp_path / "library.sqlite3"))
    code, out, err = cairn("validate", path, near)
    assert code == 2 and out == ""
    _one_line(err, "validate", [f"{path}: ", *fragments])
    code, out, err = cairn("library", "import", path, "--scenario", near)
    assert code == 2
    _one_line(err, "library", [f"{path}: ", *fragments])


@pytest.mark.parametrize("name", sorted(_bad_scenarios()))
def test_validate_and_import_refuse_a_bad_scenario_in_one_line(cairn, files, monkeypatch, name):
    motion, _, _, tmp_path = files
    text, fragments = _bad_scenarios()[name]
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    monkeypatch.setenv("CAIRN_LIBRARY", str(tmp_path / "library.sqlite3"))
    code, out, err = cairn("validate", motion, path)
    assert code == 2 and out == ""
    _one_line(err, "validate", [f"{path}: ", *fragments])
    code, out, err = cairn("library", "import", motion, "--scenario", path)
    assert code == 2
    _one_line(err, "library", [f"{path}: ", *fragments])


def _real_cairn(*argv, cwd):
    """The installed ``cairn`` command line (``cairn.cli``) in a subprocess, with a library of its own."""
    env = {**os.environ, "CAIRN_LIBRARY": str(cwd / "library.sqlite3")}
    return subprocess.run(
        [sys.executable, "-m", "cairn", *map(str, argv)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


@pytest.mark.parametrize("name", ["deep", "digits5000", "huge_value"])
def test_the_real_command_refuses_a_bad_motion_in_one_line(files, name):
    _, near, _, tmp_path = files
    text, fragments = BAD_MOTIONS[name]
    (tmp_path / "bad.json").write_text(text, encoding="utf-8")
    for argv, command in (
        (("validate", "bad.json", near), "validate"),
        (("library", "import", "bad.json"), "library"),
    ):
        result = _real_cairn(*argv, cwd=tmp_path)
        assert result.returncode == 2, result.stderr[-2000:]
        _one_line(result.stderr, command, ["bad.json: ", *fragments])


@pytest.mark.parametrize("name", ["bigint5000", "deep"])
def test_the_real_command_refuses_a_bad_scenario_in_one_line(files, name):
    motion, _, _, tmp_path = files
    text, fragments = _bad_scenarios()[name]
    (tmp_path / "bad.toml").write_text(text, encoding="utf-8")
    result = _real_cairn("validate", motion, "bad.toml", cwd=tmp_path)
    assert result.returncode == 2, result.stderr[-2000:]
    _one_line(result.stderr, "validate", ["bad.toml: ", *fragments])


def test_a_huge_goal_yaw_is_the_same_heading(cairn, files, tmp_path):
    motion, *_ = files
    turned = tmp_path / "turned.toml"
    turned.write_text(
        SCENARIO_TOML.format(goal_x=0.0).replace("base = [0.0, 0, 0.54, 0]", "base = [0.0, 0, 0.54, 1e12]")
    )
    code, out, _ = cairn("validate", motion, turned, "--json")
    goal = next(c for c in json.loads(out)["checks"] if c["name"] == "goal")
    yaw = math.atan2(math.sin(1e12), math.cos(1e12))  # the heading 1e12 rad is: about -0.66 rad
    assert code == 1 and not goal["passed"] and f"{abs(yaw):.4f}" in goal["message"]
