"""Tests of scenarios.reader: strict parsing of cairn.scenario/1 documents and the packaged scenarios."""

from __future__ import annotations

import hashlib
import itertools
from pathlib import Path

import pytest

from scenarios.errors import InputError, ScenarioError
from scenarios.model import BoxOffset, Friction, Latency, Payload, Push, SensorNoise
from scenarios.reader import (
    KNOWN_ROBOTS,
    load_scenario,
    packaged_scenario_names,
    packaged_scenario_path,
    parse_scenario,
    resolve_scenario,
)

SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "scenarios"
SHARED_REFERENCE = Path(__file__).resolve().parents[2] / "shared" / "scenarios" / "stepping_stones.toml"

VALID = """\
format = "cairn.scenario/1"
name = "test_case"
description = "A test scenario"
robot = "anymal_c"

[start]
base = [0, 0, 0.5, 0]

[goal]
base = [2.0, 0.0, 0.5, 0.0]
position_tolerance = 0.1
yaw_tolerance = 0.2

[terrain]
ground_height = -0.6
ground_steppable = false

[[terrain.boxes]]
center = [0.0, 0.0, -0.15]
size = [1.4, 1.2, 0.3]

[[terrain.boxes]]
center = [2.0, 0.0, -0.15]
size = [1.2, 1.2, 0.3]
yaw = 0.1
steppable = true

[planner]
seed = 0
time_limit = 10.0
method = "rrt"
verbose = false

[[disturbances]]
kind = "push"
at = 4.0
duration = 0.2
force = [0.0, 60.0, 0.0]

[[disturbances]]
kind = "box_offset"
box = 1
offset = [0.02, 0.0, 0.0]

[[disturbances]]
kind = "friction"
value = 0.8

[[disturbances]]
kind = "payload"
mass = 5.0
offset = [0.1, 0.0, 0.05]

[[disturbances]]
kind = "sensor_noise"
base_position_std = 0.01
joint_velocity_std = 0.05
seed = 3

[[disturbances]]
kind = "latency"
delay = 0.02
"""


def edit(*pairs: tuple[str, str]) -> str:
    """VALID with each (old, new) replacement applied once; every old text must occur exactly once."""
    text = VALID
    for old, new in pairs:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


