"""Stance sequencing: from a torso-pose path to a crawl, one leg stepping at a time.

Each step has two phases: a *shift*, all four feet down, in which the torso moves to where it stands
during the step; and a *swing* of one leg to its new foothold.

**The graph.** A stance is the four footholds and the leg that stepped last. Footholds are candidates
of ``planner.footholds``: a grid of ``foothold_resolution`` on the steppable tops, ``edge_margin`` from
their edges, along each leg's track. A step moves one leg, any leg, at most ``2 swing_reach_forward``
(the swing's reach ellipse's diameter), to the candidate nearest, on each top face, to that leg's
standing position at each of ``LOOKAHEADS`` (a quarter to one stride further along the path than the
stance) and at the goal that passes the transition test (of the ``ALTERNATES`` nearest, tried in turn).
Its cost is 1, plus ``STEP_LENGTH_COST`` for its length (over ``2 reach_forward``), ``TRACK_COST`` for
the foothold's distance from the leg's track, ``ORDER_PENALTY`` when the leg is not the crawl order's
next (left-hind, left-front, right-hind, right-front), ``REPEAT_PENALTY`` when it steps twice in a row
and ``SWING_REACH_PENALTY`` when it needs the swing test below: the regular crawl where it works,
another order where it blocks (turns, step downs).

**The transition test.** A step is feasible when a torso pose exists, at the heading and, within the
legs' height range, the height of the path pose that fits the stance best, whose horizontal position

* keeps the centre of mass over the triangle of the three standing feet (the NLP's COM margin plus a
  little), so the shift before the swing ends statically stable and the swing stays so;
* lets every leg reach its foothold, old and new (``planner.workspace``): an intersection of convex
  polygons;
* keeps the torso ``torso_clearance`` from the terrain (coal), there and halfway through the shift;
* with ``check_legs``, keeps the legs, by inverse kinematics at lift-off and at touchdown, the
  validator's clearance from boxes higher than their feet within a leg's length (coal on their collision
  shapes; the feet and a stance foot's lower shank against its own top not counted). The planner asks
  for it when a plan without it failed the validator's leg clearance (``planner.pipeline``): a shank
  leaning over a riser the NLP does not see (Go2's, whose knees all point back, after a step down). It
  costs an inverse kinematics and a clearance per transition tested, so it is not the default.

The torso may stand at another height at touchdown than at lift-off (a step down lowers it during the
swing), each within the legs' height range over the feet down then.

Where no such position exists (a step across a gap: the old and the new foothold are further apart than
one position reaches with the centre of mass over the other three), the step is queued again for the
*swing test*: the torso moves during the swing, from a lift-off position that reaches the old foothold
to a touchdown position that reaches the new one (at most the robot's ``max_swing_travel`` apart, the
centre of mass over the three standing feet at both, so all the way), and the swinging leg may stretch to the
swing's reach (``swing_reach_forward``) at lift-off and touchdown, where it bears little weight, while its hip
is at most the robot's ``swing_reach_height_max`` above the foothold. The margins and depths named here are
the robot's dimensions (:class:`robots.dimensions.RobotDimensions`).

Where the torso would touch the terrain (a bar it must pass under), it ducks: pitches of
``DUCKING_PITCHES`` first, then a crouch (``crouch_depths`` below ``leg_height_min``, the torso as low as
the legs then allow, every leg's reach ellipse shrunk by :meth:`StanceSequencer.crouch_reach_scale`, the
region inverse kinematics reaches at that height). Each tilt and crouch tried counts as a tested step.

The goal is a stance whose four feet the goal pose reaches within ``GOAL_SLACK`` of the reach ellipse,
with the centre of mass inside their support polygon.

**The search.** Weighted A* (``stance_weight``) with an admissible and consistent cost-to-go: a step
costs at least ``max(1, x)`` (``1 + STEP_LENGTH_COST x^2`` with ``x`` its length over ``2
reach_forward``) and moves one foot along one edge of that leg's candidate graph (candidates at most
``2 swing_reach_forward`` apart, an edge weighing its ``x``), so no crawl needs fewer steps than the sum
over the legs of each foot's shortest path, through its own candidates, to its goal region (at least one
step for a foot outside it). A backward Dijkstra from each leg's goal region gives it, once per search;
it follows the candidates around risers, gaps and curves where the straight line misleads, and a
foothold with no chain of candidates to the goal (infinite cost-to-go) is never a successor. Steps are
tested lazily, when they leave the queue. The search is complete over this graph (the candidates at
``foothold_resolution``, the successors named above, the transition test): when the queue empties, no
crawl exists at this resolution; before searching, a leg whose start candidate has no chain of steps to
its goal region fails at once. The crawl found costs at most ``stance_weight`` times the cheapest. The
work is bounded by ``stance_expansions`` (steps tested), with the wall clock as an outer cap only.

**Stepping to a given stance** (``StanceSequencer.step_to_stance``): each foot further than
``STANCE_TOLERANCE`` from its target steps there, one at a time, each step passing the transition test
above, in the crawl order where that works and in another order (a depth-first search over the at most
4! orders) where a step fails. ``final_stance = "nominal"`` ends the crawl so (``square_up``): the targets
are the nominal stance under the goal pose, the stance the crawl starts from at the start pose, and the
torso stands at the goal pose shifted for each step. ``planner.reposition`` uses it between given stances.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from library.leg_clearance import LegTerrainClearance
from library.provenance import StanceStats
from library.validator import ValidatorSettings
from planner.budget import WallClock
from planner.errors import PlanningError
from planner.footholds import foothold_grid
from planner.polygons import (
    closest_point,
    convex_hull_ccw,
    ellipse_polygon,
    half_planes,
    intersect,
    polygon_margin,
)
from planner.sampler import PosePath, PoseValidity
from planner.settings import PlannerSettings
from robots.description import LEG_NAMES
from robots.inverse_kinematics import LegIK
from robots.joint_ranges import planning_joint_limits
from robots.model import RobotModel
from robots.rotations import planar_rotation, rotation_x, rotation_y, rotation_z

CRAWL_ORDER: tuple[int, ...] = (2, 0, 3, 1)  # LH, LF, RH, RF in LEG_NAMES order
ORDER_PENALTY = 3.0
"""Added cost of a step by a leg that is not the crawl order's next."""
REPEAT_PENALTY = 1.0
"""Added cost of a leg stepping twice in a row."""
GOAL_SLACK = 0.6
"""Scale of the reach ellipse within which the goal pose must have every foot."""
STEP_LENGTH_COST = 2.0
"""Cost of a step of the largest length, on top of its 1: ``STEP_LENGTH_COST (length / max_step)^2``."""
TRACK_COST = 0.5
"""Cost of a foothold one lateral reach off its leg's track: ``TRACK_COST (offset / reach_lateral)^2``."""
LOOKAHEADS = (0.25, 0.5, 0.75, 1.0)
"""How far ahead of the stance along the path, in strides, the standing positions lie that a step aims at."""
ALTERNATES = 6
"""Candidates per top face and aim a step may go to: the nearest to the aim first, the next when it fails."""
DUCKING_PITCHES = (-0.5, 0.5, -1.0, 1.0)
"""Pitches tried, as fractions of ``max_torso_tilt`` added to the fitted one, when the torso collides:
the smaller first, since the reach model is made for a level torso."""
SWING_REACH_PENALTY = 2.0
"""Added cost of a step whose torso moves during the swing or whose swinging leg stretches past the
standing reach (the ``swing`` transition test): such steps are taken only where the plain ones fail."""
STANCE_TOLERANCE = 0.01
"""How far a foot may be from its target foothold and not step there [m]: the square-up of
``final_stance = "nominal"`` and a reposition step only the feet further off."""

STEP_TESTS = ("standing", "swing", "crouch")
"""The transition tests a step can pass (``Step.test``)."""

_STEP_TOLERANCE = 0.02  # [m]: a new foothold this close to the old one is no step
_COM_EXTRA_MARGIN = 0.005  # [m] added to the NLP's margin for the guess
_ELLIPSE_CORNERS = 12  # corners of the polygon inscribed in a reach ellipse
_COMFORT = 0.8  # scale of the standing legs' reach preferred for the torso during a swing
_RISER_HEIGHT = 0.005  # [m] a box this much higher than a foot's top may touch its leg
_NO_HEIGHT, _NO_POSITION, _COLLIDES = "height", "position", "collision"  # why a transition fails


