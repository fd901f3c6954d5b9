"""The packaged primitives (``scenarios/primitives/``) and ``cairn library add-primitives``."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from cairn.cli import main
from library import Library
from library.validator import validate_motion
from planner.errors import PlanningError
from planner.pipeline import effective_settings
from robots.rotations import quaternion_xyzw_to_rpy
from scenarios.errors import ScenarioError
from scenarios.primitive_set import (
    PRIMITIVE_NAMES,
    PRIMITIVES_DIR,
    load_primitive,
    load_primitives,
    primitive_names,
    primitive_path,
)

POSES = ("crouch", "sway", "nod", "twist")


def run_cli(*arguments: str) -> tuple[int, str, str]:
    """Runs ``cairn ...``; returns (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(arguments))
        except SystemExit as exited:  # argparse's usage errors
            code = int(exited.code)
    return code, out.getvalue(), err.getvalue()


def table_rows(text: str) -> dict[str, list[str]]:
    """The rows of a rich table by their first cell."""
    rows = {}
    for line in text.splitlines():
        cells = [cell.strip() for cell in line.strip("│┃").split("│")]
        if len(cells) > 1 and cells[0]:
            rows[cells[0]] = cells
    return rows


def test_every_packaged_primitive_parses_and_is_what_it_says():
    assert primitive_names() == list(PRIMITIVE_NAMES)
    assert sorted(path.stem for path in PRIMITIVES_DIR.glob("*.toml")) == sorted(PRIMITIVE_NAMES)
    for scenario in load_primitives():
        assert scenario.task.frame == "relative", scenario.name
        assert scenario.content_sha256 and scenario.text is not None
        assert scenario.terrain.ground_height == 0.0 and scenario.terrain.ground_steppable
        assert scenario.goal.position_tolerance <= 0.03 and scenario.goal.yaw_tolerance <= 0.05
        expected_z = 0.65 if scenario.name == "step_down" else 0.5  # step_down starts on the 15 cm box
        assert scenario.start.to_list() == [0.0, 0.0, expected_z, 0.0], scenario.name
        settings = effective_settings(scenario)  # the [planner] table is valid
        if scenario.name in POSES:
            assert scenario.task.kind == "pose" and scenario.task.keyframes
            assert scenario.goal.base == scenario.start
            assert scenario.terrain.boxes == ()
        else:
            assert scenario.task.kind == "travel"
            assert settings.final_stance == "nominal", scenario.name


def test_the_stepping_primitives_go_where_their_names_say():
    goals = {name: load_primitive(name).goal.base.to_list() for name in PRIMITIVE_NAMES}
    assert goals["walk"][:2] == [0.5, 0.0] and goals["walk_back"][:2] == [-0.5, 0.0]
    assert goals["side_left"][:2] == [0.0, 0.2] and goals["side_right"][:2] == [0.0, -0.2]
    assert goals["turn_left"][3] == pytest.approx(np.pi / 2) and goals["turn_right"][3] == pytest.approx(
        -np.pi / 2
    )
    up, down = load_primitive("step_up"), load_primitive("step_down")
    assert [box.top_z for box in up.terrain.boxes] == [pytest.approx(0.15)]
    assert [box.top_z for box in down.terrain.boxes] == [pytest.approx(0.15)]
    assert up.goal.base.z == pytest.approx(0.65) and down.goal.base.z == pytest.approx(0.5)


def test_an_unknown_primitive_names_the_known_ones():
    with pytest.raises(ScenarioError, match="one of: walk, walk_back"):
        primitive_path("moonwalk")


# That the primitives ship in a wheel install: tests/test_wheel.py (every data file of the tree).


@pytest.fixture(scope="module")
def added(tmp_path_factory):
    """``cairn library add-primitives`` on a new library, twice: (library path, first run, second run)."""
    path = tmp_path_factory.mktemp("primitives") / "library.sqlite3"
    first = run_cli("library", "add-primitives", "--library", str(path))
    second = run_cli("library", "add-primitives", "--library", str(path))
    return path, first, second


