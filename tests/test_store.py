"""The motion library store: versions, validation, round trips, errors, concurrency and crash safety.

Real SQLite files in ``tmp_path``; the motions are one real plan of the packaged ``flat`` scenario, and real
plans of the ``crouch`` primitive for ANYmal C and for Go2 (one name, two robots).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import multiprocessing
import os
import sqlite3
import threading
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest

from cairn.errors import InputError
from library import Library, Motion
from library.errors import (
    AmbiguousMotionError,
    LibraryNotFoundError,
    LibraryPathError,
    MotionFormatError,
    MotionMismatchError,
    MotionNotFoundError,
    MotionRejectedError,
    MotionUncheckedError,
    ReadOnlyLibraryError,
    ReferenceFormatError,
    ReportMismatchError,
    StoreError,
)
from library.motion import load_motion, motion_from_dict, motion_to_dict, motion_to_json
from library.store import (
    APPLICATION_ID,
    SCHEMA_VERSION,
    Entry,
    EntrySummary,
    default_library_path,
    parse_reference,
    resolve_library_path,
)
from library.validator import ValidatorSettings, validate_motion
from scenarios.reader import load_scenario, packaged_scenario_path, resolve_scenario

from .service_helpers import crouch_plan, crouch_scenario

# -- fixtures and helpers ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def flat():
    return resolve_scenario("flat")


@pytest.fixture(scope="module")
def planned(flat):
    from planner.pipeline import effective_settings, plan

    return plan(flat, effective_settings(flat))


@pytest.fixture(scope="module")
def motion(planned) -> Motion:
    return planned.motion


@pytest.fixture
def library(tmp_path):
    with Library(tmp_path / "library.sqlite3") as opened:
        yield opened


def truncated(motion: Motion) -> Motion:
    """The first third of a motion: it stops short of the goal."""
    document = motion_to_dict(motion)
    n = motion.n_samples // 3
    for key, value in document.items():
        if isinstance(value, list) and len(value) == motion.n_samples and key not in ("joint_names", "feet"):
            document[key] = value[:n]
    return motion_from_dict(document)


def shifted_foot(motion: Motion) -> Motion:
    """The motion with the first foot's declared position moved 5 cm at one sample (a stance foot slips)."""
    feet = motion.foot_positions.copy()
    feet[motion.n_samples // 2, 0, 0] += 0.05
    return dataclasses.replace(motion, foot_positions=feet)


def tagged(motion: Motion, **tags) -> Motion:
    """The motion with extra provenance entries (a distinct content hash)."""
    return dataclasses.replace(motion, provenance={**motion.provenance, **tags})


def sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# -- versions and round trips ------------------------------------------------------------------------------


def test_storing_a_name_again_adds_a_version_and_the_bare_name_is_the_latest(library, motion, flat):
    first = library.store(motion, flat)
    second = library.store(tagged(motion, attempt=2), flat)
    assert (first.reference, second.reference) == ("flat@1", "flat@2")
    assert library.get("flat").reference == "flat@2"
    assert library.get("flat@1").motion_sha256 == first.motion_sha256
    assert library.get("flat").provenance["attempt"] == 2
    assert [s.reference for s in library.list()] == ["flat@1", "flat@2"]


def test_the_stored_motion_equals_the_original_exactly(tmp_path, motion, flat):
    path = tmp_path / "library.sqlite3"
    with Library(path) as library:
        entry = library.store(motion, flat)
    with Library(path) as reopened:
        again = reopened.get("flat@1")
        assert again == entry
        assert again.motion_json == motion_to_json(motion)
        assert again.motion() == motion
        assert reopened.motion("flat") == motion
        assert again.motion_sha256 == sha256(again.motion_json)


def test_an_entry_keeps_what_the_issue_asks_for(library, motion, flat):
    before = datetime.now(UTC)
    entry = library.store(motion, flat, plan_key="k1")
    assert entry.name == "flat" and entry.version == 1
    assert entry.scenario == "flat" and entry.robot == "anymal_c"
    assert entry.scenario_sha256 == flat.content_sha256
    assert entry.scenario_text == packaged_scenario_path("flat").read_text(encoding="utf-8")
    assert entry.duration_s == pytest.approx(motion.duration) and entry.n_samples == motion.n_samples
    assert entry.provenance == motion.provenance
    assert entry.plan_key == "k1"
    validation = entry.validation
    assert validation["validated"] is True and validation["valid"] is True
    assert {check["name"] for check in validation["checks"]} >= {"com_margin", "goal", "start"}
    created = datetime.fromisoformat(entry.created)
    assert created.utcoffset() == timedelta(0) and entry.created.endswith("Z")
    assert before - timedelta(seconds=1) <= created <= datetime.now(UTC) + timedelta(seconds=1)
    assert library.get("flat") == entry


def test_the_summary_dict_is_json_and_has_the_list_fields(library, motion, flat):
    entry = library.store(motion, flat)
    (summary,) = library.list()
    assert summary == entry.summary()
    data = json.loads(json.dumps(summary.to_dict()))
    assert data == entry.to_summary_dict()
    assert {"name", "version", "scenario", "duration_s", "created"} <= set(data)
    assert data["name"] == "flat" and data["version"] == 1 and data["reference"] == "flat@1"
    metadata = json.loads(json.dumps(entry.to_metadata_dict()))
    assert metadata["validation"]["valid"] is True and metadata["has_scenario_text"] is True
    assert "motion_json" not in metadata


def test_store_accepts_a_dict_or_json_text(library, motion, flat):
    from_dict = library.store(motion_to_dict(motion), flat)
    from_text = library.store(motion_to_json(motion), flat)
    assert from_dict.motion_sha256 == from_text.motion_sha256 == sha256(motion_to_json(motion))
    assert library.motion("flat@2") == motion


def test_a_given_name_renames_the_stored_motion(library, motion, flat):
    entry = library.store(motion, flat, name="walk.v2")
    assert entry.reference == "walk.v2@1"
    assert entry.motion().name == "walk.v2"
    assert entry.motion() == dataclasses.replace(motion, name="walk.v2")
    with pytest.raises(ReferenceFormatError, match=r"bad motion name 'no/slash'.*\[A-Za-z0-9_\.-\]\+"):
        library.store(motion, flat, name="no/slash")


def test_find_by_plan_key_returns_the_latest_entry_with_that_key(library, motion, flat):
    assert library.find_by_plan_key("abc") is None
    library.store(motion, flat, plan_key="abc")
    library.store(tagged(motion, n=2), flat, plan_key="other")
    latest = library.store(tagged(motion, n=3), flat, name="again", plan_key="abc")
    assert library.find_by_plan_key("abc") == latest
    library.remove("again")
    assert library.find_by_plan_key("abc").reference == "flat@1"


# -- validation before storing -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("spoil", "failed_check"), [(truncated, "goal"), (shifted_foot, "foot_positions")], ids=["goal", "foot"]
)
def test_an_invalid_motion_is_refused_with_the_reasons_and_nothing_is_written(
    library, motion, flat, spoil, failed_check
):
    library.store(motion, flat, name="kept")
    bad = spoil(motion)
    for scenario in (flat, None):  # given, or found from the provenance's scenario hash
        with pytest.raises(MotionRejectedError) as raised:
            library.store(bad, scenario)
        assert failed_check in raised.value.report.failed
        assert raised.value.exit_code == 2 and isinstance(raised.value, InputError)
        message = str(raised.value)
        assert "refused" in message and "not statically stable" in message
        assert f"FAIL {failed_check}" in message
    assert [s.reference for s in library.list()] == ["kept@1"]
    assert library.names() == ["kept"]
    assert library.store(motion, flat).reference == "flat@1"  # the refused writes used no version number


