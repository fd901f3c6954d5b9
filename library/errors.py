"""The library package's errors, rooted in :class:`cairn.errors.CairnError`."""

from __future__ import annotations

from typing import Protocol

from cairn.errors import CairnError, InputError


class _Report(Protocol):
    """What an error reads of a validation report (``library.validator.ValidationReport``)."""

    scenario: str

    @property
    def failed(self) -> tuple[str, ...]: ...

    def summary(self) -> str: ...


class LibraryError(CairnError):
    """Base class of the library package's errors."""


class MotionFormatError(InputError, LibraryError):
    """A motion document is malformed: names the field and what was expected (exit code 2)."""

    def __init__(self, message: str, *, source: str = "<motion>", field: str | None = None) -> None:
        self.source = source
        self.field = field
        where = f"{source}: " + (f"{field}: " if field else "")
        super().__init__(f"{where}{message}")


class MotionMismatchError(InputError, LibraryError):
    """A motion does not fit where it is used: another robot, scenario or start state (exit code 2)."""


class StoreError(LibraryError):
    """The motion library's database cannot be used: not a cairn library, corrupt, locked or unwritable.

    Names the database file. Exit code 1: a problem of the environment, not of the request; the subclasses
    for a bad path, a missing library and a write to a read-only one are bad input (exit code 2).

    Attributes:
        path: The database file.
    """

    def __init__(self, message: str, *, path: str) -> None:
        self.path = path
        super().__init__(f"motion library {path}: {message}")


class LibraryPathError(InputError, StoreError):
    """The library path names something that cannot be a library file, e.g. a folder (exit code 2)."""


class LibraryNotFoundError(InputError, StoreError):
    """No library file exists at the path, and the caller asked not to create one (exit code 2).

    Reading commands (``cairn library list``, ``show``, ``export``) never create a library.
    """

    def __init__(self, path: str) -> None:
        self.path = path
        LibraryError.__init__(
            self,
            f"no library at {path}: nothing was stored there yet (cairn plan and cairn library import "
            "create it)",
        )


class ReadOnlyLibraryError(InputError, StoreError):
    """A write to a library that is open read-only: the file or its folder is not writable (exit code 2).

    Attributes:
        path: The database file.
        why: Why the library is read-only.
    """

    def __init__(self, path: str, why: str, doing: str | None = None) -> None:
        self.path = path
        self.why = why
        what = f": cannot {doing}" if doing else ""
        LibraryError.__init__(self, f"the library at {path} is read-only ({why}){what}")


class MotionNotFoundError(InputError, LibraryError):
    """No stored motion has the requested name (or name and version) for the robot (exit code 2).

    Attributes:
        reference: The reference asked for, e.g. ``"stepping_stones@3"``.
        close_matches: Stored names close to the requested one, best first.
        available: What exists instead: the versions of the name when the robot has the name, else the
            stored names (of the robot, when one was asked for).
        robot: The robot asked for (or the one robot that has the name), or ``None``.
        robots: The robots that have the name, when the robot asked for has not, else ``()``.
    """

    def __init__(
        self,
        message: str,
        *,
        reference: str,
        close_matches: tuple[str, ...] = (),
        available: tuple[str, ...] = (),
        robot: str | None = None,
        robots: tuple[str, ...] = (),
    ) -> None:
        self.reference = reference
        self.close_matches = tuple(close_matches)
        self.available = tuple(available)
        self.robot = robot
        self.robots = tuple(robots)
        super().__init__(message)


class AmbiguousMotionError(InputError, LibraryError):
    """A motion asked for without a robot, whose name is stored for several robots (exit code 2).

    Attributes:
        reference: The reference asked for, e.g. ``"crouch"``.
        robots: The robots that have the name, sorted.
        where: Where it is stored (e.g. ``"the library /path/library.sqlite3"``), or ``""``.
        hint: How to give the robot (e.g. ``"add --robot ID"``).
    """

    def __init__(self, reference: str, robots: tuple[str, ...], *, where: str = "", hint: str = "") -> None:
        self.reference = reference
        self.robots = tuple(robots)
        self.where = where
        self.hint = hint or "give the robot it is for"
        place = f" in {where}" if where else ""
        super().__init__(
            f"motion {reference!r} is ambiguous: its name is stored for {len(self.robots)} robots"
            f"{place} ({', '.join(self.robots)}); {self.hint}, one of {', '.join(self.robots)}"
        )


