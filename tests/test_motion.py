"""The Motion value class and the strict cairn.motion/1 reader and writer."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

import library.motion as motion_module
from library.errors import MotionFormatError, MotionMismatchError
from library.motion import (
    FORMAT,
    MAX_MOTION_SAMPLES,
    MAX_MOTION_VALUE,
    MAX_SAMPLE_GAP_S,
    Motion,
    load_motion,
    motion_content_sha256,
    motion_from_dict,
    motion_from_json,
    motion_to_dict,
    motion_to_json,
    save_motion,
)
from robots.model import load_robot
from robots.rotations import quaternion_xyzw_to_rpy, yaw_quaternion_xyzw

JOINTS = tuple(f"{leg}_{j}" for leg in ("LF", "LH", "RF", "RH") for j in ("HAA", "HFE", "KFE"))
FEET = ("LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT")


def _motion(n: int = 6, *, optional: bool = False, seed: int = 0, joint_names=JOINTS, feet=FEET) -> Motion:
    rng = np.random.default_rng(seed)
    yaw = np.linspace(0.0, 0.3, n)
    contact = np.ones((n, 4), dtype=bool)
    contact[2:4, 1] = False
    arrays = {}
    if optional:
        arrays = {
            "base_linear_velocity": rng.normal(size=(n, 3)),
            "base_angular_velocity": rng.normal(size=(n, 3)),
            "joint_velocities": rng.normal(size=(n, 12)),
            "contact_forces": rng.normal(size=(n, 4, 3)) * 100.0,
        }
    return Motion(
        name="test_motion",
        robot="anymal_c",
        scenario="flat",
        joint_names=joint_names,
        feet=feet,
        t=np.arange(n) * 0.02,
        base_position=rng.normal(size=(n, 3)),
        base_orientation=np.array([yaw_quaternion_xyzw(a) for a in yaw]),
        joint_positions=rng.normal(size=(n, 12)),
        contact=contact,
        foot_positions=rng.normal(size=(n, 4, 3)),
        provenance={"planner": "test", "seed": 3, "nested": {"a": [1, 2.5, None]}},
        **arrays,
    )


def _document(n: int = 4) -> dict:
    return motion_to_dict(_motion(n))


# --- round trip -------------------------------------------------------------------------------------------


def test_json_round_trip_is_exact_with_optional_arrays_and_extra_fields():
    motion = _motion(8, optional=True)
    document = motion_to_dict(motion)
    document["t"][3] = 0.06000000000000001  # needs all 17 significant digits
    document["base_position"][2][1] = 1.0 / 3.0
    document["x_custom"] = {"note": "kept", "values": [1, 2]}
    motion = motion_from_dict(document)
    again = motion_from_json(motion_to_json(motion))
    assert again == motion
    assert again.t[3] == 0.06000000000000001
    assert again.base_position[2, 1] == 1.0 / 3.0
    assert again.extra == {"x_custom": {"note": "kept", "values": [1, 2]}}
    assert again.provenance == {"planner": "test", "seed": 3, "nested": {"a": [1, 2.5, None]}}
    assert motion_to_dict(again) == document


def test_kinematic_only_motion_leaves_optional_arrays_out():
    document = motion_to_dict(_motion())
    assert document["format"] == FORMAT
    for key in ("base_linear_velocity", "base_angular_velocity", "joint_velocities", "contact_forces"):
        assert key not in document
    motion = motion_from_dict(json.loads(motion_to_json(_motion())))
    assert motion.joint_velocities is None and motion.contact_forces is None


def test_save_and_load_round_trip_atomically(tmp_path):
    path = tmp_path / "m.json"
    path.write_text("old content")
    motion = _motion(5, optional=True)
    assert save_motion(motion, path) == path
    assert load_motion(path) == motion
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]  # the temporary file is gone


def test_save_into_a_missing_directory_fails_without_leaving_files(tmp_path):
    with pytest.raises(OSError):
        save_motion(_motion(), tmp_path / "missing" / "m.json")
    assert list(tmp_path.iterdir()) == []


def test_equality_compares_arrays():
    assert _motion(seed=1) == _motion(seed=1)
    assert _motion(seed=1) != _motion(seed=2)
    assert _motion(optional=True) != _motion(optional=False)


def test_arrays_are_read_only_copies():
    positions = np.zeros((3, 3))
    motion = Motion(**{**_fields(_motion(3)), "base_position": positions})
    positions[0, 0] = 5.0
    assert motion.base_position[0, 0] == 0.0
    with pytest.raises(ValueError):
        motion.t[0] = 1.0


def _fields(motion: Motion) -> dict:
    return {name: getattr(motion, name) for name in motion.__dataclass_fields__}


# --- strict reader --------------------------------------------------------------------------------------


def _set(path, value):
    def mutate(doc):
        target = doc
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return mutate


def _delete(key):
    def mutate(doc):
        del doc[key]

    return mutate


MALFORMED = [
    ("no format", _delete("format"), "format"),
    ("unknown major version", _set(["format"], "cairn.motion/2"), "format"),
    ("other format family", _set(["format"], "cairn.scenario/1"), "format"),
    ("format not a string", _set(["format"], 1), "format"),
    ("missing t", _delete("t"), "t"),
    ("missing foot_positions", _delete("foot_positions"), "foot_positions"),
    ("missing contact", _delete("contact"), "contact"),
    ("name not a string", _set(["name"], 3), "name"),
    ("bad name", _set(["name"], "bad name!"), "name"),
    ("empty scenario", _set(["scenario"], ""), "scenario"),
    ("joint_names not a list", _set(["joint_names"], "LF_HAA"), "joint_names"),
    ("joint_names duplicated", _set(["joint_names", 1], "LF_HAA"), "joint_names"),
    ("feet holds a number", _set(["feet", 0], 7), "feet"),
    ("t not starting at 0", _set(["t", 0], 0.01), "t[0]"),
    ("t not increasing", _set(["t", 2], 0.02), "t[2]"),
    ("t gap too long", _set(["t", 3], 0.04 + MAX_SAMPLE_GAP_S + 1e-6), "t[3]"),
    ("t holds a string", _set(["t", 1], "0.02"), "t[1]"),
    ("t holds a boolean", _set(["t", 1], True), "t[1]"),
    ("t not an array", _set(["t"], 0.0), "t"),
    ("one sample only", _set(["t"], [0.0]), "t"),
    ("base_position row too short", _set(["base_position", 1], [0.0, 0.0]), "base_position[1]"),
    ("base_position holds null", _set(["base_position", 1, 2], None), "base_position[1][2]"),
    ("base_position too few samples", lambda d: d["base_position"].pop(), "base_position"),
    (
        "base_orientation not unit",
        _set(["base_orientation", 2], [0.0, 0.0, 0.0, 1.001]),
        "base_orientation[2]",
    ),
    ("joint_positions row of 11", lambda d: d["joint_positions"][0].pop(), "joint_positions[0]"),
    ("contact holds an integer", _set(["contact", 0, 1], 1), "contact[0][1]"),
    ("foot_positions row shape", _set(["foot_positions", 0, 2], [0.0, 0.0]), "foot_positions[0][2]"),
    ("contact_forces wrong shape", _set(["contact_forces"], [[[0.0] * 3] * 3] * 4), "contact_forces[0]"),
    ("joint_velocities too few", _set(["joint_velocities"], [[0.0] * 12] * 3), "joint_velocities"),
    ("provenance a list", _set(["provenance"], [1, 2]), "provenance"),
]


@pytest.mark.parametrize(("mutate", "field"), [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_documents_name_the_field(mutate, field):
    document = _document(4)
    mutate(document)
    with pytest.raises(MotionFormatError) as error:
        motion_from_dict(copy.deepcopy(document), source="doc.json")
    assert error.value.field == field
    assert error.value.source == "doc.json"
    assert str(error.value).startswith(f"doc.json: {field}: ")
    assert "expected" in str(error.value) or "missing" in str(error.value)


def test_unknown_major_version_is_named():
    document = _document()
    document["format"] = "cairn.motion/7"
    with pytest.raises(MotionFormatError, match=r"unsupported major version 7"):
        motion_from_dict(document)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[1, 2]", "expected a JSON object"),
        ("{not json", "not valid JSON"),
        ('{"t": NaN}', "not valid JSON"),
        ("", "not valid JSON"),
    ],
)
def test_non_documents_are_rejected(text, message):
    with pytest.raises(MotionFormatError, match=message) as error:
        motion_from_json(text, source="x.json")
    assert error.value.source == "x.json"


def test_overflowing_number_is_not_finite():
    text = motion_to_json(_motion(3)).replace("0.02,", "1e400,", 1)
    with pytest.raises(MotionFormatError, match="finite") as error:
        motion_from_json(text)
    assert error.value.field == "t[1]"


def test_gap_of_exactly_the_limit_is_accepted_and_above_rejected():
    n = 5
    document = _document(n)
    document["t"] = [i * MAX_SAMPLE_GAP_S for i in range(n)]
    assert motion_from_dict(document).duration == pytest.approx(0.2)
    document["t"][4] = document["t"][3] + 0.051
    with pytest.raises(MotionFormatError, match="gap") as error:
        motion_from_dict(document)
    assert error.value.field == "t[4]"


def test_load_motion_reports_missing_and_undecodable_files(tmp_path):
    with pytest.raises(MotionFormatError, match="no such file") as error:
        load_motion(tmp_path / "absent.json")
    assert error.value.source.endswith("absent.json")
    bad = tmp_path / "bad.json"
    bad.write_bytes(b'{"format": "\xff"}')
    with pytest.raises(MotionFormatError, match="UTF-8"):
        load_motion(bad)
    with pytest.raises(MotionFormatError, match="directory"):
        load_motion(tmp_path)


def test_constructor_checks_shapes_and_values():
    fields = _fields(_motion(4))
    cases = {
        "joint_positions": np.zeros((4, 11)),
        "contact": np.ones((4, 4)),  # not booleans
        "foot_positions": np.zeros((4, 3, 3)),
        "base_position": np.full((4, 3), np.inf),
        "t": np.array([0.0, 0.02, 0.02, 0.04]),
        "extra": {"t": 1},
    }
    for name, value in cases.items():
        with pytest.raises(MotionFormatError) as error:
            Motion(**{**fields, name: value})
        assert error.value.field is not None and error.value.field.startswith(name), name


# --- interpolation and configurations -------------------------------------------------------------------


def test_sample_interpolates_between_samples():
    motion = _motion(6)
    mid = motion.sample(0.03)  # halfway between samples 1 and 2
    np.testing.assert_allclose(mid.base_position, 0.5 * (motion.base_position[1] + motion.base_position[2]))
    np.testing.assert_allclose(
        mid.joint_positions, 0.5 * (motion.joint_positions[1] + motion.joint_positions[2])
    )
    np.testing.assert_allclose(
        mid.foot_positions, 0.5 * (motion.foot_positions[1] + motion.foot_positions[2])
    )
    yaw = [quaternion_xyzw_to_rpy(motion.base_orientation[i])[2] for i in (1, 2)]
    assert quaternion_xyzw_to_rpy(mid.base_orientation)[2] == pytest.approx(0.5 * sum(yaw), abs=1e-12)
    assert np.linalg.norm(mid.base_orientation) == pytest.approx(1.0)
    quarter = motion.sample(0.025)
    np.testing.assert_allclose(
        quarter.base_position, 0.75 * motion.base_position[1] + 0.25 * motion.base_position[2]
    )


def test_sample_holds_contact_of_the_earlier_sample_and_clamps_time():
    motion = _motion(6)  # foot 1 out of contact at samples 2 and 3
    assert motion.sample(0.039).contact.tolist() == [True, True, True, True]
    assert motion.sample(0.04).contact.tolist() == [True, False, True, True]
    assert motion.sample(0.079).contact.tolist() == [True, False, True, True]
    assert motion.sample(0.08).contact.tolist() == [True, True, True, True]
    end = motion.sample(5.0)
    assert end.time_s == motion.duration
    np.testing.assert_array_equal(end.base_position, motion.base_position[-1])
    np.testing.assert_array_equal(end.contact, motion.contact[-1])
    start = motion.sample(-1.0)
    assert start.time_s == 0.0
    np.testing.assert_array_equal(start.joint_positions, motion.joint_positions[0])
    exact = motion.sample(motion.t[3])
    np.testing.assert_allclose(exact.foot_positions, motion.foot_positions[3])


def test_slerp_takes_the_shorter_arc():
    fields = _fields(_motion(2))
    quaternions = np.array([yaw_quaternion_xyzw(0.1), -yaw_quaternion_xyzw(0.3)])  # same rotation as +q
    motion = Motion(**{**fields, "base_orientation": quaternions})
    assert quaternion_xyzw_to_rpy(motion.sample(0.01).base_orientation)[2] == pytest.approx(0.2)


def test_configuration_maps_joint_names_to_the_model_order():
    robot = load_robot("anymal_c")
    permuted = tuple(reversed(JOINTS))
    motion = _motion(3, joint_names=permuted)
    q = motion.configuration(1, robot)
    assert q.shape == (19,)
    np.testing.assert_array_equal(q[:3], motion.base_position[1])
    np.testing.assert_array_equal(q[3:7], motion.base_orientation[1])
    for k, name in enumerate(robot.joint_names):
        assert q[7 + k] == motion.joint_positions[1, permuted.index(name)]
    np.testing.assert_array_equal(motion.configurations(robot)[1], q)
    assert motion.n_samples == 3 and math.isclose(motion.duration, 0.04)


def test_configuration_rejects_other_joint_names():
    names = ("XX_HAA", *JOINTS[1:])
    with pytest.raises(MotionMismatchError, match="XX_HAA"):
        _motion(3, joint_names=names).configuration(0, load_robot("anymal_c"))


def test_provenance_must_be_json_compatible_to_be_written(tmp_path):
    motion = Motion(**{**_fields(_motion(3)), "provenance": {"when": object()}})
    with pytest.raises(ValueError, match="JSON"):
        save_motion(motion, tmp_path / "m.json")
    assert list(tmp_path.iterdir()) == []


# --- limits: hostile and careless documents ---------------------------------------------------------------


def _text_with(key: str, literal: str) -> str:
    """A valid motion's JSON with ``"<key>": <literal>`` added as an extra top-level field."""
    return motion_to_json(_motion(4))[:-2] + f',\n  "{key}": {literal}\n}}\n'


