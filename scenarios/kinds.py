"""The names of what ``cairn scenario generate`` makes (light: the command line offers them as choices).

The generators and families themselves are :mod:`scenarios.generator` and :mod:`scenarios.families`, which
check at import that their tables have exactly these names.
"""

from __future__ import annotations

__all__ = ["DIFFICULTIES", "FAMILY_NAMES", "INFEASIBLE_NAMES", "KINDS"]

KINDS: tuple[str, ...] = ("stones", "curved", "overhead")
"""The kinds :func:`scenarios.generator.generate` knows."""

DIFFICULTIES: tuple[str, ...] = ("easy", "moderate", "hard")
"""The difficulties :func:`scenarios.generator.generate` knows."""

FAMILY_NAMES: tuple[str, ...] = ("steps", "stairs", "gaps", "stones", "curved", "overhead", "mixed", "turned")
"""The generalization benchmark's feasible families, in its order (:data:`scenarios.families.FAMILIES`)."""

INFEASIBLE_NAMES: tuple[str, ...] = ("infeasible",)
"""Its infeasible family (:data:`scenarios.families.INFEASIBLE`)."""