@dataclass(frozen=True)
class Step:
    """One step of the crawl: the shift before it and the swing of one leg.

    Attributes:
        leg: The stepping leg (index in canonical ``LEG_NAMES`` order).
        torso_pose: The torso pose ``(x, y, z, yaw)`` during the swing (the end of the shift) [m, rad].
        footholds_before: The four footholds before the step, world frame [m], shape (4, 3).
        foothold: The stepping leg's new foothold, world frame [m], shape (3,).
        region: Index of the foothold's steppable region (-1 for the ground).
        torso_tilt: The torso's roll and pitch during the swing [rad], shape (2,).
        touchdown_height: The torso's height at touchdown [m] (its height at lift-off is
            ``torso_pose[2]``); ``None`` for the same.
        touchdown_xy: The torso's horizontal position at touchdown, world frame [m], shape (2,), when
            it moves during the swing (its position at lift-off is ``torso_pose[:2]``); ``None`` when
            it stays.
        test: The transition test that passed it: ``standing`` (the torso still during the swing, the
            legs within the standing reach), ``swing`` (the torso moving, the swinging leg stretched at
            most to the swing's reach) or ``crouch`` (the legs below their height range, under an
            obstacle).
    """

    leg: int
    torso_pose: np.ndarray
    footholds_before: np.ndarray
    foothold: np.ndarray
    region: int
    torso_tilt: np.ndarray = field(default_factory=lambda: np.zeros(2))
    touchdown_height: float | None = None
    touchdown_xy: np.ndarray | None = None
    test: str = "standing"

    def __post_init__(self) -> None:
        if self.test not in STEP_TESTS:
            raise ValueError(f"Step expects a test in {', '.join(STEP_TESTS)}, got {self.test!r}")
        if self.torso_tilt.shape != (2,):
            raise ValueError("Step expects a tilt (roll, pitch) of shape (2,)")
        if self.touchdown_xy is not None and self.touchdown_xy.shape != (2,):
            raise ValueError("Step expects a touchdown position of shape (2,)")
        if (
            self.torso_pose.shape != (4,)
            or self.footholds_before.shape != (4, 3)
            or self.foothold.shape != (3,)
        ):
            raise ValueError("Step expects a pose (4,), footholds (4, 3) and a foothold (3,)")
        if self.leg not in range(4):
            raise ValueError(f"Step expects a leg index in 0..3, got {self.leg}")

    @property
    def landing_pose(self) -> np.ndarray:
        """The torso pose ``(x, y, z, yaw)`` at touchdown, where the next shift starts [m, rad]."""
        pose = self.torso_pose.copy()
        if self.touchdown_xy is not None:
            pose[:2] = self.touchdown_xy
        if self.touchdown_height is not None:
            pose[2] = self.touchdown_height
        return pose

    @property
    def footholds_after(self) -> np.ndarray:
        """The four footholds after the step, world frame [m], shape (4, 3)."""
        after = self.footholds_before.copy()
        after[self.leg] = self.foothold
        return after


@dataclass(frozen=True)
class StanceSequence:
    """The crawl: the start, the steps, and the final torso pose.

    Attributes:
        start_pose: The torso's start pose ``(x, y, z, yaw)``.
        start_footholds: The footholds at the start, world frame [m], shape (4, 3).
        steps: The steps in order.
        goal_pose: The torso's final pose.
        expansions: Steps the search tested to find it.
    """

    start_pose: np.ndarray
    start_footholds: np.ndarray
    steps: tuple[Step, ...]
    goal_pose: np.ndarray
    expansions: int = 0

    @property
    def final_footholds(self) -> np.ndarray:
        """The footholds after the last step, world frame [m], shape (4, 3)."""
        return self.steps[-1].footholds_after if self.steps else self.start_footholds

    def stats(self) -> StanceStats:
        """The provenance's ``stances``: the steps tested, the swing and the crouched steps."""
        tests = [step.test for step in self.steps]
        return StanceStats(int(self.expansions), tests.count("swing"), tests.count("crouch"))


@dataclass(frozen=True)
class _Node:
    """A reached stance: its parent's key, the step into it and the torso pose of that step."""

    parent: tuple | None
    step: Step | None
    pose: np.ndarray
    cost: float


@dataclass(frozen=True)
class Transition:
    """The outcome of the transition test of one step (:meth:`StanceSequencer.transition`).

    Attributes:
        step: The step, or ``None`` when it is infeasible.
        ducking_tilts: Torso tilts tried beyond the fitted one (each a tested step of the crawl's budget).
        reason: Why the step is infeasible, in words; empty for a feasible step.
        why: The same as a code: ``height``, ``position`` or ``collision``; empty for a feasible step.
    """

    step: Step | None
    ducking_tilts: int = 0
    reason: str = ""
    why: str = ""


@dataclass(frozen=True)
class StanceSteps:
    """Steps from one stance to another, one foot at a time (:meth:`StanceSequencer.step_to_stance`).

    Attributes:
        steps: The steps in order; one per foot further than ``STANCE_TOLERANCE`` from its target.
        tested: Steps whose transition test ran (orders that failed included).
    """

    steps: tuple[Step, ...]
    tested: int


def _with(footholds: np.ndarray, leg: int, foothold: np.ndarray) -> np.ndarray:
    """``footholds`` with ``leg``'s replaced by ``foothold``."""
    out = footholds.copy()
    out[leg] = foothold
    return out


def _next_in_order(leg: int) -> int:
    return CRAWL_ORDER[(CRAWL_ORDER.index(leg) + 1) % 4]


def _crawl_order_after(last: int, legs: Sequence[int]) -> list[int]:
    """``legs`` in the crawl order, beginning with the leg after ``last`` (the order's first for -1)."""
    begin = 0 if last < 0 else (CRAWL_ORDER.index(last) + 1) % 4
    order = CRAWL_ORDER[begin:] + CRAWL_ORDER[:begin]
    return [leg for leg in order if leg in legs]


