"""A robot's dimensions for planning: its reach region, fitted by inverse kinematics, and scaled margins.

**The reach region** (:class:`ReachRegion`) is the planner's model of where a leg can put its foot: an
ellipse about the standing foot position (``reach_forward`` along the heading, ``reach_lateral`` across)
that the foot reaches at every base height from ``leg_height_min`` to ``leg_height_max`` over it. It is fitted
to the IK reach table (:func:`robots.reach.reach_table`) by one rule: of every height range, the one whose
largest inscribed ellipse (``a >= b``, worst leg) has the largest volume ``a b (h_max - h_min)``; the
semi-axes are kept at :data:`REACH_MARGIN` of the fit. The swinging leg's reach (``swing_reach_forward``,
the largest ``a`` with the same ``b`` up to ``swing_reach_height_max``, :data:`SWING_HEIGHT_MARGIN` below the
range's top) and the crouched reach (``crouch_reach_scale``: the ellipse's scale that fits
``crouch_depths[-1]`` below the range) follow from the same table; the preferred ``base_height`` is three
quarters up the range, the ``stride`` :data:`STRIDE_PER_REACH` times ``reach_forward``. A description may
state its reach region instead (ANYmal C's, measured by hand and tuned on the generalization suite; the
fitted values are compared in ``docs/robots.md``). A fitted region is cached on disk by the model's sha256.

**Length-scaled dimensions** (:class:`RobotDimensions`) are margins and step sizes tuned on ANYmal C, the
reference robot, and scaled by the robot's leg length over ANYmal C's (exactly 1 for ANYmal C); the mass
ratio scales what the controller tuned on ANYmal C (``controller/scaling.py``). The riser margin (how far a
foothold keeps from higher terrain) is ANYmal C's less its lower shank's width, scaled by leg length and by
how far the robot's shanks lean over ANYmal C's (a leaning shank reaches back over a riser), plus the
robot's own lower-shank width (Go2's calf is twice as thick for its size and leans more).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from robots.model import RobotModel
from robots.reach import ReachTable, reach_table

REFERENCE_LEG_LENGTH_M = 0.6516041464478333
"""ANYmal C's leg length (:attr:`RobotModel.leg_length`), the unit the length-scaled dimensions were tuned in
(``tests/test_robot_dimensions.py`` checks it is ANYmal C's to the bit)."""
REFERENCE_MASS_KG = 52.13484999999999
"""ANYmal C's mass (:attr:`RobotModel.mass`), the unit forces and torques tuned on it are scaled by
(checked to the bit like :data:`REFERENCE_LEG_LENGTH_M`)."""
REFERENCE_SHANK_WIDTH_M = 0.035
"""The width of ANYmal C's lower shank (its foot adapter tube): the part of its riser margin that is the
shank's own, not scaled with leg length (:func:`lower_shank_width`)."""
REFERENCE_SHANK_LEAN = 0.6223426680352081
"""ANYmal C's :func:`shank_lean` (checked to the bit): the riser margin's lean part scales with a robot's."""
REACH_MARGIN = 0.9
"""The fitted ellipse's semi-axes are kept at this fraction."""
SWING_HEIGHT_MARGIN = 0.03
"""How far below ``leg_height_max`` the swing reach ends [reference m]."""
STRIDE_PER_REACH = 0.36 / 0.26
"""The stride over ``reach_forward``: ANYmal C's tuned ratio."""
RULE_VERSION = 2
"""The version of the fitting rule: a cached region of another version is fitted again."""
CACHE_ENVIRONMENT = "CAIRN_CACHE_DIR"
"""Where fitted reach regions are cached (default ``$XDG_CACHE_HOME/cairn``, else ``~/.cache/cairn``)."""

PLANNER_SETTINGS: tuple[str, ...] = (
    "reach_forward",
    "reach_lateral",
    "swing_reach_forward",
    "leg_height_min",
    "leg_height_max",
    "base_height",
    "stride",
    "swing_clearance",
    "edge_margin",
    "foothold_resolution",
)
"""The planner settings whose defaults are a robot's dimensions (``PlannerSettings.for_robot``), in order."""
_B_STEP = 0.005  # [m] the lateral semi-axis' grid in the fit
_DECIMALS = 3  # fitted values are kept to a millimetre


@dataclass(frozen=True)
class ReachRegion:
    """Where a leg can put its foot (see the module docstring); lengths [m].

    Attributes:
        leg_height_min: Smallest base-to-foothold height.
        leg_height_max: Largest base-to-foothold height.
        base_height: Preferred base height over the footholds.
        reach_forward: The ellipse's semi-axis along the heading.
        reach_lateral: Its semi-axis across the heading.
        swing_reach_forward: A swinging leg's semi-axis along the heading, at lift-off and touchdown.
        swing_reach_height_max: The largest base-to-foothold height at which the swing reach holds.
        crouch_reach_scale: The ellipse's scale for a leg ``crouch_depths[-1]`` below ``leg_height_min``.
        stride: The largest advance of the torso per gait cycle (four steps).
    """

    leg_height_min: float
    leg_height_max: float
    base_height: float
    reach_forward: float
    reach_lateral: float
    swing_reach_forward: float
    swing_reach_height_max: float
    crouch_reach_scale: float
    stride: float

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 < value <= 2.0:
                raise ValueError(f"ReachRegion.{field.name}: expected a number in (0, 2], got {value!r}")
        if not self.leg_height_min < self.base_height < self.leg_height_max:
            raise ValueError("ReachRegion: expected leg_height_min < base_height < leg_height_max")
        if self.swing_reach_forward < self.reach_forward or self.crouch_reach_scale > 1.0:
            raise ValueError("ReachRegion: expected swing_reach_forward >= reach_forward, crouch scale <= 1")


@dataclass(frozen=True)
class RobotDimensions:
    """Everything the planner needs of a robot's size; lengths [m].

    Attributes:
        robot_id: The robot.
        length_scale: Its leg length over ANYmal C's.
        mass_scale: Its mass over ANYmal C's.
        foot_frame_height: The foot frame's height over the sole (:attr:`RobotModel.foot_frame_height`).
        reach: The reach region.
        reach_source: ``description`` (stated) or ``fitted``.
        swing_clearance: A swing foot's height over the highest terrain along its step.
        edge_margin: Distance a foothold keeps from the edges of its top face.
        foothold_resolution: Spacing of the crawl's candidate footholds.
        riser_margin: Distance a foothold keeps from higher terrain (a riser the shank would touch).
        crouch_depths: How far below ``leg_height_min`` the torso may crouch under an obstacle.
        max_swing_travel: The most the torso moves during a swing step.
        min_foot_separation: The least horizontal distance between two feet.
        interior_margin: Kept from the edges of the torso's feasible region where possible.
        height_margin: Kept from the legs' height limits when the torso height is adjusted.
        corridor: Candidate footholds are kept within the reach plus this of a leg's track.
        centering_metric: The metric the pose path is centred over the stones with, along and across.
        centering_max_shift: The most one pose moves from the sampled path when centred.
        yaw_length: How a change of heading counts in path lengths [m per rad].
        swing_box: Half-widths of a swing foot's horizontal box at its three swing knots.
        swing_band: Horizontal distance to boxes counted along a swing.
        box_neighbourhood: Boxes this close get the NLP's torso-clearance constraints.
        swing_ceiling: Boxes whose bottom is within this above the higher foothold can be hit by a swing.
    """

    robot_id: str
    length_scale: float
    mass_scale: float
    foot_frame_height: float
    reach: ReachRegion
    reach_source: str
    swing_clearance: float
    edge_margin: float
    foothold_resolution: float
    riser_margin: float
    crouch_depths: tuple[float, ...]
    max_swing_travel: float
    min_foot_separation: float
    interior_margin: float
    height_margin: float
    corridor: float
    centering_metric: tuple[float, float]
    centering_max_shift: float
    yaw_length: float
    swing_box: tuple[float, float, float]
    swing_band: float
    box_neighbourhood: float
    swing_ceiling: float

    @property
    def riser_height(self) -> float:
        """Boxes whose bottom is at least this far above a top are no risers of it (the legs' lowest)."""
        return self.reach.leg_height_min


# ANYmal C's tuned values of the length-scaled dimensions [m].
_REFERENCE = {
    "swing_clearance": 0.08,
    "edge_margin": 0.05,
    "foothold_resolution": 0.05,
    "riser_margin": 0.12,
    "crouch_depths": (0.025, 0.05),
    "max_swing_travel": 0.15,
    "min_foot_separation": 0.12,
    "interior_margin": 0.03,
    "height_margin": 0.01,
    "corridor": 0.15,
    "centering_metric": (0.45, 0.08),
    "centering_max_shift": 0.25,
    "yaw_length": 0.3,
    "swing_box": (0.03, 0.06, 0.03),
    "swing_band": 0.05,
    "box_neighbourhood": 0.25,
    "swing_ceiling": 0.3,
}


@functools.cache
def robot_dimensions(robot: RobotModel) -> RobotDimensions:
    """The planning dimensions of a robot (once per process; a fitted reach region is cached on disk)."""
    scale = robot.leg_length / REFERENCE_LEG_LENGTH_M
    scaled = {
        key: tuple(v * scale for v in value) if isinstance(value, tuple) else value * scale
        for key, value in _REFERENCE.items()
    }
    lean = shank_lean(robot) / REFERENCE_SHANK_LEAN
    scaled["riser_margin"] = round(
        scale * lean * (_REFERENCE["riser_margin"] - REFERENCE_SHANK_WIDTH_M) + lower_shank_width(robot), 6
    )
    if robot.description.reach is not None:
        reach, source = ReachRegion(**dict(robot.description.reach)), "description"
    else:
        reach, source = _cached_fit(robot, scaled["crouch_depths"][-1], SWING_HEIGHT_MARGIN * scale), "fitted"
    return RobotDimensions(
        robot_id=robot.robot_id,
        length_scale=scale,
        mass_scale=robot.mass / REFERENCE_MASS_KG,
        foot_frame_height=robot.foot_frame_height,
        reach=reach,
        reach_source=source,
        **scaled,
    )


def shank_lean(robot: RobotModel) -> float:
    """How far the shanks lean in the standing posture: the tangent of the lean from vertical.

    The mean over the legs of the knee's horizontal distance from the foot over its height above it.
    """
    data = robot.create_data()
    q = robot.configuration(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), robot.standing_joint_positions)
    pin.framesForwardKinematics(robot.model, data, q)
    leans = []
    for joints, frame in zip(robot.leg_joint_indices, robot.foot_frame_ids, strict=True):
        knee = data.oMi[robot.model.getJointId(robot.joint_names[joints[2]])].translation
        offset = knee - data.oMf[frame].translation
        leans.append(float(np.hypot(offset[0], offset[1]) / offset[2]))
    return float(np.mean(leans))


