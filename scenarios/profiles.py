"""Disturbance profiles: named sets of disturbances that can be applied to any scenario.

A profile suite is a TOML file (``cairn.disturbances/1``, e.g. the packaged ``disturbances.toml``)::

    format = "cairn.disturbances/1"
    description = "..."
    reference_robot = "anymal_c"     # optional: the robot the magnitudes are written for

    [[profiles]]
    name = "push_lateral_medium"
    description = "a 150 N shove from either side for 0.3 s, some time during the motion"
    [[profiles.disturbances]]
    kind = "push"
    at = { fraction = [0.15, 0.85] }
    duration = 0.3
    force = [0.0, { choice = [-150.0, 150.0] }, 0.0]

Each ``[[profiles.disturbances]]`` table is a disturbance of the scenario format (``scenarios.disturbances``)
whose values may also be drawn, per run, from a seeded generator:

* ``{ uniform = [lo, hi] }``: a number drawn uniformly in ``[lo, hi]``;
* ``{ choice = [a, b, ...] }``: one of the values;
* ``{ fraction = [lo, hi] }`` (``at`` only): a time drawn uniformly in ``[lo, hi]`` times the duration of
  the motion as executed [s] (its planned duration divided by the scenario's and the profile's
  ``time_scale`` factors);
* ``at = { step = K, phase = P }`` (a push's, :mod:`scenarios.step_time`): a moment of the contact
  schedule, resolved when the motion runs; ``K`` an integer or ``{ choice = [...] }``, ``P`` a number in
  [0, 1), ``{ uniform = [lo, hi] }`` or ``{ choice = [...] }``;
* ``{ horizontal = [lo, hi] }`` (a 3-vector field): a horizontal vector of random heading and a length drawn
  uniformly in ``[lo, hi]``;
* ``box = "stone"`` (``box_offset`` only): a steppable box, drawn among those not under the scenario's start
  or goal;
* a ``sensor_noise`` without ``seed`` takes the run's seed;
* ``{ horizontal = [lo, hi] }`` also draws a ``model_error``'s ``com_offset`` and a ``start_offset``'s
  ``position`` (a 2-vector: random heading in the motion's first heading frame, length in ``[lo, hi]``);
* ``center = { foothold = "any" }`` (``terrain_patch`` only): the patch is centred under one of the motion's
  footholds, drawn uniformly among those the caller passes (``footholds``: the batch passes
  :func:`library.motion.touchdown_footholds`, where the motion's feet touch down): its x and y, and the
  height of the scenario's (planned) terrain there as z. So the patch is centred on the surface the
  foot was planned to stand on: a flat patch of ``size[2] = 2 h`` stands ``h`` above it.

**One suite for every robot.** With ``reference_robot``, a profile applied to a scenario of another robot is
scaled to it after the draw: forces and payload masses by the robots' mass ratio (so a shove changes the
torso's velocity by as much and a payload is the same share of the mass), lengths (payload, box, start and
COM offsets, patch sizes) by their leg-length ratio (``robots.dimensions``); times, angles, frictions,
factors and sensor noise stay. Without it, the values are applied as written.

:func:`resolve_profile` draws them with ``numpy.random.default_rng([seed, crc32(profile name)])``: the same
profile, scenario, seed, duration (and footholds) give the same disturbances.

Limits: a suite file is read as a scenario file is (at most 1 MB, nesting at most 64 deep, 64-bit
integers: :func:`scenarios._toml.parse_toml`); it holds at most 1000 profiles
(:data:`~scenarios.limits.MAX_PROFILES`), a profile at most 100 disturbances
(:data:`~scenarios.limits.MAX_DISTURBANCES`) and a ``choice`` at most 100 values
(:data:`~scenarios.limits.MAX_CHOICES`). A plain number is checked against its field's range
(:data:`scenarios.disturbances.FIELD_RANGES`) when the suite is read; a drawn one when it is drawn.
"""

from __future__ import annotations

import dataclasses
import math
import typing
import zlib
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pydantic

from robots.registry import robot_ids
from scenarios import _checks
from scenarios._schema import FileModel, refuse, tables, validate
from scenarios._toml import parse_toml
from scenarios.disturbances import (
    DISTURBANCE_KINDS,
    FIELD_RANGES,
    INTEGER_RANGES,
    BoxOffset,
    Disturbance,
    Push,
    SensorNoise,
    TerrainPatch,
    TimeScale,
    time_scale_of,
)
from scenarios.errors import FieldError, ScenarioError
from scenarios.limits import MAX_CHOICES, MAX_DISTURBANCES, MAX_PROFILES, MAX_SCENARIO_BYTES, read_at_most
from scenarios.model import NAME_PATTERN, Scenario
from scenarios.step_time import STEP_TIME_KEYS, StepTime