class StanceSequencer:
    """Turns a pose path into a crawl for one robot, terrain and settings."""

    def __init__(
        self, robot: RobotModel, validity: PoseValidity, settings: PlannerSettings, check_legs: bool = False
    ) -> None:
        self.robot = robot
        self.check_legs = check_legs
        self.dims = validity.dims
        self._ik = LegIK(robot, planning_joint_limits(robot))
        self._leg_clearance = LegTerrainClearance(robot, validity.terrain)
        self._least_clearance = ValidatorSettings().min_leg_clearance
        boxes = validity.terrain.boxes
        self._box_tops = np.array([box.top_z for box in boxes])
        # Each box's footprint bounded by a square about its centre (any yaw): centre and half extent.
        self._box_centres = np.array([box.center[:2] for box in boxes]).reshape(-1, 2)
        self._box_halves = np.array([[0.5 * float(np.hypot(*box.size[:2]))] * 2 for box in boxes]).reshape(
            -1, 2
        )
        self.validity = validity
        self.workspace = validity.workspace
        self.regions = validity.regions
        self.terrain = validity.terrain
        self.settings = settings
        q = robot.configuration(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), robot.standing_joint_positions)
        self.com_offset_base_xy = robot.center_of_mass(q)[:2]
        self.com_margin = settings.com_margin + _COM_EXTRA_MARGIN
        self.max_step = self.workspace.max_step
        self.max_swing_step = self.workspace.max_swing_step
        self.expansions = 0
        self._ellipses: dict[tuple[float, float, float], tuple[np.ndarray, np.ndarray]] = {}

    def com_xy(self, pose: np.ndarray) -> np.ndarray:
        """The expected horizontal centre of mass at a torso pose, standing posture [m], shape (2,)."""
        return pose[:2] + planar_rotation(pose[3]) @ self.com_offset_base_xy

    def _ellipse_half_planes(self, semi_axes: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """Half-planes of an ellipse with these semi-axes, turned by ``yaw``, about the origin, cached."""
        key = (float(semi_axes[0]), float(semi_axes[1]), yaw)
        if key not in self._ellipses:
            if len(self._ellipses) > 4096:
                self._ellipses.clear()
            polygon = ellipse_polygon(np.zeros(2), semi_axes, yaw, corners=_ELLIPSE_CORNERS)
            self._ellipses[key] = half_planes(polygon)
        return self._ellipses[key]

    def torso_region(
        self,
        yaw: float,
        footholds: np.ndarray,
        support: tuple[int, ...],
        com_margin: float,
        reach_scale: np.ndarray | None = None,
        semi_axes: np.ndarray | None = None,
    ) -> np.ndarray:
        """The torso positions at a heading that reach ``footholds`` with the COM over ``support``.

        Heights are not checked here (see :meth:`torso_position`).

        Args:
            yaw: The torso's heading [rad].
            footholds: Footholds to reach, rows ``(leg, x, y, z)`` [m], shape (M, 4).
            support: Indices into ``footholds`` of the feet supporting the centre of mass.
            com_margin: The COM's distance from the support polygon's edges [m].
            reach_scale: Per row of ``footholds``, a scale (at most 1) of the reach ellipse.
            semi_axes: Per row of ``footholds``, the reach ellipse's semi-axes [m], shape (M, 2), before
                ``reach_scale``; the workspace's ``reach_xy`` when ``None``.

        Returns:
            A convex CCW polygon of horizontal base positions, world frame [m], shape (K, 2); empty
            (shape (0, 2)) when no position satisfies everything.
        """
        empty = np.zeros((0, 2))
        rotation = planar_rotation(yaw)
        com_offset = rotation @ self.com_offset_base_xy
        hull = convex_hull_ccw(footholds[list(support), 1:3])
        if len(hull) < 3:
            return empty
        scales = np.ones(len(footholds)) if reach_scale is None else reach_scale
        centers = (
            footholds[:, 1:3] - self.workspace.standing_feet_base_xy[footholds[:, 0].astype(int)] @ rotation.T
        )
        base_axes = self.workspace.reach_xy[None, :] if semi_axes is None else semi_axes
        semi_axes = scales[:, None] * base_axes
        c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
        half = np.column_stack(
            [
                np.hypot(semi_axes[:, 0] * c, semi_axes[:, 1] * s),
                np.hypot(semi_axes[:, 0] * s, semi_axes[:, 1] * c),
            ]
        )
        low, high = np.max(centers - half, axis=0), np.min(centers + half, axis=0)
        if np.any(low >= high):
            return empty  # the legs' reach boxes do not even overlap
        region = np.array([[low[0], low[1]], [high[0], low[1]], [high[0], high[1]], [low[0], high[1]]])
        a, b = half_planes(hull - com_offset, com_margin)
        planes_a, planes_b = [a], [b]
        for center, axes in zip(centers, np.broadcast_to(semi_axes, (len(centers), 2)), strict=True):
            ea, eb = self._ellipse_half_planes(axes, float(yaw))
            planes_a.append(ea)
            planes_b.append(eb + ea @ center)
        region = intersect(region, np.vstack(planes_a), np.concatenate(planes_b))
        if len(region) < 3:
            return empty
        return region

    def torso_position(
        self,
        pose: np.ndarray,
        footholds: np.ndarray,
        support: tuple[int, ...],
        com_margin: float,
        reach_scale: np.ndarray | None = None,
        tilt: np.ndarray | None = None,
        check_heights: bool = True,
        check_clearance: bool = True,
    ) -> np.ndarray | None:
        """The torso pose nearest ``pose`` that reaches ``footholds`` with the COM over ``support``.

        Only the horizontal position changes; height and yaw stay. The torso keeps
        ``torso_clearance`` from the terrain (unless ``check_clearance`` is false).

        Args:
            pose: The preferred torso pose ``(x, y, z, yaw)``.
            footholds: Footholds to reach, rows ``(leg, x, y, z)`` [m], shape (M, 4).
            support: Indices into ``footholds`` of the feet supporting the centre of mass.
            com_margin: The COM's distance from the support polygon's edges [m].
            reach_scale: Per row of ``footholds``, a scale (at most 1) of the reach ellipse.
            tilt: The torso's roll and pitch [rad], shape (2,); level when ``None``.
            check_heights: Whether every foothold must be within the legs' height range at the pose's
                height (else the caller has checked the heights).
            check_clearance: Whether the torso must clear the terrain there (else the caller checks).

        Returns:
            The pose, or ``None`` when no horizontal position satisfies everything.
        """
        heights = self.workspace.leg_heights(pose, footholds[:, 1:], footholds[:, 0].astype(int), tilt)
        low, high = self.workspace.height_min, self.workspace.height_max
        if check_heights and (np.any(heights < low) or np.any(heights > high)):
            return None
        region = self.torso_region(float(pose[3]), footholds, support, com_margin, reach_scale)
        if len(region) < 3:
            return None
        # Keep away from the region's edges where it is wide enough: a torso at the limit of one leg's
        # reach or of the support triangle leaves the next steps no room.
        ra, rb = half_planes(region, self.dims.interior_margin)
        interior = intersect(region, ra, rb)
        shifted = pose.copy()
        shifted[:2] = closest_point(interior if len(interior) >= 3 else region, pose[:2])
        if check_clearance and not self._torso_clear(shifted, tilt):
            return None
        return shifted

    def _torso_clear(self, pose: np.ndarray, tilt: np.ndarray | None = None) -> bool:
        rotation = rotation_z(pose[3])
        if tilt is not None:
            rotation = rotation @ rotation_y(float(tilt[1])) @ rotation_x(float(tilt[0]))
        clearance = self.validity.distance.min_distance(
            pose[:3], rotation, stop_below=self.settings.torso_clearance
        )
        return clearance >= self.settings.torso_clearance

    def _legs_clear(self, pose: np.ndarray, tilt: np.ndarray, footholds: np.ndarray) -> bool:
        """Whether the legs at ``footholds`` under the torso ``pose`` and ``tilt`` clear the terrain.

        As the validator wants them to (by inverse kinematics; the feet are not counted).
        """
        if not self.check_legs:
            return True
        rotation = rotation_z(pose[3]) @ rotation_y(float(tilt[1])) @ rotation_x(float(tilt[0]))
        return not self._legs_too_close(pose[:3], rotation, footholds)

    def torso_tilt(self, rows: np.ndarray) -> np.ndarray:
        """The roll and pitch that level the legs' hips over footholds ``(leg, x, y, z)`` [rad], shape (2,).

        A plane fitted to the footholds' heights over the legs' base-frame positions gives the slope
        under the torso; the tilt follows it, within ``max_torso_tilt``.
        """
        xy = self.workspace.standing_feet_base_xy[rows[:, 0].astype(int)]
        design = np.column_stack([np.ones(len(rows)), xy])
        (_, slope_x, slope_y), *_ = np.linalg.lstsq(design, rows[:, 3], rcond=None)
        limit = np.sin(self.settings.max_torso_tilt)
        pitch = -np.arcsin(np.clip(slope_x, -limit, limit))
        roll = np.arcsin(np.clip(slope_y, -limit, limit))
        return np.array([roll, pitch])

    def start_footholds(self, start: np.ndarray, where: str = "start") -> np.ndarray:
        """The nominal stance at a pose: the steppable points nearest each leg's standing position.

        The crawl starts from it at the start pose; ``final_stance = "nominal"`` ends in it at the goal.

        Args:
            start: The torso pose ``(x, y, z, yaw)`` [m, rad].
            where: What the pose is, for the error (``start``, ``goal``).

        Raises:
            PlanningError: Stage ``stances`` when a leg reaches no steppable point from the pose.
        """
        nominal = self.workspace.nominal_feet_xy(start)
        footholds = np.zeros((4, 3))
        for leg in range(4):
            points, heights, _ = self.regions.closest_points(nominal[leg], start[3], self.workspace.reach_xy)
            order = np.argsort(np.linalg.norm(points - nominal[leg], axis=1), kind="stable")
            for index in order:
                foothold = np.array(
                    [points[index, 0], points[index, 1], heights[index] + self.workspace.foot_frame_height]
                )
                trial = np.repeat(foothold[None], 4, axis=0)
                if self.workspace.reaches(start, trial, legs=(leg,)):
                    footholds[leg] = foothold
                    break
            else:
                raise PlanningError(
                    "stances", f"leg {LEG_NAMES[leg]} reaches no foothold at the {where} pose"
                )
        return footholds

    def region_of(self, foothold: np.ndarray) -> int:
        """The index of the steppable region a foothold stands on (exactly), -1 for the ground or none."""
        regions = self.regions
        for index, polygon in enumerate(regions.polygons_xy):
            a, b = half_planes(polygon)
            if (
                np.all(a @ foothold[:2] <= b + 1e-9)
                and abs(regions.heights[index] + self.workspace.foot_frame_height - foothold[2]) < 1e-9
            ):
                return index
        return -1

    # -- the transition test, shared by the crawl search, the square-up and repositioning ----------

    def transition(
        self,
        pose: np.ndarray,
        before: np.ndarray,
        leg: int,
        foothold: np.ndarray,
        region: int,
        parent_pose: np.ndarray,
        parent_tilt: np.ndarray,
        reach: str = "any",
    ) -> Transition:
        """The transition test of one step (see the module docstring).

        The torso takes the tilt that follows the footholds' slope; when it does not clear the terrain
        there (a bar it must duck under), the pitches of ``DUCKING_PITCHES`` (within ``max_torso_tilt``)
        are tried in turn: nose up lowers the rear of the torso, nose down its front.

        Args:
            pose: The preferred torso pose ``(x, y, z, yaw)`` during the swing; its height is clipped to
                the legs' range and its position shifted as the test needs.
            before: The four footholds before the step, world frame [m], shape (4, 3).
            leg: The stepping leg.
            foothold: Its new foothold, world frame [m], shape (3,).
            region: The foothold's steppable region (-1 for the ground), recorded in the step.
            parent_pose: The torso pose the shift starts from (the previous step's, or the start).
            parent_tilt: The torso's roll and pitch there [rad], shape (2,).
            reach: ``standing``: the torso stands still during the swing, every leg within the
                standing reach; ``swing``: the torso may move during the swing and the swinging leg
                stretch to the swing's reach (``_moving_swing``); ``any``: the first, else the second.

        Returns:
            The step with its torso pose, or why there is none.
        """
        if reach not in ("any", "standing", "swing"):
            raise ValueError(f"reach: expected any, standing or swing, got {reach!r}")
        others = [j for j in range(4) if j != leg]
        rows = np.vstack([np.column_stack([others, before[others]]), [leg, *before[leg]], [leg, *foothold]])
        fitted = self.torso_tilt(rows)
        args = (pose, rows, before, leg, foothold, region, parent_pose, parent_tilt, reach)
        step, why = self._transition_at_tilt(*args, fitted)
        if step is not None or why != _COLLIDES:
            return Transition(step, 0, self._reason(why), why or "")
        limit = self.settings.max_torso_tilt
        tried = 0
        for pitch in DUCKING_PITCHES:
            tilt = np.array([fitted[0], np.clip(fitted[1] + pitch * limit, -limit, limit)])
            if abs(tilt[1] - fitted[1]) < 1e-9:
                continue
            tried += 1
            step, _ = self._transition_at_tilt(*args, tilt)
            if step is not None:
                return Transition(step, tried)
        # Crouching: the legs below their standing height range, their reach shrunk to match.
        for crouch in self.dims.crouch_depths:
            for pitch in (0.0, *DUCKING_PITCHES[:2]):
                tilt = np.array([fitted[0], np.clip(fitted[1] + pitch * limit, -limit, limit)])
                tried += 1
                step, _ = self._transition_at_tilt(*args, tilt, crouch)
                if step is not None:
                    return Transition(step, tried)
        return Transition(None, tried, self._reason(_COLLIDES), _COLLIDES)

    def crouch_reach_scale(self, leg_heights: np.ndarray) -> np.ndarray:
        """The reach ellipse's scale for legs at these base-to-foothold heights [m].

        1 within the height range, falling linearly to ``CROUCH_REACH_SCALE`` at ``CROUCH_DEPTHS[-1]``
        below it.
        """
        low = self.workspace.height_min
        below = np.clip((low - np.asarray(leg_heights, dtype=float)) / self.dims.crouch_depths[-1], 0.0, 1.0)
        return 1.0 - (1.0 - self.dims.reach.crouch_reach_scale) * below

    def _reason(self, why: str | None) -> str:
        """A failed transition's reason in words (empty when it did not fail)."""
        if why == _NO_HEIGHT:
            return (
                f"no torso height reaches the footholds (the hips {self.workspace.height_min:g} to "
                f"{self.workspace.height_max:g} m above them)"
            )
        if why == _NO_POSITION:
            return (
                "no torso position reaches every foothold with the centre of mass "
                f"{self.com_margin:.3f} m inside the triangle of the other three feet"
            )
        if why == _COLLIDES:
            return f"the torso would come closer than {self.settings.torso_clearance:g} m to the terrain"
        return ""

    def _transition_at_tilt(
        self,
        pose: np.ndarray,
        rows: np.ndarray,
        before: np.ndarray,
        leg: int,
        foothold: np.ndarray,
        region: int,
        parent_pose: np.ndarray,
        parent_tilt: np.ndarray,
        reach: str,
        tilt: np.ndarray,
        crouch: float = 0.0,
    ) -> tuple[Step | None, str | None]:
        """The transition test at one torso tilt (see the module docstring and :meth:`transition`).

        With ``crouch`` > 0 the torso stands as low as the legs allow with their height range lowered
        by ``crouch`` [m], every leg's reach ellipse scaled by :meth:`crouch_reach_scale`.

        Returns:
            The step (``None`` when infeasible), and why it failed: ``_NO_HEIGHT``, ``_NO_POSITION`` or
            ``_COLLIDES`` (only the torso's clearance failed); ``None`` for a step.
        """
        pose = pose.copy()
        # The heights the hips stand over the footholds at that tilt bound the base height, at lift-off
        # (the three standing feet and the old foothold) and at touchdown (the three and the new one).
        level = rows[:, 3] - self.workspace.hip_offsets(rows[:, 0].astype(int), tilt)
        heights = []
        for phase in ([0, 1, 2, 3], [0, 1, 2, 4]):
            z_low = level[phase].max() + self.workspace.height_min - crouch + self.dims.height_margin
            z_high = level[phase].min() + self.workspace.height_max - self.dims.height_margin
            if z_low > z_high:
                return None, _NO_HEIGHT
            heights.append(float(np.clip(-np.inf if crouch > 0.0 else pose[2], z_low, z_high)))
        pose[2] = heights[0]
        full = np.ones(5)
        if crouch > 0.0:  # each leg's reach at the lower of its heights at lift-off and touchdown
            full = self.crouch_reach_scale(np.minimum(heights[0] - level, heights[1] - level))
        comfort = full * np.array([_COMFORT, _COMFORT, _COMFORT, 1.0, 1.0])
        collided = False
        # The standing legs in comfortable reach first, at their full reach when that fails.
        for scale in (comfort, full) if reach != "swing" else ():
            shifted = self.torso_position(
                pose, rows, (0, 1, 2), self.com_margin, scale, tilt, False, check_clearance=False
            )
            if shifted is None:
                continue
            landing = shifted.copy()
            landing[2] = heights[1]
            if (
                self._torso_clear(shifted, tilt)
                and self._torso_clear(landing, tilt)
                and self._torso_clear(0.5 * (parent_pose + shifted), 0.5 * (parent_tilt + tilt))
                and self._legs_clear(shifted, tilt, before)
                and self._legs_clear(landing, tilt, _with(before, leg, foothold))
            ):
                kind = "crouch" if crouch > 0.0 else "standing"
                step = Step(leg, shifted, before, foothold.copy(), region, tilt, heights[1], None, kind)
                return step, None
            collided = True
        if collided:
            return None, _COLLIDES
        if reach == "standing":
            return None, _NO_POSITION
        # No one position reaches the old and the new foothold: the torso moves during the swing, from
        # a lift-off position that reaches the old one to a touchdown position that reaches the new one,
        # both with the centre of mass over the three standing feet (so it stays there on the way).
        semi_axes = np.tile(self.workspace.reach_xy, (5, 1))
        leg_heights = (heights[0] - level[3], heights[1] - level[4])
        for row, leg_height in zip((3, 4), leg_heights, strict=True):
            if leg_height <= self.workspace.swing_height_max and crouch == 0.0:
                semi_axes[row] = self.workspace.swing_reach_xy
        semi_axes = semi_axes * full[:, None]
        moving = self._moving_swing(pose, rows, heights, semi_axes)
        if moving is None:
            return None, _NO_POSITION
        shifted, landing = moving
        travel = landing[:2] - shifted[:2]
        if (
            self._torso_clear(shifted, tilt)
            and self._torso_clear(landing, tilt)
            and self._torso_clear(0.5 * (shifted + landing), tilt)
            and self._torso_clear(0.5 * (parent_pose + shifted), 0.5 * (parent_tilt + tilt))
            and self._legs_clear(shifted, tilt, before)
            and self._legs_clear(landing, tilt, _with(before, leg, foothold))
        ):
            touchdown_xy = landing[:2].copy() if np.linalg.norm(travel) > _STEP_TOLERANCE / 10 else None
            kind = "crouch" if crouch > 0.0 else "swing"
            step = Step(leg, shifted, before, foothold.copy(), region, tilt, heights[1], touchdown_xy, kind)
            return step, None
        return None, _COLLIDES

    def _moving_swing(
        self, pose: np.ndarray, rows: np.ndarray, heights: list[float], semi_axes: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """Lift-off and touchdown torso poses of a swing during which the torso may move, or ``None``.

        The lift-off position is in the region that reaches the three standing feet and the old
        foothold (rows 0-3 of ``rows``), the touchdown position in the one that reaches them and the new
        foothold (rows 0-2 and 4), both with the centre of mass over the three standing feet. Of each
        region the point nearest the other's is taken (alternating projections from the preferred pose,
        so the torso moves as little as it can), keeping ``_INTERIOR_MARGIN`` from the edges where the
        region is wide enough. The move is at most ``MAX_SWING_TRAVEL``.

        Args:
            pose: The preferred torso pose ``(x, y, z, yaw)``.
            rows: The footholds ``(leg, x, y, z)``: the three standing feet, the old and the new one.
            heights: The torso's height at lift-off and at touchdown [m].
            semi_axes: Each row's reach ellipse [m], shape (5, 2) (the swing's reach where it applies).
        """
        yaw = float(pose[3])
        regions = []
        for phase in ([0, 1, 2, 3], [0, 1, 2, 4]):
            region = self.torso_region(
                yaw, rows[phase], (0, 1, 2), self.com_margin, semi_axes=semi_axes[phase]
            )
            if len(region) < 3:
                return None
            ra, rb = half_planes(region, self.dims.interior_margin)
            interior = intersect(region, ra, rb)
            regions.append(interior if len(interior) >= 3 else region)
        lift = closest_point(regions[0], pose[:2])
        land = closest_point(regions[1], lift)
        for _ in range(3):
            lift = closest_point(regions[0], land)
            land = closest_point(regions[1], lift)
        if np.linalg.norm(land - lift) > self.dims.max_swing_travel:
            return None
        shifted, landing = pose.copy(), pose.copy()
        shifted[:2], shifted[2] = lift, heights[0]
        landing[:2], landing[2] = land, heights[1]
        return shifted, landing

    # -- stepping to a given stance ----------------------------------------------------------------

    def step_to_stance(
        self,
        footholds: np.ndarray,
        targets: np.ndarray,
        preferred: Callable[[int, int], np.ndarray],
        goal_pose: np.ndarray,
        parent_pose: np.ndarray,
        parent_tilt: np.ndarray | None = None,
        last_leg: int = -1,
        regions: Sequence[int] | None = None,
        what: str = "the stance",
    ) -> StanceSteps:
        """Steps each foot further than ``STANCE_TOLERANCE`` from its target there, one at a time.

        The legs step in the crawl order after ``last_leg`` where every step passes the transition test
        (the torso shifted before each swing so that the centre of mass is over the other three feet);
        where one fails, another order is tried, by a depth-first search over the orders (at most 4! of
        them, the crawl order's first), so the order is chosen per step. A foot within the tolerance of
        its target is never lifted.

        Args:
            footholds: The four footholds now, world frame [m], shape (4, 3).
            targets: The four target footholds, world frame [m], shape (4, 3).
            preferred: ``preferred(k, n)``: the torso pose ``(x, y, z, yaw)`` preferred during the ``k``-th
                of ``n`` steps (the transition test moves it as far as it needs).
            goal_pose: The torso pose after the last step: every foot reached, the centre of mass over
                the targets' support polygon.
            parent_pose: The torso pose before the first step.
            parent_tilt: The torso's roll and pitch there [rad], shape (2,); level when ``None``.
            last_leg: The leg that stepped last (-1 for none): the crawl order goes on after it.
            regions: Each target's steppable region (-1 for the ground), recorded in the steps.
            what: What the steps are for, for errors (e.g. ``final_stance "nominal"``).

        Returns:
            The steps and how many were tested.

        Raises:
            PlanningError: Stage ``stances`` when no order steps every foot: the foot that could not step
                in the order that got furthest, and why.
        """
        moving = [leg for leg in range(4) if np.linalg.norm(targets[leg] - footholds[leg]) > STANCE_TOLERANCE]
        n = len(moving)
        labels = [-1] * 4 if regions is None else list(regions)
        tested = 0
        failure: tuple[int, str] | None = None  # (steps done, why) of the deepest failure

        def fail(depth: int, why: str) -> None:
            nonlocal failure
            if failure is None or depth > failure[0]:
                failure = (depth, why)

        def search(
            before: np.ndarray, left: list[int], pose: np.ndarray, tilt: np.ndarray, last: int
        ) -> list[Step] | None:
            nonlocal tested
            depth = n - len(left)
            if not left:
                return [] if self._ends_at_goal(before, goal_pose, pose, tilt, fail, depth) else None
            for leg in _crawl_order_after(last, left):
                foot = (
                    f"the {LEG_NAMES[leg]} foot cannot step from {before[leg].round(3).tolist()} "
                    f"to {targets[leg].round(3).tolist()}"
                )
                length = float(np.linalg.norm(targets[leg, :2] - before[leg, :2]))
                gaps = np.linalg.norm(np.delete(before, leg, axis=0)[:, :2] - targets[leg, :2], axis=1)
                if length > self.max_swing_step:
                    fail(depth, f"{foot}: {length:.3f} m, longer than a step ({self.max_swing_step:.2f} m)")
                    continue
                if gaps.min() < self.dims.min_foot_separation:
                    fail(
                        depth,
                        f"{foot}: it would stand {gaps.min():.3f} m from another foot "
                        f"(at least {self.dims.min_foot_separation:g} m)",
                    )
                    continue
                tested += 1
                outcome = self.transition(
                    preferred(depth, n), before, leg, targets[leg], labels[leg], pose, tilt
                )
                tested += outcome.ducking_tilts
                if outcome.step is None:
                    fail(depth, f"{foot}: {outcome.reason}")
                    continue
                step = outcome.step
                rest = search(
                    step.footholds_after,
                    [j for j in left if j != leg],
                    step.landing_pose,
                    step.torso_tilt,
                    leg,
                )
                if rest is not None:
                    return [step, *rest]
            return None

        start_tilt = np.zeros(2) if parent_tilt is None else np.asarray(parent_tilt, dtype=float)
        steps = search(footholds, moving, parent_pose, start_tilt, last_leg)
        self.expansions += tested
        if steps is None:
            depth, why = failure if failure is not None else (0, "no order of the steps is feasible")
            raise PlanningError(
                "stances",
                f"{what}: no order of one-foot steps gets every foot there ({n} feet to move, "
                f"at most {depth} stepped in any order): {why}",
            )
        return StanceSteps(tuple(steps), tested)

    def _ends_at_goal(
        self,
        footholds: np.ndarray,
        goal_pose: np.ndarray,
        pose: np.ndarray,
        tilt: np.ndarray,
        fail: Callable[[int, str], None],
        depth: int,
    ) -> bool:
        """Whether the torso can shift from ``pose`` to the goal pose over a stance (the last shift).

        The goal pose (level) reaches every foothold, its centre of mass is ``com_margin`` inside their
        support polygon and the torso clears the terrain halfway; else ``fail(depth, why)`` is called.
        """
        offsets = self.workspace.scaled_offsets(goal_pose, footholds)
        heights = self.workspace.leg_heights(goal_pose, footholds, np.arange(4))
        low, high = self.workspace.height_min, self.workspace.height_max
        for leg in range(4):
            if offsets[leg] > 1.0 or not low <= heights[leg] <= high:
                fail(
                    depth,
                    f"the goal pose does not reach the {LEG_NAMES[leg]} foot at "
                    f"{footholds[leg].round(3).tolist()} ({offsets[leg]:.2f} reach ellipses off, the base "
                    f"{heights[leg]:.3f} m above it; reach {low:g} to {high:g} m)",
                )
                return False
        hull = convex_hull_ccw(footholds[:, :2])
        margin = polygon_margin(self.com_xy(goal_pose), hull) if len(hull) >= 3 else -np.inf
        if margin < self.settings.com_margin:
            fail(
                depth,
                f"at the goal pose the centre of mass is {margin:.3f} m inside the support polygon "
                f"(at least com_margin, {self.settings.com_margin:g} m)",
            )
            return False
        if not self._torso_clear(0.5 * (pose + goal_pose), 0.5 * tilt):
            fail(
                depth,
                f"the torso would come closer than {self.settings.torso_clearance:g} m to the terrain "
                "on its way to the goal pose",
            )
            return False
        return True

    def square_up(self, sequence: StanceSequence) -> StanceSequence:
        """The crawl followed by the steps to the nominal stance under the goal pose (``final_stance``).

        Once the torso has reached the goal, each foot further than ``STANCE_TOLERANCE`` from its
        nominal foothold (:meth:`start_footholds` of the goal pose: the stance the crawl starts from at the
        start pose) steps there, one at a time, the crawl order going on after the crawl's last leg; each
        step's torso pose is the goal pose shifted by the transition test. A foot whose leg, standing at
        its nominal foothold under the goal pose, would come closer to the terrain than the validator allows
        (a shank leaning over a riser: Go2's hind legs after a step down) stays where the crawl put it.

        Raises:
            PlanningError: Stage ``stances``, naming the foot that cannot step and why.
        """
        goal = sequence.goal_pose
        targets = self.start_footholds(goal, where="goal")
        for leg in self._legs_too_close(np.array(goal[:3]), rotation_z(float(goal[3])), targets):
            targets[leg] = sequence.final_footholds[leg]
        last = sequence.steps[-1] if sequence.steps else None
        stepped = self.step_to_stance(
            sequence.final_footholds,
            targets,
            lambda k, n: goal,
            goal,
            last.landing_pose if last is not None else sequence.start_pose,
            last.torso_tilt if last is not None else None,
            last.leg if last is not None else -1,
            [self.region_of(target) for target in targets],
            what='final_stance "nominal"',
        )
        return dataclasses.replace(
            sequence, steps=sequence.steps + stepped.steps, expansions=sequence.expansions + stepped.tested
        )

    def _legs_too_close(self, base: np.ndarray, rotation: np.ndarray, footholds: np.ndarray) -> list[int]:
        """The legs whose links come closer than the validator's clearance to the terrain at ``footholds``.

        The legs stand there under the torso at ``base`` turned by ``rotation`` (by inverse kinematics from
        the standing posture); the feet are not counted. Legs the IK cannot put there count as clear: the
        reach model decides what they reach.
        """
        near = self._near_higher_terrain(footholds)
        if not near.any():
            return []
        robot = self.robot
        quaternion = pin.Quaternion(rotation).coeffs()
        legs = tuple(int(leg) for leg in np.flatnonzero(near))
        result = self._ik.solve(
            base, quaternion, footholds, robot.standing_joint_positions, legs=legs, max_iterations=30
        )
        q = robot.configuration(base, quaternion, result.joint_positions)
        clear = self._leg_clearance.clears(q, np.ones(4, dtype=bool), self._least_clearance)
        return [leg for leg in legs if result.foot_errors[leg] <= 1e-4 and not clear[leg]]

    def _near_higher_terrain(self, footholds: np.ndarray) -> np.ndarray:
        """Per leg, whether a box higher than its foot's top stands within a leg's length of it, (4,).

        The other legs clear the terrain.
        """
        if not self._box_tops.size:
            return np.zeros(4, dtype=bool)
        soles = footholds[:, 2] - self.workspace.foot_frame_height
        higher = self._box_tops[None, :] > soles[:, None] + _RISER_HEIGHT
        offsets = np.abs(footholds[:, None, :2] - self._box_centres[None]) - self._box_halves[None]
        gaps = np.linalg.norm(np.maximum(offsets, 0.0), axis=2)
        return np.any(higher & (gaps < self.robot.leg_length), axis=1)

    def sequence(self, path: PosePath, clock: WallClock | None = None) -> StanceSequence:
        """Builds the crawl along a pose path.

        With ``final_stance = "nominal"`` the crawl ends with :meth:`square_up`.

        Args:
            path: The torso-pose path.
            clock: The plan's wall-clock cap (none when ``None``).

        Returns:
            The stance sequence.

        Raises:
            PlanningError: Stage ``stances``: no crawl exists at this resolution, or the expansion budget
                (or the wall-clock cap) was spent first, naming how far the search got; or a foot cannot
                step to its nominal foothold at the goal.
        """
        search = _CrawlSearch(self, path, clock or WallClock.unlimited())
        sequence = search.run()
        if self.settings.final_stance == "nominal":
            sequence = self.square_up(sequence)
        return sequence


class _CrawlSearch:
    """One weighted-A* search of a crawl along one pose path (see the module docstring)."""

    def __init__(self, sequencer: StanceSequencer, path: PosePath, clock: WallClock) -> None:
        self.s = sequencer
        self.settings = sequencer.settings
        self.workspace = sequencer.workspace
        self.clock = clock
        self.poses = path.poses
        self.arc = path.arc_length(sequencer.dims.yaw_length)
        self.start = path.poses[0]
        self.goal = path.poses[-1]
        self.tracks = np.stack([self.workspace.nominal_feet_xy(p) for p in self.poses], axis=1)  # (4, N, 2)
        start_footholds = sequencer.start_footholds(self.start)
        try:
            grid = foothold_grid(
                sequencer.terrain,
                sequencer.regions,
                self.workspace,
                self.poses,
                self.settings.foothold_resolution,
                sequencer.dims,
            )
        except ValueError as error:
            raise PlanningError("stances", str(error)) from error
        # Each leg's candidates, its start foothold appended last.
        self.points = [np.vstack([grid.points[leg], start_footholds[leg]]) for leg in range(4)]
        self.labels = [
            np.append(grid.regions[leg], self._region_of(start_footholds[leg])) for leg in range(4)
        ]
        self.trees = [cKDTree(points[:, :2]) for points in self.points]
        # Per leg and candidate: the cost of standing off the leg's track along the path, and how far
        # along the path the torso stands when that foot is at its standing position (its progress).
        self.off_track, self.progress = [], []
        for leg in range(4):
            distance, index = cKDTree(self.tracks[leg]).query(self.points[leg][:, :2])
            self.off_track.append(TRACK_COST * (distance / self.workspace.reach_xy[1]) ** 2)
            self.progress.append(self.arc[index])
        self._pairs: dict[int, np.ndarray] = {}
        self.to_go = [self._leg_cost_to_go(leg) for leg in range(4)]
        self.root = (*tuple(len(points) - 1 for points in self.points), -1)
        self.expansions = 0
        self.best_key = self.root

    def _region_of(self, foothold: np.ndarray) -> int:
        return self.s.region_of(foothold)

    def _goal_candidates(self, leg: int) -> np.ndarray:
        """Indices of the leg's candidates inside its goal region (the ``GOAL_SLACK`` reach ellipse)."""
        centre = self.workspace.nominal_feet_xy(self.goal)[leg]
        offset = (self.points[leg][:, :2] - centre) @ planar_rotation(float(self.goal[3]))
        return np.flatnonzero(np.linalg.norm(offset / self.workspace.reach_xy, axis=1) <= GOAL_SLACK)

    def _leg_cost_to_go(self, leg: int) -> np.ndarray:
        """A lower bound on the steps the leg needs from each of its candidates to its goal region.

        A Dijkstra from the goal region (the leg's reach ellipse at the goal pose scaled by
        ``GOAL_SLACK``) over the leg's own candidate graph: an edge joins two candidates at most
        ``max_step`` apart and weighs its length over ``max_step``. Every step of the leg is such an edge
        and moves that foot only, so the foot's chain of steps is a path of this graph: it needs at least
        the path's shortest length over ``max_step`` steps, and at least one outside the region. The bound
        is at least the straight-line one (the distance to the region over ``max_step``) and follows
        the candidates around risers, gaps and curves. A candidate with no chain to the region gets
        ``inf``: no crawl moves the foot through it.

        Returns:
            Shape (M_l,).
        """
        points = self.points[leg][:, :2]
        n = len(points)
        pairs = self.trees[leg].query_pairs(self.s.max_swing_step, output_type="ndarray").reshape(-1, 2)
        self._pairs[leg] = pairs
        sources = np.concatenate([pairs[:, 0], pairs[:, 1]])
        targets = np.concatenate([pairs[:, 1], pairs[:, 0]])
        # An edge's weight: its length in steps of the longest length (at least 1e-9: csgraph drops 0s).
        weight = np.maximum(np.linalg.norm(points[sources] - points[targets], axis=1) / self.s.max_step, 1e-9)
        graph = coo_matrix((weight, (sources, targets)), shape=(n, n)).tocsr()
        at_goal = self._goal_candidates(leg)
        if len(at_goal) == 0:
            return np.full(n, np.inf)
        steps = dijkstra(graph, directed=False, indices=at_goal, min_only=True)
        # A foot outside its goal region needs at least one step, however close it is.
        outside = np.ones(n, dtype=bool)
        outside[at_goal] = False
        steps[outside] = np.maximum(steps[outside], 1.0)
        return steps

    def footholds(self, key: tuple) -> np.ndarray:
        """The four footholds of a stance key, world frame [m], shape (4, 3)."""
        return np.array([self.points[leg][key[leg]] for leg in range(4)])

    def heuristic(self, key: tuple) -> float:
        """The admissible number of steps still needed from a stance."""
        return float(sum(self.to_go[leg][key[leg]] for leg in range(4)))

    def run(self) -> StanceSequence:
        self._check_connected()
        nodes: dict[tuple, _Node] = {self.root: _Node(None, None, self.start, 0.0)}
        if self._is_goal(self.root, self.start):
            return self._sequence(self.root, nodes)
        queue = _Queue()
        self._push_successors(queue, self.root, nodes[self.root])
        budget = self.settings.stance_expansions
        while queue:
            if self.expansions >= budget:
                raise self._failure(
                    f"the crawl search spent its budget of {budget} tested steps (stance_expansions)", nodes
                )
            if self.clock.expired():
                raise self._failure(
                    f"the wall-clock cap of {self.clock.limit_s:g} s cut the crawl search short",
                    nodes,
                    cut=True,
                )
            parent_key, leg, target, cost, group, position, penalty, reach = queue.pop()
            child_key = (*parent_key[:leg], target, *parent_key[leg + 1 : 4], leg)
            if child_key in nodes:
                continue
            self.expansions += 1
            step, why = self._test_step(parent_key, nodes[parent_key], leg, target, reach)
            if step is None:
                parent = nodes[parent_key]
                if reach == "standing" and why == _NO_POSITION:
                    # the same step with the torso moving and the leg stretching, at a higher cost
                    self._push_edge(queue, parent_key, parent, leg, group, position, penalty, "swing")
                elif position + 1 < len(group):  # the group's next-nearest candidate instead
                    self._push_edge(queue, parent_key, parent, leg, group, position + 1, penalty)
                continue
            node = _Node(parent_key, step, step.landing_pose, cost)
            nodes[child_key] = node
            if self._lagging(child_key) > self._lagging(self.best_key):
                self.best_key = child_key
            if self._is_goal(child_key, step.landing_pose):
                return self._sequence(child_key, nodes)
            self._push_successors(queue, child_key, node)
        raise self._failure(
            "no crawl exists at this resolution (footholds on a "
            f"{self.settings.foothold_resolution:g} m grid of the steppable tops, "
            f"{self.settings.edge_margin:g} m "
            "from their edges): every reachable stance was tried",
            nodes,
        )

    def _lagging(self, key: tuple) -> float:
        """How far along the path the stance's most lagging foot has come [m]."""
        return float(min(self.progress[leg][key[leg]] for leg in range(4)))

    # -- the graph ---------------------------------------------------------------------------------

    def _check_connected(self) -> None:
        """Fails at once when some leg's candidates cannot carry its foot from the start to the goal."""
        goal_feet = self.workspace.nominal_feet_xy(self.goal)
        for leg in range(4):
            points = self.points[leg][:, :2]
            if len(self._goal_candidates(leg)) == 0:
                raise PlanningError(
                    "stances",
                    f"no crawl exists at this resolution: leg {LEG_NAMES[leg]} has no candidate foothold "
                    f"in its goal region (its reach ellipse at the goal pose, scaled by {GOAL_SLACK:g})",
                )
            start = len(points) - 1
            if np.isfinite(self.to_go[leg][start]):
                continue
            pairs = self._pairs[leg]
            graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(points),) * 2)
            _, labels = connected_components(graph, directed=False)
            reached = points[labels == labels[start]]
            furthest = reached[np.argmin(np.linalg.norm(reached - goal_feet[leg], axis=1))]
            raise PlanningError(
                "stances",
                f"no crawl exists at this resolution: the {LEG_NAMES[leg]} foot cannot get from its "
                f"start to the goal; from {furthest.round(3).tolist()} the next steppable candidate is "
                f"more than one step ({self.s.max_swing_step:.2f} m) away",
            )

    def _stance_pose_index(self, footholds_xy: np.ndarray) -> int:
        """The path pose whose standing feet fit the given four foot positions best."""
        return int(np.argmin(np.sum((self.tracks - footholds_xy[:, None, :]) ** 2, axis=(0, 2))))

    def _push_successors(self, queue: _Queue, key: tuple, node: _Node) -> None:
        """Queues the steps out of a stance that pass the cheap part of the transition test."""
        footholds = self.footholds(key)
        stance_index = self._stance_pose_index(footholds[:, :2])
        stance_arc = float(self.arc[stance_index])
        pose = self.poses[stance_index]
        yaw = float(pose[3])
        rotation = planar_rotation(yaw)
        # Maps a horizontal offset to the swing's reach ellipse's unit disc.
        to_unit = rotation / self.workspace.swing_reach_xy[None, :]
        standing = self.workspace.standing_feet_base_xy @ rotation.T  # (4, 2)
        last = key[4]
        height_min, height_max = self.workspace.height_min, self.workspace.height_max
        tilt_slack = float(np.abs(self.workspace.standing_feet_base_xy).sum(axis=1).max()) * np.sin(
            self.settings.max_torso_tilt
        )
        for leg in range(4):
            others = [j for j in range(4) if j != leg]
            rows = np.column_stack([[*others, leg], footholds[[*others, leg]]])
            # The torso may move during the swing, and the swinging leg may stretch to the swing's reach
            # at lift-off and touchdown: the lift-off needs a torso position over the three standing
            # feet within that reach of the old foothold, the new foothold one within it of such a
            # position (the heights are checked when the step is tested).
            standing_region = self.s.torso_region(yaw, rows[:3], (0, 1, 2), self.s.com_margin)
            if len(standing_region) < 3:
                continue
            ea, eb = self.s._ellipse_half_planes(self.workspace.swing_reach_xy, yaw)
            region = intersect(standing_region, ea, eb + ea @ (footholds[leg, :2] - standing[leg]))
            if len(region) < 3:
                continue
            # Heights: a tilt within max_torso_tilt can raise or lower a hip by up to ``slack``.
            z_low = rows[:, 3].max() + height_min + self.s.dims.height_margin - tilt_slack
            z_high = rows[:, 3].min() + height_max - self.s.dims.height_margin + tilt_slack
            if z_low > z_high:
                continue
            near = np.array(
                self.trees[leg].query_ball_point(footholds[leg, :2], self.s.max_swing_step), dtype=int
            )
            if len(near) == 0:
                continue
            points = self.points[leg][near]
            step_length = np.linalg.norm(points[:, :2] - footholds[leg, :2], axis=1)
            gaps = np.linalg.norm(points[:, None, :2] - footholds[None, others, :2], axis=2)
            separate = np.all(gaps >= self.s.dims.min_foot_separation, axis=1)
            # At touchdown the torso may stand at another height than at lift-off: the new foothold
            # needs a height range shared with the three standing feet only.
            standing_z = footholds[others, 2]
            land_low = (
                np.maximum(standing_z.max(), points[:, 2])
                + height_min
                + self.s.dims.height_margin
                - tilt_slack
            )
            land_high = (
                np.minimum(standing_z.min(), points[:, 2])
                + height_max
                - self.s.dims.height_margin
                + tilt_slack
            )
            heights_ok = land_low <= land_high
            keep = separate & heights_ok & (step_length >= _STEP_TOLERANCE)
            if not np.any(keep):
                continue
            # Reachable from some torso position of the region: the new foothold's ideal torso position
            # lies within one reach ellipse of the region (a unit disc after the map).
            ideal = (points[keep, :2] - standing[leg]) @ to_unit
            reach = _distance_to_polygon(ideal, standing_region @ to_unit) <= 1.0
            targets = near[keep][reach]
            targets = targets[np.isfinite(self.to_go[leg][targets])]  # no chain to the goal from there
            if len(targets) == 0:
                continue
            penalty = 0.0 if last < 0 or leg == _next_in_order(last) else ORDER_PENALTY
            if leg == last:
                penalty += REPEAT_PENALTY
            for group in self._lookahead_groups(leg, targets, stance_arc):
                self._push_edge(queue, key, node, leg, group, 0, penalty)

    def _push_edge(
        self,
        queue: _Queue,
        key: tuple,
        node: _Node,
        leg: int,
        group: np.ndarray,
        position: int,
        penalty: float,
        reach: str = "standing",
    ) -> None:
        """Queues the step of ``leg`` to candidate ``group[position]`` (its cost and cost-to-go).

        ``reach`` is the transition test's (:meth:`StanceSequencer.transition`): a step is first
        queued ``standing``; when no torso position passes that, it is queued again as ``swing``, with
        ``SWING_REACH_PENALTY`` added.
        """
        target = int(group[position])
        length = float(np.linalg.norm(self.points[leg][target, :2] - self.points[leg][key[leg], :2]))
        cost = node.cost + 1.0 + penalty + STEP_LENGTH_COST * (length / self.s.max_step) ** 2
        if reach == "swing":
            cost += SWING_REACH_PENALTY
        cost += float(self.off_track[leg][target])
        h = self.heuristic(key) - self.to_go[leg][key[leg]] + self.to_go[leg][target]
        queue.push(
            cost + self.settings.stance_weight * h,
            -cost,
            (key, leg, target, cost, group, position, penalty, reach),
        )

    def _lookahead_groups(self, leg: int, targets: np.ndarray, stance_arc: float) -> list[np.ndarray]:
        """The candidates a step may go to, in groups (see the module docstring).

        One group per top face and aim (a lookahead's standing position, or the goal's): that face's
        candidates among ``targets``, nearest the aim first, at most ``ALTERNATES``. The search tries a
        group's first candidate, and its next one only when a candidate fails the transition test.
        """
        points = self.points[leg][targets, :2]
        labels = self.labels[leg][targets]
        groups = []
        last = len(self.arc) - 1
        arcs = stance_arc + np.array(LOOKAHEADS) * self.settings.stride
        aims = list(self.tracks[leg, np.minimum(np.searchsorted(self.arc, arcs), last)])
        # and the leg's standing position at the goal, so that every foot can step into its goal region
        for aim in [*aims, self.tracks[leg, -1]]:
            distance = np.linalg.norm(points - aim, axis=1)
            order = np.lexsort((distance, labels))
            sorted_labels = labels[order]
            starts = np.flatnonzero(np.r_[True, sorted_labels[1:] != sorted_labels[:-1]])
            for begin, end in zip(starts, [*starts[1:], len(order)], strict=True):
                groups.append(targets[order[begin : min(end, begin + ALTERNATES)]])
        return groups

    # -- the transition test -----------------------------------------------------------------------

    def _test_step(
        self, parent_key: tuple, parent: _Node, leg: int, target: int, reach: str
    ) -> tuple[Step | None, str]:
        """The step of ``leg`` to candidate ``target`` from a stance, or ``None`` and why it fails.

        The transition test of :meth:`StanceSequencer.transition` at the path pose that fits the stance,
        with that ``reach``; each ducking tilt tried counts as one tested step of the budget.
        """
        before = self.footholds(parent_key)
        pose = self.poses[self._stance_pose_index(before[:, :2])]
        parent_tilt = np.zeros(2) if parent.step is None else parent.step.torso_tilt
        outcome = self.s.transition(
            pose,
            before,
            leg,
            self.points[leg][target],
            int(self.labels[leg][target]),
            parent.pose,
            parent_tilt,
            reach,
        )
        self.expansions += outcome.ducking_tilts
        return outcome.step, outcome.why

    def _is_goal(self, key: tuple, pose: np.ndarray) -> bool:
        footholds = self.footholds(key)
        if not self.workspace.reaches(self.goal, footholds, slack=GOAL_SLACK):
            return False
        hull = convex_hull_ccw(footholds[:, :2])
        if len(hull) < 3:
            return False
        a, b = half_planes(hull, self.s.com_margin)
        if np.any(a @ self.s.com_xy(self.goal) > b):
            return False
        return self.s._torso_clear(0.5 * (pose + self.goal))

    # -- results -----------------------------------------------------------------------------------

    def _sequence(self, key: tuple, nodes: dict[tuple, _Node]) -> StanceSequence:
        steps = []
        while nodes[key].step is not None:
            steps.append(nodes[key].step)
            key = nodes[key].parent
        self.s.expansions += self.expansions
        return StanceSequence(
            self.start, self.footholds(self.root), tuple(reversed(steps)), self.goal.copy(), self.expansions
        )

    def _failure(self, why: str, nodes: dict[tuple, _Node], cut: bool = False) -> PlanningError:
        self.s.expansions += self.expansions
        best = nodes[self.best_key]
        progress = self.arc[self._stance_pose_index(self.footholds(self.best_key)[:, :2])]
        steps = 0
        key = self.best_key
        while nodes[key].parent is not None:
            steps += 1
            key = nodes[key].parent
        return PlanningError(
            "stances",
            f"{why}; the furthest stance reached stands the torso at {best.pose.round(3).tolist()} "
            f"({progress:.2f} m of {self.arc[-1]:.2f} m along the path, {steps} steps, "
            f"{self.expansions} steps tested)",
            cut_short=cut,
        )


