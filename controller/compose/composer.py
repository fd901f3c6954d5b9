"""The trajectory composer: library motions, aligned and joined into one offline trajectory for the MPC.

For each motion of a composition, in order (Bjelonic et al. 2022, section 6):

1. **align**: a ``relative`` motion with ``align = "previous"`` is moved by the planar transform and height
   offset that maps its first torso pose onto the previous motion's last one (the first motion: onto where
   the robot stands); ``align = "world"`` keeps a motion where it was planned (a ``world`` motion may only
   be kept where it was planned);
2. **check**: the aligned motion is validated on the run's terrain (``library.validator``): footholds on
   steppable tops, the torso clear of the terrain, the COM inside the support polygon; a motion that fails
   is refused before anything moves;
3. **join**: the junction from where the robot is to the motion's first sample is bridged by the step's
   strategy, ``none`` (the motions concatenated), ``time`` (the last state held for ``transition_time``),
   ``reposition`` (a repositioning gait planned on the terrain, one foot at a time, validated) or ``auto``
   (each of those tried, the first that passes in that order taken: the one that adds least);
4. **cost**: each candidate is evaluated with one MPC iteration over the horizon that spans the junction
   (:mod:`controller.compose.junction_cost`) against the cost of a continuous junction into the same
   motion; when no allowed strategy passes, the composition is refused, naming the junction and the costs.

:func:`compose` returns the composed motion, its parts and junctions (:class:`ComposedMotion`); it runs no
simulation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from cairn.errors import CairnError
from controller.compose.alignment import PlanarTransform, TorsoPose, align_motion, torso_pose
from controller.compose.junction_cost import JunctionCost, evaluate_junction, threshold
from controller.compose.pieces import concatenate, hold, window
from controller.control.mpc import MpcSolution
from controller.control.mpc_problem import MpcSettings
from controller.errors import ControllerInputError
from library.motion import Motion
from library.validator import validate_motion
from robots.model import RobotModel
from robots.rotations import yaw_of
from scenarios.composition import DEFAULT_TRANSITION_TIME_S, Composition
from scenarios.model import BasePose, Goal, Scenario
from scenarios.task import Task

__all__ = [
    "AUTO_ORDER",
    "Candidate",
    "ComposedMotion",
    "CompositionRefusedError",
    "Junction",
    "Part",
    "RepositionPlanner",
    "Stance",
    "compose",
]

AUTO_ORDER: tuple[str, ...] = ("none", "time", "reposition")
"""The strategies ``auto`` tries, in order of what they add (nothing, a held pose, steps); it takes the first
that passes. Cost alone would not do: the horizon of a held or repositioning transition tracks a still pose
for its first part, so it always costs less than going straight on, also where going on is fine."""

CONTINUOUS_POSITION_M = 0.005
"""A junction whose torso and feet meet within this [m] (and heading within 0.01 rad) is continuous."""

_CONTINUOUS_YAW_RAD = 0.01
_EVALUATION_HORIZON_MARGIN_S = 0.25  # reference kept past the MPC's horizon [s]

RepositionPlanner = Callable[[Scenario], Motion]
"""Plans a reposition task (``scenarios.task.Task`` of kind ``reposition``) on a scenario: a validated
motion, or a raised ``CairnError`` naming why not."""


class CompositionRefusedError(ControllerInputError):
    """A composition that cannot run: a motion misses the terrain, or no strategy passes a junction."""


@dataclass(frozen=True)
class Stance:
    """Where the robot stands: its configuration and feet, at rest.

    Attributes:
        configuration: Pinocchio's configuration (19,): torso position, quaternion x y z w, joints.
        foot_positions: The foot frames in the motions' ``feet`` order, world frame [m], (4, 3).
    """

    configuration: np.ndarray
    foot_positions: np.ndarray

    def __post_init__(self) -> None:
        q = np.array(self.configuration, dtype=float)
        feet = np.array(self.foot_positions, dtype=float)
        if (
            q.shape != (19,)
            or feet.shape != (4, 3)
            or not (np.all(np.isfinite(q)) and np.all(np.isfinite(feet)))
        ):
            raise ControllerInputError(
                f"Stance: expected a finite configuration (19,) and feet (4, 3), got {q.shape} and "
                f"{feet.shape}"
            )
        q.flags.writeable = False
        feet.flags.writeable = False
        object.__setattr__(self, "configuration", q)
        object.__setattr__(self, "foot_positions", feet)

    @classmethod
    def of(cls, motion: Motion, index: int, robot: RobotModel) -> Stance:
        """The stance of a motion's sample."""
        return cls(motion.configuration(index, robot), motion.foot_positions[index])

    @property
    def torso(self) -> TorsoPose:
        """The torso's position and heading."""
        return TorsoPose(tuple(self.configuration[:3]), yaw_of(self.configuration[3:7]))