SUITE_FORMAT = "cairn.disturbances/1"
PACKAGED_SUITE = "disturbances.toml"
GAP_SUITE = "offline_online_gap.toml"
"""The offline-online gap suite (issue 14), packaged next to the default one (``packaged_suite_path``)."""
SWEEP_SUITE = "push_sweep.toml"
"""The push sweep (issue 26): one shove per profile at a moment of the gait, a direction and a strength."""
_SPEC_KEYS = ("uniform", "choice", "fraction", "horizontal", "foothold")
_HORIZONTAL_FIELDS = {"offset": 3, "force": 3, "com_offset": 3, "position": 2}  # what horizontal draws
_FOOTHOLDS = ("any",)


@dataclass(frozen=True)
class Profile:
    """A named set of disturbance templates (values or draws, see the module docstring).

    Attributes:
        name: The profile's name (``[a-z0-9_-]+``).
        description: What a real robot meets that this profile stands for.
        disturbances: The templates: each a ``{"kind": ..., field: value or draw}`` mapping.
        reference_robot: The robot the magnitudes are written for (the suite's), or ``None``.
    """

    name: str
    description: str
    disturbances: tuple[dict[str, Any], ...]
    reference_robot: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not NAME_PATTERN.fullmatch(self.name):
            raise FieldError(f"bad name {self.name!r}", key="name", expected="a name matching [a-z0-9_-]+")


@dataclass(frozen=True)
class ProfileSuite:
    """Profiles by name, in file order.

    Attributes:
        description: The suite's description.
        profiles: The profiles.
        source: The file it came from.
    """

    description: str
    profiles: tuple[Profile, ...]
    source: str = "<string>"

    def __post_init__(self) -> None:
        names = [p.name for p in self.profiles]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ScenarioError(
                f"duplicate profile names: {', '.join(duplicates)}", source=self.source, key="profiles"
            )

    @property
    def names(self) -> tuple[str, ...]:
        """The profile names in file order."""
        return tuple(p.name for p in self.profiles)

    def get(self, name: str) -> Profile:
        """The profile called ``name``.

        Raises:
            ScenarioError: For an unknown name, listing the known ones.
        """
        for profile in self.profiles:
            if profile.name == name:
                return profile
        raise ScenarioError(
            f"no profile {name!r}",
            source=self.source,
            key="profiles",
            expected="one of " + ", ".join(self.names),
        )

    def select(self, names: list[str] | None) -> tuple[Profile, ...]:
        """The named profiles (all when ``names`` is ``None``), in the order given."""
        return self.profiles if names is None else tuple(self.get(n) for n in names)


def packaged_suite_path(name: str = PACKAGED_SUITE) -> Path:
    """The path of a packaged suite: ``disturbances.toml`` unless ``name`` says otherwise (``GAP_SUITE``)."""
    return Path(str(resources.files("scenarios") / name))