def test_without_a_known_scenario_the_motion_is_refused_unless_unchecked(library, motion):
    elsewhere = dataclasses.replace(motion, scenario="my_own_terrain")
    with pytest.raises(
        MotionUncheckedError, match=r"motion 'flat' cannot be validated: .*'my_own_terrain' is not a packaged"
    ) as raised:
        library.store(elsewhere)
    assert raised.value.exit_code == 2 and "my_own_terrain" in raised.value.reason
    assert library.list() == [] and library.names() == []
    entry = library.store(elsewhere, unchecked=True)
    assert entry.checked is False and entry.validated is False
    assert entry.summary().checked is False and entry.summary().validated is False
    assert entry.to_summary_dict()["checked"] is False
    assert entry.validation["valid"] is None
    assert "'my_own_terrain' is not a packaged scenario" in entry.validation["reason"]
    assert entry.scenario_sha256 is None and entry.scenario_text is None
    assert library.get("flat") == entry and library.list() == [entry.summary()]


def test_an_invalid_motion_stored_unchecked_keeps_the_report_and_is_flagged(library, motion, flat):
    entry = library.store(truncated(motion), flat, unchecked=True)
    assert entry.reference == "flat@1" and entry.checked is False
    assert entry.validated is True and entry.validation["valid"] is False
    assert "goal" in [check["name"] for check in entry.validation["checks"] if not check["passed"]]
    (summary,) = library.list()
    assert summary.checked is False and summary.to_dict()["checked"] is False
    assert library.get("flat").checked is False
    assert library.store(motion, flat, unchecked=True).checked is True  # a valid motion is checked anyway


def test_a_motion_whose_provenance_names_other_content_is_checked_on_the_packaged_scenario(
    library, motion, flat
):
    forged = tagged(motion, scenario_sha256="0" * 64)
    entry = library.store(forged)
    assert entry.checked is True and entry.validated is True
    assert entry.scenario_sha256 == flat.content_sha256
    assert "checked on the packaged scenario 'flat' as it is now" in entry.validation["note"]
    bare = dataclasses.replace(truncated(motion), provenance={})
    with pytest.raises(MotionRejectedError, match="provenance has no scenario_sha256") as raised:
        library.store(bare)
    assert "goal" in raised.value.report.failed


def test_a_packaged_scenario_named_by_the_motion_with_its_hash_is_known(library, motion, flat):
    entry = library.store(motion)
    assert entry.validated is True
    assert entry.scenario_sha256 == flat.content_sha256 and entry.scenario_text is not None


def test_the_scenario_may_be_given_as_text(library, motion, flat):
    text = packaged_scenario_path("flat").read_text(encoding="utf-8")
    entry = library.store(motion, scenario_text=text)
    assert entry.validated and entry.scenario_text == text and entry.scenario_sha256 == sha256(text)
    with pytest.raises(
        ValueError, match="scenario_text was given with scenario 'flat'; expected one of them"
    ):
        library.store(motion, flat, scenario_text=text)
    with pytest.raises(MotionRejectedError):
        library.store(truncated(motion), scenario_text=text)


# -- the scenario's text is the Scenario's -----------------------------------------------------------------


def test_the_text_stored_is_the_scenarios_own_even_when_its_file_changed_since(library, motion, tmp_path):
    path = tmp_path / "flat.toml"
    text = packaged_scenario_path("flat").read_text(encoding="utf-8")
    path.write_text(text, encoding="utf-8")
    scenario = load_scenario(path)
    path.write_text(text + "# edited after it was read\n", encoding="utf-8")
    entry = library.store(motion, scenario)
    assert entry.scenario_text == scenario.text == text and entry.scenario_sha256 == sha256(text)


def test_a_scenario_built_in_memory_stores_no_text_and_no_digest(library, motion, flat):
    in_memory = dataclasses.replace(flat, source="<memory>", content_sha256="", text=None)
    entry = library.store(motion, in_memory)
    assert entry.checked and entry.scenario_text is None and entry.scenario_sha256 is None


# -- a report given by the caller (the planner validated the plan) -------------------------------------------


def test_a_report_given_is_stored_instead_of_validating_again(library, planned, flat):
    # A report the validator would not make (another margin): stored as given, so the store did not validate.
    report = dataclasses.replace(planned.report, min_com_margin_m=0.123456)
    entry = library.store(planned.motion, flat, report=report)
    assert entry.checked and entry.validation == {"validated": True, **report.to_dict()}
    assert entry.validation["min_com_margin_m"] == 0.123456
    assert validate_motion(planned.motion, flat).min_com_margin_m != 0.123456


def test_a_report_survives_a_new_name_and_more_provenance(library, planned, flat):
    renamed = tagged(planned.motion, note="tagged after validation")
    entry = library.store(renamed, flat, name="walk", report=planned.report)
    assert entry.reference == "walk@1" and entry.checked
    assert entry.motion().provenance["note"] == "tagged after validation"


def test_a_report_with_the_motion_as_json_text_is_taken(library, planned, flat):
    entry = library.store(motion_to_json(planned.motion), flat, report=planned.report)
    assert entry.checked and entry.motion_json == motion_to_json(planned.motion)


