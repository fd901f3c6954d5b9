"""The motion as the MPC needs it when it arrives as coarse keyframes: swings re-timed and re-shaped.

A motion sampled every 0.25 or 0.5 s (a low-rate link, a keyframe planner) loses what happens between its
samples: a 0.56 s swing is one or two keyframes, the foot's path between them a straight line through the
edge it was planned to clear, and the contact schedule (the sample at or before a time) off by up to an
interval. The set-point tracker takes it as it is (interpolating linearly, as a naive tracker does). The MPC
reconstructs what it needs (:func:`densify`), as the planner built the motion:

* **Swings** (:func:`infer_swings`): per foot, between two stance keyframes on different footholds a
  swing happened. Its window is centred on the swing keyframes between them, as long as they span plus one
  interval (within the two stance keyframes); with none between them, it is the whole interval. Windows of
  different feet that overlap are split at the overlap's middle (a crawl swings one leg at a time).
* **The swing path**: a PCHIP curve through the lift-off foothold, the foot raised over it to the apex
  height, the apex between the footholds, the foot over the landing foothold at the apex height and the
  landing foothold (at 0, 0.2, 0.5, 0.8 and 1 of the window): the planner's swing shape, with its apex
  height (:meth:`scenarios.terrain.Terrain.swing_apex_height` plus the robot's ``swing_clearance``, its
  ``swing_band`` and ``swing_ceiling``: :class:`robots.dimensions.RobotDimensions`).
* **The torso** is interpolated between the keyframes (linear, the orientation along the geodesic), and
  **the joints** solve the leg inverse kinematics (``robots.inverse_kinematics.LegIK``) for the feet on
  their footholds or their swing paths, every ``DENSE_DT_S``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from controller.control.reference import MotionReference
from robots.dimensions import RobotDimensions, robot_dimensions
from robots.inverse_kinematics import LegIK
from robots.model import RobotModel
from scenarios.terrain import Terrain

DENSE_DT_S = 0.02
"""The interval of the reconstructed motion [s]."""
DENSIFY_ABOVE_S = 0.05
"""Keyframes coarser than this [s] are reconstructed (the motion format's own interval is 0.05 s at most)."""
FOOTHOLD_MOVE_M = 0.02
"""A foot whose stance keyframes are this far apart [m] stepped in between."""
_SHAPE = np.array([0.0, 0.2, 0.5, 0.8, 1.0])


@dataclass(frozen=True)
class SwingPhase:
    """One reconstructed swing.

    Attributes:
        foot: The foot (``robot.foot_names`` order).
        start_s: Lift-off [s].
        end_s: Touchdown [s].
        lift: The lift-off foothold, world (3,) [m].
        land: The landing foothold (3,) [m].
    """

    foot: int
    start_s: float
    end_s: float
    lift: np.ndarray
    land: np.ndarray

    def __post_init__(self) -> None:
        if not self.end_s > self.start_s:
            raise ValueError(f"SwingPhase: expected end_s > start_s, got {self.start_s} and {self.end_s}")
        if np.shape(self.lift) != (3,) or np.shape(self.land) != (3,):
            raise ValueError("SwingPhase: lift and land must be (3,)")


def infer_swings(times: np.ndarray, contact: np.ndarray, feet: np.ndarray) -> list[SwingPhase]:
    """The swings between coarse keyframes (see the module docstring).

    Args:
        times: Keyframe times (K,) [s], increasing.
        contact: Per keyframe and foot, stance (K, 4).
        feet: Foot positions (K, 4, 3) [m].

    Returns:
        The swings, by start time.
    """
    times = np.asarray(times, dtype=float)
    swings: list[SwingPhase] = []
    for foot in range(4):
        stance = np.flatnonzero(contact[:, foot])
        for a, b in itertools.pairwise(stance):
            lift, land = feet[a, foot], feet[b, foot]
            if b == a + 1:
                if np.linalg.norm(land - lift) < FOOTHOLD_MOVE_M:
                    continue  # the same foothold: no step
                start, end = times[a], times[b]
            else:
                interval = (times[b] - times[a]) / (b - a)
                start = max(times[a], times[a + 1] - interval / 2)
                end = min(times[b], times[b - 1] + interval / 2)
            swings.append(SwingPhase(foot, float(start), float(end), lift.copy(), land.copy()))
    swings.sort(key=lambda s: s.start_s)
    return _without_overlaps(swings)


def _without_overlaps(swings: list[SwingPhase]) -> list[SwingPhase]:
    """Splits the overlap of two feet's swings at its middle."""
    out = list(swings)
    for i in range(len(out)):
        for j in range(i + 1, len(out)):
            a, b = out[i], out[j]
            if b.start_s >= a.end_s:
                break
            if a.foot == b.foot:
                continue
            middle = 0.5 * (b.start_s + min(a.end_s, b.end_s))
            if middle - a.start_s > 1e-3 and b.end_s - middle > 1e-3:
                out[i] = SwingPhase(a.foot, a.start_s, middle, a.lift, a.land)
                out[j] = SwingPhase(b.foot, middle, b.end_s, b.lift, b.land)
    return out


def swing_path(
    swing: SwingPhase, terrain: Terrain, times: np.ndarray, dimensions: RobotDimensions
) -> np.ndarray:
    """The foot's positions (len(times), 3) [m] on the swing's path (the module docstring's shape)."""
    apex = terrain.swing_apex_height(swing.lift, swing.land, dimensions.swing_band, dimensions.swing_ceiling)
    apex += dimensions.swing_clearance
    lift, land = swing.lift, swing.land
    mid = 0.5 * (lift + land)
    points = np.array(
        [
            lift,
            [lift[0], lift[1], max(apex, lift[2])],
            [mid[0], mid[1], max(apex, mid[2])],
            [land[0], land[1], max(apex, land[2])],
            land,
        ]
    )
    s = np.clip((np.asarray(times) - swing.start_s) / (swing.end_s - swing.start_s), 0.0, 1.0)
    return PchipInterpolator(_SHAPE, points, axis=0)(s)


def densify(
    reference: MotionReference, robot: RobotModel, terrain: Terrain, dt_s: float = DENSE_DT_S
) -> MotionReference:
    """A reference rebuilt from a coarse one every ``dt_s`` [s] (see the module docstring).

    Args:
        reference: The coarse reference (e.g. :meth:`MotionReference.resampled`).
        robot: The robot model.
        terrain: The planned terrain (the swing apex heights).
        dt_s: The rebuilt reference's interval [s], > 0.

    Returns:
        A reference of the same motion and duration; its ``sample_interval_s`` is ``dt_s``.
    """
    if not (np.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"densify: expected an interval > 0 s, got {dt_s!r}")
    duration = reference.duration
    times = np.append(np.arange(0.0, duration - 1e-9, dt_s), duration)
    samples = [reference.at(float(t)) for t in times]
    base = np.array([s.base_position for s in samples])
    quaternions = np.array([s.base_quaternion_xyzw for s in samples])
    joints = np.array([s.joint_positions for s in samples])
    key_t, key_contact, key_feet = reference.t, reference.contact, reference.foot_positions
    swings = infer_swings(key_t, key_contact, key_feet)
    contact = np.ones((len(times), 4), dtype=bool)
    feet = np.empty((len(times), 4, 3))
    dimensions = robot_dimensions(robot)
    for swing in swings:
        during = (times > swing.start_s) & (times < swing.end_s)
        feet[during, swing.foot] = swing_path(swing, terrain, times[during], dimensions)
        contact[during, swing.foot] = False
    _pin_stance(times, contact, feet, swings, key_feet[0])
    ik = LegIK(robot)
    guess = joints[0]
    for k in range(len(times)):
        result = ik.solve(base[k], quaternions[k], feet[k], guess, max_iterations=30, tolerance=1e-5)
        joints[k] = guess = result.joint_positions
    return MotionReference.from_samples(
        reference.motion, times, base, quaternions, joints, feet, contact, dt_s
    )


def _pin_stance(
    times: np.ndarray,
    contact: np.ndarray,
    feet: np.ndarray,
    swings: list[SwingPhase],
    first_feet: np.ndarray,
) -> None:
    """Puts each stance foot (in ``feet``) on its foothold: its first, then each swing's landing."""
    for foot in range(4):
        own = [s for s in swings if s.foot == foot]
        foothold = first_feet[foot]
        start = 0.0
        for swing in [*own, None]:
            end = np.inf if swing is None else swing.start_s
            stance = (times >= start) & (times <= end) & contact[:, foot]
            feet[stance, foot] = foothold
            if swing is not None:
                foothold, start = swing.land, swing.end_s
