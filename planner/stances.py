"""Stance sequencing: from a torso-pose path to a crawl, one leg stepping at a time.

Each step has two phases: a *shift*, all four feet down, in which the torso moves along the path and
over the triangle of the three feet that stay; and a *swing* of the one leg to its new foothold. The
legs step in the order left-hind, left-front, right-hind, right-front; a leg whose best foothold is the
one it stands on does not step.

The sequence is found by a beam search over leg turns (a narrow beam first, then wider ones), ranking nodes
by the progress of their most lagging foot (how far along the path the torso would stand for that
foot's foothold to be its standing position) and then of the torso:

* the torso advances along the path by up to a quarter of the stride;
* candidate footholds of the stepping leg are the steppable points (away from edges) nearest to where
  the leg would stand a quarter, a half and three quarters of a stride further along the path;
* for each candidate, the torso's horizontal position during the swing is the point nearest the path
  in the region where the centre of mass lies over the triangle of the three other feet (with a
  margin) and every leg reaches its foothold (old and new; ``planner.workspace``): an intersection of
  convex polygons. A candidate without such a position, or whose torso would come too close to the
  terrain, is dropped.

A node whose leg cannot step lets the torso advance alone as far as every foot stays comfortably
within reach. The search ends when the torso is at the goal and no leg needs to step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from library.robot import LEG_NAMES, RobotModel
from planner.errors import PlanningError
from planner.polygons import closest_point, convex_hull_ccw, ellipse_polygon, half_planes, intersect
from planner.sampler import PosePath, PoseValidity, _rotation_z
from planner.settings import PlannerSettings
from planner.workspace import FOOT_FRAME_HEIGHT, yaw_rotation

CRAWL_ORDER: tuple[int, ...] = (2, 0, 3, 1)  # LH, LF, RH, RF in FOOT_NAMES order
_STEP_TOLERANCE = 0.02  # [m]: a new foothold this close to the old one is no step
_MAX_OPTIONS = 6
_LOOKAHEADS = (0.5, 0.75, 0.25)  # in strides
_NEAREST_REGIONS = 3
_COM_EXTRA_MARGIN = 0.005  # [m] added to the NLP's margin for the guess
_INTERIOR_MARGIN = 0.03  # [m] kept from the edges of the torso's feasible region where possible
_BEAM_WIDTHS = (8, 20)  # tried in turn: the narrower first, the wider when it fails
_MAX_EXPANSIONS = 6000  # over all beams: the search's budget, independent of the machine's speed
_DISTINCT = 0.03  # [m]: footholds closer than this make the same stance in the beam
_ELLIPSE_CORNERS = 12  # corners of the polygon inscribed in a reach ellipse
_COMFORT = 0.8  # scale of the standing legs' reach preferred for the torso during a swing


@dataclass(frozen=True)
class Step:
    """One step of the crawl: the shift before it and the swing of one leg.

    Attributes:
        leg: The stepping leg (index in ``FOOT_NAMES`` order).
        torso_pose: The torso pose ``(x, y, z, yaw)`` during the swing (the end of the shift) [m, rad].
        footholds_before: The four footholds before the step, world frame [m], shape (4, 3).
        foothold: The stepping leg's new foothold, world frame [m], shape (3,).
        region: Index of the foothold's steppable region (-1 for the ground).
    """

    leg: int
    torso_pose: np.ndarray
    footholds_before: np.ndarray
    foothold: np.ndarray
    region: int

    def __post_init__(self) -> None:
        if (
            self.torso_pose.shape != (4,)
            or self.footholds_before.shape != (4, 3)
            or self.foothold.shape != (3,)
        ):
            raise ValueError("Step expects a pose (4,), footholds (4, 3) and a foothold (3,)")
        if self.leg not in range(4):
            raise ValueError(f"Step expects a leg index in 0..3, got {self.leg}")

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
    """

    start_pose: np.ndarray
    start_footholds: np.ndarray
    steps: tuple[Step, ...]
    goal_pose: np.ndarray

    @property
    def final_footholds(self) -> np.ndarray:
        """The footholds after the last step, world frame [m], shape (4, 3)."""
        return self.steps[-1].footholds_after if self.steps else self.start_footholds