@pytest.mark.parametrize(
    ("spoil", "what"),
    [
        (lambda m, r: (shifted_foot(m), r), "the motion: the report is for sha256 " + "[0-9a-f]{64}"),
        (lambda m, r: (m, dataclasses.replace(r, motion_sha256="")), "the report is for no motion digest"),
        (
            lambda m, r: (m, dataclasses.replace(r, scenario_sha256="0" * 64)),
            "the scenario: the report is for",
        ),
        (lambda m, r: (m, dataclasses.replace(r, scenario="elsewhere")), "the scenario's name"),
        (
            lambda m, r: (m, dataclasses.replace(r, settings=ValidatorSettings(com_margin_m=0.0))),
            "the thresholds: the report's are",
        ),
    ],
    ids=["other-motion", "no-digest", "other-scenario", "scenario-name", "thresholds"],
)
def test_a_stale_or_foreign_report_is_refused_naming_what_differs(library, planned, flat, spoil, what):
    motion, report = spoil(planned.motion, planned.report)
    with pytest.raises(ReportMismatchError, match=what) as raised:
        library.store(motion, flat, report=report)
    message = str(raised.value)
    assert "not stored: the validation report given is not this motion's on this scenario" in message
    assert "or no report (the store then validates)" in message and raised.value.exit_code == 1
    assert library.list() == [] and library.names() == []


def test_a_report_cannot_vouch_for_a_scenario_built_in_memory(library, planned, flat):
    in_memory = dataclasses.replace(flat, source="<memory>", content_sha256="", text=None)
    with pytest.raises(ReportMismatchError, match=r"has no content digest \(built in memory\)"):
        library.store(planned.motion, in_memory, report=planned.report)
    assert library.list() == []


def test_a_report_of_an_invalid_motion_is_a_refusal_unless_unchecked(library, planned, flat):
    bad = truncated(planned.motion)
    report = validate_motion(bad, flat)
    with pytest.raises(MotionRejectedError, match="failed: goal") as raised:
        library.store(bad, flat, report=report)
    assert raised.value.report is report and library.list() == []
    entry = library.store(bad, flat, report=report, unchecked=True)
    assert entry.checked is False and entry.validation["valid"] is False


def test_a_report_that_is_not_a_report_is_a_value_error(library, planned, flat):
    with pytest.raises(
        ValueError, match=r"report: expected a library\.validator\.ValidationReport or None, got dict"
    ):
        library.store(planned.motion, flat, report=planned.report.to_dict())
    with pytest.raises(MotionMismatchError):  # the scenario check comes first: a report does not replace it
        library.store(planned.motion, resolve_scenario("stepping_stones"), report=planned.report)


def test_a_motion_for_another_scenario_is_a_mismatch(library, motion):
    other = resolve_scenario("stepping_stones")
    with pytest.raises(MotionMismatchError, match="planned for scenario 'flat', not for the scenario given"):
        library.store(motion, other)
    assert library.list() == []


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("{not json", "not valid JSON"),
        ('{"format": "cairn.motion/2"}', "unsupported major version"),
        ({"format": "cairn.motion/1", "name": "x"}, "required key is missing"),
        (42, "got int, expected a Motion, a cairn.motion/1 dict or its JSON text"),
    ],
)
def test_a_malformed_motion_is_a_format_error_and_nothing_is_written(library, value, message):
    with pytest.raises(MotionFormatError, match=message):
        library.store(value)
    assert library.list() == []


def test_a_provenance_json_cannot_hold_is_a_format_error(library, motion, flat):
    with pytest.raises(MotionFormatError, match="provenance"):
        library.store(tagged(motion, when=object()), flat)
    with pytest.raises(ValueError, match="plan_key"):
        library.store(motion, flat, plan_key="")


# -- removing, exporting, importing ------------------------------------------------------------------------


def test_remove_the_latest_one_version_or_every_version(library, motion, flat):
    for attempt in range(4):
        library.store(tagged(motion, attempt=attempt), flat)
    library.store(motion, flat, name="other")
    assert library.remove("flat@2") == ("flat@2",)
    assert [s.reference for s in library.list()] == ["flat@1", "flat@3", "flat@4", "other@1"]
    assert library.remove("flat") == ("flat@4",)  # a bare name is the latest version
    assert library.get("flat").reference == "flat@3"
    with pytest.raises(MotionNotFoundError, match="no version 2 of motion 'flat'"):
        library.remove("flat@2")
    with pytest.raises(ReferenceFormatError, match="expected a bare NAME, not NAME@VERSION"):
        library.remove("flat@3", all_versions=True)
    assert library.remove("flat", all_versions=True) == ("flat@1", "flat@3")
    assert [s.reference for s in library.list()] == ["other@1"]
    with pytest.raises(MotionNotFoundError, match="no motion named 'flat'"):
        library.remove("flat")
    with pytest.raises(MotionNotFoundError):
        library.remove("flat", all_versions=True)
    assert library.store(motion, flat).reference == "flat@5"  # versions are never reused


def test_export_then_import_round_trips(library, motion, flat, tmp_path):
    entry = library.store(motion, flat)
    path = library.export("flat@1", tmp_path / "out.json")
    assert path.read_text(encoding="utf-8") == entry.motion_json
    assert load_motion(path) == motion
    imported = library.import_file(path, flat)
    assert imported.reference == "flat@2" and imported.motion_sha256 == entry.motion_sha256
    assert library.import_file(path, name="copy").motion() == dataclasses.replace(motion, name="copy")
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".out")) == []


def test_export_to_a_missing_folder_fails_and_leaves_nothing(library, motion, flat, tmp_path):
    library.store(motion, flat)
    with pytest.raises(OSError):
        library.export("flat", tmp_path / "missing" / "out.json")
    with pytest.raises(MotionNotFoundError):
        library.export("nothing", tmp_path / "out.json")
    assert not (tmp_path / "out.json").exists()


def test_import_is_strict(library, tmp_path, motion, flat):
    with pytest.raises(MotionFormatError, match="no such file"):
        library.import_file(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text(motion_to_json(motion).replace('"anymal_c"', "1", 1), encoding="utf-8")
    with pytest.raises(MotionFormatError, match="robot"):
        library.import_file(bad, flat)
    spoiled = tmp_path / "short.json"
    spoiled.write_text(motion_to_json(truncated(motion)), encoding="utf-8")
    with pytest.raises(MotionRejectedError, match="goal"):
        library.import_file(spoiled, flat)
    assert library.list() == []


# -- references and unknown names --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("reference", "expected"),
    [("flat", ("flat", None)), ("flat@3", ("flat", 3)), ("A.b-c_9@12", ("A.b-c_9", 12)), ("x@007", ("x", 7))],
)
def test_good_references(reference, expected):
    assert parse_reference(reference) == expected