# (id, document, the expected ScenarioError.key, fragments the message must contain)
MALFORMED = [
    (
        "unknown_top_key",
        edit(('robot = "anymal_c"', 'robot = "anymal_c"\ncolour = "red"')),
        "colour",
        ["unknown key", "one of"],
    ),
    (
        "unknown_start_key",
        edit(("base = [0, 0, 0.5, 0]", "base = [0, 0, 0.5, 0]\nheight = 1")),
        "start.height",
        ["unknown key"],
    ),
    (
        "unknown_goal_key",
        edit(("yaw_tolerance = 0.2", "yaw_tolerance = 0.2\nradius = 0.2")),
        "goal.radius",
        ["unknown key"],
    ),
    (
        "unknown_terrain_key",
        edit(("ground_steppable = false", "ground_steppable = false\nmu = 1.0")),
        "terrain.mu",
        ["unknown key"],
    ),
    (
        "unknown_box_key",
        edit(("yaw = 0.1", "yaw = 0.1\ncolor = 1")),
        "terrain.boxes[1].color",
        ["unknown key"],
    ),
    (
        "unknown_disturbance_key",
        edit(("duration = 0.2", "duration = 0.2\nstrength = 1")),
        "disturbances[0].strength",
        ["unknown key"],
    ),
    ("name_not_string", edit(('name = "test_case"', "name = 3")), "name", ["a string", "integer"]),
    (
        "description_datetime",
        edit(('description = "A test scenario"', "description = 1979-05-27")),
        "description",
        ["a string"],
    ),
    (
        "number_is_string",
        edit(("ground_height = -0.6", 'ground_height = "low"')),
        "terrain.ground_height",
        ["a finite number", "a string"],
    ),
    (
        "bool_as_number",
        edit(("position_tolerance = 0.1", "position_tolerance = true")),
        "goal.position_tolerance",
        ["a finite number", "a boolean"],
    ),
    (
        "bool_in_vector",
        edit(("center = [0.0, 0.0, -0.15]", "center = [0.0, true, -0.15]")),
        "terrain.boxes[0].center[1]",
        ["a finite number"],
    ),
    (
        "steppable_not_bool",
        edit(("steppable = true", "steppable = 1")),
        "terrain.boxes[1].steppable",
        ["a boolean"],
    ),
    (
        "ground_steppable_string",
        edit(("ground_steppable = false", 'ground_steppable = "no"')),
        "terrain.ground_steppable",
        ["a boolean"],
    ),
    ("missing_format", edit(('format = "cairn.scenario/1"\n', "")), "format", ["missing required key"]),
    (
        "format_v2",
        edit(('"cairn.scenario/1"', '"cairn.scenario/2"')),
        "format",
        ["unsupported format version 2", "cairn.scenario/1"],
    ),
    (
        "format_wrong_family",
        edit(('"cairn.scenario/1"', '"cairn.motion/1"')),
        "format",
        ["not a cairn scenario", "cairn.motion/1"],
    ),
    (
        "format_no_version",
        edit(('"cairn.scenario/1"', '"cairn.scenario"')),
        "format",
        ["not a cairn scenario"],
    ),
    ("format_not_string", edit(('format = "cairn.scenario/1"', "format = 1")), "format", ["a string"]),
    ("bad_name", edit(('name = "test_case"', 'name = "Test Case"')), "name", ["[a-z0-9_-]+", "Test Case"]),
    ("unknown_robot", edit(('robot = "anymal_c"', 'robot = "spot"')), "robot", ["spot", *KNOWN_ROBOTS]),
    (
        "missing_description",
        edit(('description = "A test scenario"\n', "")),
        "description",
        ["missing required key"],
    ),
    ("missing_start", edit(("[start]\nbase = [0, 0, 0.5, 0]\n", "")), "start", ["missing required key"]),
    (
        "missing_tolerance",
        edit(("yaw_tolerance = 0.2\n", "")),
        "goal.yaw_tolerance",
        ["missing required key"],
    ),
    (
        "missing_box_size",
        edit(("size = [1.4, 1.2, 0.3]\n", "")),
        "terrain.boxes[0].size",
        ["missing required key"],
    ),
    (
        "start_inside_box",
        edit(("base = [0, 0, 0.5, 0]", "base = [0, 0, -0.1, 0]")),
        "start.base",
        ["terrain.boxes[0]", "outside every box"],
    ),
    (
        "goal_inside_box",
        edit(("base = [2.0, 0.0, 0.5, 0.0]", "base = [2.0, 0.0, -0.2, 0.0]")),
        "goal.base",
        ["terrain.boxes[1]", "outside every box"],
    ),
    (
        "negative_size",
        edit(("size = [1.4, 1.2, 0.3]", "size = [1.4, -1.2, 0.3]")),
        "terrain.boxes[0].size[1]",
        ["> 0", "-1.2"],
    ),
    (
        "zero_size",
        edit(("size = [1.2, 1.2, 0.3]", "size = [1.2, 1.2, 0]")),
        "terrain.boxes[1].size[2]",
        ["> 0"],
    ),
    (
        "vector_too_short",
        edit(("center = [0.0, 0.0, -0.15]", "center = [0.0, 0.0]")),
        "terrain.boxes[0].center",
        ["an array of 3 numbers", "2 elements"],
    ),
    (
        "base_too_long",
        edit(("base = [0, 0, 0.5, 0]", "base = [0, 0, 0.5, 0, 1]")),
        "start.base",
        ["an array of 4 numbers"],
    ),
    (
        "vector_not_array",
        edit(("force = [0.0, 60.0, 0.0]", "force = 60.0")),
        "disturbances[0].force",
        ["an array of 3 numbers"],
    ),
    (
        "nan",
        edit(("ground_height = -0.6", "ground_height = nan")),
        "terrain.ground_height",
        ["a finite number", "nan"],
    ),
    (
        "inf_in_vector",
        edit(("force = [0.0, 60.0, 0.0]", "force = [0.0, inf, 0.0]")),
        "disturbances[0].force[1]",
        ["a finite number"],
    ),
    (
        "zero_tolerance",
        edit(("position_tolerance = 0.1", "position_tolerance = 0")),
        "goal.position_tolerance",
        ["> 0"],
    ),
    (
        "negative_yaw_tolerance",
        edit(("yaw_tolerance = 0.2", "yaw_tolerance = -0.2")),
        "goal.yaw_tolerance",
        ["> 0"],
    ),
    (
        "unknown_disturbance_kind",
        edit(('kind = "push"', 'kind = "shove"')),
        "disturbances[0].kind",
        ["shove", "push", "box_offset", "friction", "payload", "sensor_noise", "latency"],
    ),
    (
        "disturbance_missing_kind",
        edit(('kind = "friction"\n', "")),
        "disturbances[2].kind",
        ["missing required key"],
    ),
    (
        "box_offset_out_of_range",
        edit(("box = 1", "box = 2")),
        "disturbances[1].box",
        ["out of range", "[0, 1]"],
    ),
    ("box_offset_negative", edit(("box = 1", "box = -1")), "disturbances[1].box", [">= 0"]),
    ("box_offset_float_index", edit(("box = 1", "box = 1.0")), "disturbances[1].box", ["an integer"]),
    (
        "push_negative_duration",
        edit(("duration = 0.2", "duration = -0.2")),
        "disturbances[0].duration",
        ["> 0"],
    ),
    ("push_zero_duration", edit(("duration = 0.2", "duration = 0")), "disturbances[0].duration", ["> 0"]),
    ("push_negative_at", edit(("at = 4.0", "at = -1.0")), "disturbances[0].at", [">= 0"]),
    (
        "push_missing_force",
        edit(("force = [0.0, 60.0, 0.0]\n", "")),
        "disturbances[0].force",
        ["missing required key"],
    ),
    ("friction_zero", edit(("value = 0.8", "value = 0.0")), "disturbances[2].value", ["> 0"]),
    ("payload_negative_mass", edit(("mass = 5.0", "mass = -5.0")), "disturbances[3].mass", ["> 0"]),
    (
        "noise_negative_std",
        edit(("base_position_std = 0.01", "base_position_std = -0.01")),
        "disturbances[4].base_position_std",
        [">= 0"],
    ),
    ("noise_float_seed", edit(("seed = 3", "seed = 3.5")), "disturbances[4].seed", ["an integer"]),
    ("latency_too_long", edit(("delay = 0.02", "delay = 0.7")), "disturbances[5].delay", ["[0, 0.5]"]),
    (
        "planner_nested_table",
        edit(('method = "rrt"', 'method = "rrt"\n[planner.inner]\nx = 1')),
        "planner.inner",
        ["scalar"],
    ),
    ("planner_array_value", edit(("seed = 0", "seed = [0]")), "planner.seed", ["scalar"]),
    (
        "planner_nan_value",
        edit(("time_limit = 10.0", "time_limit = nan")),
        "planner.time_limit",
        ["a finite number"],
    ),
    (
        "planner_not_table",
        edit(
            ('robot = "anymal_c"', 'robot = "anymal_c"\nplanner = 3'),
            ('[planner]\nseed = 0\ntime_limit = 10.0\nmethod = "rrt"\nverbose = false\n', ""),
        ),
        "planner",
        ["a table"],
    ),
    (
        "boxes_not_array_of_tables",
        VALID.split("[[terrain.boxes]]")[0].replace(
            "ground_steppable = false", "ground_steppable = false\nboxes = 3"
        ),
        "terrain.boxes",
        ["an array of tables"],
    ),
    (
        "toml_syntax_error",
        edit(('name = "test_case"', 'name = "test_case')),
        None,
        ["invalid TOML", "line 2"],
    ),
    ("toml_duplicate_key", edit(("seed = 0", "seed = 0\nseed = 1")), None, ["invalid TOML", "line"]),
]


