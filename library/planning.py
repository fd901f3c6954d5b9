"""Plan once, then answer from the library: the plan steps ``cairn plan``, the service and the batch share.

A plan is keyed by the robot (its id and its model's sha256, so an updated URDF or SRDF plans again), the
scenario's content and the planner's effective settings (seed included, :func:`plan_key`); a stored motion
with that key (of the scenario's robot) is returned instead of planning again. The planner is
reached through the ``cairn.planner`` entry point (:func:`default_planner_backend`), so the library never
imports it.

The steps, each usable on its own where a caller does them apart (the service looks up on its library
threads and plans in worker processes; ``cairn plan`` always plans and writes its files before storing):

1. :func:`plan_request`: the request's effective settings and cache key (:class:`PlanRequest`);
2. :func:`fetch_plan`: the stored motion of that key, if any;
3. planning (the backend's ``plan``), which validates the motion (a :class:`ValidatedPlan`);
4. :func:`store_plan`: stores the motion under the key with the planner's validation report, so the library
   does not validate it again.

:func:`plan_or_fetch` is the four in a row.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any, Protocol

from library.errors import LibraryError
from library.motion import Motion
from library.store import Entry, Library
from library.validator import ValidationReport
from robots.model import load_robot
from scenarios.model import Scenario

__all__ = [
    "UNKEYED_SETTINGS",
    "PlanRequest",
    "PlannerUnavailableError",
    "PlanningBackend",
    "ValidatedPlan",
    "default_planner_backend",
    "fetch_plan",
    "plan_key",
    "plan_or_fetch",
    "plan_request",
    "store_plan",
]

_SHA256 = re.compile(r"[0-9a-f]{64}")


class PlannerUnavailableError(LibraryError):
    """No planner backend is installed (the ``cairn.planner`` entry point); exit code 2."""

    exit_code = 2


UNKEYED_SETTINGS = frozenset({"time_limit"})
"""Settings that do not change a plan, only whether it finishes: not part of its cache key (the
planner's searches are bounded by work; the time limit is an outer wall-clock cap)."""


class ValidatedPlan(Protocol):
    """What a backend's ``plan`` returns: the motion and the validator's report of it on the scenario."""

    @property
    def motion(self) -> Motion:
        """The planned motion."""
        ...

    @property
    def report(self) -> ValidationReport:
        """The validator's report of the motion on the scenario it was planned for."""
        ...


class PlanningBackend(Protocol):
    """The planner as the library reaches it (``planner.backend.PlannerBackend``)."""

    def settings(self, scenario: Scenario, overrides: Mapping[str, Any]) -> dict[str, Any]:
        """The effective settings of a request (JSON-able; raises ``InputError`` for bad ones)."""
        ...

    def plan(self, scenario: Scenario, settings: Mapping[str, Any], name: str | None = None) -> ValidatedPlan:
        """Plans and validates a motion (raises ``PlanningError`` when there is no plan)."""
        ...


def plan_key(
    scenario_sha256: str, settings: Mapping[str, Any], robot: str, model_sha256: str | None = None
) -> str:
    """The cache key of a plan: the robot and its model, the scenario's content and the effective settings.

    Settings in ``UNKEYED_SETTINGS`` are left out: the same plan under another time limit is the same. The
    seed is a setting, so it is in the key.

    Args:
        scenario_sha256: The scenario's content digest.
        settings: The effective planner settings.
        robot: The robot id (the scenario's ``robot``).
        model_sha256: The robot model's sha256 (``RobotModel.model_sha256``: its URDF and SRDF); ``None``
            loads the model to read it.

    Returns:
        The key, a sha256 hex digest.

    Raises:
        RobotModelError: When ``model_sha256`` is ``None`` and the robot cannot be loaded.
    """
    if model_sha256 is None:
        model_sha256 = load_robot(robot).model_sha256
    keyed = {name: value for name, value in settings.items() if name not in UNKEYED_SETTINGS}
    document = {
        "robot": robot,
        "model_sha256": model_sha256,
        "scenario_sha256": scenario_sha256,
        "settings": keyed,
    }
    return hashlib.sha256(json.dumps(document, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class PlanRequest:
    """A plan to make or to find: the scenario, the effective settings, the entry name and the cache key.

    Attributes:
        scenario: The scenario, read from TOML text (its ``content_sha256`` and ``text`` set): the key is its
            content's (and its robot's), and the text is stored with the motion.
        settings: Every planner setting by name (the backend's ``settings``); a copy, treat it as read-only.
        name: The entry's name; the scenario's when ``None``. A cached plan under another name is not used.
        model_sha256: The sha256 of the scenario's robot model (``load_robot(scenario.robot)``), computed.
        key: The cache key (:func:`plan_key`), computed.
    """

    scenario: Scenario
    settings: dict[str, Any]
    name: str | None = None
    model_sha256: str = field(init=False)
    key: str = field(init=False)

    def __post_init__(self) -> None:
        if not isinstance(self.scenario, Scenario):
            raise ValueError(f"PlanRequest.scenario: expected a Scenario, got {type(self.scenario).__name__}")
        if not _SHA256.fullmatch(self.scenario.content_sha256):
            raise ValueError(
                f"PlanRequest.scenario: scenario {self.scenario.name!r} has no content digest (built in "
                "memory); expected a scenario read from TOML text, whose content keys the plan cache"
            )
        if not isinstance(self.settings, Mapping):
            raise ValueError(f"PlanRequest.settings: expected a mapping, got {type(self.settings).__name__}")
        if self.name is not None and (not isinstance(self.name, str) or not self.name):
            raise ValueError(f"PlanRequest.name: expected a non-empty string or None, got {self.name!r}")
        object.__setattr__(self, "settings", dict(self.settings))
        robot = self.scenario.robot
        object.__setattr__(self, "model_sha256", load_robot(robot).model_sha256)
        key = plan_key(self.scenario.content_sha256, self.settings, robot, self.model_sha256)
        object.__setattr__(self, "key", key)

    @property
    def robot(self) -> str:
        """The robot the plan is for (the scenario's)."""
        return self.scenario.robot


def default_planner_backend() -> Any:
    """The planning backend from the ``cairn.planner`` entry points, or ``None`` when none is installed."""
    for entry in entry_points(group="cairn.planner"):
        if entry.name == "default":
            return entry.load()()
    return None


def plan_request(
    backend: PlanningBackend | None, scenario: Scenario, overrides: Mapping[str, Any], name: str | None = None
) -> PlanRequest:
    """The request of a scenario and settings: the backend's effective settings and the cache key.

    Args:
        backend: The planner backend, or ``None`` when none is installed.
        scenario: The scenario, read from TOML text.
        overrides: Planner settings overriding the scenario's (``seed``, ``time_limit``, ...).
        name: The entry's name, or ``None`` for the scenario's.

    Returns:
        The request.

    Raises:
        PlannerUnavailableError: When ``backend`` is ``None``.
        InputError: For bad settings (from the backend).
        RobotModelError: When the scenario's robot model cannot be loaded (exit code 2).
        ValueError: For a scenario built in memory (no content digest).
    """
    if backend is None:
        raise PlannerUnavailableError("no planner backend is installed (the cairn.planner entry point)")
    return PlanRequest(scenario, backend.settings(scenario, dict(overrides)), name)


def fetch_plan(library: Library, request: PlanRequest) -> Entry | None:
    """The stored motion of a request (the latest with its key, of its robot, and of its name if it has one).

    Returns:
        The entry, or ``None``.

    Raises:
        StoreError: When the library cannot be read.
    """
    cached = library.find_by_plan_key(request.key)
    if cached is None or cached.robot != request.robot:
        return None
    if request.name is not None and cached.name != request.name:
        return None
    return cached


def store_plan(
    library: Library,
    request: PlanRequest,
    motion: Motion | str,
    report: ValidationReport | None,
) -> Entry:
    """Stores a planned motion under the request's name and key, with the planner's report of it.

    Args:
        library: The motion library.
        request: The request it was planned for.
        motion: The motion (or its ``cairn.motion/1`` JSON text, e.g. from a worker process).
        report: The validator's report of it on ``request.scenario`` (the planner's: the library then does
            not validate again), or ``None`` to have the library validate it.

    Returns:
        The new entry.

    Raises:
        ReportMismatchError: When the report is not the motion's on the scenario.
        MotionRejectedError: When the motion is invalid. See ``Library.store`` for the rest.
    """
    return library.store(motion, request.scenario, name=request.name, plan_key=request.key, report=report)


def plan_or_fetch(
    library: Library,
    backend: PlanningBackend | None,
    scenario: Scenario,
    overrides: Mapping[str, Any],
    name: str | None = None,
) -> tuple[Entry, bool]:
    """The library's motion for this scenario and these settings, planned and stored if there is none.

    Args:
        library: The motion library.
        backend: The planner backend (``settings(scenario, overrides)``, ``plan(scenario, settings, name)``).
        scenario: The scenario, read from TOML text (its text is stored with the motion).
        overrides: Planner settings overriding the scenario's (``seed``, ``time_limit``, ...).
        name: The entry's name; the scenario's when ``None``. A cached plan under another name is not used.

    Returns:
        ``(entry, cached)``: the stored entry and whether it came from the library without planning.

    Raises:
        PlannerUnavailableError: When ``backend`` is ``None``.
        InputError: For bad settings (from the backend).
        PlanningError: When no plan was found (from the backend, exit code 3).
        ValueError: For a scenario built in memory (no content digest to key the cache).
    """
    request = plan_request(backend, scenario, overrides, name)
    cached = fetch_plan(library, request)
    if cached is not None:
        return cached, True
    planned = backend.plan(scenario, request.settings, name=name)  # type: ignore[union-attr]
    return store_plan(library, request, planned.motion, planned.report), False
