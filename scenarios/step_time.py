"""A moment of a motion's contact schedule: a push time given as a step of the gait and a phase of it.

``at = { step = K, phase = P }`` is the moment a fraction ``P`` of the way through the ``K``-th step, counted
from 0: step ``K`` runs from the ``K``-th lift-off to the next one (the last step to the motion's end). A
lift-off is the first sample at which a foot the previous sample had in contact is out of it; feet lifting
at the same sample make one step. It is resolved against the motion as executed (its time scale applied),
so the same ``{ step, phase }`` is the same moment of the gait however fast the motion runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from scenarios import _checks
from scenarios.errors import FieldError, ScenarioError

MAX_STEP = 100_000
"""The largest step index (a motion of at most 200 000 samples has fewer steps)."""

STEP_TIME_KEYS = ("step", "phase")
"""The keys of a step time's table, in the order files write them."""


@dataclass(frozen=True)
class StepTime:
    """The moment ``phase`` of the way through step ``step`` of the executed motion's contact schedule.

    Attributes:
        step: The step, counted from 0, in [0, 100000].
        phase: The fraction of the step, in [0, 1).
    """

    step: int
    phase: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "step", _checks.integer(self.step, "step", minimum=0, maximum=MAX_STEP))
        phase = _checks.number(self.phase, "phase", minimum=0.0)
        if phase >= 1.0:
            raise FieldError(f"got {phase!r}", key="phase", expected="a fraction in [0, 1)")
        object.__setattr__(self, "phase", phase)

    @classmethod
    def of(cls, value: Any, key: str = "at") -> StepTime:
        """A step time from its table (``{"step": K, "phase": P}``, both keys, nothing else).

        Raises:
            FieldError: Naming ``key`` when the keys are not ``step`` and ``phase`` or a value is bad.
        """
        if isinstance(value, StepTime):
            return value
        if not isinstance(value, dict) or sorted(value) != sorted(STEP_TIME_KEYS):
            raise FieldError(f"got {value!r}", key=key, expected="seconds, or { step = K, phase = P }")
        try:
            return cls(value["step"], value["phase"])
        except FieldError as error:
            raise FieldError(error.detail, key=f"{key}.{error.key}", expected=error.expected) from error

    def to_dict(self) -> dict[str, Any]:
        """The table a file writes: ``{"step": K, "phase": P}``."""
        return {"step": self.step, "phase": self.phase}

    def resolve(self, lift_offs_s: np.ndarray, duration_s: float) -> float:
        """The moment [s] on the time axis of ``lift_offs_s`` (the executed motion's lift-offs).

        Raises:
            ScenarioError: When the motion has no step ``step``.
        """
        count = len(lift_offs_s)
        if self.step >= count:
            raise ScenarioError(
                f"a push at step {self.step}: the motion has {count} steps"
                + (f" (0 to {count - 1})" if count else ""),
                key="at.step",
            )
        start = float(lift_offs_s[self.step])
        end = float(lift_offs_s[self.step + 1]) if self.step + 1 < count else float(duration_s)
        return start + self.phase * (end - start)


def lift_off_times_s(t: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """The distinct lift-off times of a contact schedule, ascending [s].

    Args:
        t: The sample times [s], shape (N,), ascending.
        contact: Per sample and foot, whether the foot is in contact, shape (N, feet).
    """
    contact = np.asarray(contact, dtype=bool)
    lifted = (contact[:-1] & ~contact[1:]).any(axis=1)
    return np.asarray(t, dtype=float)[1:][lifted]
