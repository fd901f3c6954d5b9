"""The motion validator: is a motion statically stable on its scenario (``docs/formats.md``)?

Independent of the planner: it uses only Pinocchio (forward kinematics, centre of mass) and coal (torso
distances), never the planner's CasADi expressions, so that a planner bug cannot hide itself. Every check
runs at every sample and is reported by name:

``robot``
    The motion's robot is the scenario's, and its joint and foot names are the model's (as sets).
``foot_positions``
    The motion's ``foot_positions`` equal the forward kinematics of its base poses and joints.
``support``
    At least three feet are in contact.
``com_margin``
    The horizontal projection of the whole-body centre of mass lies inside the convex hull of the contact
    feet, at least ``com_margin_m`` from its nearest edge (samples with fewer than three contact feet are
    left to ``support``).
``stance_slip``
    A foot in contact does not move: within each contact interval it stays within ``stance_slip_m`` of
    where the interval began.
``foothold``
    Every contact foot stands on the top face of a steppable box (or on the ground when it is steppable).
``joint_limits``
    Joint positions lie within the robot model's limits.
``torso_collision``
    The torso's collision shapes keep ``torso_clearance_m`` from every box and from the ground plane.
``leg_clearance``
    The legs' collision shapes but the feet (hip, thigh, knee and shank groups) keep ``min_leg_clearance``
    from every box and from the ground plane (``library.leg_clearance``). Swing feet are measured and
    reported (group ``foot``) but not held to a threshold (they touch the terrain at touchdown); the feet
    in contact are not measured.

Both clearances are also checked between samples: at the midpoint of every two consecutive samples
(positions and joints halfway, the orientation the normalised mean quaternion; a foot counts as in
contact there when it is at both ends). A failure there is reported against the sample before it.
``start``
    The first sample's torso pose is the scenario's start.
``goal``
    The last sample's torso is within the goal tolerances.

Geometric checks use the feet of the forward kinematics (what the joints say), not the declared
``foot_positions``, which ``foot_positions`` compares against them.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from library.leg_clearance import GROUND, LegClearanceProfile, LegTerrainClearance
from library.motion import Motion, motion_content_sha256
from robots.description import LEG_NAMES
from robots.model import RobotModel, load_robot
from robots.rotations import angle_distance, yaw_of
from robots.shapes import LINK_GROUPS
from scenarios.model import Scenario

CHECK_NAMES: tuple[str, ...] = (
    "robot",
    "foot_positions",
    "support",
    "com_margin",
    "stance_slip",
    "foothold",
    "joint_limits",
    "torso_collision",
    "leg_clearance",
    "start",
    "goal",
)
"""The checks of a full validation, in report order."""

_SHA256 = re.compile(r"[0-9a-f]{64}")

_KINEMATIC_CHECKS = (
    "foot_positions",
    "com_margin",
    "stance_slip",
    "foothold",
    "joint_limits",
    "torso_collision",
    "leg_clearance",
)


@dataclass(frozen=True)
class ValidatorSettings:
    """The validator's thresholds.

    Attributes:
        min_contact_feet: The fewest feet in contact at any sample.
        com_margin_m: The smallest distance of the centre of mass's horizontal projection to the nearest
            edge of the support polygon (inside) [m].
        stance_slip_m: The largest displacement of a contact foot within one contact interval [m].
        foothold_margin_m: How far inside a top face's edges a contact foot's x, y must be [m].
        foothold_height_below_m: How far a contact foot frame may be below a top face [m].
        foothold_height_above_m: How far a contact foot frame may be above a top face [m] (ANYmal's frame sits
            7.5 mm above its contact sphere's lowest point, Go2's at it).
        joint_limit_tolerance_rad: How far beyond a model joint limit a joint may be [rad].
        torso_clearance_m: The smallest distance of the torso shapes to any box or the ground [m].
        torso_prefilter_m: Box-torso pairs whose bounding boxes are farther apart than this are not handed to
            coal [m]; must be >= ``torso_clearance_m``.
        min_leg_clearance: The smallest distance of the leg shapes but the feet (hip, thigh, knee and shank
            groups) to any box or the ground [m].
        foot_position_tolerance_m: The largest distance between a declared foot position and its forward
            kinematics [m].
        start_position_tolerance_m: The largest distance of the first torso position to the start [m].
        start_yaw_tolerance_rad: The largest heading error of the first sample to the start [rad].
    """

    min_contact_feet: int = 3
    com_margin_m: float = 0.02
    stance_slip_m: float = 2e-3
    foothold_margin_m: float = 0.0
    foothold_height_below_m: float = 0.01
    foothold_height_above_m: float = 0.025
    joint_limit_tolerance_rad: float = 1e-6
    torso_clearance_m: float = 0.0
    torso_prefilter_m: float = 0.25
    min_leg_clearance: float = 0.01
    foot_position_tolerance_m: float = 1e-3
    start_position_tolerance_m: float = 0.01
    start_yaw_tolerance_rad: float = 0.02

    def __post_init__(self) -> None:
        if isinstance(self.min_contact_feet, bool) or not isinstance(self.min_contact_feet, int):
            raise ValueError(f"min_contact_feet: expected an integer, got {self.min_contact_feet!r}")
        if not 1 <= self.min_contact_feet <= 4:
            raise ValueError(f"min_contact_feet: expected 1 to 4, got {self.min_contact_feet}")
        for name in (
            "com_margin_m",
            "stance_slip_m",
            "foothold_margin_m",
            "foothold_height_below_m",
            "foothold_height_above_m",
            "joint_limit_tolerance_rad",
            "torso_clearance_m",
            "torso_prefilter_m",
            "min_leg_clearance",
            "foot_position_tolerance_m",
            "start_position_tolerance_m",
            "start_yaw_tolerance_rad",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"{name}: expected a finite number, got {value!r}")
            if name != "com_margin_m" and name != "foothold_margin_m" and value < 0.0:
                raise ValueError(f"{name}: expected a number >= 0, got {value!r}")
        if self.torso_prefilter_m < self.torso_clearance_m:
            raise ValueError("torso_prefilter_m: expected a number >= torso_clearance_m")


@dataclass(frozen=True)
class CheckResult:
    """The outcome of one named check over all samples.

    Attributes:
        name: The check's name (one of :data:`CHECK_NAMES`).
        passed: Whether the check holds at every sample.
        failing_samples: The indices of every failing sample, increasing (empty for checks that do not
            concern particular samples, such as ``robot``).
        worst: The check's worst value over the samples it evaluated, in the unit its message states (e.g.
            the smallest COM margin [m], the largest slip [m]); ``None`` when nothing was evaluated.
        message: One line for people.
    """

    name: str
    passed: bool
    failing_samples: tuple[int, ...]
    worst: float | None
    message: str

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"CheckResult.name: expected a non-empty string, got {self.name!r}")
        samples = tuple(int(i) for i in self.failing_samples)
        if any(i < 0 for i in samples) or list(samples) != sorted(set(samples)):
            raise ValueError(f"CheckResult.failing_samples: expected increasing indices >= 0, got {samples}")
        if self.passed and samples:
            raise ValueError("CheckResult: a passed check has no failing samples")
        object.__setattr__(self, "failing_samples", samples)
        object.__setattr__(self, "passed", bool(self.passed))
        if self.worst is not None:
            object.__setattr__(self, "worst", float(self.worst))


@dataclass(frozen=True)
class ValidationReport:
    """The outcome of validating a motion on a scenario.

    Attributes:
        valid: Whether every check passed.
        checks: The checks, in :data:`CHECK_NAMES` order (a check that could not run is left out and the
            ``robot`` check says why).
        min_com_margin_m: The smallest COM margin over samples with enough contact feet [m], or ``None``.
        min_torso_clearance_m: The smallest torso distance to the terrain [m] (exact below
            ``torso_prefilter_m``, otherwise a lower bound), or ``None``.
        n_samples: The number of samples.
        sample_times_s: Each sample's time [s] (for messages), length ``n_samples``.
        motion: The motion's name.
        scenario: The scenario's name.
        min_leg_clearance_m: The smallest distance of a leg shape but the feet (groups hip, thigh, knee,
            shank) to the terrain over the samples [m], or ``None`` when not measured.
        leg_clearance_by_group_m: The smallest distance to the terrain per link group over the samples and
            legs [m] (``robots.model.LINK_GROUPS``; ``foot`` over swing feet only, absent when no foot
            swings); empty when not measured.
        motion_sha256: What the report was made for: the motion's content digest
            (:func:`~library.motion.motion_content_sha256`: not its name nor its provenance), or ``""``.
        scenario_sha256: The scenario's ``content_sha256`` (its TOML text's digest) when validated, ``""`` for
            a scenario built in memory.
        settings: The thresholds the motion was validated with.

    The last three are not part of :meth:`to_dict` (the stored validation summary); the library's store uses
    them to take a report only for the motion and scenario it was made for (``Library.store(report=...)``).
    """

    valid: bool
    checks: tuple[CheckResult, ...]
    min_com_margin_m: float | None
    min_torso_clearance_m: float | None
    n_samples: int
    sample_times_s: tuple[float, ...] = ()
    motion: str = ""
    scenario: str = ""
    min_leg_clearance_m: float | None = None
    leg_clearance_by_group_m: dict[str, float] = field(default_factory=dict)
    motion_sha256: str = ""
    scenario_sha256: str = ""
    settings: ValidatorSettings = field(default_factory=ValidatorSettings)

    def __post_init__(self) -> None:
        for name in ("motion_sha256", "scenario_sha256"):
            value = getattr(self, name)
            if not isinstance(value, str) or (value and not _SHA256.fullmatch(value)):
                raise ValueError(
                    f"ValidationReport.{name}: expected a sha256 hex digest or '', got {value!r}"
                )
        if not isinstance(self.settings, ValidatorSettings):
            raise ValueError(
                f"ValidationReport.settings: expected ValidatorSettings, got {type(self.settings).__name__}"
            )
        groups = dict(self.leg_clearance_by_group_m)
        unknown = sorted(set(groups) - set(LINK_GROUPS))
        if unknown:
            raise ValueError(
                f"ValidationReport.leg_clearance_by_group_m: unknown link groups {unknown} "
                f"(expected some of {', '.join(LINK_GROUPS)})"
            )
        ordered = {name: float(groups[name]) for name in LINK_GROUPS if name in groups}
        object.__setattr__(self, "leg_clearance_by_group_m", ordered)
        if self.min_leg_clearance_m is not None:
            object.__setattr__(self, "min_leg_clearance_m", float(self.min_leg_clearance_m))
        checks = tuple(self.checks)
        if not all(isinstance(check, CheckResult) for check in checks):
            raise ValueError("ValidationReport.checks: expected CheckResult values")
        names = [check.name for check in checks]
        if len(set(names)) != len(names):
            raise ValueError(f"ValidationReport.checks: duplicate check names in {names}")
        if bool(self.valid) != all(check.passed for check in checks):
            raise ValueError("ValidationReport.valid: must be true exactly when every check passed")
        times = tuple(float(t) for t in self.sample_times_s)
        if times and len(times) != self.n_samples:
            raise ValueError(
                f"ValidationReport.sample_times_s: expected {self.n_samples} times, got {len(times)}"
            )
        object.__setattr__(self, "checks", checks)
        object.__setattr__(self, "sample_times_s", times)
        object.__setattr__(self, "valid", bool(self.valid))

    @property
    def failed(self) -> tuple[str, ...]:
        """The names of the failed checks."""
        return tuple(check.name for check in self.checks if not check.passed)

    def check(self, name: str) -> CheckResult:
        """The result of one check.

        Args:
            name: The check's name.

        Returns:
            Its result.

        Raises:
            KeyError: When the report has no such check.
        """
        for check in self.checks:
            if check.name == name:
                return check
        raise KeyError(name)

    def summary(self, max_samples: int = 5) -> str:
        """A multi-line text for people: the verdict, then one line per check.

        Args:
            max_samples: How many failing samples (index and time) to name per failed check.

        Returns:
            The text, without a trailing newline.
        """
        verdict = (
            "VALID" if self.valid else f"INVALID ({len(self.failed)} of {len(self.checks)} checks failed)"
        )
        lines = [f"motion {self.motion!r} on scenario {self.scenario!r}: {verdict}, {self.n_samples} samples"]
        for check in self.checks:
            line = f"  {'ok  ' if check.passed else 'FAIL'} {check.name}: {check.message}"
            if check.failing_samples:
                shown = ", ".join(self._describe_sample(i) for i in check.failing_samples[:max_samples])
                more = len(check.failing_samples) - max_samples
                line += f"; {len(check.failing_samples)} failing samples: {shown}" + (
                    f" and {more} more" if more > 0 else ""
                )
            lines.append(line)
        if self.leg_clearance_by_group_m:
            groups = ", ".join(
                f"{name}{' (swing feet)' if name == 'foot' else ''} {value:.4f}"
                for name, value in self.leg_clearance_by_group_m.items()
            )
            lines.append(f"  leg clearance by link group [m]: {groups}")
        return "\n".join(lines)

    def to_dict(self, max_samples: int = 50) -> dict[str, Any]:
        """The report as a JSON-compatible dict (non-finite numbers become ``None``).

        Args:
            max_samples: How many failing sample indices to list per check; ``n_failing`` counts them all.

        Returns:
            The dict.
        """
        return {
            "valid": self.valid,
            "motion": self.motion,
            "scenario": self.scenario,
            "n_samples": self.n_samples,
            "min_com_margin_m": _finite_or_none(self.min_com_margin_m),
            "min_torso_clearance_m": _finite_or_none(self.min_torso_clearance_m),
            "min_leg_clearance_m": _finite_or_none(self.min_leg_clearance_m),
            "leg_clearance_by_group_m": {
                name: _finite_or_none(value) for name, value in self.leg_clearance_by_group_m.items()
            },
            "checks": [
                {
                    "name": check.name,
                    "passed": check.passed,
                    "n_failing": len(check.failing_samples),
                    "failing_samples": list(check.failing_samples[:max_samples]),
                    "failing_times_s": [self._time(i) for i in check.failing_samples[:max_samples]],
                    "worst": _finite_or_none(check.worst),
                    "message": check.message,
                }
                for check in self.checks
            ],
        }

    def _time(self, index: int) -> float | None:
        return self.sample_times_s[index] if index < len(self.sample_times_s) else None

    def _describe_sample(self, index: int) -> str:
        time = self._time(index)
        return f"{index}" if time is None else f"{index} (t={time:.3f} s)"


def validate_motion(
    motion: Motion,
    scenario: Scenario,
    robot: RobotModel | None = None,
    settings: ValidatorSettings | None = None,
) -> ValidationReport:
    """Checks that a motion is statically stable on a scenario, at every sample.

    Args:
        motion: The motion.
        scenario: The scenario it claims to solve.
        robot: The robot model; the scenario's robot when ``None``.
        settings: The thresholds; the defaults of :class:`ValidatorSettings` when ``None``.

    Returns:
        The report, one :class:`CheckResult` per check.

    Raises:
        RobotModelError: When the scenario's robot model cannot be loaded.
    """
    settings = ValidatorSettings() if settings is None else settings
    robot = load_robot(scenario.robot) if robot is None else robot
    robot_check, mapping = _check_robot(motion, scenario, robot)
    n = motion.n_samples
    results: dict[str, CheckResult] = {"robot": robot_check}
    min_margin: float | None = None
    min_clearance: float | None = None
    min_leg: float | None = None
    leg_groups: dict[str, float] = {}
    if mapping is not None:
        foot_order = mapping
        q = motion.configurations(robot)
        contact = motion.contact[:, foot_order]
        feet, com = _forward_kinematics(robot, q)
        results["foot_positions"] = _check_foot_positions(
            motion.foot_positions[:, foot_order], feet, settings
        )
        results["support"] = _check_support(contact, settings)
        results["com_margin"], min_margin = _check_com_margin(contact, feet, com, settings)
        results["stance_slip"] = _check_stance_slip(contact, feet, settings)
        results["foothold"] = _check_foothold(contact, feet, scenario, settings)
        results["joint_limits"] = _check_joint_limits(q[:, 7:], robot, settings)
        # The clearances at the samples and halfway between them.
        q_mid, contact_mid = midpoints(q, contact)
        both = np.concatenate([q, q_mid])
        results["torso_collision"], min_clearance = _between(_check_torso(both, robot, scenario, settings), n)
        legs, min_leg, leg_groups = _check_legs(
            both, np.concatenate([contact, contact_mid]), robot, scenario, settings
        )
        results["leg_clearance"] = _between((legs, min_leg), n)[0]
    else:
        results["support"] = _check_support(motion.contact, settings)
    results["start"] = _check_start(motion, scenario, settings)
    results["goal"] = _check_goal(motion, scenario)
    checks = tuple(results[name] for name in CHECK_NAMES if name in results)
    return ValidationReport(
        valid=all(check.passed for check in checks),
        checks=checks,
        min_com_margin_m=min_margin,
        min_torso_clearance_m=min_clearance,
        n_samples=n,
        sample_times_s=tuple(motion.t.tolist()),
        motion=motion.name,
        scenario=scenario.name,
        min_leg_clearance_m=min_leg,
        leg_clearance_by_group_m=leg_groups,
        motion_sha256=motion_content_sha256(motion),
        scenario_sha256=scenario.content_sha256 if _SHA256.fullmatch(scenario.content_sha256) else "",
        settings=settings,
    )


def midpoints(q: np.ndarray, contact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The configurations halfway between consecutive samples, and which feet are in contact there.

    Args:
        q: Configurations (position, quaternion x, y, z, w, joints), shape (N, 19).
        contact: Contact flags per sample and foot, shape (N, 4).

    Returns:
        ``(q_mid (N - 1, 19), contact_mid (N - 1, 4))``: positions and joints averaged, the quaternion the
        normalised mean (of the pair on the same hemisphere), in contact where in contact at both ends.
    """
    if len(q) < 2:
        return np.zeros((0, q.shape[1])), np.zeros((0, contact.shape[1]), dtype=bool)
    first, second = q[:-1], q[1:].copy()
    flip = np.einsum("ij,ij->i", first[:, 3:7], second[:, 3:7]) < 0.0
    second[flip, 3:7] *= -1.0
    mid = 0.5 * (first + second)
    mid[:, 3:7] /= np.linalg.norm(mid[:, 3:7], axis=1, keepdims=True)
    return mid, contact[:-1] & contact[1:]