@pytest.mark.parametrize(
    ("reference", "what"),
    [
        ("a@0", "the version 0 is out of range"),
        ("a@x", "the version 'x' is not a positive integer"),
        ("a@-1", "the version '-1' is not a positive integer"),
        ("a@ 1", "the version ' 1' is not a positive integer"),
        ("a@1@2", "the version '1@2' is not a positive integer"),
        ("a@", "the version after '@' is empty"),
        ("a@99999999999999999999", "out of range 1 to 2^63-1"),
        ("@3", "the name is empty"),
        ("a b", "the name 'a b' has characters outside"),
        ("a/b", "the name 'a/b' has characters outside"),
        ("", "it is empty"),
        (3, "got int"),
        (None, "got NoneType"),
    ],
)
def test_bad_references_name_what_was_expected(library, reference, what):
    for call in (parse_reference, library.get, library.remove):
        with pytest.raises(ReferenceFormatError) as raised:
            call(reference)
        message = str(raised.value)
        assert what in message
        expected = "NAME or NAME@VERSION, NAME matching [A-Za-z0-9_.-]+ and VERSION a positive integer"
        assert f"expected {expected}" in message
        assert raised.value.exit_code == 2


def test_an_unknown_name_lists_close_and_stored_names(library, motion, flat):
    with pytest.raises(MotionNotFoundError, match="the library is empty"):
        library.get("flat")
    library.store(motion, flat)
    library.store(motion, flat, name="stairs")
    with pytest.raises(MotionNotFoundError) as raised:
        library.get("flta")
    error = raised.value
    assert error.close_matches == ("flat",) and error.available == ("flat", "stairs")
    assert error.reference == "flta" and error.exit_code == 2
    assert "did you mean 'flat'? stored names: flat, stairs" in str(error)
    assert str(library.path) in str(error)
    with pytest.raises(
        MotionNotFoundError, match=r"no version 5 of motion 'flat'.*it has version 1$"
    ) as raised:
        library.get("flat@5")
    assert raised.value.available == ("flat@1",)


# -- where the library lives -------------------------------------------------------------------------------


def test_the_path_is_explicit_else_the_environment_else_per_user(tmp_path):
    home = Path.home()
    assert resolve_library_path("x.sqlite3", {}) == Path("x.sqlite3").absolute()
    assert resolve_library_path(None, {"CAIRN_LIBRARY": "/srv/lib.db"}) == Path("/srv/lib.db")
    assert resolve_library_path(tmp_path / "a", {"CAIRN_LIBRARY": "/srv/lib.db"}) == tmp_path / "a"
    assert resolve_library_path(None, {"XDG_DATA_HOME": "/data"}) == Path("/data/cairn/library.sqlite3")
    per_user = home / ".local/share/cairn/library.sqlite3"
    assert resolve_library_path(None, {"CAIRN_LIBRARY": "", "XDG_DATA_HOME": ""}) == per_user
    assert default_library_path({"XDG_DATA_HOME": "relative/dir"}) == per_user
    assert resolve_library_path("~/lib.sqlite3", {}) == home / "lib.sqlite3"


def test_the_environment_variable_is_honoured(tmp_path, monkeypatch, motion, flat):
    path = tmp_path / "deep" / "folder" / "from_env.sqlite3"
    monkeypatch.setenv("CAIRN_LIBRARY", str(path))
    with Library() as library:
        assert library.path == path
        library.store(motion, flat)
    assert path.is_file()
    monkeypatch.delenv("CAIRN_LIBRARY")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    with Library() as library:
        assert library.path == tmp_path / "xdg" / "cairn" / "library.sqlite3"
        assert library.list() == []


def test_the_file_is_a_versioned_wal_database(library):
    with sqlite3.connect(library.path) as raw:
        assert raw.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert raw.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        assert raw.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
    assert library.integrity_check() == "ok"


def _another_database(path: Path) -> None:
    with sqlite3.connect(path) as raw:
        raw.execute("CREATE TABLE things (x)")


def _newer_library(path: Path) -> None:
    Library(path).close()
    with sqlite3.connect(path) as raw:
        raw.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p.write_bytes(b"this is not a database at all\n" * 200), "not a cairn library or corrupt"),
        (lambda p: p.write_bytes(b"SQLite format 3\x00" + b"\xff" * 4000), "not a cairn library or corrupt"),
        (_another_database, "not a cairn library: an SQLite database of something else"),
        (_newer_library, f"written by a newer cairn (schema version {SCHEMA_VERSION + 1})"),
        (lambda p: p.mkdir(), "is a folder"),
    ],
    ids=["text", "bad-header", "other-app", "newer", "folder"],
)
def test_a_file_that_is_not_a_usable_library_is_a_store_error_naming_it(tmp_path, make, message):
    path = tmp_path / "library.sqlite3"
    make(path)
    with pytest.raises(StoreError) as raised:
        Library(path)
    assert message in str(raised.value)
    assert str(path) in str(raised.value) and raised.value.path == str(path)
    assert isinstance(raised.value.__cause__, sqlite3.Error | type(None))


def test_an_empty_file_becomes_a_library(tmp_path):
    path = tmp_path / "empty.sqlite3"
    path.touch()
    with Library(path) as library:
        assert library.list() == [] and library.integrity_check() == "ok"


def test_a_closed_library_refuses_calls(tmp_path):
    library = Library(tmp_path / "library.sqlite3")
    library.close()
    library.close()
    assert library.closed
    with pytest.raises(StoreError, match="the library is closed"):
        library.list()


# -- the frozen value classes ------------------------------------------------------------------------------


def test_entries_are_frozen_and_checked(library, motion, flat):
    entry = library.store(motion, flat)
    with pytest.raises(dataclasses.FrozenInstanceError):
        entry.version = 2  # type: ignore[misc]
    for field, value, message in [
        ("version", 0, "Entry.version: expected a positive integer"),
        ("version", True, "Entry.version"),
        ("name", "a b", "Entry.name: expected a string matching"),
        ("motion_sha256", "abc", "Entry.motion_sha256"),
        ("scenario_sha256", "XYZ", "Entry.scenario_sha256"),
        ("created", "2025-01-01T00:00:00", "with a UTC offset"),
        ("duration_s", float("nan"), "Entry.duration_s: expected a finite number >= 0"),
        ("n_samples", 1, "Entry.n_samples"),
        ("plan_key", "", "Entry.plan_key"),
        ("motion_json", None, "Entry.motion_json: expected a string"),
    ]:
        with pytest.raises(ValueError, match=message):
            dataclasses.replace(entry, **{field: value})
    summary = entry.summary()
    with pytest.raises(ValueError, match=r"EntrySummary\.version"):
        dataclasses.replace(summary, version=-1)
    assert isinstance(summary, EntrySummary) and isinstance(entry, Entry)
    assert "motion_json" not in repr(entry)


# -- threads and processes ---------------------------------------------------------------------------------


