"""The plan's outer wall-clock cap.

Every search of the planner is bounded by work that does not depend on the machine's speed (OMPL
validity checks, crawl-search expansions, IPOPT iterations; see ``planner.settings``), so a seed gives
the same plan on an idle and on a loaded machine. The wall clock only caps the whole plan from outside:
when it cuts a search short, the failure says so (``PlanningError.cut_short``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass


@dataclass(frozen=True)
class WallClock:
    """A deadline on the monotonic clock.

    Attributes:
        limit_s: The cap [s] (``inf`` for none).
        started_s: When it started, ``time.monotonic()`` [s].
    """

    limit_s: float
    started_s: float

    def __post_init__(self) -> None:
        if math.isnan(self.limit_s) or self.limit_s <= 0.0:
            raise ValueError(f"WallClock expects a positive limit, got {self.limit_s!r}")

    @classmethod
    def start(cls, limit_s: float) -> WallClock:
        """A cap of ``limit_s`` seconds from now."""
        return cls(float(limit_s), time.monotonic())

    @classmethod
    def unlimited(cls) -> WallClock:
        """No cap."""
        return cls(math.inf, time.monotonic())

    def elapsed_s(self) -> float:
        """Seconds since the start [s]."""
        return time.monotonic() - self.started_s

    def remaining_s(self) -> float:
        """Seconds left before the cap, at least 0 [s]."""
        return max(0.0, self.limit_s - self.elapsed_s())

    def expired(self) -> bool:
        """Whether the cap has passed."""
        return self.elapsed_s() >= self.limit_s
