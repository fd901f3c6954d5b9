"""The motion library: a persistent, versioned store of validated motions (SQLite).

Where the library lives (:func:`resolve_library_path`): the path given to :class:`Library` (the command line's
``--library PATH``), else the environment variable ``CAIRN_LIBRARY``, else the per-user location
``$XDG_DATA_HOME/cairn/library.sqlite3``, where an unset, empty or relative ``XDG_DATA_HOME`` means
``~/.local/share`` (the XDG base directory rule). Nothing but this module (through its helper
:mod:`library.store_connection`) opens the database.

Opening (:class:`Library`): by default a missing file is created with its missing parent folders;
``create=False`` raises :class:`~library.errors.LibraryNotFoundError` instead ("no library at PATH"), and
``read_only=True`` never creates, migrates nor changes anything. A file that is not writable, or whose folder
is not (``os.access``), is opened read-only even without ``read_only=True``, so a read-only library can still
be listed and served: with SQLite's ``mode=ro``, or as ``immutable`` when its folder cannot hold the WAL index
and no write-ahead log is pending (a writable file opened ``read_only=True`` gets ``PRAGMA query_only``
instead, so that its WAL files are cleaned up as usual). A write to a read-only library raises
:class:`~library.errors.ReadOnlyLibraryError` ("the library at PATH is read-only") before any work is done.

An entry is identified by its robot, name and version (:mod:`library.store_entries`). The robot is the
stored motion's ``robot``; names match ``[A-Za-z0-9_.-]+``, and the same name may be stored for several robots
(the primitives are planned per robot under the same names). Storing a name again for the same robot adds a
version: ``name@1``, ``name@2``, ..., counted per robot and name; the bare name means the latest version.
Version numbers are never reused, not even after every version of a name was removed, so ``name@3`` of a
robot always means the same motion. Every read that takes a reference (:meth:`Library.get`,
:meth:`~Library.motion`, :meth:`~Library.export`, :meth:`~Library.remove`, :meth:`~Library.versions`) takes an
optional ``robot``: without it, a name stored for exactly one robot means that robot's, and a name stored for
several robots raises :class:`~library.errors.AmbiguousMotionError` naming them; a name the robot asked for
does not have raises :class:`~library.errors.MotionNotFoundError` naming the robots that have it.
:meth:`Library.list` and :meth:`Library.names` take a robot to filter by. Each entry keeps the motion's
``cairn.motion/1`` JSON text exactly as :func:`~library.motion.motion_to_json` writes it (returned without
re-parsing, see :attr:`Entry.motion_json`), its sha256, the scenario's name, content sha256 and TOML text
(when known), the robot, the duration, the provenance, the validation summary, an optional ``plan_key`` (the
service's cache key: same robot model, scenario content, settings and seed) and the creation time (UTC,
ISO 8601).

Validation before storing (:meth:`Library.store`, :mod:`library.store_validation`): first the format (a
:class:`~library.motion.Motion`, or a dict or JSON text that must parse strictly), then the static-stability
validator on the motion's scenario: the one the caller gives (a :class:`~scenarios.model.Scenario`, whose TOML
text :attr:`Scenario.text <scenarios.model.Scenario.text>` is stored with the entry, or, for a caller without
one, that text), else the packaged scenario the motion names when it is for the motion's robot (even when the
provenance's ``scenario_sha256`` differs: the motion is then checked on the packaged scenario as it is now). A
motion for another robot than the scenario's, or naming another scenario, is refused
(:class:`~library.errors.MotionMismatchError`, also with ``unchecked=True``). A motion is validated once: a
caller that already validated it (the planner validates every plan) gives its
:class:`~library.validator.ValidationReport` (``report=``), which is taken instead when it was made of this
motion's content on this scenario's content with the default thresholds, and refused otherwise
(:class:`~library.errors.ReportMismatchError`, naming what differs, nothing written). Only a motion that
passed is *checked* (:attr:`Entry.checked`), and by default only checked motions are stored: an invalid motion
raises :class:`~library.errors.MotionRejectedError` with the validator's reasons, a motion whose scenario is
not known raises :class:`~library.errors.MotionUncheckedError`, and nothing is written. ``unchecked=True``
stores such a motion anyway, flagged ``checked = false``, with the validation summary saying why (the
validator's report when it ran, else ``{"validated": false, "valid": null, "reason": ...}``); consumers that
execute motions (``cairn run``) refuse unchecked ones unless told otherwise.

Concurrency and durability: the database is in WAL mode, so readers never block the writer nor the writer the
readers, and several processes may read and write at once; a writer waits up to ``busy_timeout_s`` (10 s by
default) for another. Every write is one ``BEGIN IMMEDIATE`` transaction, so a process killed in the middle of
a write leaves the library exactly as it was before that write. ``synchronous=FULL``: WAL with ``NORMAL``
would also survive a killed process, but could lose the latest commits on a power cut; a stored plan costs
seconds of planning and ``cairn plan`` reports it stored, so each commit syncs the WAL (about a millisecond,
nothing next to planning; reads are unaffected). Within one process a :class:`Library` holds one connection
(``check_same_thread=False``) guarded by a lock, so one object may be shared between threads (e.g. a service's
zenoh callback and its planning worker); the motion validation of :meth:`Library.store` runs outside the lock.

The schema (:mod:`library.store_schema`) is versioned with ``PRAGMA user_version`` (:data:`SCHEMA_VERSION`, 3)
and the file is marked as a cairn library with ``PRAGMA application_id`` (:data:`APPLICATION_ID`); an empty or
new file gets the schema, and a file that is not an SQLite database, an SQLite database of something else, a
corrupt one or one written by a newer cairn is a :class:`~library.errors.StoreError` naming the file. Schema 1
(before the ``checked`` column) and schema 2 (an entry identified by its name and version alone) are migrated
to schema 3 when the file is opened for writing, in one transaction, every row kept (``checked`` is a schema-1
entry's ``validated``; each name's version counter goes to the robots that have the name). A file of schema 1
or 2 opened read-only is read as it is (a schema-1 entry's ``checked`` being its ``validated``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import math
import os
import sqlite3
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from library.errors import (
    AmbiguousMotionError,
    MotionNotFoundError,
    ReadOnlyLibraryError,
    ReferenceFormatError,
    StoreError,
)
from library.motion import Motion, load_motion, write_text_atomically
from library.store_connection import ENV_VAR, Connector, default_library_path, resolve_library_path
from library.store_entries import (
    NAME_PATTERN,
    Entry,
    EntrySummary,
    check_name,
    check_robot,
    format_reference,
    parse_reference,
)
from library.store_schema import APPLICATION_ID, SCHEMA_VERSION, select_list
from library.store_validation import Prepared, prepare
from library.validator import ValidationReport
from scenarios.model import Scenario

__all__ = [
    "APPLICATION_ID",
    "DEFAULT_BUSY_TIMEOUT_S",
    "ENV_VAR",
    "NAME_PATTERN",
    "SCHEMA_VERSION",
    "Entry",
    "EntrySummary",
    "Library",
    "check_name",
    "check_robot",
    "default_library_path",
    "format_reference",
    "parse_reference",
    "resolve_library_path",
]

DEFAULT_BUSY_TIMEOUT_S = 10.0
"""How long a write waits for another process's write to finish [s]."""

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
_LISTED_NAMES = 20
"""How many stored names a "no motion named" message lists."""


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
        self._lock = threading.RLock()
        permission_problem = _unwritable(self.path)
        self._read_only_reason = permission_problem or ("opened read-only" if read_only else "")
        self._connector = Connector(self.path, float(busy_timeout_s), self.read_only, permission_problem)
        connection, self._schema_version = self._connector.open(create=create and not read_only)
        self._connection: sqlite3.Connection | None = connection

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

        The version counts among the entries of the motion's robot (its ``robot``) with that name.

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
            MotionMismatchError: When the motion is for another robot than the scenario's, or names another
                scenario than the one given (nothing is written, even with ``unchecked``).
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

    def remove(
        self, reference: str, *, robot: str | None = None, all_versions: bool = False
    ) -> tuple[str, ...]:
        """Removes entries of one robot: the latest version of a name, version V of ``name@V``, or every one.

        Version numbers of removed entries are not reused; after the latest version is removed, the bare name
        means the version before it.

        Args:
            reference: ``NAME`` or ``NAME@VERSION``.
            robot: The robot whose entries are removed; ``None``: the one robot that has the name.
            all_versions: Remove every version of ``NAME`` (then ``reference`` must be a bare name).

        Returns:
            The references removed (``name@version``, all of the same robot), in version order; at least one.

        Raises:
            ReferenceFormatError: When the reference or robot is malformed, or the reference has a version
                with ``all_versions``.
            AmbiguousMotionError: When no robot is given and several robots have the name (nothing removed).
            MotionNotFoundError: When no entry matches; lists close names, or the robots that have the name.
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
        if robot is not None:
            check_robot(robot)
        self.check_writable(f"remove {reference}")
        where = "name = ? AND robot = ?"
        removed: list[int] = []
        with self._transaction("remove " + reference) as connection:
            robot = self.robot_of(
                reference, robot
            )  # inside the transaction: no robot adds the name meanwhile
            if robot is not None:
                if all_versions:
                    sql, parameters = f"DELETE FROM entries WHERE {where} RETURNING version", (name, robot)
                elif version is None:
                    sql = (
                        f"DELETE FROM entries WHERE {where} AND version = "
                        f"(SELECT max(version) FROM entries WHERE {where}) RETURNING version"
                    )
                    parameters = (name, robot, name, robot)
                else:
                    sql = f"DELETE FROM entries WHERE {where} AND version = ? RETURNING version"
                    parameters = (name, robot, version)
                removed = sorted(row[0] for row in connection.execute(sql, parameters).fetchall())
        if not removed:
            raise self._not_found(name, version, robot)
        return tuple(format_reference(name, v) for v in removed)

    def export(self, reference: str, path: str | Path, *, robot: str | None = None) -> Path:
        """Writes a stored motion to a ``cairn.motion/1`` file, atomically (a temporary file, then a rename).

        Args:
            reference: ``NAME`` or ``NAME@VERSION``.
            path: The file; its folder must exist. An existing file is replaced.
            robot: The robot whose entry it is; ``None``: the one robot that has the name.

        Returns:
            The path written.

        Raises:
            ReferenceFormatError: When the reference or robot is malformed.
            AmbiguousMotionError: When no robot is given and several robots have the name.
            MotionNotFoundError: When no entry matches.
            OSError: When the file cannot be written (no partial file is left behind).
        """
        entry = self.get(reference, robot=robot)
        return write_text_atomically(path, entry.motion_json)

    # -- reading -------------------------------------------------------------------------------------------

    def get(self, reference: str, *, robot: str | None = None) -> Entry:
        """Looks an entry up, without parsing its motion.

        Args:
            reference: ``NAME`` (the latest version) or ``NAME@VERSION``.
            robot: The robot whose entry it is; ``None``: the one robot that has the name.

        Returns:
            The entry; its :attr:`Entry.motion_json` is the stored text.

        Raises:
            ReferenceFormatError: When the reference or robot is malformed.
            AmbiguousMotionError: When no robot is given and several robots have the name; names them.
            MotionNotFoundError: When no entry matches; lists close names, the versions of the name, or the
                robots that have it.
            StoreError: When the database cannot be read or the row is damaged.
        """
        name, version = parse_reference(reference)
        robot = self.robot_of(reference, robot)
        rows: list[tuple[Any, ...]] = []
        if robot is not None and version is None:
            rows = self._query(
                f"{self._select_entry()} WHERE name = ? AND robot = ? ORDER BY version DESC LIMIT 1",
                (name, robot),
            )
        elif robot is not None:
            rows = self._query(
                f"{self._select_entry()} WHERE name = ? AND robot = ? AND version = ?", (name, robot, version)
            )
        if not rows:
            raise self._not_found(name, version, robot)
        return self._entry(rows[0])

    def motion(self, reference: str, *, robot: str | None = None) -> Motion:
        """The motion of an entry, parsed.

        Args:
            reference: ``NAME`` (the latest version) or ``NAME@VERSION``.
            robot: The robot whose entry it is; ``None``: the one robot that has the name.

        Returns:
            The motion.

        Raises:
            ReferenceFormatError: When the reference or robot is malformed.
            AmbiguousMotionError: When no robot is given and several robots have the name.
            MotionNotFoundError: When no entry matches.
            StoreError: When the database cannot be read.
        """
        return self.get(reference, robot=robot).motion()

    def robot_of(self, reference: str, robot: str | None = None) -> str | None:
        """The robot whose entries a reference means: the robot given, else the one robot that has the name.

        Args:
            reference: ``NAME`` or ``NAME@VERSION``.
            robot: The robot asked for, or ``None``.

        Returns:
            ``robot`` when given (whether or not it has the name); else the one robot that has the name, or
            ``None`` when no robot has it.

        Raises:
            ReferenceFormatError: When the reference or robot is malformed.
            AmbiguousMotionError: When no robot is given and several robots have the name; names them.
            StoreError: When the database cannot be read.
        """
        name, _ = parse_reference(reference)
        if robot is not None:
            return check_robot(robot)
        holders = self.robots(name)
        if len(holders) > 1:
            raise AmbiguousMotionError(reference, tuple(holders), where=f"the library {self.path}")
        return holders[0] if holders else None

    def find_by_plan_key(self, plan_key: str) -> Entry | None:
        """The latest stored entry with a plan key (the service's plan cache).

        Args:
            plan_key: The key given to :meth:`store` (it includes the robot model, see ``library.planning``).

        Returns:
            The most recently stored entry with that key, or ``None``.

        Raises:
            StoreError: When the database cannot be read.
        """
        rows = self._query(
            f"{self._select_entry()} WHERE plan_key = ? ORDER BY rowid DESC LIMIT 1", (plan_key,)
        )
        return self._entry(rows[0]) if rows else None

    def list(self, robot: str | None = None) -> list[EntrySummary]:
        """Every entry (of a robot), ordered by name, then robot, then version.

        Args:
            robot: Only this robot's entries; ``None``: every robot's.

        Returns:
            The summaries.

        Raises:
            ReferenceFormatError: When the robot is malformed.
            StoreError: When the database cannot be read.
        """
        select = f"SELECT {self._columns(_SUMMARY_COLUMNS)} FROM entries"
        order = "ORDER BY name, robot, version"
        if robot is None:
            rows = self._query(f"{select} {order}")
        else:
            rows = self._query(f"{select} WHERE robot = ? {order}", (check_robot(robot),))
        try:
            return [EntrySummary(*row) for row in rows]
        except ValueError as error:
            raise StoreError(f"a damaged entry: {error}", path=str(self.path)) from error

    def names(self, robot: str | None = None) -> list[str]:
        """The names that have at least one stored version (of a robot), sorted.

        Args:
            robot: Only this robot's names; ``None``: every robot's.

        Returns:
            The names.

        Raises:
            ReferenceFormatError: When the robot is malformed.
            StoreError: When the database cannot be read.
        """
        if robot is None:
            return [row[0] for row in self._query("SELECT DISTINCT name FROM entries ORDER BY name")]
        rows = self._query(
            "SELECT DISTINCT name FROM entries WHERE robot = ? ORDER BY name", (check_robot(robot),)
        )
        return [row[0] for row in rows]

    def robots(self, name: str | None = None) -> list[str]:
        """The robots that have at least one stored entry (of a name), sorted.

        Args:
            name: Only the robots that have this name; ``None``: every robot in the library.

        Returns:
            The robot ids.

        Raises:
            ReferenceFormatError: When the name is malformed.
            StoreError: When the database cannot be read.
        """
        if name is None:
            return [row[0] for row in self._query("SELECT DISTINCT robot FROM entries ORDER BY robot")]
        rows = self._query(
            "SELECT DISTINCT robot FROM entries WHERE name = ? ORDER BY robot", (check_name(name),)
        )
        return [row[0] for row in rows]

    def versions(self, name: str, robot: str | None = None) -> list[int]:
        """The stored versions of a name for a robot, ascending (empty for a name with none).

        Args:
            name: The entry name.
            robot: The robot; ``None``: the one robot that has the name.

        Returns:
            The versions.

        Raises:
            ReferenceFormatError: When the name or robot is malformed.
            AmbiguousMotionError: When no robot is given and several robots have the name.
            StoreError: When the database cannot be read.
        """
        robot = self.robot_of(check_name(name), robot)
        return [] if robot is None else self._versions(name, robot)

    def integrity_check(self) -> str:
        """Runs SQLite's integrity check over the whole file.

        Returns:
            ``"ok"`` when the database is sound, else SQLite's findings, one per line.

        Raises:
            StoreError: When the database cannot be read at all.
        """
        rows = self._query("PRAGMA integrity_check", tables=False)
        return "\n".join(str(row[0]) for row in rows) or "ok"

    # -- internals -----------------------------------------------------------------------------------------

    def _live(self) -> sqlite3.Connection:
        if self._connection is None:
            raise StoreError("the library is closed", path=str(self.path))
        return self._connection

    def _error(self, error: sqlite3.Error, doing: str) -> StoreError:
        """A :class:`StoreError` for an SQLite error, saying what it means for the user."""
        return self._connector.error(error, doing)

    def _columns(self, columns: tuple[str, ...]) -> str:
        """The select list of ``columns`` on this file's schema (:func:`library.store_schema.select_list`)."""
        return select_list(self._schema_version, columns)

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
    ) -> Prepared:
        """Checks and validates a motion, outside any transaction: all that :meth:`store` does but writing."""
        return prepare(
            motion,
            scenario,
            name=name,
            plan_key=plan_key,
            scenario_text=scenario_text,
            report=report,
            unchecked=unchecked,
        )

    def _insert(self, prepared: Prepared, before_commit: Callable[[], None] | None = None) -> Entry:
        """Writes a prepared motion as the next version of its robot's name, in one transaction.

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
                "INSERT INTO names (name, robot, last_version) VALUES (?, ?, 1) ON CONFLICT (name, robot) "
                "DO UPDATE SET last_version = last_version + 1 RETURNING last_version",
                (prepared.name, prepared.robot),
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

    def _versions(self, name: str, robot: str) -> list[int]:
        rows = self._query(
            "SELECT version FROM entries WHERE name = ? AND robot = ? ORDER BY version", (name, robot)
        )
        return [row[0] for row in rows]

    def _not_found(self, name: str, version: int | None, robot: str | None) -> MotionNotFoundError:
        """The error for a reference no entry matches, saying what exists instead."""
        reference = format_reference(name, version)
        where = f"in the library {self.path}"
        if robot is not None:
            versions = self._versions(name, robot)
            if versions:
                listed = ", ".join(str(v) for v in versions)
                return MotionNotFoundError(
                    f"no version {version} of motion {name!r} for robot {robot!r} {where}; it has version"
                    f"{'s' if len(versions) > 1 else ''} {listed}",
                    reference=reference,
                    available=tuple(format_reference(name, v) for v in versions),
                    robot=robot,
                )
            holders = tuple(self.robots(name))
            if holders:
                return MotionNotFoundError(
                    f"unknown motion {name!r} for robot {robot!r} {where}: it is stored for robot"
                    f"{'s' if len(holders) > 1 else ''} {', '.join(holders)} only",
                    reference=reference,
                    available=tuple(self.names(robot)),
                    robot=robot,
                    robots=holders,
                )
        names = self.names(robot)
        close = tuple(difflib.get_close_matches(name, names, n=5, cutoff=0.6))
        of_robot = "" if robot is None else f" for robot {robot!r}"
        if not names:
            detail = "the library is empty" if robot is None else f"the library has no motion{of_robot}"
        else:
            shown = ", ".join(names[:_LISTED_NAMES])
            if len(names) > _LISTED_NAMES:
                shown += f" and {len(names) - _LISTED_NAMES} more"
            hint = f"did you mean {' or '.join(repr(n) for n in close)}? " if close else ""
            detail = f"{hint}stored names{of_robot}: {shown}"
        return MotionNotFoundError(
            f"no motion named {name!r}{of_robot} {where}; {detail}",
            reference=reference,
            close_matches=close,
            available=tuple(names),
            robot=robot,
        )


def _unwritable(path: Path) -> str:
    """Why an existing library file cannot be written (``os.access``), or ``""`` (also for a missing file)."""
    if not path.is_file():
        return ""
    if not os.access(path, os.W_OK):
        return "the file is not writable"
    if not os.access(path.parent, os.W_OK | os.X_OK):
        return f"its folder {path.parent} is not writable"
    return ""
