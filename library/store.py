"""The motion library: a persistent, versioned store of validated motions (SQLite).

Where the library lives (:func:`resolve_library_path`): the path given to :class:`Library` (the command line's
``--library PATH``), else the environment variable ``CAIRN_LIBRARY``, else the per-user location
``$XDG_DATA_HOME/cairn/library.sqlite3``, where an unset, empty or relative ``XDG_DATA_HOME`` means
``~/.local/share`` (the XDG base directory rule). Missing parent folders are created. Nothing but this module
opens the database.

Entries are addressed by name (``[A-Za-z0-9_.-]+``). Storing a name again adds a version: ``name@1``,
``name@2``, ...; the bare name means the latest version. Version numbers are never reused, not even after
every version of a name was removed, so ``name@3`` always means the same motion. Each entry keeps the motion's
``cairn.motion/1`` JSON text exactly as :func:`~library.motion.motion_to_json` writes it (returned without
re-parsing, see :attr:`Entry.motion_json`), its sha256, the scenario's name, content sha256 and TOML text
(when known), the robot, the duration, the provenance, the validation summary, an optional ``plan_key`` (the
service's cache key: same scenario content, settings and seed) and the creation time (UTC, ISO 8601).

Validation before storing (:meth:`Library.store`): first the format (a :class:`~library.motion.Motion`, or a
dict or JSON text that must parse strictly), then, when the scenario is known, the static-stability validator;
an invalid motion raises :class:`~library.errors.MotionRejectedError` with the validator's reasons and nothing
is written. The scenario is known when the caller gives it (a :class:`~scenarios.model.Scenario` or its TOML
text), or when the motion names a packaged scenario whose content sha256 equals the ``scenario_sha256`` of the
motion's provenance (as every plan of a packaged scenario does). Otherwise the motion is stored with the
validation summary ``{"validated": false, ...}`` saying why it was not validated.

Concurrency and durability: the database is in WAL mode, so readers never block the writer nor the writer the
readers, and several processes may read and write at once; a writer waits up to ``busy_timeout_s`` (10 s by
default) for another. Every write is one ``BEGIN IMMEDIATE`` transaction, so a process killed in the middle of
a write leaves the library exactly as it was before that write. ``synchronous=FULL``: WAL with ``NORMAL``
would also survive a killed process, but could lose the latest commits on a power cut; a stored plan costs
seconds of planning and ``cairn plan`` reports it stored, so each commit syncs the WAL (about a millisecond,
nothing next to planning; reads are unaffected). Within one process a :class:`Library` holds one connection
(``check_same_thread=False``) guarded by a lock, so one object may be shared between threads (e.g. a service's
zenoh callback and its planning worker); the motion validation of :meth:`Library.store` runs outside the lock.

The schema is versioned with ``PRAGMA user_version`` (:data:`SCHEMA_VERSION`) and the file is marked as a
cairn library with ``PRAGMA application_id`` (:data:`APPLICATION_ID`); an empty or new file gets the schema,
and a file that is not an SQLite database, an SQLite database of something else, a corrupt one or one written
by a newer cairn is a :class:`~library.errors.StoreError` naming the file.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import hashlib
import json
import math
import os
import re
import sqlite3
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from library.errors import (
    MotionFormatError,
    MotionMismatchError,
    MotionNotFoundError,
    MotionRejectedError,
    ReferenceFormatError,
    StoreError,
)
from library.motion import (
    Motion,
    load_motion,
    motion_from_dict,
    motion_from_json,
    motion_to_json,
    write_text_atomically,
)
from library.validator import validate_motion
from scenarios.errors import ScenarioError
from scenarios.model import Scenario
from scenarios.reader import packaged_scenario_names, packaged_scenario_path, parse_scenario

__all__ = [
    "APPLICATION_ID",
    "DEFAULT_BUSY_TIMEOUT_S",
    "ENV_VAR",
    "SCHEMA_VERSION",
    "Entry",
    "EntrySummary",
    "Library",
    "check_name",
    "default_library_path",
    "format_reference",
    "parse_reference",
    "resolve_library_path",
]

ENV_VAR = "CAIRN_LIBRARY"
"""The environment variable naming the library file when no path is given."""

SCHEMA_VERSION = 1
"""The schema version this module reads and writes (``PRAGMA user_version``)."""

APPLICATION_ID = 0x6361726E
"""``PRAGMA application_id`` of a cairn library (the bytes ``carn``)."""

DEFAULT_BUSY_TIMEOUT_S = 10.0
"""How long a write waits for another process's write to finish [s]."""