@pytest.mark.parametrize(
    ("text", "key", "fragments"), [c[1:] for c in MALFORMED], ids=[c[0] for c in MALFORMED]
)
def test_malformed_scenario_is_rejected(text: str, key: str | None, fragments: list[str]) -> None:
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(text, source="case.toml")
    error = caught.value
    message = str(error)
    assert message.startswith("case.toml: ")
    assert error.source == "case.toml"
    assert error.key == key
    if key is not None:
        assert f"case.toml: {key}: " in message
    for fragment in fragments:
        assert fragment in message, message


def test_malformed_table_is_large() -> None:
    assert len(MALFORMED) >= 30
    assert len({c[0] for c in MALFORMED}) == len(MALFORMED)


def _write_non_utf8(tmp_path: Path) -> Path:
    path = tmp_path / "latin1.toml"
    path.write_bytes(VALID.replace("A test scenario", "Caf\xe9").encode("latin-1"))
    return path


def _write_unreadable(tmp_path: Path) -> Path:
    path = tmp_path / "locked.toml"
    path.write_text(VALID, encoding="utf-8")
    path.chmod(0)
    return path


FILE_CASES = [
    ("missing_file", lambda tmp: tmp / "nope.toml", ["no such file"]),
    ("directory", lambda tmp: tmp, ["is a directory"]),
    ("non_utf8", _write_non_utf8, ["not UTF-8"]),
]


