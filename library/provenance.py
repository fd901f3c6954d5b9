"""The provenance of a planned motion, typed: what cairn's planner writes into a motion's ``provenance``.

A motion's ``provenance`` is a free-form JSON object in the interchange format
(``../shared/docs/formats.md``); cairn's planner fills it as ``docs/formats.md`` documents, and
:class:`PlanProvenance` is that object as a type: the planner builds one and writes
:meth:`PlanProvenance.to_dict` (exactly the documented JSON, keys in the documented order), readers parse it
with :meth:`PlanProvenance.from_dict`, which is strict: a missing key or a value of the wrong type is a
:class:`~library.errors.ProvenanceError` naming the dotted key and what was expected. Keys the planner does
not write (another tool's, or a caller's tags) are kept in :attr:`PlanProvenance.extra` and written back after
the planner's, so ``from_dict`` then ``to_dict`` gives the object back unchanged.

A motion that was not made by cairn's planner (imported, hand-written) has some other provenance: readers that
accept any motion catch :class:`~library.errors.ProvenanceError` (or use :func:`plan_provenance_of`, which
gives ``None``), and :func:`claimed_scenario_sha256` reads the one field the library needs of any motion.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

from library.errors import ProvenanceError

__all__ = [
    "Attempt",
    "NlpStats",
    "PlanProvenance",
    "PosePathStats",
    "StanceStats",
    "ValidationSummary",
    "claimed_scenario_sha256",
    "plan_provenance_of",
]

_SHA256 = re.compile(r"[0-9a-f]{64}")
_KEYS = (
    "planner",
    "settings",
    "seed",
    "attempt_seed",
    "scenario_sha256",
    "steps",
    "knots",
    "pose_path",
    "stances",
    "nlp",
    "versions",
    "validation",
    "attempts",
    "timings_s",
    "planning_time_s",
)
"""The planner's keys, in the order it writes them."""


class _Report(Protocol):
    """What :meth:`ValidationSummary.from_report` reads of a ``library.validator.ValidationReport``."""

    valid: bool
    min_com_margin_m: float | None
    min_torso_clearance_m: float | None
    min_leg_clearance_m: float | None
    leg_clearance_by_group_m: dict[str, float]


def _get(document: Mapping[str, Any], key: str, where: str) -> Any:
    if not isinstance(document, Mapping):
        raise ProvenanceError(f"got {type(document).__name__}, expected an object", field=where)
    if key not in document:
        raise ProvenanceError("missing, expected it in a plan's provenance", field=_join(where, key))
    return document[key]


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _integer(document: Mapping[str, Any], key: str, where: str = "") -> int:
    value = _get(document, key, where)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ProvenanceError(f"got {value!r}, expected an integer", field=_join(where, key))
    return value


def _number(value: Any, where: str, *, optional: bool = False) -> float | None:
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        expected = "a finite number or null" if optional else "a finite number"
        raise ProvenanceError(f"got {value!r}, expected {expected}", field=where)
    return value


def _text(document: Mapping[str, Any], key: str, where: str = "") -> str:
    value = _get(document, key, where)
    if not isinstance(value, str):
        raise ProvenanceError(f"got {value!r}, expected a string", field=_join(where, key))
    return value


def _object(document: Mapping[str, Any], key: str, where: str = "") -> Mapping[str, Any]:
    value = _get(document, key, where)
    if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
        raise ProvenanceError(
            f"got {type(value).__name__}, expected an object with string keys", field=_join(where, key)
        )
    return value


def _numbers(document: Mapping[str, Any], key: str, where: str = "") -> dict[str, float]:
    table = _object(document, key, where)
    here = _join(where, key)
    return {name: _number(value, _join(here, name)) for name, value in table.items()}  # type: ignore[misc]


