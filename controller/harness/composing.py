"""A composition from the command line: its motions fetched, the planner reached for repositioning gaits.

The motions come from a library file (``--library PATH``, the default library when neither is given) or
from the cairn service (``--connect ENDPOINT``); an unchecked library motion (stored without validation) is
refused, as ``cairn run --motion`` refuses it. Repositioning gaits are planned by the planner installed
beside the controller (the ``cairn.planner`` entry point; the controller never imports the planner), so
``reposition`` and ``auto`` need it; without it ``reposition`` is refused with that reason.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from controller.compose.composer import ComposedMotion, RepositionPlanner, Stance, compose
from controller.control.mpc_problem import MpcSettings
from controller.errors import ControllerInputError
from controller.harness.references import checked_reference
from library.motion import Motion
from robots.model import RobotModel, load_robot
from scenarios.composition import Composition
from scenarios.model import Scenario
from scenarios.reader import resolve_scenario

__all__ = ["compose_file", "fetch_motions", "planner_reposition", "scenario_of"]


def scenario_of(composition: Composition, override: str | None = None) -> Scenario:
    """The composition's scenario (``override`` when given: ``cairn run SCENARIO --composition``).

    Raises:
        ControllerInputError: When neither names one.
    """
    reference = override or composition.scenario_reference()
    if reference is None:
        raise ControllerInputError(
            f'{composition.source}: the composition names no scenario (a scenario = "NAME" line is needed)'
        )
    return resolve_scenario(reference)


def fetch_motions(
    references: Sequence[str],
    robot: str,
    *,
    library: str | Path | None = None,
    connect: Sequence[str] | None = None,
    timeout_s: float = 10.0,
) -> list[Motion]:
    """The library motions of a composition's steps for a robot, in order (a reference fetched once).

    Args:
        references: ``NAME`` or ``NAME@V`` per step.
        robot: The robot the motions are for (the composition's scenario's): another robot's motion of the
            same name is never taken.
        library: The library file (the default library when ``None`` and no ``connect``).
        connect: Zenoh endpoints of a cairn service to fetch from instead.
        timeout_s: The service's timeout [s].

    Raises:
        ControllerInputError: For an unchecked motion.
        LibraryError: For an unknown motion or an unreadable library (exit code 2).
    """
    fetched: dict[str, Motion] = {}
    if connect:
        from library.client import ServiceClient

        with ServiceClient(list(connect), timeout=timeout_s) as client:
            listing = client.list(robot=robot)
            for reference in dict.fromkeys(references):
                fetched[reference] = client.get(checked_reference(listing, reference, robot), robot=robot)
    else:
        from library.store import Library

        with Library(library, read_only=True) as store:
            listing = [summary.to_dict() for summary in store.list(robot)]
            for reference in dict.fromkeys(references):
                fetched[reference] = store.motion(checked_reference(listing, reference, robot), robot=robot)
    return [fetched[reference] for reference in references]


def planner_reposition(seed: int = 0) -> RepositionPlanner | None:
    """Repositioning gaits from the installed planner, or ``None`` when none is installed."""
    from library.planning import default_planner_backend

    backend = default_planner_backend()
    if backend is None:
        return None

    def plan(scenario: Scenario) -> Motion:
        settings = backend.settings(scenario, {"seed": seed})
        return backend.plan(scenario, settings, name="reposition").motion

    return plan


def compose_file(
    composition: Composition,
    scenario: Scenario,
    motions: Sequence[Motion],
    *,
    robot: RobotModel | None = None,
    initial: Stance | None = None,
    settings: MpcSettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> ComposedMotion:
    """:func:`~controller.compose.composer.compose` with the installed planner for repositioning gaits."""
    robot = robot or load_robot(scenario.robot)
    return compose(
        composition,
        motions,
        scenario,
        robot,
        initial=initial,
        reposition=planner_reposition(),
        settings=settings,
        progress=progress,
    )