NAME_PATTERN = re.compile(r"[A-Za-z0-9_.-]+")
"""What an entry name must match (in full); the same rule as a motion's ``name``."""

_MAX_VERSION = 2**63 - 1
_SHA256 = re.compile(r"[0-9a-f]{64}")
_VERSION = re.compile(r"[0-9]+")
_REFERENCE_FORM = f"NAME or NAME@VERSION, NAME matching {NAME_PATTERN.pattern} and VERSION a positive integer"

# Small columns first: a row's leading bytes hold them, so listing never reads the large texts at the end.
_SCHEMA = (
    """
    CREATE TABLE names (
        name TEXT PRIMARY KEY NOT NULL,
        last_version INTEGER NOT NULL CHECK (last_version >= 1)
    ) WITHOUT ROWID
    """,
    """
    CREATE TABLE entries (
        name TEXT NOT NULL REFERENCES names (name),
        version INTEGER NOT NULL CHECK (version >= 1),
        scenario TEXT NOT NULL,
        robot TEXT NOT NULL,
        duration_s REAL NOT NULL,
        n_samples INTEGER NOT NULL,
        created TEXT NOT NULL,
        validated INTEGER NOT NULL CHECK (validated IN (0, 1)),
        motion_sha256 TEXT NOT NULL,
        scenario_sha256 TEXT,
        plan_key TEXT,
        provenance_json TEXT NOT NULL,
        validation_json TEXT NOT NULL,
        scenario_text TEXT,
        motion_json TEXT NOT NULL,
        PRIMARY KEY (name, version)
    )
    """,
    "CREATE INDEX entries_by_plan_key ON entries (plan_key)",
)
_SUMMARY_COLUMNS = (
    "name",
    "version",
    "scenario",
    "robot",
    "duration_s",
    "created",
    "motion_sha256",
    "validated",
)
_ENTRY_COLUMNS = (
    "name",
    "version",
    "scenario",
    "robot",
    "duration_s",
    "n_samples",
    "created",
    "motion_sha256",
    "scenario_sha256",
    "plan_key",
    "provenance_json",
    "validation_json",
    "scenario_text",
    "motion_json",
)
_SELECT_ENTRY = f"SELECT {', '.join(_ENTRY_COLUMNS)} FROM entries"


def check_name(name: object) -> str:
    """Checks a motion entry name.

    Args:
        name: The name.

    Returns:
        The name.

    Raises:
        ReferenceFormatError: When it is not a string matching ``[A-Za-z0-9_.-]+``.
    """
    if not isinstance(name, str):
        raise ReferenceFormatError(
            f"bad motion name {name!r}: got {type(name).__name__}, expected a string matching "
            f"{NAME_PATTERN.pattern}",
            reference=name,
        )
    if not NAME_PATTERN.fullmatch(name):
        what = "it is empty" if not name else "it has characters outside [A-Za-z0-9_.-]"
        raise ReferenceFormatError(
            f"bad motion name {name!r}: {what}; expected a name matching {NAME_PATTERN.pattern}",
            reference=name,
        )
    return name


def parse_reference(reference: object) -> tuple[str, int | None]:
    """Splits a motion reference into its name and version.

    Args:
        reference: ``NAME`` (the latest version) or ``NAME@VERSION``, e.g. ``"stepping_stones@3"``.

    Returns:
        ``(name, version)``, the version ``None`` for a bare name.

    Raises:
        ReferenceFormatError: When the reference is not a string of that form, naming what is wrong.
    """

    def bad(what: str) -> ReferenceFormatError:
        return ReferenceFormatError(
            f"bad motion reference {reference!r}: {what}; expected {_REFERENCE_FORM}", reference=reference
        )

    if not isinstance(reference, str):
        raise bad(f"got {type(reference).__name__}")
    if not reference:
        raise bad("it is empty")
    name, at, version_text = reference.partition("@")
    if not name:
        raise bad("the name is empty")
    if not NAME_PATTERN.fullmatch(name):
        raise bad(f"the name {name!r} has characters outside [A-Za-z0-9_.-]")
    if not at:
        return name, None
    if not version_text:
        raise bad("the version after '@' is empty")
    if not _VERSION.fullmatch(version_text):
        raise bad(f"the version {version_text!r} is not a positive integer")
    version = int(version_text)
    if not 1 <= version <= _MAX_VERSION:
        raise bad(f"the version {version_text} is out of range 1 to 2^63-1")
    return name, version


