"""``cairn compose`` and ``cairn run --composition`` as a user runs them: real library, real MPC, real
MuJoCo, each command a process."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from library.store import Library
from planner.pipeline import effective_settings, plan
from scenarios.primitive_set import load_primitive

from .conftest import scenario_text

pytestmark = pytest.mark.slow

COMPOSITION = """format = "cairn.composition/1"
name = "{name}"
scenario = "{scenario}"

[[motions]]
motion = "crouch"

[[motions]]
motion = "sway"
transition = "auto"
"""


@pytest.fixture(scope="module")
def library(tmp_path_factory, robot):
    """A library with two pose primitives, planned here."""
    path = tmp_path_factory.mktemp("library") / "library.sqlite3"
    with Library(path) as store:
        for name in ("crouch", "sway"):
            scenario = load_primitive(name)
            result = plan(scenario, effective_settings(scenario), name=name, robot=robot)
            store.store(result.motion, scenario=scenario, report=result.report)
    return path


def _cairn(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cairn", *arguments], capture_output=True, text=True, timeout=600
    )


def test_compose_prints_the_junctions_and_writes_the_composed_motion(tmp_path, library):
    composition = tmp_path / "pose.toml"
    composition.write_text(COMPOSITION.format(name="pose", scenario="flat"))
    out, picture = tmp_path / "pose.json", tmp_path / "pose.png"
    done = _cairn(
        "compose", str(composition), "--library", str(library), "--out", str(out), "--plot", str(picture)
    )
    assert done.returncode == 0, done.stderr
    assert "junctions of pose" in done.stdout and "sway" in done.stdout
    document = json.loads(out.read_text())
    assert document["format"] == "cairn.motion/1" and document["frame"] == "world"
    junctions = document["composition"]["junctions"]
    assert [j["strategy"] for j in junctions] == ["none", "none"]  # pose primitives share their stance
    assert [c["strategy"] for c in junctions[1]["candidates"]] == ["none"]  # auto: the first that passes
    assert picture.stat().st_size > 10_000
    dry = _cairn(
        "compose", str(composition), "--library", str(library), "--dry-run", "--out", str(tmp_path / "x.json")
    )
    assert dry.returncode == 0, dry.stderr
    assert not (tmp_path / "x.json").exists()


def test_a_composition_off_the_terrain_is_refused_with_exit_2(tmp_path, library):
    pit = tmp_path / "pit.toml"
    pit.write_text(scenario_text(name="pit"))  # the ground is a pit, there is no box to stand on
    composition = tmp_path / "pose.toml"
    composition.write_text(COMPOSITION.format(name="pose", scenario="pit.toml"))
    done = _cairn("compose", str(composition), "--library", str(library))
    assert done.returncode == 2
    assert "motions[0] (crouch), placed where it would run, is not statically stable" in done.stderr
    unknown = tmp_path / "unknown.toml"
    unknown.write_text(COMPOSITION.format(name="unknown", scenario="flat").replace('"sway"', '"moonwalk"'))
    done = _cairn("compose", str(unknown), "--library", str(library))
    assert done.returncode == 2 and "moonwalk" in done.stderr


def test_run_executes_a_composition_with_the_mpc(tmp_path, library):
    composition = tmp_path / "pose.toml"
    composition.write_text(COMPOSITION.format(name="pose", scenario="flat"))
    report_path = tmp_path / "report.json"
    done = _cairn(
        "run",
        "flat",
        "--composition",
        str(composition),
        "--library",
        str(library),
        "--report",
        str(report_path),
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(report_path.read_text())
    assert report["success"] and report["motions"] == ["crouch", "sway"]
    assert [j["strategy"] for j in report["composition"]["junctions"]] == ["none", "none"]
    assert report["goal_error"]["position_m"] < 0.02