@pytest.mark.parametrize(
    "literal",
    ["[" * 5000 + "]" * 5000, '{"a": ' * 5000 + "1" + "}" * 5000, "[" * 64 + "]" * 64],
    ids=["arrays_5000", "objects_5000", "arrays_65_with_the_document"],
)
def test_nesting_beyond_64_is_refused_before_parsing(literal):
    text = _text_with("x_deep", literal)
    with pytest.raises(
        MotionFormatError, match=r"^m\.json: line \d+: arrays or objects nested more than 64 deep"
    ):
        motion_from_json(text, source="m.json")


def test_nesting_of_64_and_brackets_in_strings_are_accepted():
    motion = motion_from_json(_text_with("x_deep", "[" * 63 + "]" * 63))  # 64 with the document's object
    assert isinstance(motion.extra["x_deep"], list)
    motion = motion_from_json(_text_with("x_note", json.dumps("[{" * 1000 + '\\"' + "9" * 5000)))
    assert motion.extra["x_note"].startswith("[{[{")


def test_the_json_parser_recursion_is_caught_too(monkeypatch):
    monkeypatch.setattr(motion_module, "nesting_violation", lambda skeleton: None)
    with pytest.raises(MotionFormatError, match="nested too deeply to parse") as error:
        motion_from_json(_text_with("deep", "[" * 100_000 + "]" * 100_000), source="m.json")
    assert isinstance(error.value.__cause__, RecursionError)