@dataclass(frozen=True)
class Attempt:
    """One attempt of a plan: a pose path with its own seed, and how far it got.

    Attributes:
        seed: The attempt's seed.
        stage: The stage it ended in (``validation`` for the attempt that gave the plan).
        outcome: ``valid``, or why it failed.
    """

    seed: int
    stage: str
    outcome: str

    def to_dict(self) -> dict[str, object]:
        """The attempt as a JSON-able dict: ``{"seed", "stage", "outcome"}``."""
        return {"seed": self.seed, "stage": self.stage, "outcome": self.outcome}

    @classmethod
    def from_dict(cls, document: Mapping[str, Any], where: str = "attempts") -> Attempt:
        """The attempt of its dict (see :meth:`to_dict`).

        Raises:
            ProvenanceError: When a key is missing or has the wrong type.
        """
        return cls(
            _integer(document, "seed", where),
            _text(document, "stage", where),
            _text(document, "outcome", where),
        )


@dataclass(frozen=True)
class PosePathStats:
    """The sampled torso-pose path: ``pose_path`` of the provenance.

    Attributes:
        states: Poses of the path.
        validity_checks: Poses the sampler checked.
    """

    states: int
    validity_checks: int

    def to_dict(self) -> dict[str, int]:
        """``{"states", "validity_checks"}``."""
        return {"states": self.states, "validity_checks": self.validity_checks}

    @classmethod
    def from_dict(cls, document: Mapping[str, Any], where: str = "pose_path") -> PosePathStats:
        """The statistics of their dict.

        Raises:
            ProvenanceError: When a key is missing or not an integer.
        """
        return cls(_integer(document, "states", where), _integer(document, "validity_checks", where))


@dataclass(frozen=True)
class StanceStats:
    """The crawl search: ``stances`` of the provenance.

    Attributes:
        expansions: Steps the search tested.
        swing_steps: Steps of the crawl whose torso moves during the swing or whose swinging leg
            stretches past the standing reach (``planner.stances``: the swing test).
        crouched_steps: Steps of the crawl with the legs crouched below their height range, under an
            obstacle.
    """

    expansions: int
    swing_steps: int = 0
    crouched_steps: int = 0

    def to_dict(self) -> dict[str, int]:
        """``{"expansions", "swing_steps", "crouched_steps"}``."""
        return {
            "expansions": self.expansions,
            "swing_steps": self.swing_steps,
            "crouched_steps": self.crouched_steps,
        }

    @classmethod
    def from_dict(cls, document: Mapping[str, Any], where: str = "stances") -> StanceStats:
        """The statistics of their dict (motions planned before the step counts have only expansions).

        Raises:
            ProvenanceError: When ``expansions`` is missing, or a count is not an integer.
        """
        counts = {
            key: _integer(document, key, where)
            for key in ("swing_steps", "crouched_steps")
            if key in document
        }
        return cls(_integer(document, "expansions", where), **counts)


@dataclass(frozen=True)
class NlpStats:
    """The refinement NLP: ``nlp`` of the provenance.

    Attributes:
        status: IPOPT's return status (e.g. ``Solve_Succeeded``).
        iterations: IPOPT iterations.
        variables: Decision variables.
        constraints: Constraints.
    """

    status: str
    iterations: int
    variables: int
    constraints: int

    def to_dict(self) -> dict[str, object]:
        """``{"status", "iterations", "variables", "constraints"}``."""
        return {
            "status": self.status,
            "iterations": self.iterations,
            "variables": self.variables,
            "constraints": self.constraints,
        }

    @classmethod
    def from_dict(cls, document: Mapping[str, Any], where: str = "nlp") -> NlpStats:
        """The statistics of their dict.

        Raises:
            ProvenanceError: When a key is missing or has the wrong type.
        """
        return cls(
            _text(document, "status", where),
            _integer(document, "iterations", where),
            _integer(document, "variables", where),
            _integer(document, "constraints", where),
        )


