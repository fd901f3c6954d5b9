"""The motion library's SQLite schema: its versions, the tables, and the migrations of older files.

Only :mod:`library.store` uses this module; it holds the statements and the header checks, the store the
connection and its transactions.

Schema versions (``PRAGMA user_version``), each file marked with ``PRAGMA application_id`` =
:data:`APPLICATION_ID`:

1. an entry is (name, version); no ``checked`` column;
2. the ``checked`` column (the motion passed the validator when it was stored);
3. an entry is (robot, name, version): the same name may be stored for several robots, and versions count
   per robot and name (the ``names`` table keeps one counter per robot and name).

A file of schema 1 or 2 is migrated to :data:`SCHEMA_VERSION` in one transaction (:func:`migrate`, the
caller's): both tables are rebuilt, every row kept with its rowid (the plan cache's order). ``checked`` is
``validated`` for a schema-1 row: schema 1 refused invalid motions, so a validated entry passed the
validator, and the others were never checked. Each version counter of a name goes to every robot that has
a version of the name, so no (robot, name, version) is ever given twice; the counter of a name none of
whose versions is left goes to ``anymal_c``, the one robot cairn planned for before schema 3. Reading a
file of schema 1 or 2 needs no migration: its entries table already has the ``robot`` column (and a
schema-1 file's ``validated`` reads as ``checked``, :func:`select_list`).
"""

from __future__ import annotations

import sqlite3

from library.errors import StoreError

__all__ = [
    "APPLICATION_ID",
    "FIRST_SCHEMA_VERSION",
    "ROBOT_BEFORE_SCHEMA_3",
    "SCHEMA_VERSION",
    "check_header",
    "create_schema",
    "header",
    "is_empty",
    "migrate",
    "object_count",
    "readable_schema",
    "select_list",
]

SCHEMA_VERSION = 3
"""The schema version :mod:`library.store` writes (``PRAGMA user_version``); it reads and migrates 1 and 2."""

FIRST_SCHEMA_VERSION = 1
"""The oldest schema version the store reads."""

APPLICATION_ID = 0x6361726E
"""``PRAGMA application_id`` of a cairn library (the bytes ``carn``)."""

ROBOT_BEFORE_SCHEMA_3 = "anymal_c"
"""The robot of a version counter whose name has no entry left when a file is migrated to schema 3."""


def _names_table(table: str) -> str:
    """The ``CREATE TABLE`` statement of the version counters (schema 3): one per name and robot."""
    return f"""
    CREATE TABLE {table} (
        name TEXT NOT NULL,
        robot TEXT NOT NULL,
        last_version INTEGER NOT NULL CHECK (last_version >= 1),
        PRIMARY KEY (name, robot)
    ) WITHOUT ROWID
    """


def _entries_table(table: str, names: str) -> str:
    """The ``CREATE TABLE`` statement of the entries table (schema 3), its counters in table ``names``.

    Small columns first: a row's leading bytes hold them, so listing never reads the large texts at the end.
    ``checked`` defaults to false, so a writer that does not know it (none should) cannot add checked rows.
    The primary key leads with the name, so a lookup by name alone (which robots have it) uses it too.
    """
    return f"""
    CREATE TABLE {table} (
        name TEXT NOT NULL,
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
        PRIMARY KEY (name, robot, version),
        FOREIGN KEY (name, robot) REFERENCES {names} (name, robot)
    )
    """


_PLAN_KEY_INDEX = "CREATE INDEX entries_by_plan_key ON entries (plan_key)"
_SCHEMA = (_names_table("names"), _entries_table("entries", "names"), _PLAN_KEY_INDEX)

