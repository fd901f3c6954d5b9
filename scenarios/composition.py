"""Reading ``cairn.composition/1`` files (TOML): library motions to run one after another.

A composition names the terrain it runs on (``scenario``: a packaged scenario's name or a path, relative to
the composition file's folder) and an ordered array ``[[motions]]``; each entry names a library motion
(``motion = "NAME[@V]"``), how the robot gets into it from what came before (``transition``, ``none``,
``time``, ``reposition`` or ``auto``; ``transition_time`` [s] for ``time``) and how it is placed
(``align``: ``previous``, the motion moved so that it starts where the previous one ended, the first
where the robot stands; or ``world``, the motion where it was planned). ``align`` defaults to
``previous``; the composer refuses ``previous`` for a motion planned in the ``world`` frame.

The reader is as strict as the scenario reader (:mod:`scenarios.reader`): unknown keys, wrong types and
values out of range are errors naming the file, the dotted key and what was expected.
"""

from __future__ import annotations

import hashlib
import re
import typing
from dataclasses import dataclass
from pathlib import Path

from scenarios import _checks
from scenarios._schema import FileModel, tables, validate
from scenarios._toml import parse_toml
from scenarios.errors import FieldError, ScenarioError
from scenarios.limits import MAX_SCENARIO_BYTES, read_at_most
from scenarios.reader import scenario_names_in, scenario_path_in

__all__ = [
    "ALIGNMENTS",
    "COMPOSITIONS_DIR",
    "COMPOSITION_FORMAT",
    "MAX_COMPOSED_MOTIONS",
    "MAX_TRANSITION_TIME_S",
    "TRANSITIONS",
    "Composition",
    "CompositionStep",
    "load_composition",
    "packaged_composition_names",
    "parse_composition",
    "resolve_composition",
]

COMPOSITION_FORMAT = "cairn.composition/1"
"""The ``format`` tag of a composition file."""

TRANSITIONS: tuple[str, ...] = ("none", "time", "reposition", "auto")
"""How a motion is joined to what came before it."""

ALIGNMENTS: tuple[str, ...] = ("previous", "world")
"""How a motion is placed."""

MAX_COMPOSED_MOTIONS = 64
"""The most motions of a composition (a bound on the work one file can cause)."""

MAX_TRANSITION_TIME_S = 10.0
"""The longest ``transition_time`` [s]."""

DEFAULT_TRANSITION_TIME_S = 0.5
"""The time a ``time`` transition adds when ``auto`` tries it [s]."""

COMPOSITIONS_DIR = Path(__file__).resolve().parent / "compositions"
"""The folder of the compositions shipped with cairn (``dance``, ``course``)."""

_NAME = re.compile(r"[a-z0-9_-]+")
_REFERENCE = re.compile(r"[A-Za-z0-9_.-]+(@[0-9]+)?")


@dataclass(frozen=True)
class CompositionStep:
    """One motion of a composition and how it is joined.

    Attributes:
        motion: A library reference, ``NAME`` (the latest version) or ``NAME@V``.
        transition: ``none``, ``time``, ``reposition`` or ``auto`` (:data:`TRANSITIONS`): how the robot gets
            from the end of the previous motion (the first: from where it stands) into this one.
        transition_time: For ``time``: how long the previous motion's final state is held [s], in
            (0, 10]; ``None`` otherwise.
        align: ``previous`` or ``world`` (:data:`ALIGNMENTS`).
    """

    motion: str
    transition: str = "none"
    transition_time: float | None = None
    align: str = "previous"

    def __post_init__(self) -> None:
        if not isinstance(self.motion, str) or not _REFERENCE.fullmatch(self.motion):
            raise FieldError(
                f"got {self.motion!r}", key="motion", expected="a motion reference NAME or NAME@V"
            )
        if self.transition not in TRANSITIONS:
            raise FieldError(
                f"unknown transition {self.transition!r}", key="transition", expected=_one_of(TRANSITIONS)
            )
        if self.align not in ALIGNMENTS:
            raise FieldError(f"unknown alignment {self.align!r}", key="align", expected=_one_of(ALIGNMENTS))
        if self.transition == "time":
            if self.transition_time is None:
                raise FieldError(
                    "missing required key",
                    key="transition_time",
                    expected=f'the time [s] a transition = "time" adds, in (0, {MAX_TRANSITION_TIME_S:g}]',
                )
            value = _checks.number(
                self.transition_time,
                "transition_time",
                positive=True,
                maximum=MAX_TRANSITION_TIME_S,
                unit="s",
            )
            object.__setattr__(self, "transition_time", value)
        elif self.transition_time is not None:
            raise FieldError(
                f"transition_time is given for transition = {self.transition!r}",
                key="transition_time",
                expected='transition_time only with transition = "time"',
            )