def _between(checked: tuple[CheckResult, float | None], n: int) -> tuple[CheckResult, float | None]:
    """A check run on ``n`` samples then ``n - 1`` midpoints, as a check of the samples.

    A failing midpoint ``i`` fails sample ``i`` (the one before it), and the message says so.
    """
    result, worst = checked
    if result.passed:
        return result, worst
    at_samples = [i for i in result.failing_samples if i < n]
    between = [i - n for i in result.failing_samples if i >= n]
    failing = sorted(set(at_samples) | set(between))
    message = result.message
    for index in sorted({int(word) for word in _sample_numbers(message)}, reverse=True):
        if index >= n:  # "sample 812" of a midpoint is named by the samples it lies between
            message = message.replace(
                f"sample {index}", f"the midpoint of samples {index - n} and {index - n + 1}"
            )
    if between:
        message += f" ({len(between)} failing between samples)"
    return CheckResult(result.name, False, tuple(failing), result.worst, message), worst


def _sample_numbers(message: str) -> list[str]:
    return re.findall(r"sample (\d+)", message)


def _result(name: str, failing: np.ndarray, worst: float | None, message: str) -> CheckResult:
    samples = tuple(int(i) for i in np.flatnonzero(failing))
    return CheckResult(name, not samples, samples, worst, message)


