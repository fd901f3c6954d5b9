"""Plan once, then answer from the library: the cache the plan service and the batch runner share.

A plan is keyed by the scenario's content and the planner's effective settings (seed included,
:func:`plan_key`); a stored motion with that key is returned instead of planning again. The planner is
reached through the ``cairn.planner`` entry point (:func:`default_planner_backend`), so the library never
imports it.
"""

from __future__ import annotations

import hashlib
import json
from importlib.metadata import entry_points
from typing import Any

from library.errors import LibraryError
from library.store import Entry, Library
from scenarios.model import Scenario


class PlannerUnavailableError(LibraryError):
    """No planner backend is installed (the ``cairn.planner`` entry point); exit code 2."""

    exit_code = 2


UNKEYED_SETTINGS = frozenset({"time_limit"})
"""Settings that do not change a plan, only whether it finishes: not part of its cache key (the
planner's searches are bounded by work; the time limit is an outer wall-clock cap)."""


def plan_key(scenario_sha256: str, settings: dict[str, Any]) -> str:
    """The cache key of a plan: the scenario's content and the effective settings, seed included.

    Settings in ``UNKEYED_SETTINGS`` are left out: the same plan under another time limit is the same.
    """
    keyed = {name: value for name, value in settings.items() if name not in UNKEYED_SETTINGS}
    text = json.dumps({"scenario_sha256": scenario_sha256, "settings": keyed}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def default_planner_backend() -> Any:
    """The planning backend from the ``cairn.planner`` entry points, or ``None`` when none is installed."""
    for entry in entry_points(group="cairn.planner"):
        if entry.name == "default":
            return entry.load()()
    return None


def plan_or_fetch(
    library: Library,
    backend: Any,
    scenario: Scenario,
    scenario_text: str | None,
    overrides: dict[str, Any],
    name: str | None = None,
) -> tuple[Entry, bool]:
    """The library's motion for this scenario and these settings, planned and stored if there is none.

    Args:
        library: The motion library.
        backend: The planner backend (``settings(scenario, overrides)``, ``plan(scenario, settings, name)``).
        scenario: The scenario.
        scenario_text: Its TOML text (stored with the motion), or ``None``.
        overrides: Planner settings overriding the scenario's (``seed``, ``time_limit``, ...).
        name: The entry's name; the scenario's when ``None``. A cached plan under another name is not used.

    Returns:
        ``(entry, cached)``: the stored entry and whether it came from the library without planning.

    Raises:
        PlannerUnavailableError: When ``backend`` is ``None``.
        InputError: For bad settings (from the backend).
        PlanningError: When no plan was found (from the backend, exit code 3).
    """
    if backend is None:
        raise PlannerUnavailableError("no planner backend is installed (the cairn.planner entry point)")
    settings = backend.settings(scenario, overrides)
    key = plan_key(scenario.content_sha256, settings)
    cached = library.find_by_plan_key(key)
    if cached is not None and (name is None or cached.name == name):
        return cached, True
    motion = backend.plan(scenario, settings, name=name)
    return library.store(motion, scenario, name=name, plan_key=key, scenario_text=scenario_text), False