@dataclass(frozen=True)
class ValidationSummary:
    """The planner's validation of the plan: ``validation`` of the provenance.

    Attributes:
        valid: Whether every check passed (true for a plan).
        min_com_margin_m: The smallest COM margin [m], or ``None``.
        min_torso_clearance_m: The smallest torso clearance [m], or ``None``.
        min_leg_clearance_m: The smallest leg clearance but the feet [m], or ``None``.
        leg_clearance_by_group_m: The smallest clearance per link group [m], rounded to 0.1 mm.
    """

    valid: bool
    min_com_margin_m: float | None
    min_torso_clearance_m: float | None
    min_leg_clearance_m: float | None
    leg_clearance_by_group_m: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "leg_clearance_by_group_m", dict(self.leg_clearance_by_group_m))

    @classmethod
    def from_report(cls, report: _Report) -> ValidationSummary:
        """The summary of a validator's report (``library.validator.ValidationReport``)."""
        return cls(
            valid=report.valid,
            min_com_margin_m=report.min_com_margin_m,
            min_torso_clearance_m=report.min_torso_clearance_m,
            min_leg_clearance_m=report.min_leg_clearance_m,
            leg_clearance_by_group_m={
                group: round(value, 4) for group, value in report.leg_clearance_by_group_m.items()
            },
        )

    def to_dict(self) -> dict[str, object]:
        """The summary's dict: ``valid``, the three minimum clearances and ``leg_clearance_by_group_m``."""
        return {
            "valid": self.valid,
            "min_com_margin_m": self.min_com_margin_m,
            "min_torso_clearance_m": self.min_torso_clearance_m,
            "min_leg_clearance_m": self.min_leg_clearance_m,
            "leg_clearance_by_group_m": dict(self.leg_clearance_by_group_m),
        }

    @classmethod
    def from_dict(cls, document: Mapping[str, Any], where: str = "validation") -> ValidationSummary:
        """The summary of its dict.

        Raises:
            ProvenanceError: When a key is missing or has the wrong type.
        """
        valid = _get(document, "valid", where)
        if not isinstance(valid, bool):
            raise ProvenanceError(f"got {valid!r}, expected true or false", field=_join(where, "valid"))
        margins = {
            key: _number(_get(document, key, where), _join(where, key), optional=True)
            for key in ("min_com_margin_m", "min_torso_clearance_m", "min_leg_clearance_m")
        }
        return cls(
            valid=valid,
            **margins,
            leg_clearance_by_group_m=_numbers(document, "leg_clearance_by_group_m", where),
        )


