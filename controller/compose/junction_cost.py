"""The cost of a junction between two motions: one MPC iteration over the horizon that spans it.

From the robot standing as the first motion ends (its last sample, at rest), the MPC plans one horizon
(``MpcSettings.horizon_s``, 1 s) of the composed reference after the junction: the transition (nothing, a
held pose, a repositioning gait) followed by the next motion. The QP's tracking cost at its solution (the
sum of its cost terms, :meth:`~controller.control.mpc_problem.MpcQP.cost_terms`: 0 for a trajectory on the
reference) says how hard the junction is for the MPC; its primal residual says whether the linearized
constraints could be met. The same iteration from the next motion's own first sample is the cost of a
*continuous* junction into that motion, the baseline: a junction passes when

    cost <= JUNCTION_COST_RATIO * baseline + JUNCTION_COST_FLOOR

and OSQP solved it. Nothing moves: the evaluation runs on the planned terrain, before execution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.control.mpc import MpcController, MpcSolution
from controller.control.mpc_problem import MpcSettings
from controller.control.reference import MotionReference
from controller.state import RobotState
from library.motion import Motion
from robots.model import RobotModel
from scenarios.terrain import Terrain

__all__ = [
    "JUNCTION_COST_FLOOR",
    "JUNCTION_COST_RATIO",
    "JunctionCost",
    "evaluate_junction",
]

JUNCTION_COST_RATIO = 4.0
"""A junction passes when its cost is at most this many times the cost of a continuous junction into the
same motion (plus :data:`JUNCTION_COST_FLOOR`). Measured on a planned 0.5 m walk on flat ground, whose
continuous junction costs 21.5 (docs/composition.md): the whole robot standing 2 cm behind the walk's start
costs 2.7 times that (passes), 5 cm 10.6 times, 10 cm 38 times, the walk's own end stance (feet up to
13 cm off) 21.5 times (refused: those need a repositioning gait)."""

JUNCTION_COST_FLOOR = 50.0
"""An absolute allowance on the cost (dimensionless, the MPC's weights), so that a junction into a motion
whose continuous junction costs almost nothing is not refused for a negligible difference."""


@dataclass(frozen=True)
class JunctionCost:
    """One MPC iteration across a junction.

    Attributes:
        cost: The QP's tracking cost at its solution (the sum of ``terms``), dimensionless.
        state_tracking: The torso, joint and velocity tracking term.
        swing_foot: The swing feet's term.
        force: The contact forces' term.
        joint_velocity: The joint velocities' term.
        primal_residual: OSQP's primal residual (scaled rows: m, rad, m/s, body weights).
        status: OSQP's status.
        iterations: OSQP's iterations.
        solved: Whether OSQP solved it (the MPC would use the iterate).
    """

    cost: float
    state_tracking: float
    swing_foot: float
    force: float
    joint_velocity: float
    primal_residual: float
    status: str
    iterations: int
    solved: bool

    def to_dict(self) -> dict[str, object]:
        """The cost as JSON-able values."""
        return {
            "cost": round(self.cost, 4),
            "terms": {
                "state_tracking": round(self.state_tracking, 4),
                "swing_foot": round(self.swing_foot, 4),
                "force": round(self.force, 4),
                "joint_velocity": round(self.joint_velocity, 4),
            },
            "primal_residual": float(f"{self.primal_residual:.3g}"),
            "status": self.status,
            "iterations": self.iterations,
            "solved": self.solved,
        }

    def passes(self, baseline: JunctionCost) -> bool:
        """Whether a junction of this cost passes against the continuous junction's ``baseline``."""
        return self.solved and self.cost <= threshold(baseline)


def threshold(baseline: JunctionCost) -> float:
    """The highest cost that passes against a continuous junction's cost."""
    return JUNCTION_COST_RATIO * baseline.cost + JUNCTION_COST_FLOOR


def evaluate_junction(
    reference: Motion,
    configuration: np.ndarray,
    robot: RobotModel,
    terrain: Terrain,
    settings: MpcSettings | None = None,
) -> tuple[JunctionCost, MpcSolution | None]:
    """One MPC iteration at the start of ``reference`` from the robot at rest in ``configuration``.

    Args:
        reference: The composed reference from the junction on (its time 0 is the junction).
        configuration: The robot's configuration at the junction (Pinocchio's, (19,)), at rest.
        robot: The robot model.
        terrain: The planned terrain.
        settings: The MPC's settings; the defaults when ``None``.

    Returns:
        The cost, and the MPC's solution (``None`` when OSQP did not solve it), for plots.
    """
    mpc = MpcController(
        MotionReference(reference, robot), robot, terrain, settings, keep_solutions_every_s=None
    )
    measured = RobotState(time=0.0, q=np.asarray(configuration, dtype=float), v=np.zeros(robot.model.nv))
    qp, result, solution = mpc.evaluate(measured)
    z = qp.scale * result.x if result.x is not None else np.zeros(qp.n)
    terms = qp.cost_terms(z)
    solved = solution is not None
    return (
        JunctionCost(
            cost=float(sum(terms.values())) if solved else float("inf"),
            state_tracking=terms["state_tracking"],
            swing_foot=terms["swing_foot"],
            force=terms["force"],
            joint_velocity=terms["joint_velocity"],
            primal_residual=float(result.primal_residual),
            status=result.status.value,
            iterations=int(result.iterations),
            solved=solved,
        ),
        solution,
    )