def load_suite(path: str | Path | None = None) -> ProfileSuite:
    """Reads and checks a profile suite (the packaged one when ``path`` is ``None``).

    Raises:
        ScenarioError: For a missing, unreadable or too large file, bad TOML, an unknown key or kind, or a
            malformed value or draw, naming the file and the key.
    """
    path = Path(path) if path is not None else packaged_suite_path()
    try:
        data = read_at_most(path, MAX_SCENARIO_BYTES)
    except OSError as error:
        raise ScenarioError(
            f"cannot read the disturbance suite: {error.strerror}", source=str(path)
        ) from error
    if data is None:
        raise ScenarioError(
            f"the file is larger than {MAX_SCENARIO_BYTES} bytes",
            source=str(path),
            expected=f"a suite of at most {MAX_SCENARIO_BYTES} bytes (1 MB)",
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ScenarioError(
            f"not UTF-8 text (byte {error.start}: {error.reason})", source=str(path), expected="a UTF-8 file"
        ) from error
    return parse_suite(text, str(path))


def parse_suite(text: str, source: str = "<string>") -> ProfileSuite:
    """Parses a profile suite from TOML text (see the module docstring).

    Raises:
        ScenarioError: As :func:`load_suite`.
    """
    data = parse_toml(text, source, invalid="not valid TOML")
    document = validate(_SuiteFile, data, source)
    profiles = []
    for p, (entry, raw) in enumerate(zip(document.profiles, data["profiles"], strict=True)):
        try:
            disturbances = tuple(raw.get("disturbances", ()))
            profiles.append(Profile(entry.name, entry.description, disturbances, document.reference_robot))
        except FieldError as error:
            raise error.rekeyed(source, f"profiles[{p}]") from error
    return ProfileSuite(document.description, tuple(profiles), source)


def _check_suite_format(tag: str) -> str:
    if tag != SUITE_FORMAT:
        raise refuse(f"format is {tag!r}", repr(SUITE_FORMAT))
    return tag


class _Template(FileModel):
    """A ``[[profiles.disturbances]]`` table: its kind's fields, each a value or a draw, all optional."""

    @pydantic.field_validator("*")
    @classmethod
    def _check_field(cls, value: Any, info: pydantic.ValidationInfo) -> Any:
        if info.field_name != "kind":
            kind = typing.get_args(cls.model_fields["kind"].annotation)[0]
            _check_value(value, info.field_name or "", "", kind)
        return value


def _template(cls: type) -> type[_Template]:
    schema: dict[str, Any] = {f.name: (Any, None) for f in fields(cls)}
    schema["kind"] = (typing.Literal[cls.kind], ...)  # type: ignore[attr-defined]
    return pydantic.create_model(f"_{cls.__name__}Template", __base__=_Template, **schema)


_AnyTemplate = typing.Annotated[
    typing.Union[tuple(_template(cls) for cls in DISTURBANCE_KINDS.values())],  # noqa: UP007
    pydantic.Field(discriminator="kind"),
]


class _ProfileFile(FileModel):
    name: str
    description: str = ""
    disturbances: tables(_AnyTemplate, MAX_DISTURBANCES) = pydantic.Field(default_factory=list)


def _check_reference_robot(robot: str | None) -> str | None:
    if robot is not None and robot not in robot_ids():
        raise refuse(f"unknown robot {robot!r}", "one of: " + ", ".join(robot_ids()))
    return robot


class _SuiteFile(FileModel):
    format: typing.Annotated[str, pydantic.AfterValidator(_check_suite_format)]
    description: str = ""
    reference_robot: typing.Annotated[str | None, pydantic.AfterValidator(_check_reference_robot)] = None
    profiles: tables(_ProfileFile, MAX_PROFILES, at_least=1) = pydantic.Field(
        default_factory=list, validate_default=True
    )


_DRAW = "{ " + " | ".join([*(f"{k} = [...]" for k in _SPEC_KEYS[:-1]), 'foothold = "any"']) + " }"


def _check_value(value: Any, name: str, at: str, kind: str) -> None:
    """Checks a template's value or draw; ``at`` is its key below the field's (``"[1].choice[0]"``)."""
    if isinstance(value, dict) and sorted(value) == sorted(STEP_TIME_KEYS):
        if name != "at" or kind != Push.kind:
            raise refuse("a step time is only a push's `at`", "at = { step = K, phase = P }", at)
        _check_step_time(value, at)
    elif isinstance(value, dict):
        if len(value) != 1 or next(iter(value)) not in _SPEC_KEYS:
            raise refuse(f"bad draw {value!r}", _DRAW, at)
        spec, args = next(iter(value.items()))
        if spec == "foothold":
            if name != "center" or kind != TerrainPatch.kind or at:
                raise refuse(
                    "a foothold draw is only a terrain_patch's center", 'center = { foothold = "any" }', at
                )
            if args not in _FOOTHOLDS:
                raise refuse(f"bad foothold {args!r}", 'foothold = "any"', at)
            return
        if not isinstance(args, list) or not args:
            raise refuse(f"{spec} needs a list", f"{spec} = [...]", at)
        if spec in ("uniform", "fraction", "horizontal") and (
            len(args) != 2 or not all(_is_number(a) for a in args) or args[0] > args[1]
        ):
            raise refuse(f"bad {spec} range {args!r}", f"{spec} = [lo, hi] with lo <= hi", at)
        if spec == "fraction" and (name != "at" or not 0.0 <= args[0] <= args[1] <= 1.0):
            raise refuse("a fraction is only for `at`, within [0, 1]", "at = { fraction = [lo, hi] }", at)
        if spec == "horizontal" and name not in _HORIZONTAL_FIELDS:
            raise refuse(
                f"horizontal draws a vector; {name!r} is not one", "offset, force, com_offset or position", at
            )
        if spec == "choice":
            if len(args) > MAX_CHOICES:
                raise refuse(f"{len(args)} values", f"at most {MAX_CHOICES} values", at)
            for i, item in enumerate(args):
                _check_value(item, name, f"{at}.choice[{i}]", kind)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            if isinstance(item, dict) and next(iter(item), None) == "horizontal":
                raise refuse("a horizontal draw is a whole vector", "a number or a draw of one", f"{at}[{i}]")
            _check_value(item, name, f"{at}[{i}]", kind)
    elif isinstance(value, str):
        if not (name == "box" and kind == BoxOffset.kind and value == "stone"):
            raise refuse(f"got the string {value!r}", 'a number (or box = "stone")', at)
    elif not _is_number(value):
        raise refuse(f"got {value!r}", "a number, a vector or a draw", at)
    else:
        _check_in_range(value, name, at, kind)


def _check_step_time(value: dict[str, Any], at: str) -> None:
    """Checks ``{ step = K, phase = P }``: each a plain value or a draw (``choice``; ``uniform`` for P)."""
    for key, allowed in (("step", ("choice",)), ("phase", ("choice", "uniform"))):
        where = f"{at}.{key}"
        item = value[key]
        if isinstance(item, dict):
            spec, args = next(iter(item.items())) if len(item) == 1 else (None, None)
            if spec not in allowed or not isinstance(args, list) or not args or len(args) > MAX_CHOICES:
                raise refuse(f"bad draw {item!r}", " or ".join(f"{a} = [...]" for a in allowed), where)
            if spec == "uniform" and (
                len(args) != 2 or not all(_is_number(a) for a in args) or args[0] > args[1]
            ):
                raise refuse(f"bad uniform range {args!r}", "uniform = [lo, hi] with lo <= hi", where)
            items = [args[0]] if spec == "uniform" else args
            if spec == "uniform" and args[1] >= 1.0:
                raise refuse(f"bad uniform range {args!r}", "a phase range within [0, 1)", where)
        else:
            items = [item]
        for element in items:
            try:
                StepTime(element, 0.0) if key == "step" else StepTime(0, element)
            except FieldError as error:
                raise refuse(error.detail, error.expected, where) from error


def _check_in_range(value: float, name: str, at: str, kind: str) -> None:
    """Checks a plain (not drawn) number against its field's range (an element of a vector's too)."""
    try:
        if name in INTEGER_RANGES.get(kind, {}):
            minimum, maximum = INTEGER_RANGES[kind][name]
            _checks.integer(value, name, minimum=minimum, maximum=maximum)
        elif name in FIELD_RANGES.get(kind, {}):
            FIELD_RANGES[kind][name].check(value, name)
    except FieldError as error:
        raise refuse(error.detail, error.expected, at) from error


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def resolve_profile(
    profile: Profile,
    scenario: Scenario,
    seed: int,
    duration_s: float,
    footholds: np.ndarray | None = None,
) -> tuple[Disturbance, ...]:
    """Draws a profile's disturbances for one run.

    Args:
        profile: The profile.
        scenario: The scenario it is applied to (its boxes, start and goal).
        seed: The run's seed, >= 0.
        duration_s: The motion's duration [s] (for ``fraction`` times).
        footholds: The motion's footholds, world frame [m], shape (K, 3), for ``{ foothold = "any" }``
            draws; ``None`` when the caller has none (a profile drawing one is then refused).

    Returns:
        The disturbances (to add to the scenario's own).

    Raises:
        ScenarioError: When a drawn value is invalid for its disturbance, there is no stone to move, or no
            foothold to put a patch under.
    """
    rng = np.random.default_rng([int(seed), zlib.crc32(profile.name.encode())])
    context = _DrawContext(scenario, duration_s, footholds)
    drawn: list[tuple[type, dict[str, Any]]] = []
    for template in profile.disturbances:
        cls = DISTURBANCE_KINDS[template["kind"]]
        values = {
            name: _draw(value, name, rng, context) for name, value in template.items() if name != "kind"
        }
        if cls is SensorNoise and "seed" not in values:
            values["seed"] = int(seed)
        if profile.reference_robot is not None and profile.reference_robot != scenario.robot:
            values = _scaled(cls, values, profile.reference_robot, scenario.robot)
        drawn.append((cls, values))
    # A fraction is of the motion as executed: its duration divided by every time_scale factor.
    factor = time_scale_of(scenario.disturbances) * math.prod(
        values["factor"] for cls, values in drawn if cls is TimeScale and "factor" in values
    )
    out: list[Disturbance] = []
    for index, (cls, values) in enumerate(drawn):
        values = {
            name: value.fraction * duration_s / factor if isinstance(value, _Fraction) else value
            for name, value in values.items()
        }
        try:
            out.append(cls(**values))
        except FieldError as error:
            raise error.rekeyed(f"profile {profile.name}", f"disturbances[{index}]") from error
    return tuple(out)


@dataclass(frozen=True)
class _Fraction:
    """A drawn ``fraction`` of the executed motion's duration, made a time once every factor is drawn."""

    fraction: float


_FORCES = {"push": ("force",), "payload": ("mass",)}
_LENGTHS = {
    "payload": ("offset",),
    "box_offset": ("offset",),
    "start_offset": ("position",),
    "terrain_patch": ("size",),
    "model_error": ("com_offset",),
}


def _scaled(cls: type, values: dict[str, Any], source: str, target: str) -> dict[str, Any]:
    """Drawn values written for robot ``source`` scaled to robot ``target`` (the module docstring)."""
    from robots.dimensions import robot_dimensions
    from robots.model import load_robot

    written, applied = robot_dimensions(load_robot(source)), robot_dimensions(load_robot(target))
    factors = {
        **dict.fromkeys(_FORCES.get(cls.kind, ()), applied.mass_scale / written.mass_scale),
        **dict.fromkeys(_LENGTHS.get(cls.kind, ()), applied.length_scale / written.length_scale),
    }
    out = dict(values)
    for name, factor in factors.items():
        if name in out:
            value = out[name]
            out[name] = [v * factor for v in value] if isinstance(value, list | tuple) else value * factor
    return out


@dataclass(frozen=True)
class _DrawContext:
    """What a draw may depend on besides the generator: the scenario, the motion's duration and footholds."""

    scenario: Scenario
    duration_s: float
    footholds: np.ndarray | None


def _draw(value: Any, name: str, rng: np.random.Generator, context: _DrawContext) -> Any:
    scenario = context.scenario
    if isinstance(value, dict) and sorted(value) == sorted(STEP_TIME_KEYS):  # resolved when the motion runs
        return {key: _draw(value[key], key, rng, context) for key in STEP_TIME_KEYS}
    if isinstance(value, dict):
        spec, args = next(iter(value.items()))
        if spec == "uniform":
            return float(rng.uniform(args[0], args[1]))
        if spec == "fraction":
            return _Fraction(float(rng.uniform(args[0], args[1])))
        if spec == "horizontal":
            heading = rng.uniform(-math.pi, math.pi)
            length = rng.uniform(args[0], args[1])
            vector = (float(length * math.cos(heading)), float(length * math.sin(heading)), 0.0)
            return vector[: _HORIZONTAL_FIELDS[name]]
        if spec == "foothold":
            return _foothold(rng, context)
        return _draw(args[int(rng.integers(len(args)))], name, rng, context)
    if isinstance(value, list):
        return tuple(_draw(item, name, rng, context) for item in value)
    if isinstance(value, str):  # box = "stone"
        stones = [
            index
            for index, box in scenario.terrain.steppable_boxes()
            if not box.contains_xy(np.asarray(scenario.start.position[:2]))
            and not box.contains_xy(np.asarray(scenario.goal.base.position[:2]))
        ]
        if not stones:
            raise ScenarioError(
                f"scenario {scenario.name!r} has no steppable box away from its start and goal to misplace",
                key="box",
            )
        return int(stones[int(rng.integers(len(stones)))])
    return value


def _foothold(rng: np.random.Generator, context: _DrawContext) -> tuple[float, float, float]:
    """A patch centre under a drawn foothold: its x, y and the planned terrain's height there."""
    footholds = context.footholds
    if footholds is None or len(footholds) == 0:
        raise ScenarioError(
            f"scenario {context.scenario.name!r}: a foothold draw needs the motion's footholds, "
            "none were given",
            key="center",
        )
    points = np.asarray(footholds, dtype=float).reshape(-1, 3)
    x, y, _ = points[int(rng.integers(len(points)))]
    z = context.scenario.terrain.height_at(np.array([x, y]))
    return (float(x), float(y), float(z))


def apply_profile(
    scenario: Scenario,
    profile: Profile,
    seed: int,
    duration_s: float,
    footholds: np.ndarray | None = None,
) -> Scenario:
    """The scenario with a profile's drawn disturbances added (no longer the file's, so no ``text``).

    ``footholds`` are the motion's (see :func:`resolve_profile`), for a patch placed under one.
    """
    drawn = resolve_profile(profile, scenario, seed, duration_s, footholds)
    try:
        return dataclasses.replace(
            scenario, disturbances=(*scenario.disturbances, *drawn), text=None, content_sha256=""
        )
    except FieldError as error:
        raise error.rekeyed(f"profile {profile.name}", "disturbances") from error
