"""The planner's settings: every knob, its unit, its default and its range, in one frozen dataclass.

Settings come from three places, later ones winning: these defaults, the scenario's ``[planner]``
table, and the command line. Unknown keys, wrong types (a boolean is not a number) and values out of
their range are errors that name the key and the range.

Every setting has a range that bounds the work one plan can take (the plan service caps ``time_limit``
lower itself):

=================== ================== ==================================================
setting             range              why
=================== ================== ==================================================
planner             rrtconnect, rrt,   the OMPL planners cairn drives
                    rrtstar
seed                0 .. 2**31 - 2     OMPL's 32-bit seed (cairn's N is its N + 1)
pose_path_checks    1 .. 1 000 000     the pose-path search's work
stance_expansions   1 .. 200 000       the crawl search's work
attempts            1 .. 32
nlp_max_iterations  1 .. 10 000
time_limit          (0, 3600] s
foothold_resolution [0.01, 0.2] m      candidate footholds grow with its inverse square
stance_weight       [1, 10]
max_torso_tilt      (0, 0.35] rad      the NLP's tilt bound
torso_clearance     (0, 0.5] m
edge_margin         (0, 0.5] m
reach_forward       (0, 1] m
reach_lateral       (0, 1] m
swing_reach_forward (0, 1] m           at least reach_forward
leg_height_min      (0, 1] m           below leg_height_max
leg_height_max      (0, 1] m
base_height         (0, 1] m           between leg_height_min and leg_height_max
stride              [0.05, 1] m        the number of steps grows with its inverse
shift_duration      [0.1, 10] s
swing_duration      [0.1, 10] s
final_duration      [0.1, 10] s
swing_clearance     (0, 0.5] m
com_margin          [0.02, 0.2] m      at least the validator's 0.02 m
sample_dt           [0.005, 0.05] s    the motion's samples grow with its inverse
nlp_tolerance       [1e-10, 0.01]
path_resolution     [0.005, 0.5] m     the densified path and its checks grow with its inverse
final_stance        free, nominal      nominal adds at most four steps at the goal
=================== ================== ==================================================

The robot's dimensions (``robots.dimensions.PLANNER_SETTINGS``: the reach region, the stride, the swing
clearance, the edge margin and the foothold grid) have no default of their own:
:meth:`PlannerSettings.for_robot` takes them from the robot (:func:`robots.dimensions.robot_dimensions`), and
a scenario or the command line may override them as any setting.

``final_stance`` says where a travel plan leaves the feet: ``free`` (the default) where the crawl search's
goal stance has them (within the goal region, on the foothold grid); ``nominal`` at the nominal stance under
the goal pose, the same stance the crawl starts from at the start pose (``StanceSequencer.start_footholds``):
once the torso is at the goal, each foot more than 1 cm off it steps there, one at a time, each after the
usual shift of the centre of mass over the other three. Library primitives use it, so that a motion starts
and ends in the same stance relative to its torso and motions compose without foot jumps.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

from planner.errors import PlannerSettingsError
from planner.planners import PLANNERS
from robots.dimensions import PLANNER_SETTINGS, robot_dimensions
from robots.model import RobotModel, load_robot
from scenarios.limits import short_repr

FINAL_STANCES: tuple[str, ...] = ("free", "nominal")
"""The values of ``final_stance``: the crawl's goal stance as found, or squared up to the nominal stance."""
MAX_SEED = 2**31 - 2
"""The largest seed: OMPL takes a 32-bit seed and reads 0 as "do not reseed", so cairn's N is its N + 1."""
MAX_TIME_LIMIT_S = 3600.0
"""The largest ``time_limit`` of the library and the command line [s]; the plan service caps it lower."""
_INT_RANGES = {  # the largest value of each integer setting: bounds the work one plan can take
    "pose_path_checks": 1_000_000,
    "stance_expansions": 200_000,
    "attempts": 32,
    "nlp_max_iterations": 10_000,
}


class FloatRange(NamedTuple):
    """The allowed values of a float setting.

    Attributes:
        low: The smallest value; excluded when ``open_low``.
        high: The largest value (included).
        unit: The unit, for errors (empty when dimensionless).
        open_low: Whether ``low`` itself is excluded.
    """

    low: float
    high: float
    unit: str = ""
    open_low: bool = False

    def contains(self, value: float) -> bool:
        """Tells whether a finite value is in the range."""
        return (self.low < value if self.open_low else self.low <= value) and value <= self.high

    def __str__(self) -> str:
        text = f"{'(' if self.open_low else '['}{self.low:g}, {self.high:g}]"
        return f"{text} {self.unit}" if self.unit else text