def test_an_integer_of_5000_digits_names_its_line():
    text = motion_to_json(_motion(4)).replace("0.02,", "9" * 5000 + ",", 1)
    line = text[: text.index("9" * 5000)].count("\n") + 1
    with pytest.raises(
        MotionFormatError, match=rf"^m\.json: line {line}: an integer of 5000 digits"
    ) as error:
        motion_from_json(text, source="m.json")
    assert "set_int_max_str_digits" not in str(error.value)
    assert isinstance(error.value.__cause__, ValueError)


@pytest.mark.parametrize(
    ("path", "field"), [(("t", 1), "t[1]"), (("base_position", 0, 0), "base_position[0][0]")]
)
def test_an_integer_of_400_digits_in_an_array_is_named(path, field):
    document = _document(4)
    target = document
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = 10**399
    with pytest.raises(MotionFormatError) as error:
        motion_from_json(json.dumps(document), source="m.json")
    assert error.value.field == field
    assert "got an integer of 400 digits, expected a finite number" in str(error.value)
    assert len(str(error.value)) < 200


def test_numbers_beyond_1e6_are_refused_naming_the_element():
    document = _document(4)
    document["foot_positions"][2][1][0] = 1e300
    with pytest.raises(
        MotionFormatError, match=r"foot_positions\[2\]\[1\]\[0\]: got 1e\+300, expected numbers"
    ) as error:
        motion_from_dict(document, source="m.json")
    assert f"+-{MAX_MOTION_VALUE:g}" in str(error.value)
    document["foot_positions"][2][1][0] = MAX_MOTION_VALUE
    assert motion_from_dict(document).foot_positions[2, 1, 0] == MAX_MOTION_VALUE


