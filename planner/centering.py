"""Centring the torso-pose path over the footholds it will use.

A sampled path is valid but arbitrary within the valid set: on a curved line of stones the straight
chord between start and goal keeps every leg within reach, yet leaves the feet on one side stretched
and the support triangles skewed. This pass moves each pose of the densified path sideways and turns
it so that the legs' standing foot positions line up with the steppable surfaces next to them:

* for each leg, the steppable point nearest its standing position in a metric that is lenient along
  the heading (the foot may land ahead or behind) and strict across it;
* the lateral correction is the mean lateral offset of those points, the heading correction the
  difference between the front and hind legs' offsets over the hip spacing;
* corrections are applied at half gain and blended with the neighbours (a moving average), pose by
  pose; a moved pose is kept only when it and the segments to its neighbours stay valid
  (``planner.sampler.PoseValidity``), so the path stays valid throughout. Start and goal stay.
* at most six such passes, fewer when a pass moves no pose by more than 1 mm (or 1 mrad).

The metric (ANYmal C's 0.45 m along the heading and 0.08 m across) and the largest shift of a pose (0.25 m)
are the robot's dimensions (:class:`robots.dimensions.RobotDimensions`).
"""

from __future__ import annotations

import numpy as np

from planner.budget import WallClock
from planner.errors import PlanningError
from planner.sampler import PoseValidity, lifted_path
from robots.rotations import planar_rotation

_ITERATIONS = 6
_CONVERGED = 1e-3  # [m, rad]: an iteration that moves no pose further than this ends the centring
_GAIN = 0.5
_SPACING = 0.05  # [m] between the poses moved


def lateral_corrections(pose: np.ndarray, validity: PoseValidity) -> tuple[float, float]:
    """The sideways shift [m] and heading change [rad] that line a pose's feet up with the terrain."""
    workspace, regions = validity.workspace, validity.regions
    feet = workspace.nominal_feet_xy(pose)
    rotation = planar_rotation(pose[3])
    metric = np.array(validity.dims.centering_metric)
    lateral = np.zeros(4)
    for leg in range(4):
        points, _, distances = regions.closest_points(feet[leg], pose[3], metric)
        if len(distances) == 0:
            return 0.0, 0.0
        offset = rotation.T @ (points[int(np.argmin(distances))] - feet[leg])
        lateral[leg] = offset[1]
    front, hind = lateral[[0, 1]].mean(), lateral[[2, 3]].mean()
    spacing = float(workspace.standing_feet_base_xy[0, 0] - workspace.standing_feet_base_xy[2, 0])
    return float(lateral.mean()), float((front - hind) / spacing)


def center_path(
    poses: np.ndarray, validity: PoseValidity, resolution: float, clock: WallClock | None = None
) -> np.ndarray:
    """Centres a pose path over the steppable surfaces (see the module docstring).

    Args:
        poses: The densified path ``(x, y, z, yaw)``, shape (N, 4).
        validity: The pose validity test.
        resolution: Spacing of the returned path [m].
        clock: The plan's wall-clock cap (none when ``None``).

    Returns:
        The centred path, densified to ``resolution``, shape (M, 4).

    Raises:
        PlanningError: Stage ``pose_path``, ``cut_short``, when the wall-clock cap passes.
    """
    clock = clock or WallClock.unlimited()
    length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1))])
    count = max(2, int(np.ceil(length[-1] / _SPACING)) + 1)
    targets = np.linspace(0.0, length[-1], count)
    coarse = np.column_stack([np.interp(targets, length, poses[:, j]) for j in range(4)])
    coarse[0], coarse[-1] = poses[0], poses[-1]
    original = coarse.copy()
    for _ in range(_ITERATIONS):
        before = coarse.copy()
        for i in range(1, count - 1):
            if clock.expired():
                raise PlanningError(
                    "pose_path",
                    f"the wall-clock cap of {clock.limit_s:g} s cut the centring of the pose path short",
                    cut_short=True,
                )
            # Gauss-Seidel: each pose moves given its neighbours' current poses, and only when it and
            # both segments to its neighbours stay valid, so the path stays valid throughout.
            shift, turn = lateral_corrections(coarse[i], validity)
            proposal = coarse[i].copy()
            proposal[:2] += _GAIN * shift * planar_rotation(coarse[i, 3])[:, 1]
            proposal[3] += _GAIN * turn
            proposal[[0, 1, 3]] = (0.5 * proposal + 0.25 * (coarse[i - 1] + coarse[i + 1]))[[0, 1, 3]]
            if np.linalg.norm(proposal[:2] - original[i, :2]) > validity.dims.centering_max_shift:
                continue
            proposal = validity.lift(proposal)[0]
            segment = lifted_path(np.array([coarse[i - 1], proposal, coarse[i + 1]]), validity, resolution)
            if all(validity(pose) for pose in segment[1:-1]):
                coarse[i] = proposal
        if np.abs(coarse - before)[:, [0, 1, 3]].max() < _CONVERGED:
            break  # converged: the next iterations would move the poses by less still
    return lifted_path(coarse, validity, resolution)
