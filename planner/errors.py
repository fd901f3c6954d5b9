"""The planner package's errors, rooted in :class:`cairn.errors.CairnError`.

A planning failure (exit code 3) names the stage that failed and why.
"""

from __future__ import annotations

from cairn.errors import CairnError, InputError


class PlannerError(CairnError):
    """Base class of the planner package's errors."""


class PlannerSettingsError(InputError, PlannerError):
    """A planner setting (from the command line or a scenario's ``[planner]`` table) is invalid (exit 2)."""


class StanceHeightError(InputError, PlannerError):
    """A scenario's start or goal torso height is one its robot cannot stand at (exit 2); names the range."""


class PlanningError(PlannerError):
    """No plan was found (exit code 3).

    Attributes:
        stage: The stage that failed: ``pose_path``, ``stances``, ``refinement`` or ``validation``.
        reason: Why, in words.
        cut_short: Whether the plan's wall-clock cap (``time_limit``), not a work budget, ended the search:
            on a faster or idler machine the same request might succeed.
        attempts: What each attempt (pose path and crawl) before the last one ended with, in words.
    """

    exit_code = 3

    def __init__(
        self, stage: str, reason: str, cut_short: bool = False, attempts: tuple[str, ...] = ()
    ) -> None:
        self.stage = stage
        self.reason = reason
        self.cut_short = cut_short
        self.attempts = attempts
        super().__init__(f"planning failed in stage {stage!r}: {reason}")
