"""How a run fails (``cairn.run/1``'s ``failure``) and the checks the closed loop makes every tick.

The kinds (:class:`FailureKind`, values as in the report):

* ``body_contact``: a torso collision shape touches the terrain;
* ``off_terrain``: a foot touches the pit floor, a non-steppable box, or a box (or a ``terrain_patch``)
  anywhere but its top; or a foot the motion has in stance stays off every steppable top (a patch's top
  counts) for ``OFF_TERRAIN_TICKS`` ticks (0.1 s);
* ``fell``: the torso is less than the fall height (:func:`fall_height_m`) above the highest terrain under it;
* ``controller_error``: the controller or the inverse dynamics cannot be solved;
* ``goal_missed``: after the motion and a settling time, the torso is outside the goal tolerances;
* ``timeout``: the run exceeded its wall-time limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np

from controller.errors import ControllerInputError
from controller.scaling import RobotScale
from robots.model import RobotModel

if TYPE_CHECKING:
    from controller.sim.simulator import ContactReport
    from scenarios.disturbances import TerrainPatch
    from scenarios.terrain import Terrain

FALL_HEIGHT = 0.25  # [m] of ANYmal C's torso above the terrain under it, below which it has fallen
OFF_TERRAIN_TICKS = 40  # control ticks (0.1 s) a stance foot may spend off every steppable top
HEIGHT_BELOW_TOLERANCE = 0.02  # [m]: the tolerance of Terrain.heights_below's default


class FailureKind(StrEnum):
    """Why a run failed; the value is the report's ``failure`` string."""

    FELL = "fell"
    OFF_TERRAIN = "off_terrain"
    BODY_CONTACT = "body_contact"
    GOAL_MISSED = "goal_missed"
    TIMEOUT = "timeout"
    CONTROLLER_ERROR = "controller_error"

    @classmethod
    def parse(cls, value: object, key: str = "failure") -> FailureKind:
        """The kind of a report's string.

        Raises:
            ControllerInputError: Naming ``key`` and the kinds, when ``value`` is none of them.
        """
        try:
            return cls(value)
        except ValueError:
            kinds = ", ".join(kind.value for kind in cls)
            raise ControllerInputError(f"{key}: expected one of {kinds}, got {value!r}") from None


@dataclass(frozen=True)
class Failure:
    """A run's failure.

    Attributes:
        kind: What failed.
        detail: When and where, for people (the report's ``failure_detail``).
        time_s: The simulated time [s] at which it was detected (``failure_time_s``); ``None`` when a report
            from before that field was read.
    """

    kind: FailureKind
    detail: str
    time_s: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", FailureKind.parse(self.kind, "failure"))
        if not isinstance(self.detail, str):
            raise ControllerInputError(f"failure_detail: expected a string, got {self.detail!r}")
        if self.time_s is not None:
            if isinstance(self.time_s, bool) or not isinstance(self.time_s, int | float):
                raise ControllerInputError(
                    f"failure_time_s: expected a number of seconds, got {self.time_s!r}"
                )
            if not math.isfinite(self.time_s):
                raise ControllerInputError(f"failure_time_s: expected a finite time, got {self.time_s!r}")
            object.__setattr__(self, "time_s", float(self.time_s))


def contact_failure(report: ContactReport, foot_names: tuple[str, ...] | list[str]) -> Failure | None:
    """The failure a tick's contacts show: ``body_contact`` first, then ``off_terrain``, else ``None``.

    Args:
        report: The classified contacts of the tick.
        foot_names: The robot's foot names (``robot.foot_names`` order), for the detail.
    """
    t = report.time
    if report.torso_contacts:
        c = report.torso_contacts[0]
        return Failure(
            FailureKind.BODY_CONTACT,
            f"at t = {t:.3f} s the torso ({c.robot_geom}) touched the {c.surface}",
            t,
        )
    if report.foot_violations:
        c = report.foot_violations[0]
        if c.surface == "ground":
            where = "the pit floor"
        elif c.surface == "patch":
            where = f"terrain patch {c.patch} off its top face"
        elif not c.steppable:
            where = f"box {c.box}, which is not steppable"
        else:
            where = f"box {c.box} off its top face"
        position = np.round(c.position, 3).tolist()
        detail = f"at t = {t:.3f} s foot {foot_names[c.foot]} touched {where} at {position}"
        return Failure(FailureKind.OFF_TERRAIN, detail, t)
    return None