def lower_shank_width(robot: RobotModel) -> float:
    """The width of the lower shank [m]: its bounding box's larger cross extent.

    The lower shank is the shape of the first foot's link nearest its contact sphere (ANYmal C's adapter
    tube, Go2's lower calf).
    """
    feet = [s for s in robot.leg_shapes if s.is_foot and s.leg == robot.leg_names[0]]
    others = [
        s
        for s in robot.leg_shapes
        if not s.is_foot and s.leg == robot.leg_names[0] and s.parent_joint == feet[0].parent_joint
    ]
    if not others:
        return 0.0

    def centre(shape) -> np.ndarray:
        box = shape.geometry.aabb_local
        return shape.placement_joint.act(0.5 * (np.asarray(box.min_) + np.asarray(box.max_)))

    foot = centre(feet[0])
    nearest = min(others, key=lambda s: float(np.linalg.norm(centre(s) - foot)))
    box = nearest.geometry.aabb_local
    extents = np.sort(np.asarray(box.max_) - np.asarray(box.min_))
    return float(extents[1])


def fit_reach_region(table: ReachTable, crouch_depth: float, swing_height_margin: float) -> ReachRegion:
    """The reach region of a reach table, by the module docstring's rule.

    Args:
        table: The IK reach table.
        crouch_depth: The deepest crouch below ``leg_height_min`` [m].
        swing_height_margin: How far below ``leg_height_max`` the swing reach ends [m].

    Raises:
        ValueError: No height range has a reachable ellipse.
    """
    worst = table.radii.min(axis=0)  # (H, D): the worst leg at each height and direction
    heights, cos2, sin2 = table.heights, np.cos(table.directions) ** 2, np.sin(table.directions) ** 2
    best = None
    for i in range(heights.size):
        for j in range(i + 1, heights.size):
            ellipse = _largest_ellipse(worst[i : j + 1].min(axis=0), cos2, sin2)
            if ellipse is None:
                continue
            volume = ellipse[0] * ellipse[1] * (heights[j] - heights[i])
            if best is None or volume > best[0]:
                best = (volume, i, j, *ellipse)
    if best is None:
        raise ValueError("no height range has a reachable ellipse")
    _, low, high, a, b = best
    h_min, h_max = float(heights[low]), float(heights[high])
    swing_top = h_max - swing_height_margin
    swing_rows = (heights >= h_min) & (heights <= swing_top)
    swing_a = _largest_a(worst[swing_rows].min(axis=0), cos2, sin2, b) if swing_rows.any() else a
    crouch = _crouch_scale(
        worst, heights, h_min, crouch_depth, REACH_MARGIN * a, REACH_MARGIN * b, cos2, sin2
    )
    reach_forward = round(REACH_MARGIN * a, _DECIMALS)
    return ReachRegion(
        leg_height_min=round(h_min, _DECIMALS),
        leg_height_max=round(h_max, _DECIMALS),
        base_height=round(h_min + 0.75 * (h_max - h_min), _DECIMALS),
        reach_forward=reach_forward,
        reach_lateral=round(REACH_MARGIN * b, _DECIMALS),
        swing_reach_forward=max(reach_forward, round(REACH_MARGIN * max(swing_a, a), _DECIMALS)),
        swing_reach_height_max=round(swing_top, _DECIMALS),
        crouch_reach_scale=round(crouch, _DECIMALS),
        stride=round(STRIDE_PER_REACH * reach_forward, _DECIMALS),
    )