@dataclass(frozen=True)
class _Node:
    index: int
    footholds: np.ndarray
    order_position: int
    steps: tuple[Step, ...]
    idle: int


class StanceSequencer:
    """Turns a pose path into a crawl for one robot, terrain and settings."""

    def __init__(self, robot: RobotModel, validity: PoseValidity, settings: PlannerSettings) -> None:
        self.robot = robot
        self.validity = validity
        self.workspace = validity.workspace
        self.regions = validity.regions
        self.settings = settings
        q = robot.configuration(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), robot.standing_joint_positions)
        self.com_offset_base_xy = robot.center_of_mass(q)[:2]
        self.com_margin = settings.com_margin + _COM_EXTRA_MARGIN
        self.expansions = 0
        self._ellipses: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}

    def foothold_candidates(
        self, pose: np.ndarray, leg: int, target_xy: np.ndarray
    ) -> list[tuple[np.ndarray, int]]:
        """Steppable footholds nearest a target, nearest first, roughly reachable from ``pose``."""
        points, heights, _ = self.regions.closest_points(target_xy, pose[3], self.workspace.reach_xy)
        order = np.argsort(np.linalg.norm(points - target_xy, axis=1), kind="stable")[:_NEAREST_REGIONS]
        out = []
        for index in order:
            foothold = np.array([points[index, 0], points[index, 1], heights[index] + FOOT_FRAME_HEIGHT])
            trial = np.repeat(foothold[None], 4, axis=0)
            if self.workspace.reaches(pose, trial, legs=(leg,), slack=1.35):
                out.append((foothold, int(index) if index < len(self.regions.heights) else -1))
        return out

    def com_xy(self, pose: np.ndarray) -> np.ndarray:
        """The expected horizontal centre of mass at a torso pose, standing posture [m], shape (2,)."""
        return pose[:2] + yaw_rotation(pose[3]) @ self.com_offset_base_xy

    def _ellipse_half_planes(self, scale: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """Half-planes of the reach ellipse (scaled, turned by ``yaw``) about the origin, cached."""
        key = (scale, yaw)
        if key not in self._ellipses:
            if len(self._ellipses) > 4096:
                self._ellipses.clear()
            polygon = ellipse_polygon(
                np.zeros(2), scale * self.workspace.reach_xy, yaw, corners=_ELLIPSE_CORNERS
            )
            self._ellipses[key] = half_planes(polygon)
        return self._ellipses[key]

    def torso_position(
        self,
        pose: np.ndarray,
        footholds: np.ndarray,
        support: tuple[int, ...],
        com_margin: float,
        reach_scale: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """The torso pose nearest ``pose`` that reaches ``footholds`` with the COM over ``support``.

        Only the horizontal position changes; height and yaw stay.

        Args:
            pose: The preferred torso pose ``(x, y, z, yaw)``.
            footholds: Footholds to reach, rows ``(leg, x, y, z)`` [m], shape (M, 4).
            support: Indices into ``footholds`` of the feet supporting the centre of mass.
            com_margin: The COM's distance from the support polygon's edges [m].
            reach_scale: Per row of ``footholds``, a scale (at most 1) of the reach ellipse.

        Returns:
            The pose, or ``None`` when no horizontal position satisfies everything.
        """
        yaw = pose[3]
        heights = pose[2] - footholds[:, 3]
        if np.any(heights < self.workspace.height_min) or np.any(heights > self.workspace.height_max):
            return None
        rotation = yaw_rotation(yaw)
        com_offset = rotation @ self.com_offset_base_xy
        hull = convex_hull_ccw(footholds[list(support), 1:3])
        if len(hull) < 3:
            return None
        scales = np.ones(len(footholds)) if reach_scale is None else reach_scale
        centers = (
            footholds[:, 1:3] - self.workspace.standing_feet_base_xy[footholds[:, 0].astype(int)] @ rotation.T
        )
        semi_axes = scales[:, None] * self.workspace.reach_xy
        c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
        half = np.column_stack(
            [
                np.hypot(semi_axes[:, 0] * c, semi_axes[:, 1] * s),
                np.hypot(semi_axes[:, 0] * s, semi_axes[:, 1] * c),
            ]
        )
        low, high = np.max(centers - half, axis=0), np.min(centers + half, axis=0)
        if np.any(low >= high):
            return None  # the legs' reach boxes do not even overlap
        region = np.array([[low[0], low[1]], [high[0], low[1]], [high[0], high[1]], [low[0], high[1]]])
        a, b = half_planes(hull - com_offset, com_margin)
        region = intersect(region, a, b)
        if len(region) < 3:
            return None
        for center, scale in zip(centers, scales, strict=True):
            ea, eb = self._ellipse_half_planes(float(scale), float(yaw))
            region = intersect(region, ea, eb + ea @ center)
            if len(region) < 3:
                return None
        # Keep away from the region's edges where it is wide enough: a torso at the limit of one leg's
        # reach or of the support triangle leaves the next steps no room.
        ra, rb = half_planes(region, _INTERIOR_MARGIN)
        interior = intersect(region, ra, rb)
        shifted = pose.copy()
        shifted[:2] = closest_point(interior if len(interior) >= 3 else region, pose[:2])
        clearance = self.validity.distance.min_distance(
            shifted[:3], _rotation_z(yaw), stop_below=self.settings.torso_clearance
        )
        return shifted if clearance >= self.settings.torso_clearance else None

    def sequence(self, path: PosePath) -> StanceSequence:
        """Builds the crawl along a pose path.

        Args:
            path: The torso-pose path.

        Returns:
            The stance sequence.

        Raises:
            PlanningError: Stage ``stances``, naming how far the search got.
        """
        poses, arc = path.poses, path.arc_length()
        start = poses[0]
        nominal = self.workspace.nominal_feet_xy(start)
        start_footholds = np.zeros((4, 3))
        for leg in range(4):
            found = self.foothold_candidates(start, leg, nominal[leg])
            if not found:
                raise PlanningError("stances", f"leg {LEG_NAMES[leg]} reaches no foothold at the start pose")
            start_footholds[leg] = found[0][0]
        deadline = time.perf_counter() + self.settings.time_limit
        root = _Node(0, start_footholds, 0, (), 0)
        ideal = self._ideal_torso_arcs(poses, arc)
        best = root
        for width in _BEAM_WIDTHS:
            found, reached = self._beam_search(poses, arc, root, width, ideal, deadline)
            if found is not None:
                return StanceSequence(start, start_footholds, found.steps, poses[-1])
            if reached.index > best.index:
                best = reached
            if time.perf_counter() > deadline:
                break
        raise PlanningError(
            "stances",
            f"no crawl found: the search got to torso pose {poses[best.index].round(3).tolist()} "
            f"({arc[best.index]:.2f} m of {arc[-1]:.2f} m along the path, {len(best.steps)} steps, "
            f"{self.expansions} expansions); no leg could step to a reachable foothold from there",
        )

    def _ideal_torso_arcs(self, poses: np.ndarray, arc: np.ndarray):
        """A function giving, per leg, how far along the path a foothold is that leg's standing position."""
        nominal = np.stack([self.workspace.nominal_feet_xy(pose) for pose in poses])  # (N, 4, 2)

        def ideal(footholds: np.ndarray) -> np.ndarray:
            distances = np.linalg.norm(nominal - footholds[None, :, :2], axis=2)  # (N, 4)
            return arc[np.argmin(distances, axis=0)]

        return ideal

    def _score(self, node: _Node, arc: np.ndarray, ideal) -> float:
        """How promising a node is: the progress of its most lagging foot, then of the torso."""
        return float(np.min(ideal(node.footholds)) + 0.25 * arc[node.index] - 0.01 * len(node.steps))

    def _beam_search(self, poses, arc, root: _Node, width: int, ideal, deadline: float):
        """A beam search of the crawl, one leg turn per level.

        Returns:
            ``(goal node or None, furthest node reached)``.
        """
        last = len(poses) - 1
        beam = [root]
        furthest = root
        while beam and time.perf_counter() <= deadline and self.expansions < _MAX_EXPANSIONS:
            done = [node for node in beam if node.idle >= 4 and node.index == last]
            if done:
                return min(done, key=lambda node: len(node.steps)), furthest
            children: dict[tuple, tuple[float, int, _Node]] = {}
            for node in beam:
                if node.idle >= 4 or len(node.steps) > _step_budget(arc[node.index], self.settings.stride):
                    continue
                self.expansions += 1
                for child in self._options(poses, arc, node):
                    # Nodes on the same footholds differ only by a few centimetres of torso: keep the
                    # most promising one, so that the beam holds different stances.
                    key = (child.order_position, child.idle, *np.round(child.footholds / _DISTINCT).ravel())
                    score = self._score(child, arc, ideal)
                    if key not in children or score > children[key][0]:
                        children[key] = (score, len(children), child)
            ranked = [
                entry[2] for entry in sorted(children.values(), key=lambda entry: (-entry[0], entry[1]))
            ]
            beam = ranked[:width]
            for node in beam:
                if node.index > furthest.index:
                    furthest = node
        return None, furthest

    def _options(self, poses: np.ndarray, arc: np.ndarray, node: _Node) -> list[_Node]:
        """The successors of a search node, best first."""
        last = len(poses) - 1
        leg = CRAWL_ORDER[node.order_position]
        next_position = (node.order_position + 1) % 4
        footholds = node.footholds
        stride = self.settings.stride
        limit = int(np.searchsorted(arc, arc[node.index] + stride / 4.0, side="right") - 1)
        limit = min(limit, last)
        indices = sorted({round(i) for i in np.linspace(node.index, limit, 4)}, reverse=True)
        labelled = np.column_stack([np.arange(4), footholds])
        others = tuple(i for i in range(4) if i != leg)
        options: list = []
        seen: set[tuple] = set()
        needs_step = False
        for index in indices:
            pose = poses[index]
            for lookahead in _LOOKAHEADS:
                ahead = int(np.searchsorted(arc, arc[index] + lookahead * stride, side="right") - 1)
                target = self.workspace.nominal_feet_xy(poses[min(ahead, last)])[leg]
                for foothold, region in self.foothold_candidates(pose, leg, target):
                    if np.linalg.norm(foothold - footholds[leg]) < _STEP_TOLERANCE:
                        continue
                    # A step must bring the foot closer to where it should stand: no steps back and forth.
                    old_gap = np.linalg.norm(footholds[leg, :2] - target)
                    if np.linalg.norm(foothold[:2] - target) > old_gap - _STEP_TOLERANCE:
                        continue
                    if lookahead == _LOOKAHEADS[0]:
                        needs_step = True
                    key = (index, *np.round(foothold, 2))
                    if key in seen:
                        continue
                    seen.add(key)
                    rows = np.vstack([labelled, [leg, *foothold]])
                    # Prefer a torso that leaves the standing legs room (they step next), else any.
                    comfort = np.where(np.arange(5) == leg, 1.0, _COMFORT)
                    comfort[4] = 1.0
                    shifted = self.torso_position(pose, rows, others, self.com_margin, comfort)
                    comfortable = shifted is not None
                    if shifted is None:
                        shifted = self.torso_position(pose, rows, others, self.com_margin)
                    if shifted is None:
                        continue
                    step = Step(leg, shifted, footholds.copy(), foothold, region)
                    node_after = _Node(index, step.footholds_after, next_position, (*node.steps, step), 0)
                    options.append((not comfortable, len(options), node_after))
                    if len(options) >= _MAX_OPTIONS:
                        break
                if len(options) >= _MAX_OPTIONS:
                    break
        options = [entry[2] for entry in sorted(options, key=lambda entry: entry[:2])]
        # Not stepping: the torso may still advance as far as all four feet allow.
        for index in indices:
            if self.workspace.reaches(poses[index], footholds, slack=_COMFORT) or index == node.index:
                idle = node.idle + 1 if index == node.index else 0
                skip = _Node(index, footholds, next_position, node.steps, idle)
                if needs_step and options:
                    options.append(skip)
                else:
                    options.insert(0, skip)
                break
        return options


def _step_budget(distance: float, stride: float) -> float:
    """The most steps a crawl may take to cover ``distance`` [m]: twice a regular crawl's, plus slack."""
    return 2.0 * 4.0 * distance / stride + 16.0
