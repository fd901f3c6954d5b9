"""The motion library: a persistent, versioned store of validated motions (SQLite).

Where the library lives (:func:`resolve_library_path`): the path given to :class:`Library` (the command line's
``--library PATH``), else the environment variable ``CAIRN_LIBRARY``, else the per-user location
``$XDG_DATA_HOME/cairn/library.sqlite3``, where an unset, empty or relative ``XDG_DATA_HOME`` means
``~/.local/share`` (the XDG base directory rule). Nothing but this module opens the database.

Opening (:class:`Library`): by default a missing file is created with its missing parent folders;
``create=False`` raises :class:`~library.errors.LibraryNotFoundError` instead ("no library at PATH"), and
``read_only=True`` never creates, migrates nor changes anything. A file that is not writable, or whose folder
is not (``os.access``), is opened read-only even without ``read_only=True``, so a read-only library can still
be listed and served: with SQLite's ``mode=ro``, or as ``immutable`` when its folder cannot hold the WAL index
and no write-ahead log is pending (a writable file opened ``read_only=True`` gets ``PRAGMA query_only``
instead, so that its WAL files are cleaned up as usual). A write to a read-only library raises
:class:`~library.errors.ReadOnlyLibraryError` ("the library at PATH is read-only") before any work is done.

Entries are addressed by name (``[A-Za-z0-9_.-]+``). Storing a name again adds a version: ``name@1``,
``name@2``, ...; the bare name means the latest version. Version numbers are never reused, not even after
every version of a name was removed, so ``name@3`` always means the same motion. Each entry keeps the motion's
``cairn.motion/1`` JSON text exactly as :func:`~library.motion.motion_to_json` writes it (returned without
re-parsing, see :attr:`Entry.motion_json`), its sha256, the scenario's name, content sha256 and TOML text
(when known), the robot, the duration, the provenance, the validation summary, an optional ``plan_key`` (the
service's cache key: same scenario content, settings and seed) and the creation time (UTC, ISO 8601).

Validation before storing (:meth:`Library.store`): first the format (a :class:`~library.motion.Motion`, or a
dict or JSON text that must parse strictly), then the static-stability validator on the motion's scenario:
the one the caller gives (a :class:`~scenarios.model.Scenario`, whose TOML text :attr:`Scenario.text
<scenarios.model.Scenario.text>` is stored with the entry, or, for a caller without one, that text), else the
packaged scenario the motion names (even when the provenance's ``scenario_sha256`` differs: the motion is then
checked on the packaged scenario as it is now). A motion is validated once: a caller that already validated it
(the planner validates every plan) gives its :class:`~library.validator.ValidationReport` (``report=``), which
is taken instead when it was made of this motion's content on this scenario's content with the default
thresholds, and refused otherwise (:class:`~library.errors.ReportMismatchError`, naming what differs, nothing
written). Only a motion that passed is *checked* (:attr:`Entry.checked`), and by
default only checked motions are stored: an invalid motion raises :class:`~library.errors.MotionRejectedError`
with the validator's reasons, a motion whose scenario is not known raises
:class:`~library.errors.MotionUncheckedError`, and nothing is written. ``unchecked=True`` stores such a motion
anyway, flagged ``checked = false``, with the validation summary saying why (the validator's report when it
ran, else ``{"validated": false, "valid": null, "reason": ...}``); consumers that execute motions
(``cairn run``) refuse unchecked ones unless told otherwise.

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
by a newer cairn is a :class:`~library.errors.StoreError` naming the file. Schema 1 (before the ``checked``
column) is migrated to schema 2 when the file is opened for writing, in one transaction: the entries table is
rebuilt with the new column (small columns first, rowids kept) and ``checked`` is set to ``validated``, since
schema 1 stored only motions that passed the validator or were not validated at all. A schema-1 file opened
read-only is read as it is, ``checked`` being its ``validated``.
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
from library.motion import (
    Motion,
    load_motion,
    motion_content_sha256,
    motion_from_dict,
    motion_from_json,
    motion_to_json,
    write_text_atomically,
)
from library.provenance import claimed_scenario_sha256
from library.validator import ValidationReport, ValidatorSettings, validate_motion
from scenarios.errors import ScenarioError
from scenarios.model import Scenario
from scenarios.reader import load_scenario, packaged_scenario_names, packaged_scenario_path, parse_scenario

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

SCHEMA_VERSION = 2
"""The schema version this module writes (``PRAGMA user_version``); it also reads (and migrates) version 1."""

APPLICATION_ID = 0x6361726E
"""``PRAGMA application_id`` of a cairn library (the bytes ``carn``)."""

DEFAULT_BUSY_TIMEOUT_S = 10.0
"""How long a write waits for another process's write to finish [s]."""