def format_reference(name: str, version: int | None = None) -> str:
    """The reference text of a name and version: ``name@version``, or the bare name.

    Args:
        name: The entry name.
        version: The version, or ``None`` for the latest.

    Returns:
        The reference.
    """
    return name if version is None else f"{name}@{version}"


def default_library_path(environ: Mapping[str, str] | None = None) -> Path:
    """The per-user library location: ``$XDG_DATA_HOME/cairn/library.sqlite3``.

    Args:
        environ: The environment; ``os.environ`` when ``None``.

    Returns:
        The path; ``~/.local/share/cairn/library.sqlite3`` when ``XDG_DATA_HOME`` is unset, empty or relative.
    """
    environ = os.environ if environ is None else environ
    data_home = environ.get("XDG_DATA_HOME", "")
    base = (
        Path(data_home) if data_home and Path(data_home).is_absolute() else Path.home() / ".local" / "share"
    )
    return base / "cairn" / "library.sqlite3"


def resolve_library_path(path: str | Path | None = None, environ: Mapping[str, str] | None = None) -> Path:
    """Where the library is: the given path, else ``$CAIRN_LIBRARY``, else :func:`default_library_path`.

    Args:
        path: An explicit path (``~`` is expanded), or ``None``.
        environ: The environment; ``os.environ`` when ``None``.

    Returns:
        The absolute path of the library file.
    """
    environ = os.environ if environ is None else environ
    if path is None or str(path) == "":
        chosen = environ.get(ENV_VAR, "")
        resolved = Path(chosen) if chosen else default_library_path(environ)
    else:
        resolved = Path(path)
    return resolved.expanduser().absolute()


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


def _check_common(owner: str, item: Entry | EntrySummary) -> None:
    """The checks that :class:`Entry` and :class:`EntrySummary` share."""
    _check_pattern(owner, "name", item.name, NAME_PATTERN)
    if (
        isinstance(item.version, bool)
        or not isinstance(item.version, int)
        or not 1 <= item.version <= _MAX_VERSION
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
        version: Its version (1, 2, ...).
        scenario: The name of the scenario the motion was planned for.
        robot: The robot model id.
        duration_s: The motion's duration [s].
        created: When the entry was stored, UTC, ISO 8601 (e.g. ``2025-01-31T12:00:00.000Z``).
        motion_sha256: The sha256 hex digest of the motion's JSON text (:attr:`Entry.motion_json`).
        validated: Whether the motion was validated against its scenario before it was stored.
    """

    name: str
    version: int
    scenario: str
    robot: str
    duration_s: float
    created: str
    motion_sha256: str
    validated: bool

    def __post_init__(self) -> None:
        _check_common("EntrySummary", self)
        if not isinstance(self.validated, bool | int):
            raise ValueError(f"EntrySummary.validated: expected a boolean, got {self.validated!r}")
        object.__setattr__(self, "validated", bool(self.validated))

    @property
    def reference(self) -> str:
        """The entry's full reference, ``name@version``."""
        return format_reference(self.name, self.version)

    def to_dict(self) -> dict[str, Any]:
        """The summary as a JSON-compatible dict, the service's answer to a list query.

        Returns:
            ``name``, ``version``, ``reference``, ``scenario``, ``robot``, ``duration_s``, ``created``,
            ``motion_sha256`` and ``validated``.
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
        }


@dataclass(frozen=True)
class Entry:
    """A stored motion and what the library knows about it.

    The motion is kept as its JSON text and parsed only on request (:meth:`motion`), so that serving it costs
    no parsing. ``provenance`` and ``validation`` are parsed from their JSON text on each access (fresh
    dicts).

    Attributes:
        name: The entry's name (equal to the stored motion's ``name``).
        version: Its version (1, 2, ...).
        scenario: The name of the scenario the motion was planned for.
        robot: The robot model id.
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

    def __post_init__(self) -> None:
        _check_common("Entry", self)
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
        """The entry's full reference, ``name@version``."""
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
        return motion_from_json(self.motion_json, source=f"library entry {self.reference}")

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


@dataclass(frozen=True)
class _Prepared:
    """A checked, validated motion ready to be written, everything but the version and creation time."""

    name: str
    scenario: str
    robot: str
    duration_s: float
    n_samples: int
    validated: bool
    motion_sha256: str
    scenario_sha256: str | None
    plan_key: str | None
    provenance_json: str
    validation_json: str
    scenario_text: str | None
    motion_json: str


