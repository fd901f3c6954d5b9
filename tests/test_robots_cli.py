"""``cairn robots [--json]`` and the robot options of the other commands, as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys

from robots.model import load_robot
from robots.registry import robot_ids


def _cairn(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cairn", *arguments], capture_output=True, text=True, timeout=120, check=False
    )


def test_cairn_robots_lists_every_robot_from_its_model():
    listed = _cairn("robots", "--json")
    assert listed.returncode == 0, listed.stderr
    robots = json.loads(listed.stdout)
    assert [r["id"] for r in robots] == list(robot_ids())
    for entry in robots:
        assert set(entry) == {
            "id",
            "name",
            "mass_kg",
            "legs",
            "end_effector",
            "standing_height_m",
            "leg_length_m",
            "source",
        }
        model = load_robot(entry["id"])
        assert entry["mass_kg"] == round(model.mass, 3) and entry["legs"] == 4
        assert entry["end_effector"] == "point_foot"
        assert entry["standing_height_m"] == round(model.standing_base_height, 4)
        assert entry["source"].startswith("example-robot-data ") and entry["source"].endswith(".urdf")
    table = _cairn("robots")
    assert table.returncode == 0 and all(robot_id in table.stdout for robot_id in robot_ids())


def test_a_scenario_scaled_to_a_robot_names_it_and_an_unknown_robot_exits_2(tmp_path):
    out = tmp_path / "go2.toml"
    scaled = _cairn("scenario", "scale", "stepping_stones", "--robot", "go2", "--out", str(out))
    assert scaled.returncode == 0, scaled.stderr
    assert 'robot = "go2"' in out.read_text() and _cairn("scenario", "check", str(out)).returncode == 0
    generated = _cairn("scenario", "generate", "bench-gaps", "--seed", "1", "--robot", "go2")
    assert generated.returncode == 0 and 'robot = "go2"' in generated.stdout
    for command in (("scenario", "scale", "flat"), ("plan", "flat"), ("run", "flat", "--motion", "m")):
        refused = _cairn(*command, "--robot", "spot")
        assert refused.returncode == 2 and "unknown robot 'spot'" in refused.stderr, refused.stderr