_OLD_COLUMNS = (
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
"""The columns of the entries table of schema 1 (schema 2 added ``checked``), all kept by the migration."""


def _migration(schema_version: int) -> tuple[str, ...]:
    """The statements migrating a file of schema 1 or 2 to schema 3 (run in one transaction).

    The counters: each name's counter goes to every robot that has a version of it (at least that version),
    and a name without entries keeps its counter under :data:`ROBOT_BEFORE_SCHEMA_3`. The entries: copied in
    rowid order with their rowids; ``checked`` is schema 1's ``validated``. The new tables are built beside
    the old ones, the old ones dropped (entries first: it references the names), the new ones renamed
    (SQLite rewrites the foreign key to the renamed table).
    """
    checked = "checked" if schema_version >= 2 else "validated"
    columns = ", ".join(_OLD_COLUMNS)
    return (
        _names_table("names_v3"),
        "INSERT INTO names_v3 (name, robot, last_version) "
        "SELECT held.name, held.robot, max(held.top, coalesce(names.last_version, 0)) "
        "FROM (SELECT name, robot, max(version) AS top FROM entries GROUP BY name, robot) AS held "
        "LEFT JOIN names ON names.name = held.name",
        "INSERT INTO names_v3 (name, robot, last_version) "
        f"SELECT name, '{ROBOT_BEFORE_SCHEMA_3}', last_version FROM names "
        "WHERE name NOT IN (SELECT name FROM entries)",
        _entries_table("entries_v3", "names_v3"),
        f"INSERT INTO entries_v3 ({columns}, checked) "
        f"SELECT {columns}, {checked} FROM entries ORDER BY rowid",
        "DROP TABLE entries",
        "DROP TABLE names",
        "ALTER TABLE names_v3 RENAME TO names",
        "ALTER TABLE entries_v3 RENAME TO entries",
        _PLAN_KEY_INDEX,
    )


def create_schema(connection: sqlite3.Connection) -> None:
    """Gives an empty file the schema and its header, inside the caller's transaction."""
    for statement in _SCHEMA:
        connection.execute(statement)
    connection.execute(f"PRAGMA application_id = {APPLICATION_ID}")
    connection.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")


def migrate(connection: sqlite3.Connection, schema_version: int) -> None:
    """Migrates a file of an older schema to :data:`SCHEMA_VERSION` inside the caller's transaction.

    Every row is kept (see the module docstring); ``ALTER TABLE ... ADD COLUMN`` is not used, as it would put
    a new column after the large texts, which listing would then read.
    """
    if schema_version < SCHEMA_VERSION:
        for statement in _migration(schema_version):
            connection.execute(statement)
    connection.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")


def header(connection: sqlite3.Connection) -> tuple[int, int]:
    """The file's ``(application_id, user_version)``."""
    application_id = connection.execute("PRAGMA application_id").fetchall()[0][0]
    schema_version = connection.execute("PRAGMA user_version").fetchall()[0][0]
    return int(application_id), int(schema_version)


def object_count(connection: sqlite3.Connection) -> int:
    """How many schema objects (tables, indexes) the file holds."""
    return int(connection.execute("SELECT count(*) FROM sqlite_master").fetchall()[0][0])


def is_empty(application_id: int, schema_version: int, objects: int) -> bool:
    """Whether the header and contents are those of a new or empty file (no schema yet)."""
    return application_id == 0 and schema_version == 0 and objects == 0


def check_header(application_id: int, schema_version: int, objects: int, path: str) -> None:
    """Raises unless the header is that of a cairn library of a schema version the store reads.

    Raises:
        StoreError: Naming the file ``path``, what it is and what was expected.
    """
    if application_id != APPLICATION_ID:
        raise StoreError(
            f"not a cairn library: an SQLite database of something else (application_id "
            f"{application_id:#x}, {objects} schema objects); expected a cairn library "
            f"(application_id {APPLICATION_ID:#x}) or a new or empty file",
            path=path,
        )
    if schema_version > SCHEMA_VERSION:
        raise StoreError(
            f"written by a newer cairn (schema version {schema_version}); this cairn reads schema "
            f"versions {FIRST_SCHEMA_VERSION} to {SCHEMA_VERSION}",
            path=path,
        )
    if schema_version < FIRST_SCHEMA_VERSION:
        raise StoreError(
            f"unknown schema version {schema_version}; expected {FIRST_SCHEMA_VERSION} to {SCHEMA_VERSION}",
            path=path,
        )


def readable_schema(connection: sqlite3.Connection, path: str) -> int:
    """The schema version of a file opened read-only: 0 for an empty file (an empty library).

    Raises:
        StoreError: When the file is not a cairn library this module reads.
    """
    application_id, schema_version = header(connection)
    objects = object_count(connection)
    if is_empty(application_id, schema_version, objects):
        return 0
    check_header(application_id, schema_version, objects, path)
    return schema_version


def select_list(schema_version: int, columns: tuple[str, ...]) -> str:
    """The select list of ``columns`` for a schema version (schema 1: ``validated`` as ``checked``)."""
    if schema_version >= 2:
        return ", ".join(columns)
    return ", ".join("validated AS checked" if column == "checked" else column for column in columns)