@dataclass(frozen=True)
class PlanProvenance:
    """How cairn's planner made a motion: its ``provenance``, as ``docs/formats.md`` documents it.

    The dict-valued fields are copied when the object is made; treat them as read-only.

    Attributes:
        planner: What planned it (e.g. ``cairn sampling+optimization (rrtconnect + crawl + ipopt
            refinement)``).
        settings: Every planner setting by name (``planner.settings.PlannerSettings.to_dict``).
        seed: The user's seed.
        attempt_seed: The seed of the attempt that gave the plan.
        scenario_sha256: The scenario's content digest (sha256 of its TOML text), ``""`` when it had none.
        steps: Steps of the crawl.
        knots: Knots of the refinement's schedule.
        pose_path: The sampled pose path.
        stances: The crawl search.
        nlp: The refinement NLP.
        versions: Versions of Python and the packages by name.
        validation: The planner's validation of the plan.
        attempts: Every attempt in order, the last one's outcome ``valid``.
        timings_s: Wall time per stage, summed over the attempts [s] (depends on the machine).
        planning_time_s: Their sum [s] (depends on the machine).
        extra: Keys the planner does not write, kept as read, written after the planner's.
    """

    planner: str
    settings: dict[str, Any]
    seed: int
    attempt_seed: int
    scenario_sha256: str
    steps: int
    knots: int
    pose_path: PosePathStats
    stances: StanceStats
    nlp: NlpStats
    versions: dict[str, str]
    validation: ValidationSummary
    attempts: tuple[Attempt, ...]
    timings_s: dict[str, float]
    planning_time_s: float
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("settings", "versions", "timings_s", "extra"):
            object.__setattr__(self, name, dict(getattr(self, name)))
        object.__setattr__(self, "attempts", tuple(self.attempts))
        clash = sorted(set(self.extra) & set(_KEYS))
        if clash:
            raise ValueError(
                f"PlanProvenance.extra: keys {clash} are the planner's fields, expected other keys"
            )

    def to_dict(self) -> dict[str, Any]:
        """The provenance object the planner writes into the motion (JSON-compatible, documented key order).

        Returns:
            A new dict.
        """
        document: dict[str, Any] = {
            "planner": self.planner,
            "settings": dict(self.settings),
            "seed": self.seed,
            "attempt_seed": self.attempt_seed,
            "scenario_sha256": self.scenario_sha256,
            "steps": self.steps,
            "knots": self.knots,
            "pose_path": self.pose_path.to_dict(),
            "stances": self.stances.to_dict(),
            "nlp": self.nlp.to_dict(),
            "versions": dict(self.versions),
            "validation": self.validation.to_dict(),
            "attempts": [attempt.to_dict() for attempt in self.attempts],
            "timings_s": dict(self.timings_s),
            "planning_time_s": self.planning_time_s,
        }
        document.update(self.extra)
        return document

    @classmethod
    def from_dict(cls, document: Mapping[str, Any]) -> PlanProvenance:
        """Reads a plan's provenance (what :meth:`to_dict` writes), strictly.

        Args:
            document: A motion's ``provenance``.

        Returns:
            The provenance; ``to_dict`` of it equals ``document``.

        Raises:
            ProvenanceError: When it is not a plan's provenance: a key missing or of the wrong type, named.
        """
        if not isinstance(document, Mapping):
            raise ProvenanceError(f"got {type(document).__name__}, expected an object")
        settings = _object(document, "settings")
        versions = _object(document, "versions")
        for name, value in versions.items():
            if not isinstance(value, str):
                raise ProvenanceError(f"got {value!r}, expected a version string", field=f"versions.{name}")
        attempts = _get(document, "attempts", "")
        if not isinstance(attempts, list) or not attempts:
            raise ProvenanceError(
                f"got {type(attempts).__name__}, expected a non-empty list of attempts", field="attempts"
            )
        scenario_sha256 = _text(document, "scenario_sha256")
        if scenario_sha256 and not _SHA256.fullmatch(scenario_sha256):
            raise ProvenanceError(
                f"got {scenario_sha256!r}, expected a sha256 hex digest or ''", field="scenario_sha256"
            )
        return cls(
            planner=_text(document, "planner"),
            settings=dict(settings),
            seed=_integer(document, "seed"),
            attempt_seed=_integer(document, "attempt_seed"),
            scenario_sha256=scenario_sha256,
            steps=_integer(document, "steps"),
            knots=_integer(document, "knots"),
            pose_path=PosePathStats.from_dict(_object(document, "pose_path")),
            stances=StanceStats.from_dict(_object(document, "stances")),
            nlp=NlpStats.from_dict(_object(document, "nlp")),
            versions=dict(versions),
            validation=ValidationSummary.from_dict(_object(document, "validation")),
            attempts=tuple(
                Attempt.from_dict(item, f"attempts[{index}]") for index, item in enumerate(attempts)
            ),
            timings_s=_numbers(document, "timings_s"),
            planning_time_s=_number(_get(document, "planning_time_s", ""), "planning_time_s"),  # type: ignore[arg-type]
            extra={key: value for key, value in document.items() if key not in _KEYS},
        )


def plan_provenance_of(provenance: Mapping[str, Any]) -> PlanProvenance | None:
    """A motion's provenance as the planner's, or ``None`` when it is some other tool's (or damaged).

    Args:
        provenance: The motion's ``provenance``.

    Returns:
        The typed provenance, or ``None``.
    """
    try:
        return PlanProvenance.from_dict(provenance)
    except ProvenanceError:
        return None


def claimed_scenario_sha256(provenance: Mapping[str, Any]) -> str | None:
    """The scenario digest a motion's provenance claims (``scenario_sha256``), of any motion.

    The planner writes it (:attr:`PlanProvenance.scenario_sha256`); another tool's motion may have it too, or
    not, so this reads that one key of any provenance.

    Args:
        provenance: The motion's ``provenance``.

    Returns:
        The claimed digest when it is a string, else ``None``.
    """
    value = provenance.get("scenario_sha256") if isinstance(provenance, Mapping) else None
    return value if isinstance(value, str) else None