@pytest.mark.parametrize(("make", "fragments"), [c[1:] for c in FILE_CASES], ids=[c[0] for c in FILE_CASES])
def test_bad_file_is_rejected(tmp_path: Path, make, fragments: list[str]) -> None:
    path = make(tmp_path)
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    assert str(caught.value).startswith(f"{path}: ")
    for fragment in fragments:
        assert fragment in str(caught.value)


def test_unreadable_file_is_rejected(tmp_path: Path) -> None:
    path = _write_unreadable(tmp_path)
    try:
        if path.read_bytes():  # running as root: permissions do not apply
            pytest.skip("file permissions are not enforced for this user")
    except PermissionError:
        pass
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(path)


def test_toml_error_is_chained() -> None:
    import tomllib

    with pytest.raises(ScenarioError) as caught:
        parse_scenario("name = ", source="x.toml")
    assert isinstance(caught.value.__cause__, tomllib.TOMLDecodeError)


def test_scenario_error_is_an_input_error() -> None:
    with pytest.raises(InputError) as caught:
        parse_scenario("")
    assert caught.value.exit_code == 2


def test_valid_document_parses() -> None:
    scenario = parse_scenario(VALID, source="valid.toml")
    assert scenario.name == "test_case"
    assert scenario.robot == "anymal_c"
    assert scenario.start.position.tolist() == [0.0, 0.0, 0.5]
    assert scenario.goal.position_tolerance == 0.1
    assert len(scenario.terrain.boxes) == 2
    assert scenario.terrain.boxes[1].yaw == 0.1
    assert scenario.terrain.boxes[0].yaw == 0.0 and scenario.terrain.boxes[0].steppable
    assert dict(scenario.planner) == {"seed": 0, "time_limit": 10.0, "method": "rrt", "verbose": False}
    assert isinstance(scenario.planner["seed"], int)
    assert [type(d) for d in scenario.disturbances] == [
        Push,
        BoxOffset,
        Friction,
        Payload,
        SensorNoise,
        Latency,
    ]
    noise = scenario.disturbances[4]
    assert isinstance(noise, SensorNoise)
    assert noise.base_orientation_std == 0.0 and noise.seed == 3
    assert scenario.source == "valid.toml"
    assert scenario.content_sha256 == hashlib.sha256(VALID.encode()).hexdigest()
    hash(scenario)