class Library:
    """The motion library: a versioned store of motions in an SQLite file.

    Use it as a context manager, or call :meth:`close`. One object may be shared between threads; several
    processes may open the same file at once (see the module docstring).

    Attributes:
        path: The library file.
    """

    def __init__(
        self, path: str | Path | None = None, *, busy_timeout_s: float = DEFAULT_BUSY_TIMEOUT_S
    ) -> None:
        """Opens the library, creating the file and its schema when missing.

        Args:
            path: The library file; ``$CAIRN_LIBRARY``, else the per-user location, when ``None`` (see
                :func:`resolve_library_path`).
            busy_timeout_s: How long to wait for another process's write [s].

        Raises:
            StoreError: When the file cannot be created or opened, is not a cairn library, is corrupt, or was
                written by a newer cairn.
            ValueError: When ``busy_timeout_s`` is not a positive finite number.
        """
        if not (
            isinstance(busy_timeout_s, int | float) and math.isfinite(busy_timeout_s) and busy_timeout_s > 0
        ):
            raise ValueError(f"busy_timeout_s: expected a positive number of seconds, got {busy_timeout_s!r}")
        self.path = resolve_library_path(path)
        self._busy_timeout_s = float(busy_timeout_s)
        self._lock = threading.RLock()
        self._connection: sqlite3.Connection | None = self._open()

    def __repr__(self) -> str:
        state = "closed" if self._connection is None else "open"
        return f"Library({str(self.path)!r}, {state})"

    def __enter__(self) -> Library:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._connection is None

    def close(self) -> None:
        """Closes the database connection; further calls on this object raise :class:`StoreError`.

        Closing twice is harmless.
        """
        with self._lock:
            if self._connection is not None:
                self._connection.close()
                self._connection = None

    # -- writing -------------------------------------------------------------------------------------------

    def store(
        self,
        motion: Motion | Mapping[str, Any] | str,
        scenario: Scenario | None = None,
        *,
        name: str | None = None,
        plan_key: str | None = None,
        scenario_text: str | None = None,
    ) -> Entry:
        """Validates a motion and stores it as the next version of its name.

        Args:
            motion: The motion: a :class:`Motion`, a ``cairn.motion/1`` dict or its JSON text.
            scenario: The scenario it was planned for, to validate against. When ``None``, the scenario is
                parsed from ``scenario_text`` if given, else it is the packaged scenario the motion names if
                that scenario's content sha256 equals the provenance's ``scenario_sha256``; otherwise the
                motion is stored unvalidated (``{"validated": false}``).
            name: The entry name; the motion's ``name`` when ``None``. A different name renames the stored
                motion (its ``name`` field) so that entry and motion agree.
            plan_key: The service's cache key of this plan, or ``None``.
            scenario_text: The scenario's TOML text, kept with the entry; read from ``scenario.source`` when
                ``None`` and that file still has the scenario's content sha256.

        Returns:
            The new entry.

        Raises:
            MotionFormatError: When ``motion`` is not a valid motion (nothing is written).
            ReferenceFormatError: When ``name`` is not a valid entry name.
            ScenarioError: When ``scenario_text`` is not a valid scenario.
            MotionMismatchError: When the motion names another scenario than the one given.
            MotionRejectedError: When the validator finds the motion invalid on its scenario (nothing is
                written); carries the report.
            RobotModelError: When the scenario's robot model cannot be loaded.
            StoreError: When the database cannot be written.
            ValueError: When ``plan_key`` is empty or not a string, or ``scenario_text`` is not the text of
                ``scenario``.
        """
        prepared = self._prepare(motion, scenario, name=name, plan_key=plan_key, scenario_text=scenario_text)
        return self._insert(prepared)

    def import_file(
        self, path: str | Path, scenario: Scenario | None = None, *, name: str | None = None
    ) -> Entry:
        """Reads a ``cairn.motion/1`` file strictly and stores it (see :meth:`store`).

        Args:
            path: The motion file.
            scenario: The scenario to validate against (see :meth:`store`).
            name: The entry name; the motion's ``name`` when ``None``.

        Returns:
            The new entry.

        Raises:
            MotionFormatError: When the file is missing, unreadable or not a valid motion.
            MotionRejectedError: When the motion is invalid on its scenario. See :meth:`store` for the rest.
        """
        return self.store(load_motion(path), scenario, name=name)

    def remove(self, reference: str) -> int:
        """Removes an entry: every version of a bare name, or the one version of ``name@V``.

        Version numbers of removed entries are not reused.

        Args:
            reference: ``NAME`` or ``NAME@VERSION``.

        Returns:
            The number of entries removed (at least 1).

        Raises:
            ReferenceFormatError: When the reference is malformed.
            MotionNotFoundError: When no entry matches; lists close names.
            StoreError: When the database cannot be written.
        """
        name, version = parse_reference(reference)
        with self._transaction("remove " + reference) as connection:
            if version is None:
                cursor = connection.execute("DELETE FROM entries WHERE name = ?", (name,))
            else:
                cursor = connection.execute(
                    "DELETE FROM entries WHERE name = ? AND version = ?", (name, version)
                )
            removed = cursor.rowcount
        if removed == 0:
            raise self._not_found(name, version)
        return removed

    def export(self, reference: str, path: str | Path) -> Path:
        """Writes a stored motion to a ``cairn.motion/1`` file, atomically (a temporary file, then a rename).

        Args:
            reference: ``NAME`` or ``NAME@VERSION``.
            path: The file; its folder must exist. An existing file is replaced.

        Returns:
            The path written.

        Raises:
            ReferenceFormatError: When the reference is malformed.
            MotionNotFoundError: When no entry matches.
            OSError: When the file cannot be written (no partial file is left behind).
        """
        entry = self.get(reference)
        return write_text_atomically(path, entry.motion_json)

    # -- reading -------------------------------------------------------------------------------------------

    def get(self, reference: str) -> Entry:
        """Looks an entry up, without parsing its motion.

        Args:
            reference: ``NAME`` (the latest version) or ``NAME@VERSION``.

        Returns:
            The entry; its :attr:`Entry.motion_json` is the stored text.

        Raises:
            ReferenceFormatError: When the reference is malformed.
            MotionNotFoundError: When no entry matches; lists close names (or the versions of the name).
            StoreError: When the database cannot be read or the row is damaged.
        """
        name, version = parse_reference(reference)
        if version is None:
            rows = self._query(f"{_SELECT_ENTRY} WHERE name = ? ORDER BY version DESC LIMIT 1", (name,))
        else:
            rows = self._query(f"{_SELECT_ENTRY} WHERE name = ? AND version = ?", (name, version))
        if not rows:
            raise self._not_found(name, version)
        return self._entry(rows[0])

    def motion(self, reference: str) -> Motion:
        """The motion of an entry, parsed.

        Args:
            reference: ``NAME`` (the latest version) or ``NAME@VERSION``.

        Returns:
            The motion.

        Raises:
            ReferenceFormatError: When the reference is malformed.
            MotionNotFoundError: When no entry matches.
            StoreError: When the database cannot be read.
        """
        return self.get(reference).motion()

    def find_by_plan_key(self, plan_key: str) -> Entry | None:
        """The latest stored entry with a plan key (the service's plan cache).

        Args:
            plan_key: The key given to :meth:`store`.

        Returns:
            The most recently stored entry with that key, or ``None``.

        Raises:
            StoreError: When the database cannot be read.
        """
        rows = self._query(f"{_SELECT_ENTRY} WHERE plan_key = ? ORDER BY rowid DESC LIMIT 1", (plan_key,))
        return self._entry(rows[0]) if rows else None

    def list(self) -> list[EntrySummary]:
        """Every entry, ordered by name, then version.

        Returns:
            The summaries.

        Raises:
            StoreError: When the database cannot be read.
        """
        rows = self._query(f"SELECT {', '.join(_SUMMARY_COLUMNS)} FROM entries ORDER BY name, version")
        try:
            return [EntrySummary(*row) for row in rows]
        except ValueError as error:
            raise StoreError(f"a damaged entry: {error}", path=str(self.path)) from error

    def names(self) -> list[str]:
        """The names that have at least one stored version, sorted.

        Returns:
            The names.

        Raises:
            StoreError: When the database cannot be read.
        """
        return [row[0] for row in self._query("SELECT DISTINCT name FROM entries ORDER BY name")]

    def integrity_check(self) -> str:
        """Runs SQLite's integrity check over the whole file.

        Returns:
            ``"ok"`` when the database is sound, else SQLite's findings, one per line.

        Raises:
            StoreError: When the database cannot be read at all.
        """
        return "\n".join(str(row[0]) for row in self._query("PRAGMA integrity_check"))

    # -- internals -----------------------------------------------------------------------------------------

    def _open(self) -> sqlite3.Connection:
        where = str(self.path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise StoreError(
                f"cannot create its folder {self.path.parent}: {error.strerror or error}", path=where
            ) from error
        if self.path.is_dir():
            raise StoreError("is a folder, expected a cairn library file (SQLite)", path=where)
        try:
            connection = sqlite3.connect(
                self.path, timeout=self._busy_timeout_s, isolation_level=None, check_same_thread=False
            )
        except sqlite3.Error as error:
            raise self._error(error, "cannot open") from error
        try:
            connection.execute(f"PRAGMA busy_timeout = {round(self._busy_timeout_s * 1000)}")
            self._configure(connection)
            self._ensure_schema(connection)
        except sqlite3.Error as error:
            connection.close()
            raise self._error(error, "cannot open") from error
        except BaseException:
            connection.close()
            raise
        return connection

    def _configure(self, connection: sqlite3.Connection) -> None:
        mode = connection.execute("PRAGMA journal_mode").fetchall()[0][0]
        if str(mode).lower() != "wal":
            mode = self._switch_to_wal(connection)
            if str(mode).lower() != "wal":
                raise StoreError(
                    f"cannot switch to write-ahead logging (the journal mode stays {mode!r}); expected a "
                    "file on a local file system",
                    path=str(self.path),
                )
        connection.execute("PRAGMA synchronous = FULL")
        connection.execute("PRAGMA foreign_keys = ON")

    def _switch_to_wal(self, connection: sqlite3.Connection) -> str:
        """Switches a new file to WAL; several processes opening it at once may find it busy.

        Changing the journal mode can fail with "database is locked" without waiting for the busy
        timeout, so it is retried until the timeout has passed.
        """
        deadline = time.monotonic() + self._busy_timeout_s
        delay = 0.005
        while True:
            try:
                return str(connection.execute("PRAGMA journal_mode = WAL").fetchall()[0][0])
            except sqlite3.OperationalError as error:
                busy = "locked" in str(error) or "busy" in str(error)
                if not busy or time.monotonic() > deadline:
                    raise
                time.sleep(delay)
                delay = min(2 * delay, 0.2)

    def _ensure_schema(self, connection: sqlite3.Connection) -> None:
        if self._header(connection) == (APPLICATION_ID, SCHEMA_VERSION):
            return
        connection.execute("BEGIN IMMEDIATE")
        try:
            application_id, schema_version = self._header(connection)
            objects = connection.execute("SELECT count(*) FROM sqlite_master").fetchall()[0][0]
            if (application_id, schema_version) == (APPLICATION_ID, SCHEMA_VERSION):
                pass  # another process created it meanwhile
            elif application_id == 0 and schema_version == 0 and objects == 0:
                for statement in _SCHEMA:
                    connection.execute(statement)
                connection.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                connection.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            elif application_id != APPLICATION_ID:
                raise StoreError(
                    f"not a cairn library: an SQLite database of something else (application_id "
                    f"{application_id:#x}, {objects} schema objects); expected a cairn library "
                    f"(application_id {APPLICATION_ID:#x}) or a new or empty file",
                    path=str(self.path),
                )
            elif schema_version > SCHEMA_VERSION:
                raise StoreError(
                    f"written by a newer cairn (schema version {schema_version}); this cairn reads schema "
                    f"version {SCHEMA_VERSION}",
                    path=str(self.path),
                )
            else:
                raise StoreError(
                    f"unknown schema version {schema_version}; expected {SCHEMA_VERSION}", path=str(self.path)
                )
            connection.execute("COMMIT")
        except BaseException:
            connection.execute("ROLLBACK")
            raise

    @staticmethod
    def _header(connection: sqlite3.Connection) -> tuple[int, int]:
        application_id = connection.execute("PRAGMA application_id").fetchall()[0][0]
        schema_version = connection.execute("PRAGMA user_version").fetchall()[0][0]
        return int(application_id), int(schema_version)

    def _live(self) -> sqlite3.Connection:
        if self._connection is None:
            raise StoreError("the library is closed", path=str(self.path))
        return self._connection

    def _error(self, error: sqlite3.Error, doing: str) -> StoreError:
        """A :class:`StoreError` for an SQLite error, saying what it means for the user."""
        text = str(error)
        if isinstance(error, sqlite3.DatabaseError) and (
            "not a database" in text or "malformed" in text or "corrupt" in text
        ):
            detail = f"not a cairn library or corrupt ({text}); expected an SQLite database made by cairn"
        elif "locked" in text or "busy" in text:
            detail = f"busy: another process held it longer than {self._busy_timeout_s:g} s ({text})"
        else:
            detail = text
        return StoreError(f"{doing}: {detail}", path=str(self.path))

    def _query(self, sql: str, parameters: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        """Runs one read statement (its own read transaction) and returns every row."""
        with self._lock:
            connection = self._live()
            try:
                return connection.execute(sql, parameters).fetchall()
            except sqlite3.Error as error:
                raise self._error(error, "cannot read") from error

    @contextmanager
    def _transaction(self, doing: str) -> Iterator[sqlite3.Connection]:
        """One write transaction (``BEGIN IMMEDIATE``): committed when the block ends, else rolled back."""
        with self._lock:
            connection = self._live()
            try:
                connection.execute("BEGIN IMMEDIATE")
            except sqlite3.Error as error:
                raise self._error(error, f"cannot {doing}") from error
            try:
                yield connection
                connection.execute("COMMIT")
            except BaseException as failure:
                with contextlib.suppress(sqlite3.Error):  # SQLite may have rolled back already (I/O error)
                    connection.execute("ROLLBACK")
                if isinstance(failure, sqlite3.Error):
                    raise self._error(failure, f"cannot {doing}") from failure
                raise

    def _prepare(
        self,
        motion: Motion | Mapping[str, Any] | str,
        scenario: Scenario | None,
        *,
        name: str | None,
        plan_key: str | None,
        scenario_text: str | None,
    ) -> _Prepared:
        """Checks and validates a motion, outside any transaction: all that :meth:`store` does but writing."""
        motion = _as_motion(motion)
        entry_name = motion.name if name is None else check_name(name)
        if entry_name != motion.name:
            motion = dataclasses.replace(motion, name=entry_name)
        if plan_key is not None and (not isinstance(plan_key, str) or not plan_key):
            raise ValueError(f"plan_key: expected a non-empty string or None, got {plan_key!r}")
        if scenario_text is not None and not isinstance(scenario_text, str):
            raise ValueError(f"scenario_text: expected TOML text or None, got {type(scenario_text).__name__}")
        try:
            motion_json = motion_to_json(motion)
        except ValueError as error:
            raise MotionFormatError(
                str(error), source=f"motion {entry_name!r}", field="provenance"
            ) from error
        scenario, scenario_text, why_unknown = _known_scenario(motion, scenario, scenario_text)
        if scenario is None:
            validation: dict[str, Any] = {"validated": False, "valid": None, "reason": why_unknown}
        else:
            if motion.scenario != scenario.name:
                raise MotionMismatchError(
                    f"motion {entry_name!r} was planned for scenario {motion.scenario!r}, not for the "
                    f"scenario given, {scenario.name!r}; expected the motion's own scenario"
                )
            report = validate_motion(motion, scenario)
            if not report.valid:
                raise MotionRejectedError(entry_name, report)
            validation = {"validated": True, **report.to_dict()}
        scenario_sha256 = None
        if scenario_text is not None:
            scenario_sha256 = _sha256(scenario_text)
        elif scenario is not None and _SHA256.fullmatch(scenario.content_sha256):
            scenario_sha256 = scenario.content_sha256
        return _Prepared(
            name=entry_name,
            scenario=motion.scenario,
            robot=motion.robot,
            duration_s=float(motion.duration),
            n_samples=int(motion.n_samples),
            validated=scenario is not None,
            motion_sha256=_sha256(motion_json),
            scenario_sha256=scenario_sha256,
            plan_key=plan_key,
            provenance_json=json.dumps(motion.provenance, allow_nan=False),
            validation_json=json.dumps(validation, allow_nan=False),
            scenario_text=scenario_text,
            motion_json=motion_json,
        )

    def _insert(self, prepared: _Prepared, before_commit: Callable[[], None] | None = None) -> Entry:
        """Writes a prepared motion as the next version of its name, in one transaction.

        Args:
            prepared: The motion, checked and validated by :meth:`_prepare`.
            before_commit: Called inside the transaction after the rows are written (tests use it to kill a
                writer in the middle of a write).

        Returns:
            The new entry.
        """
        with self._transaction(f"store {prepared.name!r}") as connection:
            created = datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")
            version = connection.execute(
                "INSERT INTO names (name, last_version) VALUES (?, 1) "
                "ON CONFLICT (name) DO UPDATE SET last_version = last_version + 1 RETURNING last_version",
                (prepared.name,),
            ).fetchall()[0][0]
            values = {
                **{field.name: getattr(prepared, field.name) for field in dataclasses.fields(prepared)},
                "version": version,
                "created": created,
            }
            columns = (*_ENTRY_COLUMNS, "validated")
            connection.execute(
                f"INSERT INTO entries ({', '.join(columns)}) VALUES ({', '.join('?' * len(columns))})",
                tuple(values[column] for column in columns),
            )
            if before_commit is not None:
                before_commit()
        return Entry(**{column: values[column] for column in _ENTRY_COLUMNS})

    def _entry(self, row: tuple[Any, ...]) -> Entry:
        try:
            return Entry(*row)
        except ValueError as error:
            raise StoreError(f"a damaged entry: {error}", path=str(self.path)) from error

    def _not_found(self, name: str, version: int | None) -> MotionNotFoundError:
        reference = format_reference(name, version)
        versions = [
            row[0]
            for row in self._query("SELECT version FROM entries WHERE name = ? ORDER BY version", (name,))
        ]
        if versions:
            listed = ", ".join(str(v) for v in versions)
            return MotionNotFoundError(
                f"no version {version} of motion {name!r} in the library {self.path}; it has version"
                f"{'s' if len(versions) > 1 else ''} {listed}",
                reference=reference,
                available=tuple(format_reference(name, v) for v in versions),
            )
        names = self.names()
        close = tuple(difflib.get_close_matches(name, names, n=5, cutoff=0.6))
        if not names:
            detail = "the library is empty"
        else:
            shown = ", ".join(names[:20]) + (f" and {len(names) - 20} more" if len(names) > 20 else "")
            hint = f"did you mean {' or '.join(repr(n) for n in close)}? " if close else ""
            detail = f"{hint}stored names: {shown}"
        return MotionNotFoundError(
            f"no motion named {name!r} in the library {self.path}; {detail}",
            reference=reference,
            close_matches=close,
            available=tuple(names),
        )


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _as_motion(value: object) -> Motion:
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


def _known_scenario(
    motion: Motion, scenario: Scenario | None, scenario_text: str | None
) -> tuple[Scenario | None, str | None, str]:
    """The scenario to validate against and its text, or ``None`` and why it is not known.

    Returns:
        ``(scenario, scenario_text, why_unknown)``.
    """
    if scenario is None and scenario_text is not None:
        return (
            parse_scenario(scenario_text, source=f"<scenario text of motion {motion.name!r}>"),
            scenario_text,
            "",
        )
    if scenario is not None:
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario: expected a Scenario or None, got {type(scenario).__name__}")
        if scenario_text is None:
            scenario_text = _source_text(scenario)
        elif scenario.content_sha256 and _sha256(scenario_text) != scenario.content_sha256:
            raise ValueError(
                f"scenario_text is not the text of scenario {scenario.name!r} (sha256 "
                f"{_sha256(scenario_text)} != {scenario.content_sha256}); expected the TOML text the "
                "scenario was read from"
            )
        return scenario, scenario_text, ""
    claimed = motion.provenance.get("scenario_sha256")
    if motion.scenario not in packaged_scenario_names():
        return None, None, f"no scenario given, and {motion.scenario!r} is not a packaged scenario"
    path = packaged_scenario_path(motion.scenario)
    try:
        text = path.read_text(encoding="utf-8")
        packaged = parse_scenario(text, source=str(path))
    except (OSError, UnicodeDecodeError, ScenarioError):
        return None, None, f"no scenario given, and the packaged scenario {motion.scenario!r} cannot be read"
    if claimed != packaged.content_sha256:
        return (
            None,
            None,
            f"no scenario given, and the motion's provenance scenario_sha256 ({claimed!r}) is not that of "
            f"the packaged scenario {motion.scenario!r}",
        )
    return packaged, text, ""


def _source_text(scenario: Scenario) -> str | None:
    """The text of the file a scenario was read from, if that file still has the scenario's content."""
    if not scenario.content_sha256 or scenario.source.startswith("<"):
        return None
    try:
        text = Path(scenario.source).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    return text if _sha256(text) == scenario.content_sha256 else None
