"""Library references a run may execute: resolved to their exact version, unchecked motions refused."""

from __future__ import annotations

from controller.errors import ControllerInputError
from library.references import format_reference, parse_reference

__all__ = ["checked_reference"]


def checked_reference(
    entries: list[dict], reference: str, robot: str, *, allow_unchecked: bool = False
) -> str:
    """The exact ``name@version`` a reference means for a robot in a listing; an unchecked motion refused.

    Args:
        entries: The library's listing (:meth:`~library.store.EntrySummary.to_dict` per entry, as the
            service's ``cairn/library/motions`` answers); only ``robot``'s entries count.
        reference: ``NAME`` (the latest version) or ``NAME@VERSION``.
        robot: The robot the motion is for.
        allow_unchecked: Accept an entry that is not checked.

    Returns:
        The entry's full reference; the reference as given when the listing has no such entry (fetching it
        then reports the unknown motion).

    Raises:
        ControllerInputError: When the entry is unchecked and not ``allow_unchecked`` (exit code 2).
    """
    name, version = parse_reference(reference)
    versions = [
        entry
        for entry in entries
        if entry.get("name") == name
        and entry.get("robot") == robot
        and version in (None, entry.get("version"))
    ]
    if not versions:
        return reference
    entry = max(versions, key=lambda item: item["version"])
    found = format_reference(name, entry["version"])
    # A service older than the checked flag stored only validated motions as "validated".
    checked = entry.get("checked", entry.get("validated", False))
    if not checked and not allow_unchecked:
        raise ControllerInputError(
            f"motion {found} is unchecked: it was not found valid on its scenario when it was stored "
            "(imported with --unchecked), so it may be unsafe to execute; validate it (cairn library import "
            "FILE.json --scenario SCENARIO) or run it anyway with --allow-unchecked"
        )
    return found