def test_integers_are_accepted_as_numbers() -> None:
    text = edit(
        ("base = [2.0, 0.0, 0.5, 0.0]", "base = [2, 0, 1, 0]"), ("ground_height = -0.6", "ground_height = -1")
    )
    scenario = parse_scenario(text)
    assert scenario.goal.base.to_list() == [2.0, 0.0, 1.0, 0.0]
    assert all(isinstance(v, float) for v in scenario.goal.base.to_list())
    assert scenario.terrain.ground_height == -1.0 and isinstance(scenario.terrain.ground_height, float)


def test_optional_sections_may_be_left_out() -> None:
    text = VALID.split("[planner]")[0]
    scenario = parse_scenario(text)
    assert dict(scenario.planner) == {}
    assert scenario.disturbances == ()


def test_payload_offset_defaults_to_zero() -> None:
    scenario = parse_scenario(edit(("offset = [0.1, 0.0, 0.05]\n", "")))
    payload = scenario.disturbances[3]
    assert isinstance(payload, Payload)
    assert payload.offset == (0.0, 0.0, 0.0)


def test_to_dict_of_disturbances_names_kind() -> None:
    scenario = parse_scenario(VALID)
    assert scenario.disturbances[0].to_dict() == {
        "kind": "push",
        "at": 4.0,
        "duration": 0.2,
        "force": [0.0, 60.0, 0.0],
    }


@pytest.mark.parametrize("name", packaged_scenario_names())
def test_packaged_scenarios_load(name: str) -> None:
    scenario = resolve_scenario(name)
    assert scenario.name == name
    path = packaged_scenario_path(name)
    assert scenario.content_sha256 == hashlib.sha256(path.read_bytes()).hexdigest()


def test_packaged_names_include_the_shipped_files() -> None:
    assert {"flat", "step_up_down", "stepping_stones"} <= set(packaged_scenario_names())


def test_unknown_packaged_name_lists_the_available_ones() -> None:
    with pytest.raises(ScenarioError) as caught:
        packaged_scenario_path("moon_walk")
    assert "moon_walk" in str(caught.value)
    assert "stepping_stones" in str(caught.value)
    with pytest.raises(ScenarioError, match="flat"):
        resolve_scenario("moon_walk")


def test_resolve_accepts_paths(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(VALID, encoding="utf-8")
    assert resolve_scenario(path).name == "test_case"
    assert resolve_scenario(str(path)).source == str(path)
    with pytest.raises(ScenarioError, match="no such file"):
        resolve_scenario(str(tmp_path / "absent.toml"))


def test_reference_copy_is_identical() -> None:
    if not SHARED_REFERENCE.is_file():
        pytest.skip("../shared is absent")
    assert (SCENARIOS_DIR / "stepping_stones.toml").read_bytes() == SHARED_REFERENCE.read_bytes()


def test_reference_geometry() -> None:
    scenario = resolve_scenario("stepping_stones")
    boxes = scenario.terrain.boxes
    assert len(boxes) == 12 and not scenario.terrain.ground_steppable
    assert [round(b.center[0], 4) for b in boxes[1:11]] == [round(0.95 + 0.175 * i, 4) for i in range(10)]


def test_step_up_down_pieces_abut() -> None:
    boxes = resolve_scenario("step_up_down").terrain.boxes
    assert [b.top_z for b in boxes] == pytest.approx([0.0, 0.15, 0.0])
    for a, b in itertools.pairwise(boxes):
        assert a.center[0] + a.size[0] / 2 == pytest.approx(b.center[0] - b.size[0] / 2)
    assert boxes[1].size[0] == pytest.approx(1.0)


def test_flat_has_steppable_ground_and_no_boxes() -> None:
    scenario = resolve_scenario("flat")
    assert scenario.terrain.ground_steppable and scenario.terrain.boxes == ()
    assert scenario.goal.base.to_list() == [2.0, 0.0, 0.5, 0.0]