def test_at_most_200000_samples(monkeypatch):
    document = _document(4)
    document["t"] = [0.0] * (MAX_MOTION_SAMPLES + 1)
    with pytest.raises(MotionFormatError, match=r"t: has 200001 samples, expected at most 200000"):
        motion_from_dict(document, source="m.json")
    fields = _fields(_motion(4))
    monkeypatch.setattr(motion_module, "MAX_MOTION_SAMPLES", 3)
    with pytest.raises(MotionFormatError, match=r"t: has 4 samples, expected at most 3"):
        Motion(**fields)


def test_the_text_and_the_file_are_bounded(monkeypatch, tmp_path):
    text = motion_to_json(_motion(4))
    monkeypatch.setattr(motion_module, "MAX_MOTION_BYTES", len(text) - 1)
    with pytest.raises(MotionFormatError, match=rf"is more than {len(text) - 1} characters"):
        motion_from_json(text, source="m.json")
    path = tmp_path / "m.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(MotionFormatError, match=rf"the file is larger than {len(text) - 1} bytes"):
        load_motion(path)
    if Path("/dev/zero").exists():
        with pytest.raises(MotionFormatError, match="the file is larger than"):
            load_motion("/dev/zero")
    monkeypatch.setattr(motion_module, "MAX_MOTION_BYTES", len(text))
    assert load_motion(path) == motion_from_json(text)