def _crouch_scale(
    worst: np.ndarray,
    heights: np.ndarray,
    h_min: float,
    depth: float,
    a: float,
    b: float,
    cos2: np.ndarray,
    sin2: np.ndarray,
) -> float:
    """The crouched ellipse's scale ``depth`` below ``h_min``, shrinking linearly from 1 at ``h_min``.

    The largest that fits every table row from ``h_min`` down to the first row below ``depth``.
    """
    ellipse = 1.0 / np.sqrt(cos2 / a**2 + sin2 / b**2)
    step = float(heights[1] - heights[0]) if heights.size > 1 else 0.0
    rows = np.flatnonzero((heights < h_min) & (heights >= h_min - depth - step))
    scale = 1.0
    for row in rows:
        fitting = float(np.clip((worst[row] / ellipse).min(), 0.0, 1.0))
        fraction = (h_min - float(heights[row])) / depth
        scale = min(scale, 1.0 - (1.0 - fitting) / fraction)
    return float(np.clip(scale, 0.01, 1.0))


def _largest_ellipse(radii: np.ndarray, cos2: np.ndarray, sin2: np.ndarray) -> tuple[float, float] | None:
    """The ellipse ``(a, b)``, ``a >= b``, of largest area inside the polar curve ``radii`` (None if none)."""
    if radii.min() <= 0.0:
        return None
    b = np.arange(_B_STEP, radii.max(), _B_STEP)
    a = np.array([_largest_a(radii, cos2, sin2, value) for value in b])
    ok = a >= b
    if not ok.any():
        return None
    k = int(np.argmax(np.where(ok, a * b, 0.0)))
    return float(a[k]), float(b[k])