FLOAT_RANGES: dict[str, FloatRange] = {
    "time_limit": FloatRange(0.0, MAX_TIME_LIMIT_S, "s", open_low=True),
    "foothold_resolution": FloatRange(0.01, 0.2, "m"),
    "stance_weight": FloatRange(1.0, 10.0),
    "max_torso_tilt": FloatRange(0.0, 0.35, "rad", open_low=True),
    "torso_clearance": FloatRange(0.0, 0.5, "m", open_low=True),
    "edge_margin": FloatRange(0.0, 0.5, "m", open_low=True),
    "reach_forward": FloatRange(0.0, 1.0, "m", open_low=True),
    "reach_lateral": FloatRange(0.0, 1.0, "m", open_low=True),
    "swing_reach_forward": FloatRange(0.0, 1.0, "m", open_low=True),
    "leg_height_min": FloatRange(0.0, 1.0, "m", open_low=True),
    "leg_height_max": FloatRange(0.0, 1.0, "m", open_low=True),
    "base_height": FloatRange(0.0, 1.0, "m", open_low=True),
    "stride": FloatRange(0.05, 1.0, "m"),
    "shift_duration": FloatRange(0.1, 10.0, "s"),
    "swing_duration": FloatRange(0.1, 10.0, "s"),
    "final_duration": FloatRange(0.1, 10.0, "s"),
    "swing_clearance": FloatRange(0.0, 0.5, "m", open_low=True),
    "com_margin": FloatRange(0.02, 0.2, "m"),
    "sample_dt": FloatRange(0.005, 0.05, "s"),
    "nlp_tolerance": FloatRange(1e-10, 1e-2),
    "path_resolution": FloatRange(0.005, 0.5, "m"),
}
"""The range of every float setting (the module docstring's table)."""
_NOTES = {"com_margin": " (at least the validator's 0.02 m)"}