def test_one_library_object_is_shared_by_threads(library, motion, flat):
    errors: list[BaseException] = []

    def work(worker: int) -> None:
        try:
            for k in range(5):
                library.store(motion_to_json(tagged(motion, worker=worker, k=k)), name="shared")
                assert library.get("shared").motion_json.startswith("{")
                library.list()
        except BaseException as error:  # pragma: no cover - reported below
            errors.append(error)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=120)
    assert errors == []
    assert [s.version for s in library.list()] == list(range(1, 21))
    tags = {(e.provenance["worker"], e.provenance["k"]) for e in map(library.get, _references(library))}
    assert tags == {(i, k) for i in range(4) for k in range(5)}


def _references(library: Library) -> list[str]:
    return [summary.reference for summary in library.list()]


def _write_versions(path: str, motion_json: str, writer: int, count: int, start: object) -> None:
    """A child process: waits for the start signal, then stores ``count`` versions of ``shared``."""
    document = json.loads(motion_json)
    start.wait(60)  # type: ignore[attr-defined]
    with Library(path) as library:
        for k in range(count):
            document["provenance"] = {**document["provenance"], "writer": writer, "k": k}
            library.store(document, name="shared")
            library.get("shared")
            library.list()


def test_four_processes_write_at_once(tmp_path, motion):
    path = tmp_path / "library.sqlite3"
    context = multiprocessing.get_context("spawn")
    start = context.Event()
    children = [
        context.Process(target=_write_versions, args=(str(path), motion_to_json(motion), i, 10, start))
        for i in range(4)
    ]
    for child in children:
        child.start()
    start.set()
    for child in children:
        child.join(timeout=240)
    assert [child.exitcode for child in children] == [0, 0, 0, 0]
    with Library(path) as library:
        assert library.integrity_check() == "ok"
        summaries = library.list()
        assert [s.version for s in summaries] == list(range(1, 41))
        assert all(s.validated for s in summaries)
        tags = [(e.provenance["writer"], e.provenance["k"]) for e in map(library.get, _references(library))]
        assert sorted(tags) == [(i, k) for i in range(4) for k in range(10)]


def _write_then_hang(path: str, motion_json: str, ready: object) -> None:
    """A child process: writes a new version and hangs inside the transaction, before the commit."""
    with Library(path) as library:
        library._connection.execute("PRAGMA cache_size = 2")  # spill the pages to the WAL before the commit
        prepared = library._prepare(motion_json, None, name="flat", plan_key="half", scenario_text=None)

        def hang() -> None:
            ready.set()  # type: ignore[attr-defined]
            time.sleep(600)

        library._insert(prepared, before_commit=hang)


def test_a_writer_killed_in_the_middle_of_a_write_leaves_the_library_as_before(tmp_path, motion, flat):
    path = tmp_path / "library.sqlite3"
    with Library(path) as library:
        kept = [library.store(tagged(motion, n=n), flat) for n in range(2)]
        before = library.list()
    wal = Path(f"{path}-wal")
    wal_size_before = wal.stat().st_size if wal.exists() else 0
    context = multiprocessing.get_context("spawn")
    ready = context.Event()
    half_write = motion_to_json(tagged(motion, n=9))
    child = context.Process(target=_write_then_hang, args=(str(path), half_write, ready))
    child.start()
    try:
        assert ready.wait(120), "the writer never reached the middle of its write"
        assert wal.stat().st_size > wal_size_before  # the half write is on disk, uncommitted
        child.kill()  # SIGKILL
    finally:
        child.join(timeout=30)
    assert child.exitcode == -9
    with Library(path) as library:
        assert library.integrity_check() == "ok"
        assert library.list() == before
        assert [library.get(e.reference) for e in kept] == kept
        assert library.find_by_plan_key("half") is None
        with pytest.raises(MotionNotFoundError):
            library.get("flat@3")
        assert library.store(motion, flat).reference == "flat@3"


# -- reading without writing: read-only libraries, missing files -------------------------------------------


def _files_of(folder: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(folder.iterdir()) if path.is_file()}


def test_a_read_only_library_reads_and_refuses_every_write_before_any_work(tmp_path, motion, flat):
    path = tmp_path / "library.sqlite3"
    with Library(path) as library:
        entry = library.store(motion, flat)
    before = path.read_bytes()
    with Library(path, read_only=True) as library:
        assert library.read_only and "read-only" in repr(library)
        assert library.list() == [entry.summary()] and library.get("flat") == entry
        assert library.find_by_plan_key("none") is None and library.integrity_check() == "ok"
        library.export("flat", tmp_path / "out.json")
        message = rf"the library at {path} is read-only \(opened read-only\): cannot"
        for write in (
            lambda: library.store(42),  # refused as read-only before the motion is even looked at
            lambda: library.store(motion, flat),
            lambda: library.import_file(tmp_path / "out.json"),
            lambda: library.remove("flat"),
            lambda: library.remove("nothing", all_versions=True),
            lambda: library.check_writable(),
        ):
            with pytest.raises(ReadOnlyLibraryError, match=message) as raised:
                write()
            assert raised.value.exit_code == 2 and isinstance(raised.value, StoreError)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["library.sqlite3", "out.json"]  # no WAL left over
    with Library(path) as library:
        assert not library.read_only and [s.reference for s in library.list()] == ["flat@1"]


def test_reading_a_missing_library_creates_nothing(tmp_path):
    path = tmp_path / "no" / "such" / "library.sqlite3"
    for options in ({"read_only": True}, {"create": False}, {"read_only": True, "create": True}):
        with pytest.raises(
            LibraryNotFoundError, match=rf"no library at {path}: nothing was stored"
        ) as raised:
            Library(path, **options)
        assert raised.value.exit_code == 2 and raised.value.path == str(path)
    assert list(tmp_path.iterdir()) == []
    with Library(path) as library:  # a writer creates it, folders and all
        assert library.list() == []
    assert path.is_file()


def test_an_empty_file_opened_read_only_is_an_empty_library_and_stays_empty(tmp_path):
    path = tmp_path / "empty.sqlite3"
    path.touch()
    with Library(path, read_only=True) as library:
        assert library.list() == [] and library.names() == [] and library.integrity_check() == "ok"
        with pytest.raises(MotionNotFoundError, match="the library is empty"):
            library.get("flat")
    assert path.read_bytes() == b""


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file permissions")
def test_a_library_in_a_read_only_folder_opens_read_only(tmp_path, motion, flat):
    folder = tmp_path / "shared"
    folder.mkdir()
    path = folder / "library.sqlite3"
    with Library(path) as library:
        library.store(motion, flat)
    folder.chmod(0o555)
    try:
        with Library(path) as library:
            assert library.read_only and [s.reference for s in library.list()] == ["flat@1"]
            with pytest.raises(ReadOnlyLibraryError, match=rf"its folder {folder} is not writable"):
                library.store(motion, flat)
        with pytest.raises(ReadOnlyLibraryError, match=rf"the folder {folder} is not writable"):
            Library(folder / "new.sqlite3")
        assert sorted(p.name for p in folder.iterdir()) == ["library.sqlite3"]
    finally:
        folder.chmod(0o755)
    path.chmod(0o444)
    with Library(path) as library:
        assert library.read_only
        with pytest.raises(ReadOnlyLibraryError, match="the file is not writable"):
            library.remove("flat")


