"""Validation before storing: the scenario a motion is checked on, the validator's verdict, a caller's report.

Only :mod:`library.store` uses this module (see its docstring, "Validation before storing").
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from library.errors import (
    MotionFormatError,
    MotionMismatchError,
    MotionRejectedError,
    MotionUncheckedError,
    ReportMismatchError,
)
from library.motion import Motion, motion_content_sha256, motion_from_dict, motion_from_json, motion_to_json
from library.provenance import claimed_scenario_sha256
from library.store_entries import check_name
from library.validator import ValidationReport, ValidatorSettings, validate_motion
from scenarios.errors import ScenarioError
from scenarios.model import Scenario
from scenarios.reader import load_scenario, packaged_scenario_names, packaged_scenario_path, parse_scenario

__all__ = ["KnownScenario", "Prepared", "as_motion", "known_scenario", "prepare", "validation"]

_SHA256 = re.compile(r"[0-9a-f]{64}")


@dataclass(frozen=True)
class Prepared:
    """A checked, validated motion ready to be written, everything but the version and creation time."""

    name: str
    scenario: str
    robot: str
    duration_s: float
    n_samples: int
    validated: bool
    checked: bool
    motion_sha256: str
    scenario_sha256: str | None
    plan_key: str | None
    provenance_json: str
    validation_json: str
    scenario_text: str | None
    motion_json: str


def prepare(
    motion: Motion | Mapping[str, Any] | str,
    scenario: Scenario | None,
    *,
    name: str | None,
    plan_key: str | None,
    scenario_text: str | None,
    report: ValidationReport | None = None,
    unchecked: bool = False,
) -> Prepared:
    """Checks and validates a motion to store, outside any transaction: all that ``Library.store`` does.

    All but the writing; the arguments and errors are :meth:`library.store.Library.store`'s.
    """
    motion = as_motion(motion)
    entry_name = motion.name if name is None else check_name(name)
    if entry_name != motion.name:
        motion = dataclasses.replace(motion, name=entry_name)
    if plan_key is not None and (not isinstance(plan_key, str) or not plan_key):
        raise ValueError(f"plan_key: expected a non-empty string or None, got {plan_key!r}")
    if scenario_text is not None and not isinstance(scenario_text, str):
        raise ValueError(f"scenario_text: expected TOML text or None, got {type(scenario_text).__name__}")
    if report is not None and not isinstance(report, ValidationReport):
        raise ValueError(
            f"report: expected a library.validator.ValidationReport or None, got {type(report).__name__}"
        )
    try:
        motion_json = motion_to_json(motion)
    except ValueError as error:
        raise MotionFormatError(str(error), source=f"motion {entry_name!r}", field="provenance") from error
    known = known_scenario(motion, scenario, scenario_text)
    summary, checked = validation(motion, known, report, unchecked=unchecked)
    scenario_sha256 = None
    if known.scenario is not None and _SHA256.fullmatch(known.scenario.content_sha256):
        scenario_sha256 = known.scenario.content_sha256
    return Prepared(
        name=entry_name,
        scenario=motion.scenario,
        robot=motion.robot,
        duration_s=float(motion.duration),
        n_samples=int(motion.n_samples),
        validated=known.scenario is not None,
        checked=checked,
        motion_sha256=hashlib.sha256(motion_json.encode("utf-8")).hexdigest(),
        scenario_sha256=scenario_sha256,
        plan_key=plan_key,
        provenance_json=json.dumps(motion.provenance, allow_nan=False),
        validation_json=json.dumps(summary, allow_nan=False),
        scenario_text=None if known.scenario is None else known.scenario.text,
        motion_json=motion_json,
    )


def as_motion(value: object) -> Motion:
    """The motion of a :class:`Motion`, a ``cairn.motion/1`` dict or its JSON text, checked strictly."""
    if isinstance(value, Motion):
        return value
    if isinstance(value, str):
        return motion_from_json(value, source="<motion to store>")
    if isinstance(value, Mapping):
        return motion_from_dict(dict(value), source="<motion to store>")
    raise MotionFormatError(
        f"got {type(value).__name__}, expected a Motion, a cairn.motion/1 dict or its JSON text",
        source="<motion to store>",
    )


@dataclass(frozen=True)
class KnownScenario:
    """The scenario a motion is validated against (its text is :attr:`Scenario.text`), or why none is known.

    Attributes:
        scenario: The scenario, or ``None``.
        why_unknown: Why there is no scenario (``""`` when there is one).
        note: What else a refusal should say (e.g. the provenance names another version of the scenario).
    """

    scenario: Scenario | None
    why_unknown: str = ""
    note: str = ""


def known_scenario(motion: Motion, scenario: Scenario | None, scenario_text: str | None) -> KnownScenario:
    """The scenario to validate against: the one given (or parsed from its text), else the packaged one."""
    if scenario is not None:
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario: expected a Scenario or None, got {type(scenario).__name__}")
        if scenario_text is not None:
            raise ValueError(
                f"scenario_text was given with scenario {scenario.name!r}; expected one of them: a Scenario "
                "keeps its own TOML text (Scenario.text), scenario_text is for a caller without a Scenario"
            )
        return KnownScenario(scenario)
    if scenario_text is not None:
        return KnownScenario(
            parse_scenario(scenario_text, source=f"<scenario text of motion {motion.name!r}>")
        )
    return _packaged_scenario(motion)


def _packaged_scenario(motion: Motion) -> KnownScenario:
    """The packaged scenario a motion names, read now, with a note when its provenance names other content.

    A packaged scenario of another robot than the motion's is not the motion's: no scenario is known then.
    """
    if motion.scenario not in packaged_scenario_names():
        return KnownScenario(
            None, why_unknown=f"no scenario given, and {motion.scenario!r} is not a packaged scenario"
        )
    try:
        packaged = load_scenario(packaged_scenario_path(motion.scenario))
    except ScenarioError as error:
        why = f"no scenario given, and the packaged scenario {motion.scenario!r} cannot be read ({error})"
        return KnownScenario(None, why_unknown=why)
    if packaged.robot != motion.robot:
        why = (
            f"no scenario given, and the packaged scenario {motion.scenario!r} is for robot "
            f"{packaged.robot!r}, not for the motion's robot {motion.robot!r}"
        )
        return KnownScenario(None, why_unknown=why)
    claimed = claimed_scenario_sha256(motion.provenance)
    note = ""
    if claimed != packaged.content_sha256:
        what = (
            "has no scenario_sha256"
            if claimed is None
            else f"scenario_sha256 {claimed!r} is not its content's"
        )
        note = (
            f"it was checked on the packaged scenario {motion.scenario!r} as it is now, since the motion's "
            f"provenance {what}"
        )
    return KnownScenario(packaged, note=note)


def validation(
    motion: Motion, known: KnownScenario, report: ValidationReport | None, *, unchecked: bool
) -> tuple[dict[str, Any], bool]:
    """Validates a motion on its known scenario, or takes the caller's report of it: the summary and verdict.

    Raises:
        MotionUncheckedError: When no scenario is known and not ``unchecked``.
        MotionMismatchError: When the motion is for another robot than the known scenario's, or names another
            scenario (even with ``unchecked``: it is not this scenario's motion at all).
        ReportMismatchError: When ``report`` is not this motion's on this scenario (default thresholds).
        MotionRejectedError: When the validator (or the report) finds it invalid and not ``unchecked``.
    """
    if known.scenario is None:
        if not unchecked:
            raise MotionUncheckedError(
                motion.name,
                known.why_unknown,
                hint="give the scenario it was planned for, or store it unchecked",
            )
        return {"validated": False, "valid": None, "reason": known.why_unknown}, False
    if motion.robot != known.scenario.robot:
        raise MotionMismatchError(
            f"motion {motion.name!r} is for robot {motion.robot!r}, but scenario {known.scenario.name!r} is "
            f"for robot {known.scenario.robot!r}; expected a motion planned for {known.scenario.robot!r}"
        )
    if motion.scenario != known.scenario.name:
        raise MotionMismatchError(
            f"motion {motion.name!r} was planned for scenario {motion.scenario!r}, not for the "
            f"scenario given, {known.scenario.name!r}; expected the motion's own scenario"
        )
    if report is None:
        report = validate_motion(motion, known.scenario)
    else:
        _check_report(motion, known.scenario, report)
    if not report.valid and not unchecked:
        raise MotionRejectedError(motion.name, report, known.note)
    summary = {"validated": True, **report.to_dict()}
    if known.note:
        summary["note"] = known.note
    return summary, bool(report.valid)


def _check_report(motion: Motion, scenario: Scenario, report: ValidationReport) -> None:
    """Raises unless ``report`` was made of this motion's content on this scenario's (default thresholds).

    Raises:
        ReportMismatchError: Naming each difference, what the report was made for and what was expected.
    """
    mismatches = []
    content = motion_content_sha256(motion)
    if report.motion_sha256 != content:
        made_for = f"sha256 {report.motion_sha256}" if report.motion_sha256 else "no motion digest"
        mismatches.append(
            f"the motion: the report is for {made_for}, this motion's content is sha256 {content}"
        )
    if not _SHA256.fullmatch(scenario.content_sha256):
        mismatches.append(
            f"the scenario: {scenario.name!r} has no content digest (built in memory), so no report can "
            "vouch for it; expected a scenario read from TOML text"
        )
    elif report.scenario_sha256 != scenario.content_sha256:
        made_for = f"sha256 {report.scenario_sha256}" if report.scenario_sha256 else "no scenario digest"
        mismatches.append(
            f"the scenario: the report is for {made_for}, scenario {scenario.name!r} is sha256 "
            f"{scenario.content_sha256}"
        )
    if report.scenario != scenario.name:
        mismatches.append(
            f"the scenario's name: the report is for {report.scenario!r}, not {scenario.name!r}"
        )
    if report.n_samples != motion.n_samples:
        mismatches.append(f"the samples: the report has {report.n_samples}, the motion {motion.n_samples}")
    if report.settings != ValidatorSettings():
        mismatches.append(f"the thresholds: the report's are {report.settings}, expected the defaults")
    if mismatches:
        raise ReportMismatchError(motion.name, tuple(mismatches))
