"""Library references a run may execute: resolved to their exact version, unchecked motions refused."""

from __future__ import annotations

from controller.errors import ControllerInputError
from library.store import format_reference, parse_reference

__all__ = ["checked_reference"]


def checked_reference(entries: list[dict], reference: str, *, allow_unchecked: bool = False) -> str:
    """The exact ``name@version`` a reference means in a library listing, refusing an unchecked motion.

    Args:
        entries: The library's listing (:meth:`~library.store.EntrySummary.to_dict` per entry, as the
            service's ``cairn/library/motions`` answers).
        reference: ``NAME`` (the latest version) or ``NAME@VERSION``.
        allow_unchecked: Accept an entry that is not checked.

    Returns:
        The entry's full reference; the reference as given when the listing has no such entry (fetching it
        then reports the unknown motion).

    Raises:
        ControllerInputError: When the entry is unchecked and not ``allow_unchecked`` (exit code 2).
    """
    name, version = parse_reference(reference)
    versions = [
        entry for entry in entries if entry.get("name") == name and version in (None, entry.get("version"))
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