@dataclass(frozen=True)
class Composition:
    """A composition file.

    Attributes:
        name: Its name, ``[a-z0-9_-]+``.
        scenario: The terrain it runs on: a packaged scenario's name or a path (relative paths are relative
            to the file's folder, see :meth:`scenario_reference`).
        steps: The motions in order, 1 to 64 (:data:`MAX_COMPOSED_MOTIONS`).
        description: One line for people (optional).
        source: Where it was read from.
        text: The TOML text, or ``None`` for one built in memory.
    """

    name: str
    scenario: str | None
    steps: tuple[CompositionStep, ...]
    description: str = ""
    source: str = "<memory>"
    text: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.fullmatch(self.name):
            raise FieldError(f"bad name {self.name!r}", key="name", expected="a name matching [a-z0-9_-]+")
        object.__setattr__(self, "steps", tuple(self.steps))
        if not 1 <= len(self.steps) <= MAX_COMPOSED_MOTIONS:
            raise FieldError(
                f"{len(self.steps)} motions",
                key="motions",
                expected=f"1 to {MAX_COMPOSED_MOTIONS} [[motions]]",
            )
        if self.scenario is not None and (not isinstance(self.scenario, str) or not self.scenario):
            raise FieldError(f"got {self.scenario!r}", key="scenario", expected="a scenario name or path")

    @property
    def sha256(self) -> str:
        """The sha256 hex of the file's text, or ``""``."""
        return "" if self.text is None else hashlib.sha256(self.text.encode("utf-8")).hexdigest()

    def scenario_reference(self) -> str | None:
        """The scenario as a name or a path a reader resolves (a relative path from the file's folder)."""
        if self.scenario is None:
            return None
        looks_like_path = self.scenario.endswith(".toml") or "/" in self.scenario
        if looks_like_path and not Path(self.scenario).is_absolute() and not self.source.startswith("<"):
            return str(Path(self.source).resolve().parent / self.scenario)
        return self.scenario


class _StepFile(FileModel):
    motion: str
    transition: typing.Literal["none", "time", "reposition", "auto"] = "none"
    transition_time: float | None = None
    align: typing.Literal["previous", "world"] = "previous"


class _CompositionFile(FileModel):
    format: typing.Literal["cairn.composition/1"]
    name: str
    description: str = ""
    scenario: str | None = None
    motions: tables(_StepFile, MAX_COMPOSED_MOTIONS, at_least=1)


def parse_composition(text: str, source: str = "<string>", *, require_scenario: bool = True) -> Composition:
    """Parses the text of a composition file.

    Args:
        text: The TOML text (at most 1 MB).
        source: Where it came from, for errors and relative scenario paths.
        require_scenario: Whether the ``scenario`` line is required (a command to a running controller
            may leave it out: the robot is already on its terrain).

    Returns:
        The composition.

    Raises:
        ScenarioError: Naming the file, the key and what was expected.
    """
    if not isinstance(text, str):
        raise ScenarioError(f"got {type(text).__name__}", source=source, expected="the TOML text")
    if len(text.encode("utf-8")) > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            f"{len(text.encode('utf-8'))} bytes",
            source=source,
            expected=f"at most {MAX_SCENARIO_BYTES} bytes",
        )
    document = validate(_CompositionFile, parse_toml(text, source), source)
    if require_scenario and document.scenario is None:
        raise ScenarioError(
            "missing required key", source=source, key="scenario", expected="a scenario name or path"
        )
    steps = []
    for i, step in enumerate(document.motions):
        try:
            steps.append(CompositionStep(step.motion, step.transition, step.transition_time, step.align))
        except FieldError as error:
            raise error.rekeyed(source, f"motions[{i}]") from error
    try:
        return Composition(document.name, document.scenario, tuple(steps), document.description, source, text)
    except FieldError as error:
        raise error.rekeyed(source, "") from error


def load_composition(path: str | Path, *, require_scenario: bool = True) -> Composition:
    """Reads a composition file.

    Raises:
        ScenarioError: The file cannot be read, or is not a valid composition.
    """
    path = Path(path)
    try:
        data = read_at_most(path, MAX_SCENARIO_BYTES)
    except OSError as error:
        raise ScenarioError(f"cannot read the file: {error.strerror or error}", source=str(path)) from error
    if data is None:
        raise ScenarioError(
            "the file is too large", source=str(path), expected=f"at most {MAX_SCENARIO_BYTES} bytes"
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ScenarioError("the file is not UTF-8 text", source=str(path)) from error
    return parse_composition(text, str(path), require_scenario=require_scenario)


def _one_of(values: tuple[str, ...]) -> str:
    return "one of: " + ", ".join(values)


def packaged_composition_names() -> list[str]:
    """The names of the compositions shipped with cairn (the stems of :data:`COMPOSITIONS_DIR`'s files)."""
    return scenario_names_in(COMPOSITIONS_DIR)


def resolve_composition(name_or_path: str | Path, *, require_scenario: bool = True) -> Composition:
    """Reads a composition given by a path or by the name of a packaged one (``dance``, ``course``).

    An existing file, a :class:`~pathlib.Path`, or text that looks like a path (a path separator, or ending in
    ``.toml``) is read as a file; anything else is looked up among the packaged compositions.

    Raises:
        ScenarioError: When the file or name does not exist, or the composition is invalid.
    """
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or Path(text).exists() or "/" in text or text.endswith(".toml"):
        return load_composition(name_or_path, require_scenario=require_scenario)
    path = scenario_path_in(COMPOSITIONS_DIR, text, packaged_composition_names(), "packaged composition")
    return load_composition(path, require_scenario=require_scenario)