@dataclass(frozen=True)
class Candidate:
    """One strategy tried at a junction.

    Attributes:
        strategy: ``none``, ``time`` or ``reposition``.
        cost: Its MPC iteration, or ``None`` when the strategy could not be built (``reason`` says why).
        passed: Whether it passed.
        added_s: The time it adds before the next motion [s].
        reason: Why it did not pass (empty when it did).
    """

    strategy: str
    cost: JunctionCost | None
    passed: bool
    added_s: float
    reason: str = ""

    def to_dict(self) -> dict[str, object]:
        """JSON-able values."""
        return {
            "strategy": self.strategy,
            "cost": None if self.cost is None else self.cost.to_dict(),
            "passed": self.passed,
            "added_s": round(self.added_s, 4),
            "reason": self.reason,
        }


@dataclass(frozen=True)
class Junction:
    """Where the robot goes into a motion of the composition.

    Attributes:
        index: The composition step it leads into (0: from where the robot stands into the first motion).
        into: The motion's reference.
        time_s: When the bridge starts in the composed motion [s] (the previous part's end).
        motion_start_s: When the motion starts in the composed motion [s].
        torso_gap_m: The horizontal torso distance between the two sides [m].
        height_gap_m: Their torso height difference [m].
        yaw_gap_rad: Their heading difference [rad].
        foot_gap_m: The largest foot distance between the two sides [m].
        requested: The composition's transition (``auto`` included).
        strategy: The strategy taken.
        baseline: The cost of a continuous junction into the motion.
        threshold: The highest cost that passes.
        candidates: The strategies tried, in order, up to the first that passed.
        solution: The MPC's solution of the taken strategy's iteration (for the plot), or ``None``.
    """

    index: int
    into: str
    time_s: float
    motion_start_s: float
    torso_gap_m: float
    height_gap_m: float
    yaw_gap_rad: float
    foot_gap_m: float
    requested: str
    strategy: str
    baseline: JunctionCost
    threshold: float
    candidates: tuple[Candidate, ...]
    solution: MpcSolution | None = dataclasses.field(default=None, compare=False, repr=False)

    @property
    def cost(self) -> JunctionCost:
        """The taken strategy's cost."""
        return next(c.cost for c in self.candidates if c.strategy == self.strategy and c.cost is not None)

    def to_dict(self) -> dict[str, object]:
        """JSON-able values (the run report's ``composition.junctions``)."""
        return {
            "index": self.index,
            "into": self.into,
            "time_s": round(self.time_s, 4),
            "motion_start_s": round(self.motion_start_s, 4),
            "gap": {
                "torso_m": round(self.torso_gap_m, 4),
                "height_m": round(self.height_gap_m, 4),
                "yaw_rad": round(self.yaw_gap_rad, 4),
                "feet_m": round(self.foot_gap_m, 4),
            },
            "requested": self.requested,
            "strategy": self.strategy,
            "cost": self.cost.to_dict(),
            "baseline": self.baseline.to_dict(),
            "threshold": round(self.threshold, 4),
            "candidates": [c.to_dict() for c in self.candidates],
        }


@dataclass(frozen=True)
class Part:
    """A piece of the composed motion.

    Attributes:
        kind: ``motion``, ``hold`` or ``reposition``.
        label: The motion's reference, or what the bridge leads into.
        start_s: Its start in the composed motion [s].
        end_s: Its end [s].
        transform: How a ``motion`` part was moved (identity for the others).
    """

    kind: str
    label: str
    start_s: float
    end_s: float
    transform: PlanarTransform = dataclasses.field(default_factory=PlanarTransform)


