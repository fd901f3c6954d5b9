"""The planner's settings: every knob, its unit and its default, in one frozen dataclass.

Settings come from three places, later ones winning: these defaults, the scenario's ``[planner]``
table, and the command line. Unknown keys and wrong types are errors that name the key.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from planner.errors import PlannerSettingsError

PLANNERS: tuple[str, ...] = ("rrtconnect", "rrt", "rrtstar")
MAX_SEED = 2**31 - 2
"""The largest seed: OMPL takes a 32-bit seed and reads 0 as "do not reseed", so cairn's N is its N + 1."""
_INT_RANGES = {  # the largest value of each integer setting: bounds the work one plan can take
    "pose_path_checks": 1_000_000,
    "stance_expansions": 200_000,
    "attempts": 32,
    "nlp_max_iterations": 10_000,
}


@dataclass(frozen=True)
class PlannerSettings:
    """Settings of the whole planning pipeline.

    Attributes:
        planner: The OMPL planner of the torso-pose path: ``rrtconnect``, ``rrt`` or ``rrtstar``.
        seed: Seed of every random choice (OMPL's sampler and path simplifier); attempt ``k`` after the
            first uses a seed derived from it (``planner.pipeline.attempt_seed``).
        time_limit: Wall-clock cap on the whole plan [s]. An outer cap only: the work budgets below decide
            the result, so a seed plans the same on any machine unless the cap cuts it short (the
            failure then says so).
        pose_path_checks: Work budget of one pose-path search: torso poses OMPL may check (RRT* uses
            all of it, refining).
        stance_expansions: Work budget of one crawl search: steps it may test.
        attempts: Pose paths tried, each with a derived seed, before planning fails.
        foothold_resolution: Spacing of the crawl search's candidate footholds on the steppable tops [m].
        stance_weight: Weight of the crawl search's cost-to-go (weighted A*; 1 finds the cheapest crawl).
        max_torso_tilt: Largest roll and pitch the crawl gives the torso to follow the terrain's slope
            under it [rad], at most the NLP's 0.35 rad.
        torso_clearance: Distance the torso's collision shapes keep from every box in the pose path [m].
        edge_margin: Distance a foothold keeps from the edges of its top face [m].
        reach_forward: Semi-axis of a leg's reachable ellipse along the heading, about the standing
            foot position [m] (see ``planner.workspace``).
        reach_lateral: Semi-axis of a leg's reachable ellipse across the heading [m].
        leg_height_min: Smallest base-to-foothold height a leg reaches [m].
        leg_height_max: Largest base-to-foothold height a leg reaches [m].
        base_height: Preferred height of the base over the footholds [m].
        stride: Largest advance of the torso per gait cycle (four steps) [m].
        shift_duration: Duration of a four-foot phase in which the torso shifts its weight [s].
        swing_duration: Duration of one leg's swing [s].
        final_duration: Duration of the last four-foot phase, settling at the goal [s].
        swing_clearance: Height of a swing foot over the highest terrain along its step [m].
        com_margin: Margin of the centre of mass inside the support polygon in the NLP [m]; above the
            validator's 2 cm so that the samples between knots keep it too.
        sample_dt: Time between two samples of the output motion [s], at most 0.05.
        nlp_max_iterations: IPOPT's iteration limit.
        nlp_tolerance: IPOPT's convergence tolerance.
        path_resolution: Spacing of the densified torso-pose path and of its motion checks [m].
    """

    planner: str = "rrtconnect"
    seed: int = 0
    time_limit: float = 60.0
    pose_path_checks: int = 20000
    stance_expansions: int = 1500
    attempts: int = 4
    foothold_resolution: float = 0.05
    stance_weight: float = 5.0
    max_torso_tilt: float = 0.25
    torso_clearance: float = 0.03
    edge_margin: float = 0.05
    reach_forward: float = 0.26
    reach_lateral: float = 0.17
    leg_height_min: float = 0.35
    leg_height_max: float = 0.55
    base_height: float = 0.50
    stride: float = 0.36
    shift_duration: float = 0.6
    swing_duration: float = 0.6
    final_duration: float = 0.8
    swing_clearance: float = 0.08
    com_margin: float = 0.03
    sample_dt: float = 0.04
    nlp_max_iterations: int = 500
    nlp_tolerance: float = 1e-6
    path_resolution: float = 0.02

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise PlannerSettingsError(
                f"planner: unknown planner {self.planner!r} (expected one of {', '.join(PLANNERS)})"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_SEED:
            raise PlannerSettingsError(f"seed: expected an integer in 0..{MAX_SEED}, got {self.seed!r}")
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.type == "float" and (not math.isfinite(value) or value <= 0.0):
                raise PlannerSettingsError(f"{field.name}: expected a positive number, got {value!r}")
        if self.sample_dt > 0.05:
            raise PlannerSettingsError(f"sample_dt: expected at most 0.05 s, got {self.sample_dt}")
        if self.leg_height_min >= self.leg_height_max:
            raise PlannerSettingsError("leg_height_min: expected less than leg_height_max")
        if not self.leg_height_min <= self.base_height <= self.leg_height_max:
            raise PlannerSettingsError("base_height: expected between leg_height_min and leg_height_max")
        if self.com_margin < 0.02:
            raise PlannerSettingsError("com_margin: expected at least the validator's 0.02 m")
        for name, high in _INT_RANGES.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= high:
                raise PlannerSettingsError(f"{name}: expected an integer in 1..{high}, got {value!r}")
        if not 0.01 <= self.foothold_resolution <= 0.2:
            raise PlannerSettingsError(
                f"foothold_resolution: expected 0.01 to 0.2 m, got {self.foothold_resolution}"
            )
        if not self.max_torso_tilt <= 0.35:
            raise PlannerSettingsError(
                f"max_torso_tilt: expected at most 0.35 rad, got {self.max_torso_tilt}"
            )
        if not 1.0 <= self.stance_weight <= 10.0:
            raise PlannerSettingsError(f"stance_weight: expected 1 to 10, got {self.stance_weight}")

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
            if kind == "float":
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise PlannerSettingsError(f"{source}: {key}: expected a number, got {value!r}")
                value = float(value)
            elif kind == "int":
                if isinstance(value, bool) or not isinstance(value, int):
                    raise PlannerSettingsError(f"{source}: {key}: expected an integer, got {value!r}")
            elif kind == "str" and not isinstance(value, str):
                raise PlannerSettingsError(f"{source}: {key}: expected a string, got {value!r}")
            changes[key] = value
        try:
            return dataclasses.replace(self, **changes)
        except PlannerSettingsError as error:
            raise PlannerSettingsError(f"{source}: {error}") from error

    def to_dict(self) -> dict[str, Any]:
        """The settings as a JSON-able dict."""
        return dataclasses.asdict(self)