@pytest.mark.slow
def test_add_primitives_plans_and_stores_every_primitive_validated(added, robot):
    path, (code, out, err), _ = added
    assert code == 0, err
    rows = table_rows(out)
    assert "planning time [s]" in out
    with Library(path, read_only=True) as library:
        for name in PRIMITIVE_NAMES:
            scenario = load_primitive(name)
            assert rows[name][1:3] == [scenario.task.kind, "relative"], rows[name]
            assert rows[name][-1] == f"stored {name}@1"
            entry = library.get(name)
            assert entry.checked and entry.plan_key
            assert float(rows[name][3]) == pytest.approx(entry.duration_s, abs=0.01)
            motion = entry.motion()
            assert motion.frame == "relative"
            report = validate_motion(motion, scenario, robot)
            assert report.valid, report.summary()
            goal = scenario.goal.base
            assert np.linalg.norm(motion.base_position[-1, :2] - goal.position[:2]) <= 0.03
            yaw = quaternion_xyzw_to_rpy(motion.base_orientation[-1])[2]
            assert abs(np.angle(np.exp(1j * (yaw - goal.yaw)))) <= 0.05
            if name in POSES:
                assert motion.contact.all()
                assert np.max(np.abs(motion.foot_positions - motion.foot_positions[0])) < 1e-5


@pytest.mark.slow
def test_add_primitives_a_second_time_fetches_them_all(added):
    path, _, (code, out, err) = added
    assert code == 0, err
    rows = table_rows(out)
    for name in PRIMITIVE_NAMES:
        assert rows[name][-1] == f"already stored {name}@1"
    with Library(path, read_only=True) as library:
        assert all(library.versions(name) == [1] for name in PRIMITIVE_NAMES)


@pytest.mark.slow
def test_the_listing_shows_the_frame(added):
    path = added[0]
    code, out, _ = run_cli("library", "list", "--json", "--library", str(path))
    entries = json.loads(out)
    assert code == 0 and sorted(e["name"] for e in entries) == sorted(PRIMITIVE_NAMES)
    assert {e["frame"] for e in entries} == {"relative"}
    code, out, _ = run_cli("library", "list", "--library", str(path))
    assert code == 0 and "frame" in out and table_rows(out)["walk"][4] == "relative"


class _TravelFails:
    """The planner backend, but every travel primitive fails to plan (the pose ones plan in a second)."""

    def __init__(self):
        from planner.backend import PlannerBackend

        self.backend = PlannerBackend()

    def settings(self, scenario, overrides):
        return self.backend.settings(scenario, overrides)

    def plan(self, scenario, settings, name=None, progress=None):
        if scenario.task.kind == "travel":
            raise PlanningError("stances", f"no crawl for {scenario.name} (test)")
        return self.backend.plan(scenario, settings, name=name, progress=progress)


def test_a_primitive_that_cannot_be_planned_exits_3_and_the_others_are_stored(monkeypatch, tmp_path):
    import library.library_commands as library_commands

    monkeypatch.setattr(library_commands, "default_planner_backend", _TravelFails)
    path = tmp_path / "library.sqlite3"
    code, out, err = run_cli("library", "add-primitives", "--library", str(path), "--seed", "3")
    assert code == 3
    assert "8 of 12 primitives were not planned" in err and "no crawl for walk (test)" in err
    rows = table_rows(out)
    assert rows["walk"][-1].startswith("FAILED") and rows["walk"][3:5] == ["-", "-"]
    with Library(path, read_only=True) as library:
        assert sorted(library.names()) == sorted(POSES)
        assert library.get("crouch").provenance["seed"] == 3
    assert all(rows[name][-1] == f"stored {name}@1" for name in POSES)


@pytest.mark.parametrize("seed", ["-1", "x", "2147483647"])
def test_a_bad_seed_exits_2_before_anything_is_planned(tmp_path, seed):
    path = tmp_path / "library.sqlite3"
    code, _, err = run_cli("library", "add-primitives", "--library", str(path), "--seed", seed)
    assert code == 2 and "seed" in err
    if path.exists():
        with Library(path, read_only=True) as library:
            assert library.names() == []
