"""The OMPL planners a torso-pose path may be planned with (light: the command line offers them)."""

from __future__ import annotations

PLANNERS: tuple[str, ...] = ("rrtconnect", "rrt", "rrtstar")
"""The ``planner`` setting's values: OMPL's RRT-Connect (the default), RRT and RRT*."""
