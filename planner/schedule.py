"""The knot schedule: the times, contacts and targets at which the refinement NLP places the robot.

From a stance sequence, every step contributes five knots: the end of its shift (lift-off, four feet
down), three knots of the swing (the foot raised over its lift-off point, at the apex between, and over
its touchdown point) and the touchdown. The first knot is the start, the last the goal after a final
shift. Times follow the phase durations of the settings (``shift_duration``, ``swing_duration``,
``final_duration``); the swing knots sit at a quarter, half and three quarters of the swing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.polygons import convex_hull_ccw, half_planes
from planner.settings import PlannerSettings
from planner.stances import StanceSequence
from robots.dimensions import RobotDimensions
from scenarios.terrain import Terrain

SWING_FRACTIONS: tuple[float, ...] = (0.25, 0.5, 0.75)


@dataclass(frozen=True)
class KnotSchedule:
    """Knots of the refinement NLP.

    Attributes:
        times: Knot times [s], shape (N,), strictly increasing, starting at 0.
        contact: Whether each foot bears weight at each knot, shape (N, 4).
        foot_targets: Foot-frame positions [m], world frame, shape (N, 4, 3): the foothold of a
            stance foot; the initial guess of a swing foot.
        swing_min_height: The lowest height a swing foot may take at a knot [m], shape (N, 4)
            (``-inf`` for stance feet).
        swing_box_half: Half-width of the horizontal box about ``foot_targets`` a swing foot stays in
            [m], shape (N, 4) (0 for stance feet).
        base_guess: Initial guess of the torso ``(x, y, z, roll, pitch, yaw)`` [m, rad], shape (N, 6).
        support_a: Per knot, the support polygon shrunk by the COM margin as half-planes (at lift-off
            and touchdown knots, the triangle of the three feet that stay)
            ``support_a[k] @ com_xy <= support_b[k]``; rows of unused half-planes are zero.
        support_b: Shape (N, 4).
        phase: Per knot, ``start``, ``lift``, ``swing``, ``touchdown`` or ``goal``; a pose motion's knots
            between its start and goal (``planner.pose_task``, every foot in contact) are ``pose``.
        step_of_knot: Per knot, the index of its step (-1 for start and goal), shape (N,).
    """

    times: np.ndarray
    contact: np.ndarray
    foot_targets: np.ndarray
    swing_min_height: np.ndarray
    swing_box_half: np.ndarray
    base_guess: np.ndarray
    support_a: np.ndarray
    support_b: np.ndarray
    phase: tuple[str, ...]
    step_of_knot: np.ndarray

    def __post_init__(self) -> None:
        n = self.times.shape[0]
        shapes = {
            "contact": (self.contact, (n, 4)),
            "foot_targets": (self.foot_targets, (n, 4, 3)),
            "swing_min_height": (self.swing_min_height, (n, 4)),
            "swing_box_half": (self.swing_box_half, (n, 4)),
            "base_guess": (self.base_guess, (n, 6)),
            "support_a": (self.support_a, (n, 4, 2)),
            "support_b": (self.support_b, (n, 4)),
            "step_of_knot": (self.step_of_knot, (n,)),
        }
        for name, (value, shape) in shapes.items():
            if value.shape != shape:
                raise ValueError(f"KnotSchedule.{name}: expected shape {shape}, got {value.shape}")
        if len(self.phase) != n or n < 2 or self.times[0] != 0.0 or np.any(np.diff(self.times) <= 0):
            raise ValueError("KnotSchedule expects N >= 2 phases and strictly increasing times from 0")

    @property
    def n_knots(self) -> int:
        """The number of knots."""
        return int(self.times.shape[0])


def _pose6(pose4: np.ndarray, tilt: np.ndarray | None = None) -> np.ndarray:
    roll, pitch = (0.0, 0.0) if tilt is None else (float(tilt[0]), float(tilt[1]))
    return np.array([pose4[0], pose4[1], pose4[2], roll, pitch, pose4[3]])


def _support(footholds: np.ndarray, contact: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    hull = convex_hull_ccw(footholds[contact, :2])
    a, b = half_planes(hull, margin)
    out_a, out_b = np.zeros((4, 2)), np.zeros(4)
    out_a[: len(a)], out_b[: len(b)] = a, b
    return out_a, out_b


def swing_apex_height(
    terrain: Terrain, lift: np.ndarray, land: np.ndarray, dimensions: RobotDimensions
) -> float:
    """The highest terrain a swing foot passes over between two footholds [m].

    :meth:`Terrain.swing_apex_height` with the robot's ``swing_band`` and ``swing_ceiling``: boxes a foot
    could hit from above, not overhead obstacles such as a bar the torso ducks under.
    """
    return terrain.swing_apex_height(lift, land, dimensions.swing_band, dimensions.swing_ceiling)


def build_schedule(
    sequence: StanceSequence, terrain: Terrain, settings: PlannerSettings, dimensions: RobotDimensions
) -> KnotSchedule:
    """Lays out the knots of a stance sequence in time.

    Args:
        sequence: The crawl.
        terrain: The terrain (for the swing feet's clearance heights).
        settings: Phase durations, swing clearance and COM margin.
        dimensions: The robot's dimensions (the swing foot's boxes, the terrain counted along a swing).

    Returns:
        The knot schedule.
    """
    times, contact, targets, min_h, box, base, sa, sb, phase, steps = [], [], [], [], [], [], [], [], [], []

    def add(t, c, f, base_pose, label, step, heights=None, boxes=None, support=None):
        a, b = _support(f, c if support is None else support, settings.com_margin)
        times.append(t)
        contact.append(c)
        targets.append(f)
        min_h.append(np.full(4, -np.inf) if heights is None else heights)
        box.append(np.zeros(4) if boxes is None else boxes)
        base.append(base_pose)
        sa.append(a)
        sb.append(b)
        phase.append(label)
        steps.append(step)

    all_down = np.ones(4, dtype=bool)
    footholds = sequence.start_footholds
    add(0.0, all_down, footholds, _pose6(sequence.start_pose), "start", -1)
    t = 0.0
    for k, step in enumerate(sequence.steps):
        pose = _pose6(step.torso_pose, step.torso_tilt)
        landing = pose.copy()
        landing[:3] = step.landing_pose[:3]
        t += settings.shift_duration
        lift, land = step.footholds_before[step.leg], step.foothold
        others = all_down.copy()
        others[step.leg] = False
        # At lift-off and touchdown the centre of mass must already (still) be over the three other
        # feet: the samples just after lift-off and just before touchdown stand on them alone.
        add(t, all_down, step.footholds_before, pose, "lift", k, support=others)
        apex = swing_apex_height(terrain, lift, land, dimensions) + settings.swing_clearance
        in_air = others
        for fraction, half in zip(SWING_FRACTIONS, dimensions.swing_box, strict=True):
            f = step.footholds_before.copy()
            xy = lift[:2] + (land[:2] - lift[:2]) * (
                0.0 if fraction < 0.5 else 1.0 if fraction > 0.5 else 0.5
            )
            f[step.leg] = [xy[0], xy[1], apex]
            heights = np.full(4, -np.inf)
            heights[step.leg] = apex - (0.0 if fraction == 0.5 else 0.02)
            boxes = np.zeros(4)
            boxes[step.leg] = half
            swing_pose = pose.copy()  # the torso moves from its lift-off position to its touchdown one
            swing_pose[:3] = pose[:3] + fraction * (landing[:3] - pose[:3])
            add(t + fraction * settings.swing_duration, in_air, f, swing_pose, "swing", k, heights, boxes)
        t += settings.swing_duration
        add(t, all_down, step.footholds_after, landing, "touchdown", k, support=others)
        footholds = step.footholds_after
    t += settings.final_duration
    add(t, all_down, footholds, _pose6(sequence.goal_pose), "goal", -1)
    return KnotSchedule(
        times=np.array(times),
        contact=np.array(contact, dtype=bool),
        foot_targets=np.array(targets),
        swing_min_height=np.array(min_h),
        swing_box_half=np.array(box),
        base_guess=np.array(base),
        support_a=np.array(sa),
        support_b=np.array(sb),
        phase=tuple(phase),
        step_of_knot=np.array(steps, dtype=int),
    )