@dataclass(frozen=True)
class ComposedMotion:
    """A composition, composed.

    Attributes:
        name: The composition's name.
        motion: The composed motion (frame ``world``, on the run's terrain).
        parts: Its pieces in order.
        junctions: One per composition step.
        goal: The torso pose the composed motion ends at (what the run is judged against).
    """

    name: str
    motion: Motion
    parts: tuple[Part, ...]
    junctions: tuple[Junction, ...]
    goal: TorsoPose

    @property
    def motion_references(self) -> tuple[str, ...]:
        """The library references of the composed motions, in order."""
        return tuple(part.label for part in self.parts if part.kind == "motion")

    def to_dict(self) -> dict[str, object]:
        """JSON-able summary (the run report's ``composition``)."""
        return {
            "name": self.name,
            "duration_s": round(self.motion.duration, 4),
            "goal": {"position": [round(v, 4) for v in self.goal.position], "yaw": round(self.goal.yaw, 4)},
            "parts": [
                {"kind": p.kind, "label": p.label, "start_s": round(p.start_s, 4), "end_s": round(p.end_s, 4)}
                for p in self.parts
            ],
            "junctions": [j.to_dict() for j in self.junctions],
        }

    def goal_scenario(
        self, scenario: Scenario, position_tolerance: float = 0.1, yaw_tolerance: float = 0.2
    ) -> Scenario:
        """The run's scenario with the composed start and goal: what a run of the composition is judged by."""
        start = self.motion.base_position[0]
        start_yaw = torso_pose(self.motion, 0).yaw
        goal = Goal(BasePose(*self.goal.position, self.goal.yaw), position_tolerance, yaw_tolerance)
        return dataclasses.replace(
            scenario, start=BasePose(*start, start_yaw), goal=goal, source=scenario.source, text=None
        )


