"""A robot's description (``cairn.robot/1``, TOML): where its model comes from and what names its feet.

A description holds only what the model files cannot tell: the installed distribution and the paths of the
URDF and SRDF inside it (never a copied file), the SRDF group state of the standing posture, the URDF frame
of each foot by canonical leg, the kind of end effector and which point of each foot cairn plans and controls
(:data:`FOOT_POINTS`). Everything else (joints, contact shapes, limits,
dimensions) is read or derived from the model (:mod:`robots.model`, :mod:`robots.dimensions`). The format is
documented in ``docs/formats.md``; unknown keys and wrong types are errors naming the key.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from robots.errors import RobotModelError

FORMAT = "cairn.robot/1"
"""The format tag of a robot description."""
LEG_NAMES: tuple[str, ...] = ("LF", "RF", "LH", "RH")
"""The canonical legs, in the order of every per-foot array: left and right front, left and right hind."""
END_EFFECTORS: tuple[str, ...] = ("point_foot", "wheel")
"""The kinds of end effector: a foot that stands on one point, or a wheel that rolls."""
_ID = re.compile(r"[a-z][a-z0-9_]{0,31}")
_NAME = re.compile(r"[A-Za-z0-9_.\-]{1,128}")
_KEYS = {"format", "id", "name", "maker", "end_effector", "source", "feet"}
_OPTIONAL_KEYS = {"reach", "foot_point"}
FOOT_POINTS: tuple[str, ...] = ("frame", "sphere_bottom")
"""Which point of each foot cairn plans and controls (a description's optional ``foot_point``).

``frame`` (the default): the URDF's foot frame, for a URDF that puts it at the sole (ANYmal's, 7.5 mm above
the contact sphere's lowest point). ``sphere_bottom``: the contact sphere's lowest point in the standing
posture, its axes the world's there, for a URDF whose foot frame is the foot ball's centre (Go2's): a ball
that rolls in stance as the shank turns carries its centre ``radius x angle`` along (1 to 3 cm per stance
on Go2), while the point on its sole moves only to second order."""
REACH_KEYS: tuple[str, ...] = (
    "leg_height_min",
    "leg_height_max",
    "base_height",
    "reach_forward",
    "reach_lateral",
    "swing_reach_forward",
    "swing_reach_height_max",
    "crouch_reach_scale",
    "stride",
)
"""The keys of a description's optional ``[reach]`` table (:class:`robots.dimensions.ReachRegion`)."""
_SOURCE_KEYS = {"distribution", "urdf", "srdf", "standing"}


@dataclass(frozen=True)
class RobotSource:
    """Where a robot's model files are: inside an installed Python distribution.

    Attributes:
        distribution: The distribution's name (e.g. ``example-robot-data``).
        urdf: The URDF's path inside the distribution's files (a suffix of the installed file's path).
        srdf: The SRDF's path likewise.
        standing: The SRDF group state of the standing posture.
    """

    distribution: str
    urdf: str
    srdf: str
    standing: str


@dataclass(frozen=True)
class RobotDescription:
    """One robot, as its description file gives it.

    Attributes:
        robot_id: The id scenarios and motions name (``go2``).
        name: A human name (``Unitree Go2``).
        maker: Who builds the robot.
        end_effector: ``point_foot`` or ``wheel``.
        source: Where the model files are.
        feet: The URDF frame of each foot, in :data:`LEG_NAMES` order.
        path: The description file.
        reach: The reach region the description states (:data:`REACH_KEYS` and their values [m], a scale
            for ``crouch_reach_scale``), or ``None``: fitted by inverse kinematics.
        foot_point: Which point of each foot cairn plans and controls, one of :data:`FOOT_POINTS`.
    """

    robot_id: str
    name: str
    maker: str
    end_effector: str
    source: RobotSource
    feet: tuple[str, ...]
    path: Path
    reach: tuple[tuple[str, float], ...] | None = None
    foot_point: str = "frame"

    def __post_init__(self) -> None:
        if not _ID.fullmatch(self.robot_id):
            raise RobotModelError(
                f"{self.path}: id: expected 1 to 32 of a-z 0-9 _, a letter first, got {self.robot_id!r}"
            )
        if self.end_effector not in END_EFFECTORS:
            raise RobotModelError(
                f"{self.path}: end_effector: expected one of {', '.join(END_EFFECTORS)}, got "
                f"{self.end_effector!r}"
            )
        if self.foot_point not in FOOT_POINTS:
            raise RobotModelError(
                f"{self.path}: foot_point: expected one of {', '.join(FOOT_POINTS)}, got {self.foot_point!r}"
            )
        if len(self.feet) != len(LEG_NAMES) or len(set(self.feet)) != len(self.feet):
            raise RobotModelError(f"{self.path}: feet: expected four different frames, got {self.feet}")


def read_description(path: Path) -> RobotDescription:
    """Reads a robot description file strictly.

    Args:
        path: The TOML file.

    Returns:
        The description.

    Raises:
        RobotModelError: The file cannot be read, is not TOML, or a key is missing, unknown or of a wrong
            type; the message names the file and the key.
    """
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as error:
        raise RobotModelError(f"{path}: cannot read the robot description: {error}") from error
    except tomllib.TOMLDecodeError as error:
        raise RobotModelError(f"{path}: invalid TOML: {error}") from error
    _check_keys(path, "", {k: v for k, v in document.items() if k not in _OPTIONAL_KEYS}, _KEYS)
    if document.get("format") != FORMAT:
        raise RobotModelError(f"{path}: format: expected {FORMAT!r}, got {document.get('format')!r}")
    source = _table(path, document, "source")
    _check_keys(path, "source.", source, _SOURCE_KEYS)
    feet = _table(path, document, "feet")
    _check_keys(path, "feet.", feet, set(LEG_NAMES))
    return RobotDescription(
        robot_id=_text(path, "id", document),
        name=_text(path, "name", document),
        maker=_text(path, "maker", document),
        end_effector=_text(path, "end_effector", document),
        source=RobotSource(
            distribution=_text(path, "source.distribution", source),
            urdf=_text(path, "source.urdf", source),
            srdf=_text(path, "source.srdf", source),
            standing=_text(path, "source.standing", source),
        ),
        feet=tuple(_frame(path, f"feet.{leg}", feet) for leg in LEG_NAMES),
        path=path,
        reach=_reach(path, document["reach"]) if "reach" in document else None,
        foot_point=_text(path, "foot_point", document) if "foot_point" in document else "frame",
    )


def _reach(path: Path, table: object) -> tuple[tuple[str, float], ...]:
    if not isinstance(table, dict):
        raise RobotModelError(f"{path}: reach: expected a table, got {type(table).__name__}")
    _check_keys(path, "reach.", table, set(REACH_KEYS))
    values = []
    for key in REACH_KEYS:
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 < value <= 2.0:
            raise RobotModelError(f"{path}: reach.{key}: expected a number in (0, 2], got {value!r}")
        values.append((key, float(value)))
    return tuple(values)


def _check_keys(path: Path, prefix: str, table: dict, allowed: set[str]) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise RobotModelError(
            f"{path}: {prefix}{unknown[0]}: unknown key (expected one of {', '.join(sorted(allowed))})"
        )
    missing = sorted(allowed - set(table))
    if missing:
        raise RobotModelError(f"{path}: {prefix}{missing[0]}: missing")


def _table(path: Path, document: dict, key: str) -> dict:
    value = document.get(key)
    if not isinstance(value, dict):
        raise RobotModelError(f"{path}: {key}: expected a table, got {type(value).__name__}")
    return value


def _text(path: Path, key: str, table: dict) -> str:
    value = table.get(key.rpartition(".")[2])
    if not isinstance(value, str) or not value.strip() or len(value) > 256:
        raise RobotModelError(f"{path}: {key}: expected a non-empty string of at most 256 characters")
    return value


def _frame(path: Path, key: str, table: dict) -> str:
    value = _text(path, key, table)
    if not _NAME.fullmatch(value):
        raise RobotModelError(f"{path}: {key}: expected a URDF frame name, got {value!r}")
    return value