@dataclass(frozen=True, kw_only=True)
class PlannerSettings:
    """Settings of the whole planning pipeline.

    Attributes:
        planner: The OMPL planner of the torso-pose path: ``rrtconnect``, ``rrt`` or ``rrtstar``.
        seed: Seed of every random choice (OMPL's sampler and path simplifier); attempt ``k`` after the
            first uses a seed derived from it (``planner.pipeline.attempt_seed``).
        time_limit: Wall-clock cap on the whole plan [s], at most 3600. An outer cap only: the work
            budgets below decide the result, so a seed plans the same on any machine unless the cap cuts
            it short (the failure then says so).
        pose_path_checks: Work budget of one pose-path search: torso poses OMPL may check (RRT* uses
            all of it, refining).
        stance_expansions: Work budget of one crawl search: steps it may test.
        attempts: Pose paths tried, each with a derived seed, before planning fails.
        foothold_resolution: Spacing of the crawl search's candidate footholds on the steppable tops [m] (a
            robot dimension).
        stance_weight: Weight of the crawl search's cost-to-go (weighted A*; 1 finds the cheapest crawl).
        max_torso_tilt: Largest roll and pitch the crawl gives the torso to follow the terrain's slope
            under it [rad], at most the NLP's 0.35 rad.
        torso_clearance: Distance the torso's collision shapes keep from every box in the pose path [m].
        edge_margin: Distance a foothold keeps from the edges of its top face [m] (a robot dimension).
        reach_forward: Semi-axis of a leg's reachable ellipse along the heading, about the standing
            foot position [m] (see ``planner.workspace``). This and the settings below to ``stride`` are the
            robot's reach region (:class:`robots.dimensions.ReachRegion`).
        reach_lateral: Semi-axis of a leg's reachable ellipse across the heading [m].
        swing_reach_forward: Semi-axis along the heading of the ellipse a swinging leg reaches at
            lift-off and touchdown, where it bears little weight [m], at least ``reach_forward``: used
            only where the ``reach_forward`` ellipse allows no step (a gap), and only while that leg's
            base-to-foothold height is at most the robot's ``swing_reach_height_max``.
        leg_height_min: Smallest base-to-foothold height a leg reaches [m].
        leg_height_max: Largest base-to-foothold height a leg reaches [m].
        base_height: Preferred height of the base over the footholds [m].
        stride: Largest advance of the torso per gait cycle (four steps) [m].
        shift_duration: Duration of a four-foot phase in which the torso shifts its weight [s].
        swing_duration: Duration of one leg's swing [s].
        final_duration: Duration of the last four-foot phase, settling at the goal [s].
        swing_clearance: Height of a swing foot over the highest terrain along its step [m] (a robot
            dimension).
        com_margin: Margin of the centre of mass inside the support polygon in the NLP [m]; above the
            validator's 2 cm so that the samples between knots keep it too.
        sample_dt: Time between two samples of the output motion [s], 0.005 to 0.05.
        nlp_max_iterations: IPOPT's iteration limit.
        nlp_tolerance: IPOPT's convergence tolerance.
        path_resolution: Spacing of the densified torso-pose path and of its motion checks [m].
        final_stance: Where a travel plan leaves the feet: ``free`` (the crawl's goal stance, the default)
            or ``nominal`` (every foot stepped to its nominal foothold under the goal pose, one at a time,
            after the torso reaches the goal; see the module docstring).
    """

    planner: str = "rrtconnect"
    seed: int = 0
    time_limit: float = 60.0
    pose_path_checks: int = 20000
    stance_expansions: int = 1500
    attempts: int = 4
    foothold_resolution: float
    stance_weight: float = 5.0
    max_torso_tilt: float = 0.25
    torso_clearance: float = 0.03
    edge_margin: float
    reach_forward: float
    reach_lateral: float
    swing_reach_forward: float
    leg_height_min: float
    leg_height_max: float
    base_height: float
    stride: float
    shift_duration: float = 0.6
    swing_duration: float = 0.6
    final_duration: float = 0.8
    swing_clearance: float
    com_margin: float = 0.03
    sample_dt: float = 0.04
    nlp_max_iterations: int = 500
    nlp_tolerance: float = 1e-6
    path_resolution: float = 0.02
    final_stance: str = "free"

    def __post_init__(self) -> None:
        if not isinstance(self.planner, str) or self.planner not in PLANNERS:
            raise PlannerSettingsError(
                f"planner: unknown planner {short_repr(self.planner)} (expected one of {', '.join(PLANNERS)})"
            )
        if not isinstance(self.final_stance, str) or self.final_stance not in FINAL_STANCES:
            expected = f"final_stance: expected one of {', '.join(FINAL_STANCES)}"
            raise PlannerSettingsError(f"{expected}, got {short_repr(self.final_stance)}")
        self._check_integer("seed", 0, MAX_SEED)
        for name, high in _INT_RANGES.items():
            self._check_integer(name, 1, high)
        for name, allowed in FLOAT_RANGES.items():
            self._check_float(name, allowed)
        if self.swing_reach_forward < self.reach_forward:
            raise PlannerSettingsError("swing_reach_forward: expected at least reach_forward")
        if self.leg_height_min >= self.leg_height_max:
            raise PlannerSettingsError("leg_height_min: expected less than leg_height_max")
        if not self.leg_height_min <= self.base_height <= self.leg_height_max:
            raise PlannerSettingsError("base_height: expected between leg_height_min and leg_height_max")

    @classmethod
    def for_robot(cls, robot: RobotModel | str, **settings: Any) -> PlannerSettings:
        """The settings of a robot: its dimensions (``PLANNER_SETTINGS``) and the other defaults.

        Args:
            robot: The robot, or its id.
            **settings: Settings to set instead (checked as every setting).

        Raises:
            RobotModelError: For an unknown robot id.
            PlannerSettingsError: For a bad setting.
        """
        model = load_robot(robot) if isinstance(robot, str) else robot
        dimensions = robot_dimensions(model)
        reach = dataclasses.asdict(dimensions.reach)
        robot_values = {
            name: reach[name] if name in reach else getattr(dimensions, name) for name in PLANNER_SETTINGS
        }
        return cls(**(robot_values | settings))

    def _check_integer(self, name: str, low: int, high: int) -> None:
        value = getattr(self, name)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise PlannerSettingsError(
                f"{name}: expected an integer in {low}..{high}, got {short_repr(value)}"
            )

    def _check_float(self, name: str, allowed: FloatRange) -> None:
        """Checks a float setting, storing an integer given for it as a float."""
        value = getattr(self, name)
        expected = f"{name}: expected a number in {allowed}{_NOTES.get(name, '')}"
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise PlannerSettingsError(f"{expected}, got {short_repr(value)}")
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the float range
            raise PlannerSettingsError(f"{expected}, got {short_repr(value)}") from None
        if not math.isfinite(number) or not allowed.contains(number):
            raise PlannerSettingsError(f"{expected}, got {short_repr(value)}")
        object.__setattr__(self, name, number)

    def replace(self, overrides: Mapping[str, Any], source: str = "settings") -> PlannerSettings:
        """Returns these settings with some fields replaced, each checked by name and type.

        Args:
            overrides: Field names and their new values (``None`` values are ignored).
            source: Where the overrides come from, for error messages (a scenario file, the CLI).

        Returns:
            The new settings.

        Raises:
            PlannerSettingsError: For an unknown key, a wrong type or a value out of range.
        """
        fields = {field.name: field for field in dataclasses.fields(self)}
        changes: dict[str, Any] = {}
        for key, value in overrides.items():
            if value is None:
                continue
            if key not in fields:
                raise PlannerSettingsError(
                    f"{source}: unknown planner setting {key!r} (expected one of {', '.join(sorted(fields))})"
                )
            kind = fields[key].type
            shown = short_repr(value)
            if kind == "float":
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise PlannerSettingsError(
                        f"{source}: {key}: expected a number in {FLOAT_RANGES[key]}, got {shown}"
                    )
            elif kind == "int":
                if isinstance(value, bool) or not isinstance(value, int):
                    raise PlannerSettingsError(f"{source}: {key}: expected an integer, got {shown}")
            elif kind == "str" and not isinstance(value, str):
                raise PlannerSettingsError(f"{source}: {key}: expected a string, got {shown}")
            changes[key] = value
        try:
            return dataclasses.replace(self, **changes)
        except PlannerSettingsError as error:
            raise PlannerSettingsError(f"{source}: {error}") from error

    def to_dict(self) -> dict[str, Any]:
        """The settings as a JSON-able dict."""
        return dataclasses.asdict(self)