class MotionRejectedError(InputError, LibraryError):
    """A motion was refused by the library because the validator found it invalid (exit code 2).

    Attributes:
        name: The name the motion was to be stored under.
        report: The validator's report (``report.valid`` is false).
        note: What else the user should know (e.g. how to store it anyway), or ``""``.
    """

    def __init__(self, name: str, report: _Report, note: str = "") -> None:
        self.name = name
        self.report = report
        self.note = note
        extra = f"; {note}" if note else ""
        super().__init__(
            f"motion {name!r} refused: it is not statically stable on scenario {report.scenario!r} "
            f"(failed: {', '.join(report.failed)}){extra}:\n{report.summary()}"
        )


class ReportMismatchError(LibraryError):
    """A validation report given to the store is not the report of this motion on this scenario (exit code 1).

    The store takes a caller's report instead of validating again only when it was made for the motion's
    content, the scenario's content and the store's thresholds; a stale or foreign report is a bug of the
    caller, not bad input, so nothing is stored and the message names what differs.

    Attributes:
        name: The name the motion was to be stored under.
        mismatches: What differs, one phrase each (e.g. ``"the motion: the report is for sha256 ..."``).
    """

    def __init__(self, name: str, mismatches: tuple[str, ...]) -> None:
        self.name = name
        self.mismatches = tuple(mismatches)
        super().__init__(
            f"motion {name!r} not stored: the validation report given is not this motion's on this scenario "
            f"({'; '.join(self.mismatches)}); expected the report validate_motion made of this motion on "
            "this scenario with the default thresholds, or no report (the store then validates)"
        )


class ProvenanceError(InputError, LibraryError):
    """A motion's provenance is not that of cairn's planner (``library.provenance``), exit code 2.

    Attributes:
        field: The dotted provenance key that is missing or wrong (``""`` for the whole object).
    """

    def __init__(self, message: str, *, field: str = "") -> None:
        self.field = field
        super().__init__(f"provenance{'.' + field if field else ''}: {message}")


class MotionUncheckedError(InputError, LibraryError):
    """A motion cannot be validated because its scenario is not known, so it is not stored (exit code 2).

    Only a motion stored with ``unchecked=True`` (``cairn library import --unchecked``) may skip validation;
    it is then flagged unchecked.

    Attributes:
        name: The name the motion was to be stored under.
        reason: Why its scenario is not known.
        hint: How to store it after all, or ``""``.
    """

    def __init__(self, name: str, reason: str, hint: str = "") -> None:
        self.name = name
        self.reason = reason
        self.hint = hint
        super().__init__(f"motion {name!r} cannot be validated: {reason}" + (f"; {hint}" if hint else ""))


class MotionNotStoredError(LibraryError):
    """A motion was made (planned) but could not be kept everywhere asked: stored, or written to a file.

    The message says why and where the motion was kept, if anywhere.

    Attributes:
        exit_code: That of the error that prevented keeping it (e.g. 1 for an unusable library file, 2 for a
            read-only one or a file that cannot be written).
    """

    def __init__(self, message: str, *, exit_code: int) -> None:
        self.exit_code = exit_code
        super().__init__(message)


class ReferenceFormatError(InputError, LibraryError):
    """A motion reference (``NAME`` or ``NAME@VERSION``) or a motion name is malformed (exit code 2).

    Attributes:
        reference: The text as given.
    """

    def __init__(self, message: str, *, reference: object) -> None:
        self.reference = reference
        super().__init__(message)


class ServiceError(LibraryError):
    """An error answered by (or about) the zenoh plan service.

    Attributes:
        code: The service's error code (``unknown_motion``, ``ambiguous_motion``, ``bad_selector``,
            ``bad_scenario``, ``bad_request``, ``forbidden``, ``planning_failed``, ``planning_unavailable``,
            ``busy``, ``timeout``, ``shutting_down``, ``internal``; ``docs/service.md``), or
            ``unavailable`` when no service answered.
        details: The rest of the error document.
    """

    def __init__(self, code: str, message: str, details: dict | None = None) -> None:
        self.code = code
        self.details = dict(details or {})
        super().__init__(f"{code}: {message}")


class ServiceUnavailableError(InputError, ServiceError):
    """No service answered within the timeout (exit code 2)."""

    def __init__(self, message: str) -> None:
        super().__init__("unavailable", message)


class RemoteInputError(InputError, ServiceError):
    """The service refused a request as bad input: unknown or ambiguous motion, bad selector (exit 2).

    Also a bad scenario, a bad request or a forbidden parameter.
    """


class RemotePlanningError(ServiceError):
    """The service found no plan (exit code 3), naming the stage that failed."""

    exit_code = 3