def test_free_form_provenance_is_bounded_in_depth_not_in_content():
    fields = _fields(_motion(4))
    deep: list = []
    inner = deep
    for _ in range(70):
        inner.append([])
        inner = inner[0]
    with pytest.raises(MotionFormatError, match="provenance: is nested more than 64 deep"):
        Motion(**{**fields, "provenance": {"x": deep}})
    big = {"n": 10**399, "s": "[" * 1000}
    motion = Motion(**{**fields, "provenance": big})
    assert motion_from_json(motion_to_json(motion)).provenance == big


def test_huge_values_are_described_not_printed():
    document = _document(4)
    document["name"] = 16**5000
    with pytest.raises(MotionFormatError, match="got an integer of more than 3999 digits, expected a string"):
        motion_from_dict(document)


# --- the content digest (what a validation report is bound to) ------------------------------------------


def test_the_content_digest_ignores_name_provenance_and_extra_and_survives_json():
    motion = _motion(8, optional=True)
    digest = motion_content_sha256(motion)
    assert len(digest) == 64 and int(digest, 16) >= 0
    assert motion_content_sha256(motion_from_json(motion_to_json(motion))) == digest
    renamed = Motion(**{**_fields(motion), "name": "other", "provenance": {"k": 1}, "extra": {"x_note": 2}})
    assert motion_content_sha256(renamed) == digest