NAME_PATTERN = re.compile(r"[A-Za-z0-9_.-]+")
"""What an entry name must match (in full); the same rule as a motion's ``name``."""

_MAX_VERSION = 2**63 - 1
_SHA256 = re.compile(r"[0-9a-f]{64}")
_VERSION = re.compile(r"[0-9]+")
_NO_WAL_INDEX = frozenset({"SQLITE_READONLY_DIRECTORY", "SQLITE_CANTOPEN", "SQLITE_READONLY_CANTINIT"})
"""SQLite's errors when a read-only connection cannot create the WAL index (``-shm``) next to the file."""
_REFERENCE_FORM = f"NAME or NAME@VERSION, NAME matching {NAME_PATTERN.pattern} and VERSION a positive integer"

_FIRST_SCHEMA_VERSION = 1
"""The oldest schema version this module reads (it has no ``checked`` column)."""


def _entries_table(table: str) -> str:
    """The ``CREATE TABLE`` statement of the entries table (schema 2) under a name.

    Small columns first: a row's leading bytes hold them, so listing never reads the large texts at the end.
    ``checked`` defaults to false, so a writer that does not know it (none should) cannot add checked rows.
    """
    return f"""
    CREATE TABLE {table} (
        name TEXT NOT NULL REFERENCES names (name),
        version INTEGER NOT NULL CHECK (version >= 1),
        scenario TEXT NOT NULL,
        robot TEXT NOT NULL,
        duration_s REAL NOT NULL,
        n_samples INTEGER NOT NULL,
        created TEXT NOT NULL,
        validated INTEGER NOT NULL CHECK (validated IN (0, 1)),
        checked INTEGER NOT NULL DEFAULT 0 CHECK (checked IN (0, 1)),
        motion_sha256 TEXT NOT NULL,
        scenario_sha256 TEXT,
        plan_key TEXT,
        provenance_json TEXT NOT NULL,
        validation_json TEXT NOT NULL,
        scenario_text TEXT,
        motion_json TEXT NOT NULL,
        PRIMARY KEY (name, version)
    )
    """


_PLAN_KEY_INDEX = "CREATE INDEX entries_by_plan_key ON entries (plan_key)"
_SCHEMA = (
    """
    CREATE TABLE names (
        name TEXT PRIMARY KEY NOT NULL,
        last_version INTEGER NOT NULL CHECK (last_version >= 1)
    ) WITHOUT ROWID
    """,
    _entries_table("entries"),
    _PLAN_KEY_INDEX,
)
_SCHEMA_1_COLUMNS = (
    "rowid",
    "name",
    "version",
    "scenario",
    "robot",
    "duration_s",
    "n_samples",
    "created",
    "validated",
    "motion_sha256",
    "scenario_sha256",
    "plan_key",
    "provenance_json",
    "validation_json",
    "scenario_text",
    "motion_json",
)
"""The columns of schema 1's entries table, all kept by the migration to schema 2."""
_MIGRATE_1_TO_2 = (
    _entries_table("entries_v2"),
    f"INSERT INTO entries_v2 ({', '.join(_SCHEMA_1_COLUMNS)}, checked) "
    f"SELECT {', '.join(_SCHEMA_1_COLUMNS)}, validated FROM entries ORDER BY rowid",
    "DROP TABLE entries",
    "ALTER TABLE entries_v2 RENAME TO entries",
    _PLAN_KEY_INDEX,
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
    "checked",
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
    "checked",
)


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
        """The entry's full reference, ``name@version``."""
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


@dataclass(frozen=True)
class _Prepared:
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