def _largest_a(radii: np.ndarray, cos2: np.ndarray, sin2: np.ndarray, b: float) -> float:
    """The largest ``a`` of the ellipse with semi-axis ``b`` inside the polar curve ``radii``."""
    need = 1.0 / radii**2 - sin2 / b**2  # the ellipse's radius <= r  <=>  cos2 / a^2 >= need
    with np.errstate(divide="ignore", invalid="ignore"):
        limit = np.where(need > 0.0, np.sqrt(cos2 / np.maximum(need, 1e-300)), np.inf)
    return float(limit.min())


def _cache_path(robot: RobotModel) -> Path:
    root = os.environ.get(CACHE_ENVIRONMENT) or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "cairn"
    )
    return Path(root) / "robots" / f"{robot.robot_id}-{robot.model_sha256[:16]}-reach{RULE_VERSION}.json"


def _cached_fit(robot: RobotModel, crouch_depth: float, swing_height_margin: float) -> ReachRegion:
    path = _cache_path(robot)
    key = {
        "model_sha256": robot.model_sha256,
        "rule": RULE_VERSION,
        "crouch": crouch_depth,
        "swing": swing_height_margin,
    }
    with contextlib.suppress(OSError, ValueError, TypeError, KeyError):
        document = json.loads(path.read_text(encoding="utf-8"))
        if document["key"] == key:
            return ReachRegion(**document["reach"])
    reach = fit_reach_region(reach_table(robot), crouch_depth, swing_height_margin)
    with contextlib.suppress(OSError):  # an unwritable cache: fitted again next time
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", dir=path.parent, delete=False, suffix=".tmp") as file:
            json.dump({"key": key, "reach": dataclasses.asdict(reach)}, file)
        os.replace(file.name, path)
    return reach