def test_an_unwritable_library_is_opened_read_only_even_for_root(tmp_path, motion, flat, monkeypatch):
    path = tmp_path / "library.sqlite3"
    with Library(path) as library:
        library.store(motion, flat)
    monkeypatch.setattr("library.store._unwritable", lambda _: f"its folder {tmp_path} is not writable")
    with Library(path) as library:
        assert library.read_only and library.get("flat").checked
        with pytest.raises(ReadOnlyLibraryError, match=rf"the library at {path} is read-only \(its folder"):
            library.store(motion, flat)


@pytest.mark.parametrize(
    ("path", "message"),
    [(".", "is a folder"), ("/dev/null", "is not a regular file")],
    ids=["folder", "device"],
)
def test_a_library_path_that_is_no_file_is_bad_input(tmp_path, path, message):
    path = tmp_path if path == "." else Path(path)
    for options in ({}, {"read_only": True}):
        with pytest.raises(LibraryPathError, match=message) as raised:
            Library(path, **options)
        assert raised.value.exit_code == 2 and str(path) in str(raised.value)


# -- the schema migration ----------------------------------------------------------------------------------

_SCHEMA_1 = (
    "CREATE TABLE names (name TEXT PRIMARY KEY NOT NULL, last_version INTEGER NOT NULL "
    "CHECK (last_version >= 1)) WITHOUT ROWID",
    """CREATE TABLE entries (
        name TEXT NOT NULL REFERENCES names (name), version INTEGER NOT NULL CHECK (version >= 1),
        scenario TEXT NOT NULL, robot TEXT NOT NULL, duration_s REAL NOT NULL, n_samples INTEGER NOT NULL,
        created TEXT NOT NULL, validated INTEGER NOT NULL CHECK (validated IN (0, 1)),
        motion_sha256 TEXT NOT NULL, scenario_sha256 TEXT, plan_key TEXT, provenance_json TEXT NOT NULL,
        validation_json TEXT NOT NULL, scenario_text TEXT, motion_json TEXT NOT NULL,
        PRIMARY KEY (name, version))""",
    "CREATE INDEX entries_by_plan_key ON entries (plan_key)",
)
_SCHEMA_1_COLUMNS = (
    "name, version, scenario, robot, duration_s, n_samples, created, validated, motion_sha256, "
    "scenario_sha256, plan_key, provenance_json, validation_json, scenario_text, motion_json"
)


def _schema_1_library(path: Path, entries: list[Entry]) -> None:
    """A library file as cairn wrote it before the ``checked`` column (schema 1), holding ``entries``."""
    with sqlite3.connect(path, isolation_level=None) as raw:
        raw.execute("PRAGMA journal_mode = WAL")
        for statement in _SCHEMA_1:
            raw.execute(statement)
        for entry in entries:
            raw.execute(
                "INSERT INTO names VALUES (?, ?) ON CONFLICT (name) DO UPDATE SET last_version = ?",
                (entry.name, entry.version, entry.version),
            )
            raw.execute(
                f"INSERT INTO entries ({_SCHEMA_1_COLUMNS}) VALUES ({', '.join('?' * 15)})",
                (
                    *(entry.name, entry.version, entry.scenario, entry.robot, entry.duration_s),
                    *(entry.n_samples, entry.created, int(entry.validated), entry.motion_sha256),
                    *(entry.scenario_sha256, entry.plan_key, entry.provenance_json, entry.validation_json),
                    *(entry.scenario_text, entry.motion_json),
                ),
            )
        raw.execute(f"PRAGMA application_id = {APPLICATION_ID}")
        raw.execute("PRAGMA user_version = 1")
    raw.close()


def test_a_schema_1_library_is_read_as_it_is_and_migrated_by_a_writer_without_losing_data(
    tmp_path, motion, flat
):
    with Library(tmp_path / "source.sqlite3") as source:
        old = [
            source.store(motion, flat, plan_key="key"),
            source.store(dataclasses.replace(motion, scenario="elsewhere"), name="other", unchecked=True),
            source.store(tagged(motion, n=2), flat, plan_key="key"),
        ]
    path = tmp_path / "old.sqlite3"
    _schema_1_library(path, old)
    before = _files_of(tmp_path)["old.sqlite3"]
    with Library(path, read_only=True) as library:  # read as it is: checked is validated
        assert library.list() == [entry.summary() for entry in sorted(old, key=lambda e: e.reference)]
        assert library.get("other").checked is False and library.get("flat@2").checked is True
        assert library.find_by_plan_key("key").reference == "flat@2"
    assert path.read_bytes() == before
    with Library(path) as library:  # a writer migrates it
        assert [library.get(entry.reference) for entry in old] == old
        assert library.find_by_plan_key("key").reference == "flat@2"  # the insertion order is kept
        assert library.integrity_check() == "ok"
        assert library.store(motion, flat).reference == "flat@3"
    with sqlite3.connect(path) as raw:
        assert raw.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 3
        columns = [row[1] for row in raw.execute("PRAGMA table_info(entries)")]
        assert columns.index("checked") < columns.index("provenance_json")  # small columns first
        checked = raw.execute("SELECT name, version, checked FROM entries ORDER BY rowid").fetchall()
        assert checked == [("flat", 1, 1), ("other", 1, 0), ("flat", 2, 1), ("flat", 3, 1)]
        assert "entries_by_plan_key" in [row[1] for row in raw.execute("PRAGMA index_list(entries)")]
    raw.close()


# -- schema 2 (an entry is a name and a version) to schema 3 (robot, name and version) ----------------------

_SCHEMA_2 = (
    _SCHEMA_1[0],
    """CREATE TABLE entries (
        name TEXT NOT NULL REFERENCES names (name), version INTEGER NOT NULL CHECK (version >= 1),
        scenario TEXT NOT NULL, robot TEXT NOT NULL, duration_s REAL NOT NULL, n_samples INTEGER NOT NULL,
        created TEXT NOT NULL, validated INTEGER NOT NULL CHECK (validated IN (0, 1)),
        checked INTEGER NOT NULL DEFAULT 0 CHECK (checked IN (0, 1)),
        motion_sha256 TEXT NOT NULL, scenario_sha256 TEXT, plan_key TEXT, provenance_json TEXT NOT NULL,
        validation_json TEXT NOT NULL, scenario_text TEXT, motion_json TEXT NOT NULL,
        PRIMARY KEY (name, version))""",
    _SCHEMA_1[2],
)


