"""The root of cairn's exception hierarchy, below every package.

Every error cairn raises on purpose derives from :class:`CairnError`; each package roots its own
hierarchy in it (``RobotModelError`` in ``robots``, ``ScenarioError`` in ``scenarios``, ``LibraryError`` in
``library``, ``PlannerError`` in ``planner``, ``ControllerError`` in ``controller``). The command line maps an
error to its process exit code through ``exit_code``.
"""

from __future__ import annotations


class CairnError(Exception):
    """Base class of every error cairn raises on purpose.

    Attributes:
        exit_code: The process exit code the command line uses for this error.
    """

    exit_code: int = 1


class InputError(CairnError):
    """Bad input from a user: a file, a query or a command-line argument (exit code 2)."""

    exit_code = 2
