"""Tests of scenarios.reader: strict parsing of cairn.scenario/1 documents and the packaged scenarios."""

from __future__ import annotations

import hashlib
import itertools
import math
import time
from pathlib import Path

import pytest

from cairn.errors import InputError
from robots.registry import robot_ids
from scenarios import _toml, limits, reader
from scenarios.errors import FieldError, ScenarioError
from scenarios.model import BasePose, Box, BoxOffset, Friction, Latency, Payload, Push, SensorNoise, Terrain
from scenarios.model import PlannerSettings as PlannerSettingsMapping
from scenarios.profiles import load_suite, parse_suite
from scenarios.reader import (
    load_scenario,
    packaged_scenario_names,
    packaged_scenario_path,
    parse_scenario,
    resolve_scenario,
)
from scenarios.writer import scenario_to_toml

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
    ("unknown_robot", edit(('robot = "anymal_c"', 'robot = "spot"')), "robot", ["spot", *robot_ids()]),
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
        ["in (0, 100] m", "-1.2"],
    ),
    (
        "zero_size",
        edit(("size = [1.2, 1.2, 0.3]", "size = [1.2, 1.2, 0]")),
        "terrain.boxes[1].size[2]",
        ["in (0, 100] m"],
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
    ("box_offset_negative", edit(("box = 1", "box = -1")), "disturbances[1].box", ["in [0, 1999]"]),
    ("box_offset_float_index", edit(("box = 1", "box = 1.0")), "disturbances[1].box", ["an integer"]),
    (
        "push_negative_duration",
        edit(("duration = 0.2", "duration = -0.2")),
        "disturbances[0].duration",
        ["in (0, 10000] s"],
    ),
    (
        "push_zero_duration",
        edit(("duration = 0.2", "duration = 0")),
        "disturbances[0].duration",
        ["in (0, 10000] s"],
    ),
    ("push_negative_at", edit(("at = 4.0", "at = -1.0")), "disturbances[0].at", ["in [0, 10000] s"]),
    (
        "push_step_time_without_phase",
        edit(("at = 4.0", "at = { step = 2 }")),
        "disturbances[0].at",
        ["seconds, or { step = K, phase = P }"],
    ),
    (
        "push_step_time_phase_one",
        edit(("at = 4.0", "at = { step = 2, phase = 1.0 }")),
        "disturbances[0].at.phase",
        ["a fraction in [0, 1)"],
    ),
    (
        "push_step_time_fractional_step",
        edit(("at = 4.0", "at = { step = 2.5, phase = 0.5 }")),
        "disturbances[0].at.step",
        ["an integer in [0, 100000]"],
    ),
    (
        "push_missing_force",
        edit(("force = [0.0, 60.0, 0.0]\n", "")),
        "disturbances[0].force",
        ["missing required key"],
    ),
    ("friction_zero", edit(("value = 0.8", "value = 0.0")), "disturbances[2].value", ["in (0, 10]"]),
    (
        "payload_negative_mass",
        edit(("mass = 5.0", "mass = -5.0")),
        "disturbances[3].mass",
        ["in (0, 1000] kg"],
    ),
    (
        "noise_negative_std",
        edit(("base_position_std = 0.01", "base_position_std = -0.01")),
        "disturbances[4].base_position_std",
        ["in [0, 10] m"],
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


# ---------------------------------------------------------------------------------------------------------
# Limits: every bound of scenarios.limits, and the lexical checks that keep the parser from working long.


def _with_boxes(count: int) -> str:
    """VALID with ``count`` boxes: its two, then small ones away from the start and goal."""
    extra = "".join(
        f"\n[[terrain.boxes]]\ncenter = [{5 + (i % 50) * 0.1:.1f}, {5 + (i // 50) * 0.1:.1f}, -0.15]\n"
        "size = [0.05, 0.05, 0.3]\n"
        for i in range(count - 2)
    )
    return VALID.replace("[planner]", extra + "\n[planner]")


LIMITS = [
    (
        "integer_400_digits_in_a_vector",
        edit(("base = [2.0, 0.0, 0.5, 0.0]", "base = [2.0, 0.0, 0.5, " + "9" * 400 + "]")),
        "goal.base[3]",
        ["got an integer of 400 digits", "2**63 - 1", "64-bit"],
    ),
    (
        "integer_5000_digits_names_the_line_and_key",
        edit(("base = [2.0, 0.0, 0.5, 0.0]", "base = [2.0, 0.0, 0.5, " + "9" * 5000 + "]")),
        "goal.base",
        ["line 10", "got an integer of 5000 digits", "64-bit"],
    ),
    (
        "integer_5000_digits_in_an_array_of_tables",
        edit(("center = [2.0, 0.0, -0.15]", "center = [2.0, -" + "1" * 5000 + ", -0.15]")),
        "terrain.boxes[1].center",
        ["5000 digits"],
    ),
    (
        "hex_integer_of_5000_digits",
        edit(("ground_height = -0.6", "ground_height = 0x" + "f" * 5000)),
        "terrain.ground_height",
        ["more than 3999 digits"],
    ),
    (
        "integer_2_63_in_planner",
        edit(("seed = 0", f"seed = {2**63}")),
        "planner.seed",
        ["got integer 9223372036854775808", "64-bit"],
    ),
    (
        "integer_400_digits_under_an_unknown_key",
        edit(('robot = "anymal_c"', 'robot = "anymal_c"\njunk = [' + "7" * 400 + "]")),
        "junk[0]",
        ["400 digits"],
    ),
    (
        "arrays_nested_5000_deep",
        edit(('robot = "anymal_c"', 'robot = "anymal_c"\ndeep = ' + "[" * 5000 + "]" * 5000)),
        None,
        ["line 5", "nested more than 64 deep", "at most 64 levels"],
    ),
    (
        "inline_tables_nested_5000_deep",
        edit(('robot = "anymal_c"', 'robot = "anymal_c"\ndeep = ' + "{a = " * 5000 + "1" + "}" * 5000)),
        None,
        ["line 5", "nested more than 64 deep"],
    ),
    (
        "dotted_key_of_40000_parts",
        edit(('robot = "anymal_c"', 'robot = "anymal_c"\n' + "a" + ".a" * 40000 + " = 1")),
        None,
        ["line 5", "dotted key of more than 64 parts"],
    ),
    (
        "quoted_dotted_key_of_100_parts",
        edit(('robot = "anymal_c"', 'robot = "anymal_c"\n' + '"a"' + '."a"' * 100 + " = 1")),
        None,
        ["dotted key of more than 64 parts"],
    ),
    (
        "table_header_of_100_parts",
        edit(('robot = "anymal_c"\n', 'robot = "anymal_c"\n[t' + ".t" * 100 + "]\nx = 1\n")),
        None,
        ["dotted key of more than 64 parts"],
    ),
    (
        "tables_nested_65_deep_without_brackets",
        edit(
            (
                'robot = "anymal_c"\n',
                'robot = "anymal_c"\n[t' + ".t" * 32 + "]\n" + "u" + ".u" * 32 + " = 1\n",
            )
        ),
        "t" + ".t" * 32 + ".u" + ".u" * 31,
        ["arrays and tables nested more than 64 deep"],
    ),
    ("too_many_boxes", _with_boxes(2001), "terrain.boxes", ["2001 boxes", "at most 2000 boxes"]),
    (
        "box_centre_beyond_1000_m",
        edit(("center = [2.0, 0.0, -0.15]", "center = [2.0, 1000.5, -0.15]")),
        "terrain.boxes[1].center[1]",
        ["1000.5", "in [-1000, 1000] m"],
    ),
    (
        "box_centre_1e300",
        edit(("center = [0.0, 0.0, -0.15]", "center = [1e300, 0.0, -0.15]")),
        "terrain.boxes[0].center[0]",
        ["1e+300", "in [-1000, 1000] m"],
    ),
    (
        "box_larger_than_100_m",
        edit(("size = [1.4, 1.2, 0.3]", "size = [1.4, 100.01, 0.3]")),
        "terrain.boxes[0].size[1]",
        ["in (0, 100] m"],
    ),
    (
        "ground_beyond_1000_m",
        edit(("ground_height = -0.6", "ground_height = -1e4")),
        "terrain.ground_height",
        ["in [-1000, 1000] m"],
    ),
    (
        "goal_x_1e300",
        edit(("base = [2.0, 0.0, 0.5, 0.0]", "base = [1e300, 0.0, 0.5, 0.0]")),
        "goal.base[0]",
        ["1e+300", "in [-1000, 1000] m"],
    ),
    (
        "start_z_beyond_1000_m",
        edit(("base = [0, 0, 0.5, 0]", "base = [0, 0, 1001, 0]")),
        "start.base[2]",
        ["in [-1000, 1000] m"],
    ),
    (
        "too_many_disturbances",
        VALID + '\n[[disturbances]]\nkind = "friction"\nvalue = 0.5\n' * 95,
        "disturbances",
        ["101 disturbances", "at most 100 disturbances"],
    ),
    (
        "push_force_beyond_10_kN",
        edit(("force = [0.0, 60.0, 0.0]", "force = [0.0, 6e4, 0.0]")),
        "disturbances[0].force[1]",
        ["in [-10000, 10000] N"],
    ),
    ("push_at_beyond_10000_s", edit(("at = 4.0", "at = 1e9")), "disturbances[0].at", ["in [0, 10000] s"]),
    (
        "box_offset_beyond_10_m",
        edit(("offset = [0.02, 0.0, 0.0]", "offset = [0.02, 0.0, 11.0]")),
        "disturbances[1].offset[2]",
        ["in [-10, 10] m"],
    ),
    ("box_index_beyond_the_limit", edit(("box = 1", "box = 5000")), "disturbances[1].box", ["[0, 1999]"]),
    ("friction_above_10", edit(("value = 0.8", "value = 11.0")), "disturbances[2].value", ["in (0, 10]"]),
    ("payload_above_1000_kg", edit(("mass = 5.0", "mass = 1e5")), "disturbances[3].mass", ["(0, 1000] kg"]),
    (
        "payload_offset_beyond_10_m",
        edit(("offset = [0.1, 0.0, 0.05]", "offset = [0.1, -20.0, 0.05]")),
        "disturbances[3].offset[1]",
        ["in [-10, 10] m"],
    ),
    (
        "noise_std_above_10",
        edit(("joint_velocity_std = 0.05", "joint_velocity_std = 50.0")),
        "disturbances[4].joint_velocity_std",
        ["in [0, 10] rad/s"],
    ),
    (
        "noise_negative_seed",
        edit(("seed = 3", "seed = -3")),
        "disturbances[4].seed",
        ["[0, 9223372036854775807]"],
    ),
]


@pytest.mark.parametrize(("text", "key", "fragments"), [c[1:] for c in LIMITS], ids=[c[0] for c in LIMITS])
def test_a_scenario_beyond_a_limit_is_rejected_naming_it(
    text: str, key: str | None, fragments: list[str]
) -> None:
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(text, source="case.toml")
    error = caught.value
    message = str(error)
    assert message.startswith("case.toml: ") and "\n" not in message
    assert error.key == key and error.exit_code == 2
    if key is not None:
        assert message.startswith(f"case.toml: {key}: ")
    for fragment in fragments:
        assert fragment in message, message
    assert len(message) < 400


def test_the_limits_are_public_and_those_of_the_service() -> None:
    assert reader.MAX_SCENARIO_BYTES == 1_000_000 and reader.MAX_BOXES == 2000
    assert reader.MAX_COORDINATE_M == 1000.0 and reader.MAX_BOX_SIZE_M == 100.0
    assert reader.MAX_NESTING_DEPTH == 64 and reader.MAX_DISTURBANCES == 100
    assert set(reader.__all__) >= {"MAX_SCENARIO_BYTES", "MAX_BOXES", "MAX_COORDINATE_M", "MAX_BOX_SIZE_M"}
    for name in ("1 MB", "2000 boxes", "+-1000 m", "(0, 100] m", "64 deep", "100 disturbances", "(-pi, pi]"):
        assert name in reader.__doc__, name


def test_values_at_the_limits_are_accepted() -> None:
    assert len(parse_scenario(_with_boxes(2000)).terrain.boxes) == 2000
    text = edit(
        ("center = [2.0, 0.0, -0.15]", "center = [1000, -1000, -0.15]"),
        ("size = [1.2, 1.2, 0.3]", "size = [100, 100, 0.3]"),
        ("base = [2.0, 0.0, 0.5, 0.0]", "base = [-1000, 1000, 1000, 0.0]"),
        ("force = [0.0, 60.0, 0.0]", "force = [-10000, 10000, 0.0]"),
        ("seed = 0", f"seed = {2**63 - 1}"),
        ("seed = 3", f"seed = {2**63 - 1}"),
    )
    scenario = parse_scenario(text)
    assert scenario.terrain.boxes[1].center[:2] == (1000.0, -1000.0)
    assert scenario.goal.base.to_list()[:3] == [-1000.0, 1000.0, 1000.0]
    assert scenario.planner["seed"] == 2**63 - 1
    assert scenario.disturbances[4].seed == 2**63 - 1
    assert (
        len(parse_scenario(VALID + '\n[[disturbances]]\nkind = "friction"\nvalue = 0.5\n' * 94).disturbances)
        == 100
    )


def test_nesting_up_to_the_limit_is_left_to_the_other_checks() -> None:
    for depth, message in ((64, "unknown key"), (65, "nested more than 64 deep")):
        text = edit(('robot = "anymal_c"', 'robot = "anymal_c"\ndeep = ' + "[" * depth + "]" * depth))
        with pytest.raises(ScenarioError, match=message):
            parse_scenario(text)


def test_brackets_digits_and_dots_in_strings_and_comments_do_not_count() -> None:
    noise = "[" * 100 + "{" * 100 + "9" * 5000 + ".a" * 100
    text = edit(
        ('description = "A test scenario"', f'description = "{noise}" # {noise}'),
        ("[start]", f"# {noise}\n[start]"),
        (
            'method = "rrt"',
            f'method = \'{noise}\'\nnotes = """\n{noise}\n\\"""\n{noise}"""\nlit = \'\'\'{noise}\'\'\'',
        ),
    )
    scenario = parse_scenario(text, source="noisy.toml")
    assert scenario.description == noise and scenario.planner["method"] == noise
    assert scenario.planner["notes"].startswith(noise)


def test_the_text_and_the_file_are_at_most_1_mb(tmp_path: Path) -> None:
    padded = VALID + "#" * (reader.MAX_SCENARIO_BYTES - len(VALID.encode()) - 1) + "\n"
    assert len(padded.encode()) == reader.MAX_SCENARIO_BYTES
    assert parse_scenario(padded).name == "test_case"
    with pytest.raises(
        ScenarioError, match=r"more than 1000000 bytes \(expected at most 1000000 bytes \(1 MB\)"
    ):
        parse_scenario(padded + "\n")
    with pytest.raises(ScenarioError, match="more than 1000000 bytes"):
        parse_scenario(VALID.replace("A test scenario", "é" * 500_000))  # 1 MB of UTF-8 in fewer characters
    path = tmp_path / "big.toml"
    path.write_text(padded + "#" * 10_000_000, encoding="utf-8")
    with pytest.raises(ScenarioError, match=rf"^{path}: the file is larger than 1000000 bytes"):
        load_scenario(path)


def test_a_device_is_read_no_further_than_the_limit() -> None:
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    with pytest.raises(ScenarioError, match="larger than 1000000 bytes"):
        load_scenario("/dev/zero")


def test_a_lone_surrogate_is_an_error_not_a_crash() -> None:
    with pytest.raises(ScenarioError, match=r"character \d+ is not text"):
        parse_scenario(VALID.replace("A test scenario", "\ud800"), source="api")


def test_parser_errors_are_chained(monkeypatch: pytest.MonkeyPatch) -> None:
    long = edit(("ground_height = -0.6", "ground_height = " + "9" * 5000))
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(long)
    assert isinstance(caught.value.__cause__, ValueError)
    # Without the nesting check, the parser's RecursionError is still caught and named.
    monkeypatch.setattr(_toml, "nesting_violation", lambda skeleton: None)
    deep = edit(('robot = "anymal_c"', 'robot = "anymal_c"\ndeep = ' + "[" * 5000 + "]" * 5000))
    with pytest.raises(ScenarioError, match="invalid TOML: nested too deeply to parse") as caught:
        parse_scenario(deep, source="deep.toml")
    assert isinstance(caught.value.__cause__, RecursionError)


def test_the_lexical_checks_are_fast_on_a_hostile_megabyte() -> None:
    for hostile in (
        "a" * 999_000,
        "a." * 499_000,
        "1" * 999_000,
        "[" * 999_000,
        '"' * 999_000,
        "'''" * 333_000,
    ):
        began = time.perf_counter()
        with pytest.raises(ScenarioError):
            parse_scenario(hostile)
        assert time.perf_counter() - began < 5.0, hostile[:10]


YAWS = [0.0, 0.5, -3.0, math.pi, -math.pi, 1.5 * math.pi, -1.5 * math.pi, 7.0, 1e12, -1e12, 1e300, 2**53]


@pytest.mark.parametrize("yaw", YAWS)
def test_a_yaw_of_any_finite_size_is_normalised_to_the_same_heading(yaw: float) -> None:
    text = edit(
        ("base = [2.0, 0.0, 0.5, 0.0]", f"base = [2.0, 0.0, 0.5, {yaw!r}]"),
        ("base = [0, 0, 0.5, 0]", f"base = [0, 0, 0.5, {yaw!r}]"),
        ("yaw = 0.1", f"yaw = {yaw!r}"),
    )
    scenario = parse_scenario(text)
    for got in (scenario.goal.base.yaw, scenario.start.yaw, scenario.terrain.boxes[1].yaw):
        assert -math.pi < got <= math.pi
        assert math.cos(got) == pytest.approx(math.cos(yaw), abs=1e-9)
        assert math.sin(got) == pytest.approx(math.sin(yaw), abs=1e-9)
        if -math.pi < yaw <= math.pi:
            assert got == yaw  # kept bit for bit
    assert parse_scenario(scenario_to_toml(scenario)) == scenario


def test_a_non_finite_yaw_is_still_refused() -> None:
    with pytest.raises(ScenarioError, match=r"goal\.base\[3\]: got inf"):
        parse_scenario(edit(("base = [2.0, 0.0, 0.5, 0.0]", "base = [2.0, 0.0, 0.5, inf]")))


def test_value_classes_enforce_the_limits_too() -> None:
    with pytest.raises(FieldError, match=r"x: got 2000.0 \(expected a finite number in \[-1000, 1000\] m\)"):
        BasePose(2000.0, 0.0, 0.5, 0.0)
    assert BasePose(0.0, 0.0, 0.5, 3 * math.pi).yaw == pytest.approx(math.pi, abs=1e-15)
    with pytest.raises(FieldError, match=r"size\[0\]"):
        Box((0.0, 0.0, 0.0), (101.0, 1.0, 1.0))
    with pytest.raises(FieldError, match="at most 2000 boxes"):
        Terrain(0.0, True, (Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)),) * 2001)
    with pytest.raises(FieldError, match=r"seed: got integer 9223372036854775808"):
        SensorNoise(seed=2**63)
    with pytest.raises(FieldError, match=r"delay: got 0.6 \(expected a finite number in \[0, 0.5\] s\)"):
        Latency(0.6)
    with pytest.raises(FieldError, match="got an integer of 400 digits"):
        Friction(10**399)
    with pytest.raises(FieldError, match=r"seed: got an integer of \d+ digits"):
        PlannerSettingsMapping({"seed": 10**30})


