"""The planner as the library service's planning backend (entry point ``cairn.planner``).

The library sits below the planner and never imports it; ``cairn serve`` finds this backend through
the ``cairn.planner`` entry-point group, so the service can plan on demand. The planner's modules (CasADi,
OMPL, Pinocchio) are imported when a method first needs them, not with the entry point: a service listens
before it has them (its first plan request pays for them, its workers import them at start).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.pipeline import PlanResult
    from scenarios.model import Scenario


class PlannerBackend:
    """Plans motions for the service: settings resolution (for the plan cache key) and planning."""

    def settings(self, scenario: Scenario, overrides: Mapping[str, Any]) -> dict[str, Any]:
        """The effective planner settings of a request, as a JSON-able dict.

        Args:
            scenario: The scenario (its ``[planner]`` table applies first).
            overrides: The request's settings (``seed``, ``planner``, ``time_limit``).

        Returns:
            Every planner setting by name.

        Raises:
            PlannerSettingsError: For an unknown key or a bad value (exit code 2).
        """
        from planner.pipeline import effective_settings

        return effective_settings(scenario, dict(overrides)).to_dict()

    def warm_up(self) -> None:
        """Loads every robot's model (cached per process): a worker's first plan does not pay for it."""
        import planner.pipeline  # noqa: F401 - the planner's modules, before the first plan
        from robots.model import load_robot
        from robots.registry import robot_ids

        for robot_id in robot_ids():
            load_robot(robot_id)

    def plan(
        self,
        scenario: Scenario,
        settings: Mapping[str, Any],
        name: str | None = None,
        progress: Callable[[str, str], None] | None = None,
    ) -> PlanResult:
        """Plans a validated motion.

        Args:
            scenario: The scenario.
            settings: Settings from :meth:`settings`.
            name: The motion's name; the scenario's when ``None``.
            progress: Called with ``(stage, event)`` as the pipeline goes (see ``planner.pipeline.plan``).

        Returns:
            The plan: its ``motion`` and the validator's ``report`` of it, which the library's store takes
            instead of validating again (``library.planning.store_plan``).

        Raises:
            PlanningError: When no plan was found (exit code 3).
        """
        from planner.pipeline import plan
        from planner.settings import PlannerSettings

        return plan(scenario, PlannerSettings(**settings), name=name, progress=progress)


def backend() -> PlannerBackend:
    """The entry point: a new planner backend."""
    return PlannerBackend()