def _check_robot(
    motion: Motion, scenario: Scenario, robot: RobotModel
) -> tuple[CheckResult, np.ndarray | None]:
    """The ``robot`` check, and the motion's foot index of each robot foot (``None`` if names differ)."""
    problems = []
    if motion.robot != scenario.robot:
        problems.append(f"motion robot {motion.robot!r} is not the scenario's {scenario.robot!r}")
    if robot.robot_id != scenario.robot:
        problems.append(f"the model is {robot.robot_id!r}, the scenario's robot is {scenario.robot!r}")
    names_match = sorted(motion.joint_names) == sorted(robot.joint_names)
    feet_match = sorted(motion.feet) == sorted(robot.foot_names)
    if not names_match:
        problems.append(
            f"joint names {sorted(motion.joint_names)} are not the model's {sorted(robot.joint_names)}"
        )
    if not feet_match:
        problems.append(f"feet {sorted(motion.feet)} are not the model's {sorted(robot.foot_names)}")
    mapping = (
        np.array([motion.feet.index(f) for f in robot.foot_names]) if names_match and feet_match else None
    )
    if mapping is None:
        problems.append("kinematic checks (" + ", ".join(_KINEMATIC_CHECKS) + ") not run")
    message = "; ".join(problems) if problems else f"{robot.robot_id}, joint and foot names match the model"
    return CheckResult("robot", not problems, (), None, message), mapping