def test_lexical_helpers() -> None:
    skeleton = limits.toml_skeleton('a = "x#[" # [[\nb = """\n[\n"""\nc = \'[\'\n')
    assert skeleton.count("\n") == 5 and "[" not in skeleton and "#" not in skeleton
    assert limits.nesting_violation("x\ny\n" + "[" * 65) == 3
    assert limits.nesting_violation("[" * 64 + "]" * 64) is None
    assert limits.long_integer("x = 1.5e" + "9" * 50 + "\ny = 0." + "1" * 50, 10) is None
    assert limits.long_integer("x = 1\ny = -" + "1_2" * 20, 30) == (2, 40)
    assert limits.describe_integer(7) == "integer 7"
    assert limits.describe_integer(-(10**399)) == "an integer of 400 digits"
    assert limits.short_repr("x" * 100) == "'" + "x" * 36 + "..."
    assert limits.json_skeleton('{"a[": "]]"}') == "{\x00: \x00}"


# The disturbance suites (scenarios.profiles) are read within the same limits.
SUITE = 'format = "cairn.disturbances/1"\n[[profiles]]\nname = "a"\n[[profiles.disturbances]]\n'

SUITE_LIMITS = [
    (
        "plain_value_out_of_range",
        SUITE + 'kind = "friction"\nvalue = 20\n',
        "profiles[0].disturbances[0].value",
    ),
    (
        "vector_element_out_of_range",
        SUITE + 'kind = "push"\nat = 1\nduration = 0.1\nforce = [0, { choice = [1, 1e6] }, 0]\n',
        "profiles[0].disturbances[0].force[1].choice[1]",
    ),
    ("box_index_out_of_range", SUITE + 'kind = "box_offset"\nbox = 5000\noffset = [0, 0, 0]\n', None),
    ("long_choice", SUITE + 'kind = "friction"\nvalue = { choice = [' + "0.5, " * 101 + "] }\n", None),
    ("integer_5000_digits", SUITE + 'kind = "friction"\nvalue = ' + "9" * 5000 + "\n", None),
    ("nested_5000_deep", SUITE + 'kind = "friction"\nvalue = ' + "[" * 5000 + "]" * 5000 + "\n", None),
    (
        "too_many_disturbances",
        SUITE + 'kind = "friction"\nvalue = 0.5\n[[profiles.disturbances]]\n' * 101,
        None,
    ),
    (
        "too_many_profiles",
        'format = "cairn.disturbances/1"\n' + "".join(f'[[profiles]]\nname = "p{i}"\n' for i in range(1001)),
        "profiles",
    ),
]


@pytest.mark.parametrize(("text", "key"), [c[1:] for c in SUITE_LIMITS], ids=[c[0] for c in SUITE_LIMITS])
def test_a_suite_beyond_a_limit_is_rejected_naming_it(text: str, key: str | None) -> None:
    with pytest.raises(ScenarioError) as caught:
        parse_suite(text, source="suite.toml")
    message = str(caught.value)
    assert message.startswith("suite.toml: ") and "expected" in message and len(message) < 400
    if key is not None:
        assert caught.value.key == key, message


def test_the_packaged_suite_is_within_the_limits() -> None:
    assert len(load_suite().profiles) >= 15
