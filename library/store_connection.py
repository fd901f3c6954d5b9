"""Where the library lives, and opening its file: the path's checks, SQLite's modes, WAL, errors in words.

:mod:`library.store` re-exports the path functions and uses the rest; its docstring says what opening
guarantees (a missing file is created only when asked, read-only opening never writes, WAL with
``synchronous=FULL``, the schema created or migrated in one transaction).
"""

from __future__ import annotations

import os
import sqlite3
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from library.errors import LibraryNotFoundError, LibraryPathError, ReadOnlyLibraryError, StoreError
from library.store_schema import (
    APPLICATION_ID,
    SCHEMA_VERSION,
    check_header,
    create_schema,
    header,
    is_empty,
    migrate,
    object_count,
    readable_schema,
)

__all__ = ["ENV_VAR", "Connector", "default_library_path", "resolve_library_path"]

ENV_VAR = "CAIRN_LIBRARY"
"""The environment variable naming the library file when no path is given."""

_NO_WAL_INDEX = frozenset({"SQLITE_READONLY_DIRECTORY", "SQLITE_CANTOPEN", "SQLITE_READONLY_CANTINIT"})
"""SQLite's errors when a read-only connection cannot create the WAL index (``-shm``) next to the file."""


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


@dataclass(frozen=True)
class Connector:
    """How a library file is opened, and what its SQLite errors mean.

    Attributes:
        path: The library file (absolute).
        busy_timeout_s: How long to wait for another process's write [s].
        read_only: Whether to open it for reading only (never creating, migrating nor writing).
        permission_problem: Why the existing file or its folder is not writable, or ``""``.
    """

    path: Path
    busy_timeout_s: float
    read_only: bool
    permission_problem: str

    def open(self, *, create: bool) -> tuple[sqlite3.Connection, int]:
        """Opens the connection: checks the path, creates or migrates the schema unless read-only.

        Args:
            create: Whether a missing file (and its missing folders) is created.

        Returns:
            The connection (autocommit, shareable between threads) and the file's schema version (0 for an
            empty file opened read-only).

        Raises:
            LibraryNotFoundError: When the file is missing and not ``create``.
            LibraryPathError: When the path is a folder or another file than a regular one.
            ReadOnlyLibraryError: When the file is missing and its folder is not writable.
            StoreError: When the file cannot be created or opened, is not a cairn library, is corrupt, or was
                written by a newer cairn.
        """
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
            raise self.error(error, "cannot open") from error
        try:
            connection.execute(f"PRAGMA busy_timeout = {round(self.busy_timeout_s * 1000)}")
            if self.read_only:
                schema_version = readable_schema(connection, str(self.path))
            else:
                self._configure(connection)
                self._ensure_schema(connection)
                schema_version = SCHEMA_VERSION
        except sqlite3.Error as error:
            connection.close()
            raise self.error(error, "cannot open") from error
        except BaseException:
            connection.close()
            raise
        return connection, schema_version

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
            self.path, timeout=self.busy_timeout_s, isolation_level=None, check_same_thread=False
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
        if not self.permission_problem:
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
            uri, uri=True, timeout=self.busy_timeout_s, isolation_level=None, check_same_thread=False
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
        deadline = time.monotonic() + self.busy_timeout_s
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
        if header(connection) == (APPLICATION_ID, SCHEMA_VERSION):
            return
        connection.execute("BEGIN IMMEDIATE")
        try:
            application_id, schema_version = header(connection)
            objects = object_count(connection)
            if (application_id, schema_version) == (APPLICATION_ID, SCHEMA_VERSION):
                pass  # another process created or migrated it meanwhile
            elif is_empty(application_id, schema_version, objects):
                create_schema(connection)
            else:
                check_header(application_id, schema_version, objects, str(self.path))
                migrate(connection, schema_version)
            connection.execute("COMMIT")
        except BaseException:
            connection.execute("ROLLBACK")
            raise

    def error(self, error: sqlite3.Error, doing: str) -> StoreError:
        """A :class:`StoreError` for an SQLite error, saying what it means for the user."""
        text = str(error)
        if isinstance(error, sqlite3.DatabaseError) and (
            "not a database" in text or "malformed" in text or "corrupt" in text
        ):
            detail = f"not a cairn library or corrupt ({text}); expected an SQLite database made by cairn"
        elif "locked" in text or "busy" in text:
            detail = f"busy: another process held it longer than {self.busy_timeout_s:g} s ({text})"
        elif "readonly" in text or "read-only" in text:
            return ReadOnlyLibraryError(str(self.path), f"SQLite: {text}", doing.removeprefix("cannot "))
        else:
            detail = text
        return StoreError(f"{doing}: {detail}", path=str(self.path))