@pytest.mark.parametrize(
    "change",
    [
        lambda f: {"scenario": "elsewhere"},
        lambda f: {"robot": "other_robot"},
        lambda f: {"base_position": f["base_position"] + np.array([0.0, 0.0, 1e-12])},
        lambda f: {"contact": ~f["contact"]},
        lambda f: {"joint_velocities": None},
        lambda f: {"t": f["t"] * 0.5},
        lambda f: {"feet": tuple(reversed(f["feet"]))},
    ],
    ids=["scenario", "robot", "position", "contact", "optional-array", "times", "feet"],
)
def test_the_content_digest_changes_with_what_the_motion_does(change):
    motion = _motion(8, optional=True)
    fields = _fields(motion)
    assert motion_content_sha256(Motion(**{**fields, **change(fields)})) != motion_content_sha256(motion)


def test_foot_order_maps_the_robots_feet_and_rejects_others():
    robot = load_robot("anymal_c")
    reversed_feet = tuple(reversed(robot.foot_names))
    motion = _motion(3, feet=reversed_feet)
    np.testing.assert_array_equal(motion.foot_order(robot), [3, 2, 1, 0])
    with pytest.raises(MotionMismatchError, match=r"feet .*LF_FOOT.* are not those of robot 'go2'"):
        _motion(3).foot_order(load_robot("go2"))


@pytest.mark.parametrize(
    ("key", "literal"),
    [("x_note", '"mine"'), ("composition", '{"name": "dance"}')],
)
def test_extension_keys_are_kept(key, literal):
    assert key in motion_from_json(_text_with(key, literal)).extra


@pytest.mark.parametrize("key", ["contacts", "joint_position", "x_", "X_note", "frames"])
def test_an_unknown_top_level_key_is_refused_naming_it(key):
    expected = rf"m\.json: unknown top-level key '{key}': expected the format"
    with pytest.raises(MotionFormatError, match=expected):
        motion_from_json(_text_with(key, "1"), source="m.json")
    with pytest.raises(MotionFormatError, match=rf"extra.*{key}.*are not extension keys"):
        Motion(**{**_fields(_motion(4)), "extra": {key: 1}})


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda text: text[:-2] + ',\n  "name": "again"\n}\n', "name"),  # top level
        (lambda text: text.replace('"seed": 3', '"seed": 3, "seed": 4'), "seed"),  # inside provenance
    ],
    ids=["top_level", "nested"],
)
def test_a_key_given_twice_is_refused_naming_it(edit, key):
    text = edit(motion_to_json(_motion(4)))
    with pytest.raises(MotionFormatError, match=rf"m\.json: the key '{key}' appears twice in one object"):
        motion_from_json(text, source="m.json")