def _schema_2_library(path: Path, entries: list[Entry], counters: dict[str, int]) -> None:
    """A library file as cairn wrote it before robots were part of an entry's identity (schema 2).

    ``counters``: each name's last version given (at least its entries' largest; a name without entries had
    every version removed).
    """
    with sqlite3.connect(path, isolation_level=None) as raw:
        raw.execute("PRAGMA journal_mode = WAL")
        raw.execute("PRAGMA foreign_keys = ON")
        for statement in _SCHEMA_2:
            raw.execute(statement)
        raw.executemany("INSERT INTO names VALUES (?, ?)", sorted(counters.items()))
        for entry in entries:
            raw.execute(
                f"INSERT INTO entries ({_SCHEMA_1_COLUMNS}, checked) VALUES ({', '.join('?' * 16)})",
                (
                    *(entry.name, entry.version, entry.scenario, entry.robot, entry.duration_s),
                    *(entry.n_samples, entry.created, int(entry.validated), entry.motion_sha256),
                    *(entry.scenario_sha256, entry.plan_key, entry.provenance_json, entry.validation_json),
                    *(entry.scenario_text, entry.motion_json, int(entry.checked)),
                ),
            )
        raw.execute(f"PRAGMA application_id = {APPLICATION_ID}")
        raw.execute("PRAGMA user_version = 2")
    raw.close()


@pytest.fixture
def schema_2_file(tmp_path, motion, flat):
    """A schema-2 library: flat@1 (key k), flat@3 (unchecked; flat@2 removed), walk@1 (key k), and the
    counter of ``gone``, whose 4 versions were all removed."""
    with Library(tmp_path / "source.sqlite3") as source:
        first = source.store(motion, flat, plan_key="k")
        source.store(tagged(motion, n=2), flat)
        third = source.store(truncated(motion), flat, unchecked=True)
        walk = source.store(tagged(motion, n=4), flat, name="walk", plan_key="k")
    old = [first, third, walk]
    path = tmp_path / "v2.sqlite3"
    _schema_2_library(path, old, {"flat": 3, "walk": 1, "gone": 4})
    return path, old


def test_a_schema_2_library_is_read_as_it_is_and_migrated_by_a_writer_without_losing_data(
    schema_2_file, motion, flat
):
    path, old = schema_2_file
    before = path.read_bytes()
    with Library(path, read_only=True) as library:  # read as it is: no migration, nothing written
        assert library.list() == [entry.summary() for entry in old]
        assert library.get("flat").reference == "flat@3" and library.get("flat").checked is False
        assert library.get("flat@1", robot="anymal_c") == old[0]
        assert library.robots() == ["anymal_c"] and library.versions("flat") == [1, 3]
        assert library.find_by_plan_key("k").reference == "walk@1"
    assert path.read_bytes() == before
    with Library(path) as library:  # a writer migrates it
        assert [library.get(entry.reference, robot="anymal_c") for entry in old] == old
        assert library.list() == [entry.summary() for entry in old]
        assert library.find_by_plan_key("k").reference == "walk@1"  # the insertion order is kept
        assert library.integrity_check() == "ok"
        # Versions go on from each name's counter, never reused: flat@2 and gone@1..4 were given before.
        assert library.store(motion, flat).reference == "flat@4"
        assert library.store(motion, flat, name="gone").reference == "gone@5"
        assert library.store(tagged(motion, n=5), flat, name="walk").reference == "walk@2"
    with sqlite3.connect(path) as raw:
        assert raw.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 3
        counters = raw.execute("SELECT name, robot, last_version FROM names ORDER BY name").fetchall()
        assert counters == [("flat", "anymal_c", 4), ("gone", "anymal_c", 5), ("walk", "anymal_c", 2)]
        columns = [row[1] for row in raw.execute("PRAGMA table_info(entries)")]
        assert columns.index("checked") < columns.index("provenance_json")  # small columns first
        keys = [row[1] for row in raw.execute("PRAGMA index_list(entries)")]
        assert "entries_by_plan_key" in keys
        assert raw.execute("PRAGMA foreign_key_check").fetchall() == []
        foreign = raw.execute("PRAGMA foreign_key_list(entries)").fetchall()
        assert {(row[2], row[3], row[4]) for row in foreign} == {
            ("names", "name", "name"),
            ("names", "robot", "robot"),
        }
    raw.close()


def test_a_migration_that_fails_leaves_the_old_file_as_it_was(schema_2_file, monkeypatch):
    path, old = schema_2_file
    import library.store_schema as schema

    real = schema._migration

    def failing(version: int) -> tuple[str, ...]:
        statements = real(version)
        return (*statements[:-2], "SELECT no_such_function()", *statements[-2:])  # fails after the drops

    monkeypatch.setattr(schema, "_migration", failing)
    with pytest.raises(StoreError, match="cannot open: no such function"):
        Library(path)
    monkeypatch.undo()
    with sqlite3.connect(path) as raw:
        assert raw.execute("PRAGMA user_version").fetchone()[0] == 2
        assert raw.execute("SELECT count(*) FROM entries").fetchone()[0] == len(old)
        assert raw.execute("SELECT name, last_version FROM names ORDER BY name").fetchall() == [
            ("flat", 3),
            ("gone", 4),
            ("walk", 1),
        ]
    raw.close()
    with Library(path) as library:  # the next writer migrates it
        assert [library.get(entry.reference) for entry in old] == old


# -- one name, several robots --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def crouches():
    """Real plans of the crouch primitive for ANYmal C and Go2: ``{robot: (scenario, PlanResult)}``."""
    return {robot: (crouch_scenario(robot), crouch_plan(robot)) for robot in ("anymal_c", "go2")}


@pytest.fixture
def two_robots(library, crouches, motion, flat):
    """A library with crouch@1 of ANYmal C, crouch@1 and crouch@2 of Go2, and flat@1 (ANYmal C)."""
    for robot, times in (("anymal_c", 1), ("go2", 2)):
        scenario, planned = crouches[robot]
        for n in range(times):
            library.store(tagged(planned.motion, n=n), scenario)
    library.store(motion, flat)
    return library


