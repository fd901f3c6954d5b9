"""The motion library's entries: the values the store returns (references and names: ``library.references``).

References are ``NAME`` or ``NAME@VERSION``; :class:`Entry` and :class:`EntrySummary` are frozen. An entry is
identified by its robot, name and version; a reference names the name and, optionally, the version (the
robot is given beside it, see :mod:`library.store`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from library.motion import Motion, motion_from_json
from library.references import (
    MAX_VERSION,
    NAME_PATTERN,
    check_name,
    check_robot,
    format_reference,
    parse_reference,
)

__all__ = [
    "NAME_PATTERN",
    "Entry",
    "EntrySummary",
    "check_name",
    "check_robot",
    "format_reference",
    "parse_reference",
]

_SHA256 = re.compile(r"[0-9a-f]{64}")


def _check_text(owner: str, field_name: str, value: object, *, optional: bool = False) -> None:
    if value is None and optional:
        return
    if not isinstance(value, str):
        expected = "a string or None" if optional else "a string"
        raise ValueError(f"{owner}.{field_name}: expected {expected}, got {type(value).__name__}")


def _check_pattern(
    owner: str, field_name: str, value: object, pattern: re.Pattern[str], *, optional: bool = False
) -> None:
    _check_text(owner, field_name, value, optional=optional)
    if isinstance(value, str) and not pattern.fullmatch(value):
        raise ValueError(f"{owner}.{field_name}: expected a string matching {pattern.pattern}, got {value!r}")


def _check_flag(owner: str, item: Entry | EntrySummary, field_name: str) -> None:
    """Checks a boolean field (SQLite gives 0 or 1) and stores it as a ``bool``."""
    value = getattr(item, field_name)
    if not isinstance(value, bool) and value not in (0, 1):
        raise ValueError(f"{owner}.{field_name}: expected a boolean, got {value!r}")
    object.__setattr__(item, field_name, bool(value))


def _check_common(owner: str, item: Entry | EntrySummary) -> None:
    """The checks that :class:`Entry` and :class:`EntrySummary` share."""
    _check_pattern(owner, "name", item.name, NAME_PATTERN)
    if (
        isinstance(item.version, bool)
        or not isinstance(item.version, int)
        or not 1 <= item.version <= MAX_VERSION
    ):
        raise ValueError(f"{owner}.version: expected a positive integer, got {item.version!r}")
    _check_pattern(owner, "scenario", item.scenario, NAME_PATTERN)
    _check_pattern(owner, "robot", item.robot, NAME_PATTERN)
    duration = item.duration_s
    if (
        isinstance(duration, bool)
        or not isinstance(duration, int | float)
        or not math.isfinite(duration)
        or duration < 0
    ):
        raise ValueError(f"{owner}.duration_s: expected a finite number >= 0, got {duration!r}")
    object.__setattr__(item, "duration_s", float(duration))
    _check_text(owner, "created", item.created)
    try:
        created = datetime.fromisoformat(item.created)
    except ValueError:
        created = None
    if created is None or created.utcoffset() is None:
        raise ValueError(
            f"{owner}.created: expected an ISO 8601 time with a UTC offset, got {item.created!r}"
        )
    _check_pattern(owner, "motion_sha256", item.motion_sha256, _SHA256)


@dataclass(frozen=True)
class EntrySummary:
    """One line of the library's listing: an entry without its motion, provenance and validation details.

    Attributes:
        name: The entry's name.
        version: Its version (1, 2, ..., counted per robot and name).
        scenario: The name of the scenario the motion was planned for.
        robot: The robot model id; with the name and version, what identifies the entry.
        duration_s: The motion's duration [s].
        created: When the entry was stored, UTC, ISO 8601 (e.g. ``2025-01-31T12:00:00.000Z``).
        motion_sha256: The sha256 hex digest of the motion's JSON text (:attr:`Entry.motion_json`).
        validated: Whether the motion was validated against its scenario before it was stored.
        checked: Whether it passed that validation (see :attr:`Entry.checked`); false for a motion stored
            with ``unchecked=True`` that was not validated or was found invalid.
    """

    name: str
    version: int
    scenario: str
    robot: str
    duration_s: float
    created: str
    motion_sha256: str
    validated: bool
    checked: bool

    def __post_init__(self) -> None:
        _check_common("EntrySummary", self)
        for flag in ("validated", "checked"):
            _check_flag("EntrySummary", self, flag)

    @property
    def reference(self) -> str:
        """The entry's full reference, ``name@version`` (among the entries of its robot)."""
        return format_reference(self.name, self.version)

    def to_dict(self) -> dict[str, Any]:
        """The summary as a JSON-compatible dict, the service's answer to a list query.

        Returns:
            ``name``, ``version``, ``reference``, ``scenario``, ``robot``, ``duration_s``, ``created``,
            ``motion_sha256``, ``validated`` and ``checked`` (added with schema 2).
        """
        return {
            "name": self.name,
            "version": self.version,
            "reference": self.reference,
            "scenario": self.scenario,
            "robot": self.robot,
            "duration_s": self.duration_s,
            "created": self.created,
            "motion_sha256": self.motion_sha256,
            "validated": self.validated,
            "checked": self.checked,
        }


