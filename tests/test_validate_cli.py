"""``cairn validate``: exit codes 0 (valid), 1 (invalid) and 2 (bad input) through the real dispatcher."""

from __future__ import annotations

import argparse
import io
import json

import numpy as np
import pytest

import library.cli
from library import validate_cli
from library.motion import Motion, motion_to_json, save_motion
from library.robot import load_robot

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
    """Runs ``library.cli.main`` with the library's subcommands registered (no installed entry points)."""
    monkeypatch.setattr(
        library.cli, "entry_points", lambda group: [_Entry()] if group == "cairn.commands" else []
    )

    def run(*argv):
        code = library.cli.main([str(a) for a in argv])
        out, err = capsys.readouterr()
        return code, out, err

    return run


def _standing_motion(n=50):
    """The standing posture, the base at the height that puts the feet 7.5 mm above z = 0 (sphere on top)."""
    robot = load_robot()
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