class SteppableTops:
    """The steppable top faces of a terrain, to test four feet against all of them at once.

    The test is :meth:`Terrain.footprints_contain`'s (the same operations on the same numbers) restricted to
    the steppable boxes. Each foot remembers the last box that contained it and is tested against that one
    first, in Python floats: a stance foot stays on its box for many ticks. The simulated world's
    ``terrain_patch`` boxes (``patches``) are steppable tops too: a foot over a patch's top face
    (:meth:`TerrainPatch.top_height_at`) is supported.
    """

    def __init__(self, terrain: Terrain, patches: tuple[TerrainPatch, ...] = ()) -> None:
        self.terrain = terrain
        self.patches = tuple(patches)
        self.steppable = np.array([box.steppable for box in terrain.boxes], dtype=bool)
        boxes = [box for box in terrain.boxes if box.steppable]
        self._centre = np.array([box.center[:2] for box in boxes], dtype=float).reshape(-1, 2)
        self._cos = np.cos([box.yaw for box in boxes])
        self._sin = np.sin([box.yaw for box in boxes])
        self._half = np.array([box.half_extents_xy for box in boxes], dtype=float).reshape(-1, 2)
        self._boxes = list(
            zip(
                self._centre[:, 0].tolist(),
                self._centre[:, 1].tolist(),
                self._cos.tolist(),
                self._sin.tolist(),
                self._half[:, 0].tolist(),
                self._half[:, 1].tolist(),
                strict=True,
            )
        )
        self._last = [-1, -1, -1, -1]  # per foot, the steppable box that last contained it

    def _in_box(self, k: int, x: float, y: float) -> bool:
        cx, cy, cos, sin, hx, hy = self._boxes[k]
        dx, dy = x - cx, y - cy
        return abs(cos * dx + sin * dy) <= hx and abs(-sin * dx + cos * dy) <= hy

    def _inside_any(self, foot: int, x: float, y: float) -> bool:
        last = self._last[foot]
        if last >= 0 and self._in_box(last, x, y):
            return True
        d = np.array([x, y]) - self._centre
        local_x = self._cos * d[:, 0] + self._sin * d[:, 1]
        local_y = -self._sin * d[:, 0] + self._cos * d[:, 1]
        inside = np.flatnonzero((np.abs(local_x) <= self._half[:, 0]) & (np.abs(local_y) <= self._half[:, 1]))
        self._last[foot] = int(inside[0]) if inside.size else -1
        return bool(inside.size)

    def unsupported(self, feet_world: np.ndarray, stance: np.ndarray) -> np.ndarray:
        """Which feet the motion has in stance stand over no steppable top (nor a steppable ground)."""
        return np.array(self.unsupported_feet(feet_world, stance), dtype=bool)

    def unsupported_feet(self, feet_world: np.ndarray, stance: np.ndarray) -> list[bool]:
        """:meth:`unsupported` as a list of four bools (what the per-tick counter reads)."""
        if self.terrain.ground_steppable:
            return [False, False, False, False]
        xy = np.asarray(feet_world)[:, :2].tolist()
        result = []
        for foot, in_stance in enumerate(np.asarray(stance, dtype=bool).tolist()):
            off = False
            if in_stance:
                off = not self._boxes or not self._inside_any(foot, *xy[foot])
                if off and self.patches:
                    off = not any(p.top_height_at(xy[foot]) is not None for p in self.patches)
            result.append(off)
        return result


class OffTerrainCounter:
    """Counts, per foot, the consecutive ticks a stance foot spends off every steppable top."""

    def __init__(
        self,
        terrain: Terrain,
        foot_names: tuple[str, ...] | list[str],
        patches: tuple[TerrainPatch, ...] = (),
    ) -> None:
        self.tops = SteppableTops(terrain, patches)
        self.foot_names = tuple(foot_names)
        self.ticks = [0, 0, 0, 0]

    def update(self, time_s: float, feet_world: np.ndarray, stance: np.ndarray) -> Failure | None:
        """Counts one tick; ``off_terrain`` once a foot reaches ``OFF_TERRAIN_TICKS``, else ``None``.

        Args:
            time_s: The tick's simulated time [s].
            feet_world: The soles, world frame [m], shape (4, 3).
            stance: Which feet the motion has in stance, shape (4,).
        """
        unsupported = self.tops.unsupported_feet(feet_world, stance)
        ticks = self.ticks
        for foot in range(4):
            ticks[foot] = ticks[foot] + 1 if unsupported[foot] else 0
        if max(ticks) < OFF_TERRAIN_TICKS:
            return None
        leg = ticks.index(max(ticks))
        position = np.round(feet_world[leg], 3).tolist()
        detail = f"at t = {time_s:.3f} s foot {self.foot_names[leg]} is off every steppable top at {position}"
        return Failure(FailureKind.OFF_TERRAIN, detail, time_s)


def fall_height_m(robot: RobotModel) -> float:
    """The torso height over the terrain below which a robot has fallen: ANYmal C's, scaled by size [m]."""
    return RobotScale.of(robot).length_m(FALL_HEIGHT)


class FallCheck:
    """``fell``: the torso less than ``fall_height`` above the highest terrain under it.

    A bar the torso passes under is not under it (:meth:`Terrain.heights_below`). The terrain is only
    looked at when the torso is low enough for it to matter: below ``fall_height`` over the highest top (or
    the ground), or over the highest the torso could count.
    """

    def __init__(self, terrain: Terrain, fall_height: float) -> None:
        self.terrain = terrain
        self.fall_height = fall_height
        tops = [box.top_z for box in terrain.boxes]
        self._highest_m = max([terrain.ground_height, *tops])

    def check(self, time_s: float, base_position_world: np.ndarray) -> Failure | None:
        """The failure at one tick, or ``None``.

        Args:
            time_s: The tick's simulated time [s].
            base_position_world: The torso position, world frame [m], shape (3,).
        """
        z = float(base_position_world[2])
        if z - self._highest_m >= self.fall_height:  # no terrain under it can be high enough
            return None
        height = z - self.terrain.heights_below(np.asarray(base_position_world)[None, :])[0]
        if height >= self.fall_height:
            return None
        return Failure(
            FailureKind.FELL, f"at t = {time_s:.3f} s the torso is {height:.3f} m above the terrain", time_s
        )


def goal_failure(
    position_error_m: float,
    yaw_error_rad: float,
    position_tolerance_m: float,
    yaw_tolerance_rad: float,
    time_s: float,
) -> Failure | None:
    """``goal_missed`` when the torso ended outside a tolerance, else ``None``."""
    if position_error_m > position_tolerance_m or yaw_error_rad > yaw_tolerance_rad:
        detail = f"the torso ended {position_error_m:.3f} m and {yaw_error_rad:.3f} rad from the goal"
        return Failure(FailureKind.GOAL_MISSED, detail, time_s)
    return None