@dataclass(frozen=True)
class Entry:
    """A stored motion and what the library knows about it.

    The motion is kept as its JSON text and parsed only on request (:meth:`motion`), so that serving it costs
    no parsing. ``provenance`` and ``validation`` are parsed from their JSON text on each access (fresh
    dicts).

    Attributes:
        name: The entry's name (equal to the stored motion's ``name``).
        version: Its version (1, 2, ..., counted per robot and name).
        scenario: The name of the scenario the motion was planned for.
        robot: The robot model id (the motion's ``robot``); with the name and version, what identifies the
            entry.
        duration_s: The motion's duration [s].
        n_samples: The motion's number of samples.
        created: When the entry was stored, UTC, ISO 8601.
        motion_sha256: The sha256 hex digest of ``motion_json`` (UTF-8).
        scenario_sha256: The sha256 hex digest of the scenario's TOML text, or ``None`` when not known.
        plan_key: The service's cache key of the plan (scenario content, settings and seed), or ``None``.
        provenance_json: The motion's provenance, JSON text.
        validation_json: The validation summary, JSON text: ``{"validated": true, ...}`` followed by
            :meth:`~library.validator.ValidationReport.to_dict`, or ``{"validated": false, "valid": null,
            "reason": ...}``.
        scenario_text: The scenario's TOML text, or ``None`` when not known.
        motion_json: The ``cairn.motion/1`` JSON text, exactly as :func:`~library.motion.motion_to_json`
            writes it.
        checked: Whether the motion passed the validator on its scenario before it was stored. Only checked
            motions are stored by default; ``unchecked=True`` stores others with ``checked`` false.
    """

    name: str
    version: int
    scenario: str
    robot: str
    duration_s: float
    n_samples: int
    created: str
    motion_sha256: str
    scenario_sha256: str | None
    plan_key: str | None
    provenance_json: str = dataclasses.field(repr=False)
    validation_json: str = dataclasses.field(repr=False)
    scenario_text: str | None = dataclasses.field(repr=False)
    motion_json: str = dataclasses.field(repr=False)
    checked: bool

    def __post_init__(self) -> None:
        _check_common("Entry", self)
        _check_flag("Entry", self, "checked")
        if isinstance(self.n_samples, bool) or not isinstance(self.n_samples, int) or self.n_samples < 2:
            raise ValueError(f"Entry.n_samples: expected an integer >= 2, got {self.n_samples!r}")
        _check_pattern("Entry", "scenario_sha256", self.scenario_sha256, _SHA256, optional=True)
        _check_text("Entry", "plan_key", self.plan_key, optional=True)
        if self.plan_key == "":
            raise ValueError("Entry.plan_key: expected a non-empty string or None, got ''")
        for name in ("provenance_json", "validation_json", "motion_json"):
            _check_text("Entry", name, getattr(self, name))
        _check_text("Entry", "scenario_text", self.scenario_text, optional=True)

    @property
    def reference(self) -> str:
        """The entry's full reference, ``name@version`` (among the entries of its robot)."""
        return format_reference(self.name, self.version)

    @property
    def provenance(self) -> dict[str, Any]:
        """The motion's provenance (a fresh dict on each access)."""
        return json.loads(self.provenance_json)

    @property
    def validation(self) -> dict[str, Any]:
        """The validation summary (a fresh dict on each access), see :attr:`validation_json`."""
        return json.loads(self.validation_json)

    @property
    def validated(self) -> bool:
        """Whether the motion was validated against its scenario before it was stored."""
        return bool(self.validation.get("validated", False))

    def motion(self) -> Motion:
        """Parses the stored motion (a new object on each call).

        Returns:
            The motion; it equals the motion that was stored.

        Raises:
            MotionFormatError: When the stored text is not a valid motion (a damaged library).
        """
        return motion_from_json(self.motion_json, source=f"library entry {self.reference} ({self.robot})")

    def summary(self) -> EntrySummary:
        """The entry's line in the listing.

        Returns:
            The summary.
        """
        return EntrySummary(
            name=self.name,
            version=self.version,
            scenario=self.scenario,
            robot=self.robot,
            duration_s=self.duration_s,
            created=self.created,
            motion_sha256=self.motion_sha256,
            validated=self.validated,
            checked=self.checked,
        )

    def to_summary_dict(self) -> dict[str, Any]:
        """The entry's line in the listing as a JSON-compatible dict (:meth:`EntrySummary.to_dict`).

        Returns:
            The dict.
        """
        return self.summary().to_dict()

    def to_metadata_dict(self) -> dict[str, Any]:
        """Everything about the entry but the motion and scenario texts, JSON-compatible.

        Returns:
            The summary fields plus ``n_samples``, ``scenario_sha256``, ``plan_key``, ``has_scenario_text``,
            ``provenance`` and ``validation``.
        """
        return {
            **self.to_summary_dict(),
            "n_samples": self.n_samples,
            "scenario_sha256": self.scenario_sha256,
            "plan_key": self.plan_key,
            "has_scenario_text": self.scenario_text is not None,
            "provenance": self.provenance,
            "validation": self.validation,
        }