def compose(
    composition: Composition,
    motions: Sequence[Motion],
    scenario: Scenario,
    robot: RobotModel,
    *,
    initial: Stance | None = None,
    reposition: RepositionPlanner | None = None,
    settings: MpcSettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> ComposedMotion:
    """Composes library motions into one trajectory on a scenario's terrain.

    Args:
        composition: The composition (its steps, in order).
        motions: The library motions of its steps, one per step, fetched.
        scenario: The run's scenario: its terrain, and its start (where the robot stands when ``initial``
            is ``None``).
        robot: The robot model.
        initial: Where the robot stands; ``None``: standing as the first motion begins, at the scenario's
            start (the first motion aligned onto it when relative).
        reposition: Plans repositioning gaits; ``None`` refuses ``reposition`` (``auto`` then skips it).
        settings: The MPC's settings for the junction costs; the defaults when ``None``.
        progress: Called with a line per junction evaluated.

    Returns:
        The composed motion.

    Raises:
        CompositionRefusedError: Naming the step and why (a world motion aligned, a motion off the terrain,
            no strategy passing a junction, a reposition that could not be planned).
        ControllerInputError: For motions that do not match the composition or each other.
    """
    if len(motions) != len(composition.steps):
        raise ControllerInputError(
            f"the composition has {len(composition.steps)} motions, {len(motions)} were given"
        )
    report = progress or (lambda line: None)
    pieces: list[Motion] = []
    kinds: list[tuple[str, str, PlanarTransform]] = []
    junctions: list[Junction] = []
    here = initial
    end_pose = (
        TorsoPose(tuple(scenario.start.position), scenario.start.yaw) if initial is None else initial.torso
    )
    for index, (step, motion) in enumerate(zip(composition.steps, motions, strict=True)):
        label = f"motions[{index}] ({step.motion})"
        if motion.robot != robot.robot_id:
            raise ControllerInputError(
                f"{label} is for robot {motion.robot!r}, the run's is {robot.robot_id!r}"
            )
        transform = _placement(step.align, motion, end_pose, here, label)
        aligned = align_motion(motion, transform, name=motion.name)
        _check_on_terrain(aligned, scenario, robot, label)
        if here is None:  # standing as the first motion begins
            here = Stance.of(aligned, 0, robot)
        junction, bridge = _join(index, step, aligned, here, pieces, scenario, robot, reposition, settings)
        report(
            f"junction {index} into {step.motion}: {junction.strategy} (cost {junction.cost.cost:.1f}, "
            f"continuous {junction.baseline.cost:.1f}, threshold {junction.threshold:.1f})"
        )
        if bridge is not None:
            pieces.append(bridge[1])
            kinds.append((bridge[0], f"into {step.motion}", PlanarTransform()))
        pieces.append(aligned)
        kinds.append(("motion", step.motion, transform))
        junctions.append(junction)
        here = Stance.of(aligned, -1, robot)
        end_pose = torso_pose(aligned, -1)
    joined, starts = concatenate(pieces, composition.name)
    parts = tuple(
        Part(kind, label, start, start + piece.duration, transform)
        for (kind, label, transform), start, piece in zip(kinds, starts, pieces, strict=True)
    )
    motion_parts = [i for i, part in enumerate(parts) if part.kind == "motion"]
    placed = []
    for junction, part_index in zip(junctions, motion_parts, strict=True):
        bridge_start = (
            parts[part_index - 1].start_s if junction.strategy != "none" else parts[part_index].start_s
        )
        placed.append(
            dataclasses.replace(
                junction, time_s=float(bridge_start), motion_start_s=parts[part_index].start_s
            )
        )
    return ComposedMotion(composition.name, joined, parts, tuple(placed), torso_pose(joined, -1))


def _placement(
    align: str, motion: Motion, end_pose: TorsoPose, here: Stance | None, label: str
) -> PlanarTransform:
    """How a motion is moved: its first torso pose onto ``end_pose`` (x, y, yaw).

    The height offset puts the motion's first footholds at the height of the robot's feet (their mean
    heights matched), not its torso at the torso's height: two plans on the same ground may hold the torso
    a few centimetres apart, and the feet must land on the ground. The torso's height difference is left to
    the junction. Without a stance (standing at the scenario's start) the torso heights are matched.
    """
    if align == "world":
        return PlanarTransform()
    if motion.frame != "relative":
        raise CompositionRefusedError(
            f"{label} was planned in the world frame (tied to the terrain of scenario "
            f"{motion.scenario!r}), so it cannot be moved onto the previous motion: use "
            'align = "world" for it'
        )
    transform = PlanarTransform.between(torso_pose(motion, 0), end_pose)
    if here is None:
        return transform
    height = float(np.mean(here.foot_positions[:, 2]) - np.mean(motion.foot_positions[0, :, 2]))
    return dataclasses.replace(transform, z=height)


def _check_on_terrain(motion: Motion, scenario: Scenario, robot: RobotModel, label: str) -> None:
    """Validates an aligned motion on the run's terrain from its own start to its own end."""
    start, end = torso_pose(motion, 0), torso_pose(motion, -1)
    local = dataclasses.replace(
        scenario,
        name=scenario.name,
        start=BasePose(*start.position, start.yaw),
        goal=Goal(BasePose(*end.position, end.yaw), 0.05, 0.05),
        task=Task(),
        text=None,
    )
    report = validate_motion(motion, local, robot)
    if not report.valid:
        raise CompositionRefusedError(
            f"{label}, placed where it would run, is not statically stable on the terrain of scenario "
            f"{scenario.name!r}: {report.summary()}"
        )


def _join(
    index: int,
    step,
    aligned: Motion,
    here: Stance,
    pieces: list[Motion],
    scenario: Scenario,
    robot: RobotModel,
    reposition: RepositionPlanner | None,
    settings: MpcSettings | None,
) -> tuple[Junction, tuple[str, Motion] | None]:
    """Evaluates the step's strategies at the junction into ``aligned`` and picks one."""
    settings = settings or MpcSettings.for_robot(robot)
    until = settings.horizon_s + _EVALUATION_HORIZON_MARGIN_S
    terrain = scenario.terrain
    target = Stance.of(aligned, 0, robot)
    gap = _gap(here, target)
    head = window(aligned, until)
    baseline, _ = evaluate_junction(head, target.configuration, robot, terrain, settings)
    limit = threshold(baseline)
    continuous = gap[0] <= CONTINUOUS_POSITION_M and abs(gap[1]) <= CONTINUOUS_POSITION_M
    continuous = continuous and gap[2] <= _CONTINUOUS_YAW_RAD and gap[3] <= CONTINUOUS_POSITION_M
    requested = step.transition
    strategies = AUTO_ORDER if requested == "auto" else (requested,)
    previous = pieces[-1] if pieces else None
    candidates: list[Candidate] = []
    bridges: dict[str, tuple[str, Motion] | None] = {}
    solutions: dict[str, MpcSolution | None] = {}
    for strategy in strategies:
        try:
            bridge = _bridge(
                strategy, step, here, target, previous, aligned, scenario, robot, reposition, continuous
            )
        except CompositionRefusedError as error:
            candidates.append(Candidate(strategy, None, False, 0.0, str(error)))
            continue
        except CairnError as error:  # the planner's (its errors are CairnErrors of another package)
            candidates.append(Candidate(strategy, None, False, 0.0, f"no repositioning gait: {error}"))
            continue
        reference = head if bridge is None else concatenate([bridge[1], head], "junction")[0]
        added = 0.0 if bridge is None else bridge[1].duration + float(head.t[1] - head.t[0])
        cost, solution = evaluate_junction(
            window(reference, until), here.configuration, robot, terrain, settings
        )
        passed = cost.passes(baseline)
        reason = (
            ""
            if passed
            else (
                f"cost {cost.cost:.1f} over the threshold {limit:.1f}"
                if cost.solved
                else f"OSQP: {cost.status}"
            )
        )
        candidates.append(Candidate(strategy, cost, passed, added, reason))
        bridges[strategy], solutions[strategy] = bridge, solution
        if passed:  # the first that passes is taken: the later ones are not built (nor planned)
            break
    passing = [c for c in candidates if c.passed]
    if not passing:
        tried = "; ".join(
            f"{c.strategy}: {c.reason}" + ("" if c.cost is None else f" (cost {c.cost.cost:.1f})")
            for c in candidates
        )
        raise CompositionRefusedError(
            f"junction {index} into motions[{index}] ({step.motion}) passes with no allowed strategy: "
            f"the robot is {gap[0]:.3f} m, {gap[1]:+.3f} m in height and {gap[2]:.3f} rad from the "
            f"motion's start, its feet up to {gap[3]:.3f} m from the motion's first footholds; "
            f"the continuous junction costs {baseline.cost:.1f}, the threshold is {limit:.1f}; {tried}"
        )
    # The first that passes, in AUTO_ORDER: a held or repositioning transition's horizon tracks a still pose
    # and so always costs less than going straight on; cost decides whether a strategy passes, the order
    # (the time and the steps it adds) which passing one is taken.
    chosen = passing[-1]
    junction = Junction(
        index=index,
        into=step.motion,
        time_s=0.0,
        motion_start_s=0.0,
        torso_gap_m=gap[0],
        height_gap_m=gap[1],
        yaw_gap_rad=gap[2],
        foot_gap_m=gap[3],
        requested=requested,
        strategy=chosen.strategy,
        baseline=baseline,
        threshold=limit,
        candidates=tuple(candidates),
        solution=solutions[chosen.strategy],
    )
    return junction, bridges[chosen.strategy]


def _gap(here: Stance, target: Stance) -> tuple[float, float, float, float]:
    distance, yaw = here.torso.distance_to(target.torso)
    height = target.torso.position[2] - here.torso.position[2]
    feet = float(np.max(np.linalg.norm(target.foot_positions - here.foot_positions, axis=1)))
    return distance, float(height), yaw, feet


def _bridge(
    strategy: str,
    step,
    here: Stance,
    target: Stance,
    previous: Motion | None,
    aligned: Motion,
    scenario: Scenario,
    robot: RobotModel,
    reposition: RepositionPlanner | None,
    continuous: bool,
) -> tuple[str, Motion] | None:
    """The motion bridging a junction by a strategy (``None`` for ``none``)."""
    if strategy == "none":
        return None
    if strategy == "time":
        duration = step.transition_time if step.transition_time is not None else DEFAULT_TRANSITION_TIME_S
        source = previous if previous is not None else aligned
        index = -1 if previous is not None else 0
        held = hold(source, index, duration, name="hold")
        if previous is None:  # standing where the robot is, not on the motion's first sample
            joints = np.empty(12)
            joints[aligned.joint_order(robot)] = here.configuration[7:]
            count = held.n_samples
            held = dataclasses.replace(
                held,
                base_position=np.repeat(here.configuration[None, :3], count, axis=0),
                base_orientation=np.repeat(here.configuration[None, 3:7], count, axis=0),
                joint_positions=np.repeat(joints[None], count, axis=0),
                foot_positions=np.repeat(here.foot_positions[None], count, axis=0),
                contact=np.ones((count, 4), dtype=bool),
            )
        return "hold", held
    if reposition is None:
        raise CompositionRefusedError("no planner to plan a repositioning gait (reposition is not available)")
    if continuous:
        raise CompositionRefusedError("the junction is continuous: there is nothing to reposition")
    start, goal = here.torso, target.torso
    task = Task(
        kind="reposition",
        frame="world",
        feet_start=tuple(tuple(float(v) for v in foot) for foot in here.foot_positions),
        feet_goal=tuple(tuple(float(v) for v in foot) for foot in target.foot_positions),
    )
    request = dataclasses.replace(
        scenario,
        name="reposition",
        description=f"reposition into {step.motion}",
        start=BasePose(*start.position, start.yaw),
        goal=Goal(BasePose(*goal.position, goal.yaw), 0.02, 0.05),
        task=task,
        disturbances=(),
        text=None,
    )
    return "reposition", reposition(request)