def test_the_same_name_is_stored_for_two_robots_with_versions_of_its_own(two_robots, crouches):
    library = two_robots
    listed = [(s.name, s.robot, s.version) for s in library.list()]
    assert listed == [
        ("crouch", "anymal_c", 1),
        ("crouch", "go2", 1),
        ("crouch", "go2", 2),
        ("flat", "anymal_c", 1),
    ]
    go2 = library.get("crouch", robot="go2")
    assert (go2.robot, go2.reference, go2.motion().robot) == ("go2", "crouch@2", "go2")
    assert library.get("crouch@1", robot="go2").provenance["n"] == 0
    assert library.get("crouch", robot="anymal_c").motion_sha256 != go2.motion_sha256
    assert library.motion("crouch@1", robot="anymal_c").robot == "anymal_c"
    scenario, planned = crouches["anymal_c"]
    assert library.store(planned.motion, scenario).reference == "crouch@2"  # ANYmal C's own count
    assert library.versions("crouch", "anymal_c") == [1, 2] and library.versions("crouch", "go2") == [1, 2]
    assert library.get("flat").robot == "anymal_c"  # a name of one robot needs no robot


def test_listing_filters_by_robot(two_robots):
    library = two_robots
    assert [s.reference for s in library.list("go2")] == ["crouch@1", "crouch@2"]
    assert [s.reference for s in library.list("anymal_c")] == ["crouch@1", "flat@1"]
    assert library.list("anymal_b") == [] and library.names("anymal_b") == []
    assert library.names() == ["crouch", "flat"] and library.names("go2") == ["crouch"]
    assert library.robots() == ["anymal_c", "go2"] and library.robots("flat") == ["anymal_c"]
    assert library.robots("crouch") == ["anymal_c", "go2"] and library.robots("nothing") == []
    assert {s.to_dict()["robot"] for s in library.list("go2")} == {"go2"}
    with pytest.raises(ReferenceFormatError, match="bad robot id 'a b'"):
        library.list("a b")


def test_a_name_of_several_robots_without_a_robot_is_ambiguous_and_names_them(two_robots, tmp_path):
    library = two_robots
    calls = {
        "get": lambda: library.get("crouch"),
        "get@1": lambda: library.get("crouch@1"),
        "motion": lambda: library.motion("crouch"),
        "export": lambda: library.export("crouch", tmp_path / "out.json"),
        "remove": lambda: library.remove("crouch"),
        "remove-all": lambda: library.remove("crouch", all_versions=True),
        "versions": lambda: library.versions("crouch"),
        "robot_of": lambda: library.robot_of("crouch"),
    }
    for what, call in calls.items():
        with pytest.raises(AmbiguousMotionError) as raised:
            call()
        error = raised.value
        assert error.robots == ("anymal_c", "go2") and error.exit_code == 2, what
        assert isinstance(error, InputError) and error.reference.startswith("crouch")
        message = str(error)
        assert "is stored for 2 robots" in message and str(library.path) in message, message
        assert "give the robot it is for, one of anymal_c, go2" in message, message
    assert len(library.list()) == 4 and not (tmp_path / "out.json").exists()  # nothing removed or written


def test_a_name_the_robot_asked_for_does_not_have_is_unknown_naming_the_robots_that_have_it(two_robots):
    library = two_robots
    with pytest.raises(MotionNotFoundError) as raised:
        library.get("flat", robot="go2")
    error = raised.value
    assert error.robot == "go2" and error.robots == ("anymal_c",) and error.available == ("crouch",)
    assert "unknown motion 'flat' for robot 'go2'" in str(error)
    assert "it is stored for robot anymal_c only" in str(error) and error.exit_code == 2
    with pytest.raises(MotionNotFoundError, match="stored for robots anymal_c, go2 only") as raised:
        library.remove("crouch", robot="anymal_b")
    assert raised.value.robots == ("anymal_c", "go2")
    with pytest.raises(
        MotionNotFoundError, match=r"no version 2 of motion 'crouch' for robot 'anymal_c'.*version 1$"
    ):
        library.get("crouch@2", robot="anymal_c")
    with pytest.raises(
        MotionNotFoundError, match=r"no motion named 'crouhc' for robot 'go2'.*did you mean 'crouch'"
    ):
        library.get("crouhc", robot="go2")
    with pytest.raises(MotionNotFoundError, match="the library has no motion for robot 'anymal_b'"):
        library.get("walk", robot="anymal_b")
    for robot in ("", "a/b", 3):
        with pytest.raises(ReferenceFormatError, match="bad robot id"):
            library.get("crouch", robot=robot)
    assert library.versions("nothing") == [] and library.versions("flat", "go2") == []
    assert library.robot_of("nothing") is None and library.robot_of("crouch", "anymal_b") == "anymal_b"


def test_removing_one_robots_versions_leaves_the_others_and_never_reuses_a_version(
    two_robots, crouches, tmp_path
):
    library = two_robots
    assert library.remove("crouch", robot="go2") == ("crouch@2",)
    assert library.get("crouch", robot="go2").reference == "crouch@1"
    assert library.remove("crouch", robot="go2", all_versions=True) == ("crouch@1",)
    assert library.robots("crouch") == ["anymal_c"]
    assert library.get("crouch").robot == "anymal_c"  # now a name of one robot: no robot needed
    path = library.export("crouch", tmp_path / "crouch.json")
    assert load_motion(path).robot == "anymal_c"
    scenario, planned = crouches["go2"]
    assert library.store(planned.motion, scenario).reference == "crouch@3"  # Go2's 1 and 2 are not reused


def test_a_motion_for_another_robot_than_the_scenarios_is_refused_even_unchecked(library, crouches):
    go2_scenario, go2_plan = crouches["go2"]
    anymal_scenario, anymal_plan = crouches["anymal_c"]
    for motion, scenario, report in (
        (go2_plan.motion, anymal_scenario, None),
        (anymal_plan.motion, go2_scenario, None),
        (go2_plan.motion, anymal_scenario, go2_plan.report),
    ):
        for unchecked in (False, True):
            with pytest.raises(MotionMismatchError) as raised:
                library.store(motion, scenario, report=report, unchecked=unchecked)
            message = str(raised.value)
            assert (
                f"is for robot {motion.robot!r}, but scenario 'crouch' is for robot {scenario.robot!r}"
                in message
            )
            assert raised.value.exit_code == 2
    assert library.list() == [] and library.names() == []


def test_a_packaged_scenario_of_another_robot_is_not_the_motions(library, crouches):
    on_flat = dataclasses.replace(crouches["go2"][1].motion, scenario="flat")  # flat is ANYmal C's
    with pytest.raises(
        MotionUncheckedError, match="the packaged scenario 'flat' is for robot 'anymal_c', not"
    ):
        library.store(on_flat)
    entry = library.store(on_flat, unchecked=True)
    assert entry.robot == "go2" and entry.checked is False and entry.validated is False