class Library:
    """The motion library: a versioned store of motions in an SQLite file.

    Use it as a context manager, or call :meth:`close`. One object may be shared between threads; several
    processes may open the same file at once (see the module docstring).

    Attributes:
        path: The library file.
    """

    def __init__(
        self,
        path: str | Path | None = None,
        *,
        busy_timeout_s: float = DEFAULT_BUSY_TIMEOUT_S,
        read_only: bool = False,
        create: bool = True,
    ) -> None:
        """Opens the library, by default creating the file and its schema when missing.

        Args:
            path: The library file; ``$CAIRN_LIBRARY``, else the per-user location, when ``None`` (see
                :func:`resolve_library_path`).
            busy_timeout_s: How long to wait for another process's write [s].
            read_only: Open for reading only: nothing is created, migrated or written, and every write raises
                :class:`~library.errors.ReadOnlyLibraryError`. A library whose file or folder is not writable
                is opened so even when this is false.
            create: Whether a missing file (and its missing folders) is created; never when ``read_only``.

        Raises:
            LibraryNotFoundError: When the file is missing and ``read_only`` or not ``create``.
            LibraryPathError: When the path is a folder or another file than a regular one.
            ReadOnlyLibraryError: When the file is missing and its folder is not writable.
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
        self._permission_problem = _unwritable(self.path)
        self._read_only_reason = self._permission_problem or ("opened read-only" if read_only else "")
        self._schema_version = SCHEMA_VERSION
        self._connection: sqlite3.Connection | None = self._open(create=create and not read_only)

    def __repr__(self) -> str:
        state = "closed" if self._connection is None else "open"
        mode = ", read-only" if self.read_only else ""
        return f"Library({str(self.path)!r}, {state}{mode})"

    def __enter__(self) -> Library:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._connection is None

    @property
    def read_only(self) -> bool:
        """Whether the library is open for reading only (asked for, or its file or folder is not writable)."""
        return bool(self._read_only_reason)

    def check_writable(self, doing: str = "write to it") -> None:
        """Raises when the library is open read-only, so a caller can learn it before a long piece of work.

        Args:
            doing: What the caller was about to do, for the message (e.g. ``"store 'walk'"``).

        Raises:
            ReadOnlyLibraryError: When the library is read-only.
        """
        if self._read_only_reason:
            raise ReadOnlyLibraryError(str(self.path), self._read_only_reason, doing)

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
        report: ValidationReport | None = None,
        unchecked: bool = False,
    ) -> Entry:
        """Validates a motion (unless a report of it is given) and stores it as the next version of its name.

        Args:
            motion: The motion: a :class:`Motion`, a ``cairn.motion/1`` dict or its JSON text.
            scenario: The scenario it was planned for, to validate against; its TOML text
                (:attr:`~scenarios.model.Scenario.text`, ``None`` for a scenario built in memory) is kept with
                the entry. When ``None``, the scenario is parsed from ``scenario_text`` if given, else it is
                the packaged scenario the motion names.
            name: The entry name; the motion's ``name`` when ``None``. A different name renames the stored
                motion (its ``name`` field) so that entry and motion agree.
            plan_key: The service's cache key of this plan, or ``None``.
            scenario_text: The scenario's TOML text, for a caller that has no :class:`Scenario` (it is parsed
                here); only without ``scenario``.
            report: The validator's report of this motion on this scenario, made by the caller (the planner
                validates every plan): the motion is then not validated again. It must be the report of the
                motion's content (:func:`~library.motion.motion_content_sha256`) on the scenario's content
                (its ``content_sha256``) with the default thresholds. ``None``: the store validates.
            unchecked: Store the motion even when it cannot be validated (no scenario known) or the validator
                (or ``report``) finds it invalid; the entry is then flagged ``checked = false``. A motion that
                passes is checked either way.

        Returns:
            The new entry.

        Raises:
            ReadOnlyLibraryError: When the library is read-only (raised first, before any validation).
            MotionFormatError: When ``motion`` is not a valid motion (nothing is written).
            ReferenceFormatError: When ``name`` is not a valid entry name.
            ScenarioError: When ``scenario_text`` is not a valid scenario.
            MotionMismatchError: When the motion names another scenario than the one given.
            MotionUncheckedError: When no scenario is known and not ``unchecked`` (nothing is written).
            MotionRejectedError: When the validator finds the motion invalid on its scenario and not
                ``unchecked`` (nothing is written); carries the report.
            ReportMismatchError: When ``report`` is not the report of this motion on this scenario with
                the default thresholds (a stale or foreign report); it names what differs.
            RobotModelError: When the scenario's robot model cannot be loaded.
            StoreError: When the database cannot be written.
            ValueError: When ``plan_key`` is empty or not a string, ``scenario_text`` is not a string or is
                given with ``scenario``, or ``report`` is not a :class:`~library.validator.ValidationReport`.
        """
        self.check_writable("store a motion")
        prepared = self._prepare(
            motion,
            scenario,
            name=name,
            plan_key=plan_key,
            scenario_text=scenario_text,
            report=report,
            unchecked=unchecked,
        )
        return self._insert(prepared)

    def import_file(
        self,
        path: str | Path,
        scenario: Scenario | None = None,
        *,
        name: str | None = None,
        unchecked: bool = False,
    ) -> Entry:
        """Reads a ``cairn.motion/1`` file strictly and stores it (see :meth:`store`).

        Args:
            path: The motion file.
            scenario: The scenario to validate against (see :meth:`store`).
            name: The entry name; the motion's ``name`` when ``None``.
            unchecked: Store it even when it cannot be validated or is invalid, flagged unchecked.

        Returns:
            The new entry.

        Raises:
            ReadOnlyLibraryError: When the library is read-only.
            MotionFormatError: When the file is missing, unreadable or not a valid motion.
            MotionRejectedError: When the motion is invalid on its scenario. See :meth:`store` for the rest.
        """
        self.check_writable(f"import {path}")
        return self.store(load_motion(path), scenario, name=name, unchecked=unchecked)

    def remove(self, reference: str, *, all_versions: bool = False) -> tuple[str, ...]:
        """Removes entries: the latest version of a bare name, version V of ``name@V``, or every version.

        Version numbers of removed entries are not reused; after the latest version is removed, the bare name
        means the version before it.

        Args:
            reference: ``NAME`` or ``NAME@VERSION``.
            all_versions: Remove every version of ``NAME`` (then ``reference`` must be a bare name).

        Returns:
            The references removed (``name@version``), in version order; at least one.

        Raises:
            ReferenceFormatError: When the reference is malformed, or has a version with ``all_versions``.
            MotionNotFoundError: When no entry matches; lists close names.
            ReadOnlyLibraryError: When the library is read-only.
            StoreError: When the database cannot be written.
        """
        name, version = parse_reference(reference)
        if all_versions and version is not None:
            raise ReferenceFormatError(
                f"bad motion reference {reference!r} for removing every version: expected a bare NAME, not "
                "NAME@VERSION",
                reference=reference,
            )
        self.check_writable(f"remove {reference}")
        if all_versions:
            sql, parameters = "DELETE FROM entries WHERE name = ? RETURNING version", (name,)
        elif version is None:
            sql = (
                "DELETE FROM entries WHERE name = ? AND version = "
                "(SELECT max(version) FROM entries WHERE name = ?) RETURNING version"
            )
            parameters = (name, name)
        else:
            sql, parameters = (
                "DELETE FROM entries WHERE name = ? AND version = ? RETURNING version",
                (name, version),
            )
        with self._transaction("remove " + reference) as connection:
            removed = sorted(row[0] for row in connection.execute(sql, parameters).fetchall())
        if not removed:
            raise self._not_found(name, version)
        return tuple(format_reference(name, v) for v in removed)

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
            rows = self._query(
                f"{self._select_entry()} WHERE name = ? ORDER BY version DESC LIMIT 1", (name,)
            )
        else:
            rows = self._query(f"{self._select_entry()} WHERE name = ? AND version = ?", (name, version))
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
        rows = self._query(
            f"{self._select_entry()} WHERE plan_key = ? ORDER BY rowid DESC LIMIT 1", (plan_key,)
        )
        return self._entry(rows[0]) if rows else None

    def list(self) -> list[EntrySummary]:
        """Every entry, ordered by name, then version.

        Returns:
            The summaries.

        Raises:
            StoreError: When the database cannot be read.
        """
        rows = self._query(f"SELECT {self._columns(_SUMMARY_COLUMNS)} FROM entries ORDER BY name, version")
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

    def versions(self, name: str) -> list[int]:
        """The stored versions of a name, ascending (empty for a name with none).

        Args:
            name: The entry name.

        Returns:
            The versions.

        Raises:
            ReferenceFormatError: When the name is malformed.
            StoreError: When the database cannot be read.
        """
        check_name(name)
        return [
            row[0]
            for row in self._query("SELECT version FROM entries WHERE name = ? ORDER BY version", (name,))
        ]

    def integrity_check(self) -> str:
        """Runs SQLite's integrity check over the whole file.

        Returns:
            ``"ok"`` when the database is sound, else SQLite's findings, one per line.

        Raises:
            StoreError: When the database cannot be read at all.
        """
        rows = self._query("PRAGMA integrity_check", tables=False)
        return "\n".join(str(row[0]) for row in rows) or "ok"

    # -- opening -------------------------------------------------------------------------------------------

    def _open(self, *, create: bool) -> sqlite3.Connection:
        """Opens the connection: checks the path, creates or migrates the schema unless read-only."""
        where = str(self.path)
        if self.path.is_dir():
            raise LibraryPathError("is a folder, expected a cairn library file (SQLite)", path=where)
        if self.path.exists() and not self.path.is_file():
            raise LibraryPathError(
                "is not a regular file, expected a cairn library file (SQLite)", path=where
            )
        if not self.path.exists():
            if not create:
                raise LibraryNotFoundError(where)
            self._make_folder()
        try:
            connection = self._connect_read_only() if self.read_only else self._connect()
        except sqlite3.Error as error:
            raise self._error(error, "cannot open") from error
        try:
            connection.execute(f"PRAGMA busy_timeout = {round(self._busy_timeout_s * 1000)}")
            if self.read_only:
                self._schema_version = self._readable_schema(connection)
            else:
                self._configure(connection)
                self._ensure_schema(connection)
        except sqlite3.Error as error:
            connection.close()
            raise self._error(error, "cannot open") from error
        except BaseException:
            connection.close()
            raise
        return connection

    def _make_folder(self) -> None:
        """Creates the missing folders of a new library file, after checking the nearest existing one."""
        existing = next(folder for folder in self.path.parents if folder.exists())
        if existing.is_dir() and not os.access(existing, os.W_OK | os.X_OK):
            raise ReadOnlyLibraryError(str(self.path), f"the folder {existing} is not writable", "create it")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise StoreError(
                f"cannot create its folder {self.path.parent}: {error.strerror or error}", path=str(self.path)
            ) from error

    def _connect(self) -> sqlite3.Connection:
        return sqlite3.connect(
            self.path, timeout=self._busy_timeout_s, isolation_level=None, check_same_thread=False
        )

    def _connect_read_only(self) -> sqlite3.Connection:
        """A connection that never writes: ``query_only``, ``mode=ro``, or ``immutable``.

        A library the process could write (opened with ``read_only=True``) is opened ``mode=rw`` with
        ``PRAGMA query_only``: SQLite then removes its WAL files at the end, as for any connection, so a
        read leaves nothing behind. Otherwise it is opened ``mode=ro``. A WAL database read so needs its
        ``-shm`` file, which SQLite cannot create in a read-only folder; with no write-ahead log pending, the
        file alone is then the whole database, and it is read as immutable (nobody can write it there). With
        a pending log, it cannot be read.
        """
        uri = self.path.as_uri()
        if not self._permission_problem:
            connection = self._connect_uri(f"{uri}?mode=rw")
            connection.execute("PRAGMA query_only = ON")
            return connection
        connection = self._connect_uri(f"{uri}?mode=ro")
        try:
            connection.execute("SELECT count(*) FROM sqlite_master").fetchall()
            return connection
        except sqlite3.OperationalError as error:
            connection.close()
            if getattr(error, "sqlite_errorname", "") not in _NO_WAL_INDEX:
                raise
        wal = Path(f"{self.path}-wal")
        if wal.exists() and wal.stat().st_size > 0:
            raise StoreError(
                f"cannot read it read-only: it has a pending write-ahead log ({wal}) and its folder is not "
                "writable; open it once with write access to the folder, to checkpoint the log",
                path=str(self.path),
            )
        return self._connect_uri(f"{uri}?immutable=1")

    def _connect_uri(self, uri: str) -> sqlite3.Connection:
        return sqlite3.connect(
            uri, uri=True, timeout=self._busy_timeout_s, isolation_level=None, check_same_thread=False
        )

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
        """Gives a new or empty file the schema, or migrates an older one, in one write transaction."""
        if self._header(connection) == (APPLICATION_ID, SCHEMA_VERSION):
            return
        connection.execute("BEGIN IMMEDIATE")
        try:
            application_id, schema_version = self._header(connection)
            objects = self._object_count(connection)
            if (application_id, schema_version) == (APPLICATION_ID, SCHEMA_VERSION):
                pass  # another process created or migrated it meanwhile
            elif application_id == 0 and schema_version == 0 and objects == 0:
                for statement in _SCHEMA:
                    connection.execute(statement)
                connection.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                connection.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            else:
                self._check_header(application_id, schema_version, objects)
                self._migrate(connection, schema_version)
            connection.execute("COMMIT")
        except BaseException:
            connection.execute("ROLLBACK")
            raise

    def _readable_schema(self, connection: sqlite3.Connection) -> int:
        """The schema version of a file opened read-only: 0 for an empty file (an empty library)."""
        application_id, schema_version = self._header(connection)
        objects = self._object_count(connection)
        if application_id == 0 and schema_version == 0 and objects == 0:
            return 0
        self._check_header(application_id, schema_version, objects)
        return schema_version

    def _check_header(self, application_id: int, schema_version: int, objects: int) -> None:
        """Raises unless the header is that of a cairn library of a schema version this module reads."""
        if application_id != APPLICATION_ID:
            raise StoreError(
                f"not a cairn library: an SQLite database of something else (application_id "
                f"{application_id:#x}, {objects} schema objects); expected a cairn library "
                f"(application_id {APPLICATION_ID:#x}) or a new or empty file",
                path=str(self.path),
            )
        if schema_version > SCHEMA_VERSION:
            raise StoreError(
                f"written by a newer cairn (schema version {schema_version}); this cairn reads schema "
                f"versions {_FIRST_SCHEMA_VERSION} to {SCHEMA_VERSION}",
                path=str(self.path),
            )
        if schema_version < _FIRST_SCHEMA_VERSION:
            raise StoreError(
                f"unknown schema version {schema_version}; expected {_FIRST_SCHEMA_VERSION} to "
                f"{SCHEMA_VERSION}",
                path=str(self.path),
            )

    @staticmethod
    def _migrate(connection: sqlite3.Connection, schema_version: int) -> None:
        """Migrates the schema to :data:`SCHEMA_VERSION` inside the caller's transaction, keeping every row.

        Schema 1 to 2: the entries table is rebuilt with the ``checked`` column among the small columns
        (``ALTER TABLE ... ADD COLUMN`` would put it after the large texts, which listing would then read),
        keeping the rowids (the plan cache's order). ``checked`` is ``validated``: schema 1 refused invalid
        motions, so a validated entry passed the validator, and the others were never checked.
        """
        if schema_version == 1:
            for statement in _MIGRATE_1_TO_2:
                connection.execute(statement)
        connection.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    @staticmethod
    def _header(connection: sqlite3.Connection) -> tuple[int, int]:
        application_id = connection.execute("PRAGMA application_id").fetchall()[0][0]
        schema_version = connection.execute("PRAGMA user_version").fetchall()[0][0]
        return int(application_id), int(schema_version)

    @staticmethod
    def _object_count(connection: sqlite3.Connection) -> int:
        return int(connection.execute("SELECT count(*) FROM sqlite_master").fetchall()[0][0])

    # -- internals -----------------------------------------------------------------------------------------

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
        elif "readonly" in text or "read-only" in text:
            return ReadOnlyLibraryError(str(self.path), f"SQLite: {text}", doing.removeprefix("cannot "))
        else:
            detail = text
        return StoreError(f"{doing}: {detail}", path=str(self.path))

    def _columns(self, columns: tuple[str, ...]) -> str:
        """The select list of ``columns``; a schema-1 file (read-only) has ``validated`` for ``checked``."""
        if self._schema_version >= 2:
            return ", ".join(columns)
        return ", ".join("validated AS checked" if column == "checked" else column for column in columns)

    def _select_entry(self) -> str:
        return f"SELECT {self._columns(_ENTRY_COLUMNS)} FROM entries"

    def _query(
        self, sql: str, parameters: tuple[Any, ...] = (), *, tables: bool = True
    ) -> list[tuple[Any, ...]]:
        """Runs one read statement (its own read transaction) and returns every row.

        ``tables``: whether the statement reads the tables, which an empty file opened read-only lacks (it
        reads as an empty library).
        """
        with self._lock:
            connection = self._live()
            if tables and self._schema_version == 0:
                return []
            try:
                return connection.execute(sql, parameters).fetchall()
            except sqlite3.Error as error:
                raise self._error(error, "cannot read") from error

    @contextmanager
    def _transaction(self, doing: str) -> Iterator[sqlite3.Connection]:
        """One write transaction (``BEGIN IMMEDIATE``): committed when the block ends, else rolled back."""
        self.check_writable(doing)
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
        report: ValidationReport | None = None,
        unchecked: bool = False,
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
        if report is not None and not isinstance(report, ValidationReport):
            raise ValueError(
                f"report: expected a library.validator.ValidationReport or None, got {type(report).__name__}"
            )
        try:
            motion_json = motion_to_json(motion)
        except ValueError as error:
            raise MotionFormatError(
                str(error), source=f"motion {entry_name!r}", field="provenance"
            ) from error
        known = _known_scenario(motion, scenario, scenario_text)
        validation, checked = _validation(motion, known, report, unchecked=unchecked)
        scenario_sha256 = None
        if known.scenario is not None and _SHA256.fullmatch(known.scenario.content_sha256):
            scenario_sha256 = known.scenario.content_sha256
        return _Prepared(
            name=entry_name,
            scenario=motion.scenario,
            robot=motion.robot,
            duration_s=float(motion.duration),
            n_samples=int(motion.n_samples),
            validated=known.scenario is not None,
            checked=checked,
            motion_sha256=_sha256(motion_json),
            scenario_sha256=scenario_sha256,
            plan_key=plan_key,
            provenance_json=json.dumps(motion.provenance, allow_nan=False),
            validation_json=json.dumps(validation, allow_nan=False),
            scenario_text=None if known.scenario is None else known.scenario.text,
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
        versions = self.versions(name)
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


def _unwritable(path: Path) -> str:
    """Why an existing library file cannot be written (``os.access``), or ``""`` (also for a missing file)."""
    if not path.is_file():
        return ""
    if not os.access(path, os.W_OK):
        return "the file is not writable"
    if not os.access(path.parent, os.W_OK | os.X_OK):
        return f"its folder {path.parent} is not writable"
    return ""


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


@dataclass(frozen=True)
class _KnownScenario:
    """The scenario a motion is validated against (its text is :attr:`Scenario.text`), or why none is known.

    Attributes:
        scenario: The scenario, or ``None``.
        why_unknown: Why there is no scenario (``""`` when there is one).
        note: What else a refusal should say (e.g. the provenance names another version of the scenario).
    """

    scenario: Scenario | None
    why_unknown: str = ""
    note: str = ""


def _known_scenario(motion: Motion, scenario: Scenario | None, scenario_text: str | None) -> _KnownScenario:
    """The scenario to validate against: the one given (or parsed from its text), else the packaged one."""
    if scenario is not None:
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario: expected a Scenario or None, got {type(scenario).__name__}")
        if scenario_text is not None:
            raise ValueError(
                f"scenario_text was given with scenario {scenario.name!r}; expected one of them: a Scenario "
                "keeps its own TOML text (Scenario.text), scenario_text is for a caller without a Scenario"
            )
        return _KnownScenario(scenario)
    if scenario_text is not None:
        return _KnownScenario(
            parse_scenario(scenario_text, source=f"<scenario text of motion {motion.name!r}>")
        )
    return _packaged_scenario(motion)


def _packaged_scenario(motion: Motion) -> _KnownScenario:
    """The packaged scenario a motion names, read now, with a note when its provenance names other content."""
    if motion.scenario not in packaged_scenario_names():
        return _KnownScenario(
            None, why_unknown=f"no scenario given, and {motion.scenario!r} is not a packaged scenario"
        )
    try:
        packaged = load_scenario(packaged_scenario_path(motion.scenario))
    except ScenarioError as error:
        why = f"no scenario given, and the packaged scenario {motion.scenario!r} cannot be read ({error})"
        return _KnownScenario(None, why_unknown=why)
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
    return _KnownScenario(packaged, note=note)


def _validation(
    motion: Motion, known: _KnownScenario, report: ValidationReport | None, *, unchecked: bool
) -> tuple[dict[str, Any], bool]:
    """Validates a motion on its known scenario, or takes the caller's report of it: the summary and verdict.

    Raises:
        MotionUncheckedError: When no scenario is known and not ``unchecked``.
        MotionMismatchError: When the motion names another scenario than the one known.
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
    validation = {"validated": True, **report.to_dict()}
    if known.note:
        validation["note"] = known.note
    return validation, bool(report.valid)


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