def _forward_kinematics(robot: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Foot frame positions (N, 4, 3) in ``robot.foot_names`` order and the COM (N, 3), world frame [m]."""
    model, data = robot.model, robot.create_data()
    n = len(q)
    feet = np.empty((n, len(robot.foot_frame_ids), 3))
    com = np.empty((n, 3))
    for i in range(n):
        com[i] = pin.centerOfMass(model, data, q[i])  # runs the forward kinematics
        pin.updateFramePlacements(model, data)
        for k, fid in enumerate(robot.foot_frame_ids):
            feet[i, k] = data.oMf[fid].translation
    return feet, com


def _check_foot_positions(declared: np.ndarray, feet: np.ndarray, settings: ValidatorSettings) -> CheckResult:
    error = np.linalg.norm(declared - feet, axis=2).max(axis=1)
    tolerance = settings.foot_position_tolerance_m
    worst = float(error.max())
    return _result(
        "foot_positions",
        error > tolerance,
        worst,
        f"largest distance of a declared foot position to forward kinematics {worst:.2e} m "
        f"(allowed {tolerance:g} m)",
    )


def _check_support(contact: np.ndarray, settings: ValidatorSettings) -> CheckResult:
    count = contact.sum(axis=1)
    fewest = int(count.min())
    return _result(
        "support",
        count < settings.min_contact_feet,
        float(fewest),
        f"fewest feet in contact {fewest} (required {settings.min_contact_feet})",
    )


def _check_com_margin(
    contact: np.ndarray, feet: np.ndarray, com: np.ndarray, settings: ValidatorSettings
) -> tuple[CheckResult, float | None]:
    margins = np.full(len(contact), np.nan)
    for i in range(len(contact)):
        if contact[i].sum() >= 3:
            margins[i] = support_margin(feet[i, contact[i], :2], com[i, :2])
    evaluated = ~np.isnan(margins)
    if not evaluated.any():
        return CheckResult("com_margin", False, (), None, "no sample has three feet in contact"), None
    worst = float(np.nanmin(margins))
    skipped = int((~evaluated).sum())
    message = f"smallest COM margin {worst:.4f} m (required {settings.com_margin_m:g} m)" + (
        f"; {skipped} samples with fewer than three contact feet left to 'support'" if skipped else ""
    )
    return _result("com_margin", evaluated & (margins < settings.com_margin_m), worst, message), worst


def support_margin(points_xy: np.ndarray, point_xy: np.ndarray) -> float:
    """Signed distance of a point to the boundary of the convex hull of points, in the plane.

    Args:
        points_xy: The support points (e.g. contact feet), shape (k, 2), k >= 1 [m].
        point_xy: The point (e.g. the COM's horizontal projection), shape (2,) [m].

    Returns:
        The distance to the nearest hull edge [m]: positive inside, negative outside; for a hull without
        interior (fewer than three non-collinear points) minus the distance to it.
    """
    hull = convex_hull_xy(points_xy)
    if len(hull) < 3:
        if len(hull) == 1:
            return -float(np.linalg.norm(point_xy - hull[0]))
        return -_point_segment_distance(point_xy, hull[0], hull[1])
    edges = np.roll(hull, -1, axis=0) - hull
    rel = point_xy - hull
    signed = (edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]) / np.linalg.norm(edges, axis=1)
    if np.all(signed >= 0.0):
        return float(signed.min())
    return -min(
        _point_segment_distance(point_xy, a, b) for a, b in zip(hull, np.roll(hull, -1, axis=0), strict=True)
    )


def convex_hull_xy(points_xy: np.ndarray) -> np.ndarray:
    """The convex hull of planar points, counter-clockwise (Andrew's monotone chain).

    Args:
        points_xy: The points, shape (k, 2), k >= 1 [m].

    Returns:
        The hull's vertices, counter-clockwise, without collinear ones, shape (h, 2), 1 <= h <= k.
    """
    pts = sorted({(float(x), float(y)) for x, y in np.asarray(points_xy, dtype=float)})
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    upper: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    length_sq = float(ab @ ab)
    s = 0.0 if length_sq == 0.0 else float(np.clip((p - a) @ ab / length_sq, 0.0, 1.0))
    return float(np.linalg.norm(p - (a + s * ab)))


def _check_stance_slip(contact: np.ndarray, feet: np.ndarray, settings: ValidatorSettings) -> CheckResult:
    slip = np.zeros(contact.shape)
    for k in range(contact.shape[1]):
        anchor = None
        for i in range(len(contact)):
            if not contact[i, k]:
                anchor = None
                continue
            if anchor is None:
                anchor = feet[i, k]
            slip[i, k] = np.linalg.norm(feet[i, k] - anchor)
    worst = float(slip.max())
    return _result(
        "stance_slip",
        (slip > settings.stance_slip_m).any(axis=1),
        worst,
        f"largest contact foot displacement within a contact interval {worst:.4f} m "
        f"(allowed {settings.stance_slip_m:g} m)",
    )


def _check_foothold(
    contact: np.ndarray, feet: np.ndarray, scenario: Scenario, settings: ValidatorSettings
) -> CheckResult:
    """Per contact foot, the distance to the nearest admissible foothold (0 when on one)."""
    terrain = scenario.terrain
    below, above = settings.foothold_height_below_m, settings.foothold_height_above_m
    points = feet[contact]  # (M, 3)
    errors = np.full((len(points), 0), np.inf)
    boxes = [box for _, box in terrain.steppable_boxes()]
    boxes = [box for box in boxes if np.all(box.half_extents_xy - settings.foothold_margin_m > 0.0)]
    if boxes:
        centers = np.array([box.center[:2] for box in boxes])
        cos = np.cos([box.yaw for box in boxes])
        sin = np.sin([box.yaw for box in boxes])
        half = np.array([box.half_extents_xy for box in boxes]) - settings.foothold_margin_m
        tops = np.array([box.top_z for box in boxes])
        d = points[:, None, :2] - centers[None]  # (M, B, 2)
        local = np.stack([cos * d[..., 0] + sin * d[..., 1], -sin * d[..., 0] + cos * d[..., 1]], axis=-1)
        outside_xy = np.linalg.norm(np.maximum(np.abs(local) - half, 0.0), axis=-1)
        z = points[:, None, 2]
        outside_z = np.maximum.reduce([tops - below - z, z - tops - above, np.zeros_like(z - tops)])
        errors = np.hypot(outside_xy, outside_z)
    if terrain.ground_steppable:
        z = points[:, 2]
        ground = np.maximum.reduce(
            [terrain.ground_height - below - z, z - terrain.ground_height - above, np.zeros_like(z)]
        )
        errors = np.concatenate([errors, ground[:, None]], axis=1)
    per_foot = np.full(contact.shape, 0.0)
    per_foot[contact] = errors.min(axis=1) if errors.shape[1] else np.inf
    worst = float(per_foot.max())
    surfaces = f"{len(boxes)} steppable box tops" + (" and the ground" if terrain.ground_steppable else "")
    return _result(
        "foothold",
        (per_foot > 0.0).any(axis=1),
        worst,
        f"largest distance of a contact foot to an admissible foothold {worst:.4f} m ({surfaces}; "
        f"height band -{below:g}/+{above:g} m, edge margin {settings.foothold_margin_m:g} m)",
    )


def _check_joint_limits(joints: np.ndarray, robot: RobotModel, settings: ValidatorSettings) -> CheckResult:
    violation = np.maximum(robot.joint_lower - joints, joints - robot.joint_upper).max(axis=1)
    worst = float(violation.max())
    failing = violation > settings.joint_limit_tolerance_rad
    detail = ""
    if failing.any():
        i = int(np.flatnonzero(failing)[0])
        j = int(np.argmax(np.maximum(robot.joint_lower - joints[i], joints[i] - robot.joint_upper)))
        detail = f"; first: {robot.joint_names[j]} = {joints[i, j]:.4f} rad at sample {i}"
    return _result(
        "joint_limits",
        failing,
        worst,
        f"largest limit violation {max(worst, 0.0):.2e} rad "
        f"(allowed {settings.joint_limit_tolerance_rad:g} rad){detail}",
    )


def _quaternions_to_matrices(quaternions_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = (quaternions_xyzw / np.linalg.norm(quaternions_xyzw, axis=1, keepdims=True)).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=1,
    )


def _box_corners(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    return np.array([[(lower, upper)[bits >> axis & 1][axis] for axis in range(3)] for bits in range(8)])


def _torso_corners_base(robot: RobotModel) -> np.ndarray:
    """The 8 corners of a box in the base frame enclosing every torso shape, shape (8, 3) [m]."""
    corners = []
    for shape in robot.torso_shapes:
        aabb = shape.geometry.aabb_local  # computed when the model was loaded
        local = _box_corners(np.array(aabb.min_), np.array(aabb.max_))
        corners.append(local @ shape.placement_base.rotation.T + shape.placement_base.translation)
    stacked = np.concatenate(corners)
    return _box_corners(stacked.min(axis=0), stacked.max(axis=0))


def _check_torso(
    q: np.ndarray, robot: RobotModel, scenario: Scenario, settings: ValidatorSettings
) -> tuple[CheckResult, float]:
    terrain = scenario.terrain
    n = len(q)
    rotations = _quaternions_to_matrices(q[:, 3:7])
    corners = np.einsum("nij,kj->nki", rotations, _torso_corners_base(robot)) + q[:, None, :3]
    torso_lo, torso_hi = corners.min(axis=1), corners.max(axis=1)  # (N, 3) world AABB of the torso
    # Lower bounds of the distances: AABB to AABB per box, AABB bottom to the ground plane.
    bounds = [torso_lo[:, 2] - terrain.ground_height]
    obstacles: list[tuple[coal.CollisionGeometry, coal.Transform3s]] = [
        (coal.Halfspace(np.array([0.0, 0.0, 1.0]), terrain.ground_height), coal.Transform3s())
    ]
    for box in terrain.boxes:
        xy = box.corners_xy()
        box_lo = np.array([*xy.min(axis=0), box.bottom_z])
        box_hi = np.array([*xy.max(axis=0), box.top_z])
        gap = np.maximum(np.maximum(box_lo - torso_hi, torso_lo - box_hi), 0.0)
        bounds.append(np.linalg.norm(gap, axis=1))
        obstacles.append((coal.Box(*box.size), coal.Transform3s(box.rotation, np.array(box.center))))
    lower_bounds = np.stack(bounds, axis=1)  # (N, 1 + B)
    near = lower_bounds <= settings.torso_prefilter_m
    far = np.where(near, np.inf, lower_bounds)
    clearance, nearest = far.min(axis=1), far.argmin(axis=1)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    shapes = [(s.geometry, s.placement_base) for s in robot.torso_shapes]
    for i in np.flatnonzero(near.any(axis=1)):
        base = pin.SE3(rotations[i], q[i, :3])
        placed = []
        for geometry, placement in shapes:
            pose = base * placement
            placed.append((geometry, coal.Transform3s(pose.rotation, pose.translation)))
        for j in np.flatnonzero(near[i]):
            obstacle, obstacle_pose = obstacles[j]
            for geometry, pose in placed:
                result.clear()
                distance = coal.distance(geometry, pose, obstacle, obstacle_pose, request, result)
                if distance < clearance[i]:
                    clearance[i], nearest[i] = distance, j
    worst = float(clearance.min()) if n else math.inf
    failing = clearance < settings.torso_clearance_m
    detail = ""
    if failing.any():
        i = int(np.flatnonzero(failing)[0])
        j = int(nearest[i])
        detail = f"; first at sample {i}, " + ("the ground" if j == 0 else f"terrain.boxes[{j - 1}]")
    return (
        _result(
            "torso_collision",
            failing,
            worst,
            f"smallest torso distance to the terrain {worst:.4f} m "
            f"(required {settings.torso_clearance_m:g} m){detail}",
        ),
        worst,
    )


def _check_legs(
    q: np.ndarray, contact: np.ndarray, robot: RobotModel, scenario: Scenario, settings: ValidatorSettings
) -> tuple[CheckResult, float | None, dict[str, float]]:
    """The ``leg_clearance`` check, the smallest non-foot leg distance [m] and the distance per link group."""
    threshold = settings.min_leg_clearance
    profile = LegTerrainClearance(robot, scenario.terrain).profile(q, contact, exact_below=threshold)
    by_group = profile.by_group()
    worst = profile.min_non_foot
    if math.isnan(worst):
        return (
            CheckResult("leg_clearance", True, (), None, "no leg shape but the feet to measure"),
            None,
            by_group,
        )
    per_sample = profile.non_foot_per_sample()
    failing = per_sample < threshold
    detail = ""
    if failing.any():
        first, lowest = int(np.flatnonzero(failing)[0]), int(np.nanargmin(per_sample))
        detail = (
            f"; first at sample {first} ({_leg_detail(profile, first)}), "
            f"worst at sample {lowest} ({_leg_detail(profile, lowest)})"
        )
    groups = ", ".join(f"{name} {value:.4f}" for name, value in by_group.items() if name != "foot")
    swing = f"; swing feet {by_group['foot']:.4f} m (not held to it)" if "foot" in by_group else ""
    return (
        _result(
            "leg_clearance",
            failing,
            worst,
            f"smallest distance of a leg link to the terrain {worst:.4f} m (required {threshold:g} m; "
            f"by group {groups}){swing}{detail}",
        ),
        worst,
        by_group,
    )


def _leg_detail(profile: LegClearanceProfile, index: int) -> str:
    """Names the leg, link group and obstacle of a sample's smallest non-foot distance, and the distance."""
    distances = np.where(np.isnan(profile.distances[index]), np.inf, profile.distances[index])
    distances[:, LINK_GROUPS.index("foot")] = np.inf
    leg, group = np.unravel_index(int(np.argmin(distances)), distances.shape)
    obstacle = int(profile.nearest[index, leg, group])
    where = "the ground" if obstacle == GROUND else f"terrain.boxes[{obstacle}]"
    return f"{LEG_NAMES[leg]} {LINK_GROUPS[group]} {distances[leg, group]:.4g} m from {where}"


def _check_start(motion: Motion, scenario: Scenario, settings: ValidatorSettings) -> CheckResult:
    start = scenario.start
    distance = float(np.linalg.norm(motion.base_position[0] - start.position))
    yaw_error = angle_distance(yaw_of(motion.base_orientation[0]), start.yaw)
    ok = distance <= settings.start_position_tolerance_m and yaw_error <= settings.start_yaw_tolerance_rad
    return _result(
        "start",
        np.array([not ok]),
        distance,
        f"first torso position {distance:.4f} m from the start "
        f"(allowed {settings.start_position_tolerance_m:g} m), "
        f"heading error {yaw_error:.4f} rad (allowed {settings.start_yaw_tolerance_rad:g} rad)",
    )


def _check_goal(motion: Motion, scenario: Scenario) -> CheckResult:
    goal = scenario.goal
    distance = float(np.linalg.norm(motion.base_position[-1, :2] - goal.base.position[:2]))
    yaw_error = angle_distance(yaw_of(motion.base_orientation[-1]), goal.base.yaw)
    ok = distance <= goal.position_tolerance and yaw_error <= goal.yaw_tolerance
    failing = np.zeros(motion.n_samples, dtype=bool)
    failing[-1] = not ok
    return _result(
        "goal",
        failing,
        distance,
        f"last torso position {distance:.4f} m horizontally from the goal "
        f"(allowed {goal.position_tolerance:g} m), "
        f"heading error {yaw_error:.4f} rad (allowed {goal.yaw_tolerance:g} rad)",
    )


def _finite_or_none(value: float | None) -> float | None:
    return value if value is not None and math.isfinite(value) else None