def _distance_to_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Euclidean distance of points (P, 2) to a convex polygon (K, 2) of either orientation, 0 inside."""
    a = polygon
    edge = np.roll(polygon, -1, axis=0) - a  # (K, 2)
    rel = points[:, None, :] - a[None]  # (P, K, 2)
    cross = edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0]
    inside = np.all(cross >= 0.0, axis=1) | np.all(cross <= 0.0, axis=1)
    t = np.clip(
        np.einsum("pkj,kj->pk", rel, edge) / np.maximum(np.einsum("kj,kj->k", edge, edge), 1e-18), 0, 1
    )
    nearest = a[None] + t[..., None] * edge[None]
    distance = np.min(np.linalg.norm(points[:, None, :] - nearest, axis=2), axis=1)
    return np.where(inside, 0.0, distance)


class _Queue:
    """The open list: least ``f`` first, then the deeper entry (least ``tie``), then the older one."""

    def __init__(self) -> None:
        self._heap: list = []
        self._count = itertools.count()

    def __bool__(self) -> bool:
        return bool(self._heap)

    def push(self, f: float, tie: float, item: tuple) -> None:
        """Adds an entry."""
        heapq.heappush(self._heap, (f, tie, next(self._count), item))

    def pop(self) -> tuple:
        """Removes and returns the first entry's item."""
        return heapq.heappop(self._heap)[3]
