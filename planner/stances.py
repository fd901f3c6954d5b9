"""Stance sequencing: from a torso-pose path to a crawl, one leg stepping at a time.

Each step has two phases: a *shift*, all four feet down, in which the torso moves along the path and
over the triangle of the three feet that stay; and a *swing* of the one leg to its new foothold. The
legs step in the order left-hind, left-front, right-hind, right-front; a leg whose best foothold is the
one it stands on does not step.

The sequence is found by a depth-first search, best option first, with backtracking:

* the torso advances along the path by up to a quarter of the stride;
* candidate footholds of the stepping leg are the steppable points (away from edges) nearest to where
  the leg would stand a quarter, a half and three quarters of a stride further along the path;
* for each candidate, the torso's horizontal position during the swing is the point nearest the path
  in the region where the centre of mass lies over the triangle of the three other feet (with a
  margin) and every leg reaches its foothold (old and new; ``planner.workspace``): an intersection of
  convex polygons. A candidate without such a position, or whose torso would come too close to the
  terrain, is dropped.

Options are tried furthest along the path first; a dead end (no leg can go on) backtracks. The search
ends when the torso is at the goal and no leg needs to step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from library.robot import LEG_NAMES, RobotModel
from planner.errors import PlanningError
from planner.polygons import clip, closest_point, convex_hull_ccw, ellipse_polygon, half_planes, intersect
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

    def torso_position(
        self, pose: np.ndarray, footholds: np.ndarray, support: tuple[int, ...], com_margin: float
    ) -> np.ndarray | None:
        """The torso pose nearest ``pose`` that reaches ``footholds`` with the COM over ``support``.

        Only the horizontal position changes; height and yaw stay.

        Args:
            pose: The preferred torso pose ``(x, y, z, yaw)``.
            footholds: Footholds to reach, rows ``(leg, x, y, z)`` [m], shape (M, 4).
            support: Indices into ``footholds`` of the feet supporting the centre of mass.
            com_margin: The COM's distance from the support polygon's edges [m].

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
        a, b = half_planes(hull - com_offset, com_margin)
        region = intersect(_square(pose[:2], 1.0), a, b)
        for leg, x, y, _ in footholds:
            center = np.array([x, y]) - rotation @ self.workspace.standing_feet_base_xy[int(leg)]
            ellipse = ellipse_polygon(center, self.workspace.reach_xy, yaw)
            ea, eb = half_planes(ellipse)
            region = intersect(region, ea, eb)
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
        stack = [_Node(0, start_footholds, 0, (), 0)]
        best = stack[0]
        last = len(poses) - 1
        while stack:
            node = stack.pop()
            if node.index > best.index or (node.index == best.index and len(node.steps) > len(best.steps)):
                best = node
            if node.idle >= 4:
                if node.index == last:
                    return StanceSequence(start, start_footholds, node.steps, poses[-1])
                continue
            if time.perf_counter() > deadline:
                break
            if len(node.steps) > _step_budget(arc[node.index], self.settings.stride):
                continue  # wandering: far more steps than the distance covered needs
            self.expansions += 1
            stack.extend(reversed(self._options(poses, arc, node)))
        raise PlanningError(
            "stances",
            f"no crawl found: the search got to torso pose {poses[best.index].round(3).tolist()} "
            f"({arc[best.index]:.2f} m of {arc[-1]:.2f} m along the path, {len(best.steps)} steps, "
            f"{self.expansions} expansions); no leg could step to a reachable foothold from there",
        )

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
        options: list[_Node] = []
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
                    shifted = self.torso_position(pose, rows, others, self.com_margin)
                    if shifted is None:
                        continue
                    step = Step(leg, shifted, footholds.copy(), foothold, region)
                    options.append(_Node(index, step.footholds_after, next_position, (*node.steps, step), 0))
                    if len(options) >= _MAX_OPTIONS:
                        break
                if len(options) >= _MAX_OPTIONS:
                    break
        # Not stepping: the torso may still advance as far as all four feet allow.
        for index in indices:
            if self.workspace.reaches(poses[index], footholds, slack=0.97) or index == node.index:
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


def _square(center: np.ndarray, half: float) -> np.ndarray:
    """An axis-aligned square, counter-clockwise, shape (4, 2)."""
    return center + half * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


__all__ = ["CRAWL_ORDER", "StanceSequence", "StanceSequencer", "Step", "clip"]
