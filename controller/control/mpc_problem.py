"""The MPC's quadratic program over a 1 s horizon: built here, solved in :mod:`controller.control.mpc`.

One real-time iteration: the kinodynamic model (:mod:`controller.control.kinodynamics`) is linearized about a
trajectory ``x_bar, u_bar`` (the previous solution shifted to now, or the offline motion) and the QP is
posed in the deviations ``z = [dx_1 .. dx_N, du_0 .. du_{N-1}]`` (knot 0 is linearized at the measured
state, so ``dx_0 = 0``)::

    min  sum_k |x_k - x_ref,k|^2_Q + |r_i,k - r_ref,i,k|^2_{W_foot} (swing feet)
             + |f_k - f_static,k|^2_{W_f} + |q_dot_k - q_dot_ref,k|^2_{W_qd}
    s.t. dx_k+1 = A_k dx_k + B_k du_k + (step(x_bar_k, u_bar_k) - x_bar_k+1)
         stance feet (the motion's contact schedule): friction pyramid, f_min <= f_z <= f_max,
             no foot velocity  c_dot + omega x l_i + R J_i q_dot_i = 0
         swing feet: f = 0, foot height >= terrain height under the planned foot
         touchdown knots: the foot inside its planned stone (the box's half-spaces, shrunk by a margin)
         joint position and velocity limits

The offline motion enters only the cost, never the constraints, so a motion that is not dynamically
feasible, or a state away from it, still gives a solution. Each cost and constraint is one named term of
:mod:`controller.control.mpc_terms`; every constraint row exists at every knot (inactive rows get infinite
bounds), so the sparsity pattern is fixed: it is recorded once per horizon length (a
:class:`~controller.control.mpc_terms.QpLayout`) and later builds only write values. OSQP is set up once
per run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from controller.control.contact_model import STANDARD_GRAVITY, ContactModel
from controller.control.external_wrench import ExternalWrench
from controller.control.kinodynamics import (
    CD,
    NX,
    OM,
    TH,
    BodyModel,
    C,
    KnotStates,
    LegKinematics,
    Linearization,
    Q,
    difference,
    linearize,
    step,
    torso_from_states,
)
from controller.control.mpc_reference import MpcReference
from controller.control.mpc_terms import (
    ContactForceConstraint,
    DynamicsConstraint,
    ForceCost,
    IterationData,
    JointLimitConstraint,
    JointVelocityCost,
    JointVelocityLimitConstraint,
    QpLayout,
    Regularization,
    StanceVelocityConstraint,
    StateTrackingCost,
    SwingFootCost,
    SwingHeightConstraint,
    TouchdownConstraint,
    assemble,
    create_layout,
    u_index,
    x_index,
)
from controller.control.qp_solver import SparseQP
from controller.errors import ControllerInputError
from controller.options import MPC_RATE_HZ
from controller.scaling import RobotScale
from robots.model import RobotModel
from scenarios.terrain import Terrain

__all__ = [
    "Horizon",
    "MpcQP",
    "MpcSettings",
    "build_mpc_qp",
    "iteration_data",
    "mpc_terms",
    "u_index",
    "x_index",
]

GRAVITY = STANDARD_GRAVITY
"""The magnitude of gravity [m/s^2] (the contact model's)."""


@dataclass(frozen=True)
class MpcSettings:
    """The MPC's horizon, rate, weights and limits.

    Attributes:
        horizon_s: The horizon [s].
        intervals: Its number of intervals (>= 20).
        rate_hz: How often the MPC re-solves, in simulated time [Hz].
        w_position: COM position [1/m^2].
        w_orientation: Orientation [1/rad^2].
        w_linear_velocity: COM velocity [s^2/m^2].
        w_angular_velocity: Angular velocity [s^2/rad^2].
        w_joints: Joint positions [1/rad^2].
        w_foot: Swing foot positions [1/m^2].
        w_force: Force regularization toward the static distribution [1/N^2].
        w_joint_velocity: Joint velocities toward the motion's [s^2/rad^2].
        terminal_factor: The weight of the last knot's state relative to the others.
        contact: The friction pyramid and normal-force bounds of the feet (shared with the inverse
            dynamics).
        touchdown_margin: How far inside its stone's edges a touchdown foot stays [m].
        swing_clearance: How far above the terrain a swing foot stays [m].
        measurement_gain_pose: How much of the measured pose and joints' difference from the previous
            prediction the initial state takes, in (0, 1] (1: the measurement alone).
        measurement_gain_velocity: The same for the velocities.
        osqp_max_iter: OSQP's iteration limit per solve.
        osqp_eps: OSQP's absolute and relative tolerance.
    """

    horizon_s: float = 1.0
    intervals: int = 20
    rate_hz: float = MPC_RATE_HZ
    w_position: float = 2e4
    w_orientation: float = 1e4
    w_linear_velocity: float = 1e3
    w_angular_velocity: float = 300.0
    w_joints: float = 100.0
    w_foot: float = 1e4
    w_force: float = 1e-4
    w_joint_velocity: float = 10.0
    terminal_factor: float = 5.0
    contact: ContactModel = field(default_factory=ContactModel)
    touchdown_margin: float = 0.04
    swing_clearance: float = 0.0
    measurement_gain_pose: float = 0.5
    measurement_gain_velocity: float = 0.3
    osqp_max_iter: int = 200
    osqp_eps: float = 1e-3

    @classmethod
    def for_robot(cls, robot: RobotModel, **settings: Any) -> MpcSettings:
        """The settings of a robot: the weights, bounds and margin tuned on ANYmal C, scaled.

        The scaling laws are ``controller/scaling.py``'s; ``settings`` are set instead.
        """
        scale, tuned = RobotScale.of(robot), cls()
        scaled = {
            "w_position": scale.per_length2(tuned.w_position),
            "w_linear_velocity": scale.per_velocity2(tuned.w_linear_velocity),
            "w_angular_velocity": scale.per_rate2(tuned.w_angular_velocity),
            "w_foot": scale.per_length2(tuned.w_foot),
            "w_force": scale.per_force2(tuned.w_force),
            "w_joint_velocity": scale.per_rate2(tuned.w_joint_velocity),
            "contact": ContactModel.for_robot(robot),
            "touchdown_margin": scale.length_m(tuned.touchdown_margin),
        }
        return cls(**(scaled | settings))

    def __post_init__(self) -> None:
        def bad(name: str, expected: str) -> ControllerInputError:
            return ControllerInputError(
                f"MpcSettings.{name}: expected {expected}, got {getattr(self, name)!r}"
            )

        for name in ("horizon_s", "rate_hz", "osqp_eps"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise bad(name, "a finite number > 0")
        for name in ("intervals", "osqp_max_iter"):
            value = getattr(self, name)
            least = 20 if name == "intervals" else 1
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise bad(name, f"an integer >= {least}")
        for f in fields(self):
            if f.name.startswith("w_") or f.name in (
                "terminal_factor",
                "touchdown_margin",
                "swing_clearance",
            ):
                value = getattr(self, f.name)
                if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                    raise bad(f.name, "a finite number >= 0")
        if not isinstance(self.contact, ContactModel):
            raise ControllerInputError(
                f"MpcSettings.contact: expected a ContactModel, got {type(self.contact).__name__}"
            )
        for name in ("measurement_gain_pose", "measurement_gain_velocity"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0.0 < value <= 1.0):
                raise bad(name, "a number in (0, 1]")

    @property
    def dt(self) -> float:
        """The interval [s]."""
        return self.horizon_s / self.intervals

    @property
    def state_weights(self) -> np.ndarray:
        """The state cost's diagonal over the error state (24,)."""
        weights = np.zeros(NX)
        weights[C] = self.w_position
        weights[TH] = self.w_orientation
        weights[CD] = self.w_linear_velocity
        weights[OM] = self.w_angular_velocity
        weights[Q] = self.w_joints
        return weights


@dataclass(frozen=True)
class Horizon:
    """What one MPC iteration linearizes about and aims at, at the ``N + 1`` knots ``t0 + k dt``.

    Attributes:
        t0: The time of knot 0 (the measured state's time) [s].
        dt: The interval [s].
        measured: The measured state (one knot).
        nominal: The linearization states (N + 1 knots).
        nominal_forces: The linearization forces (N, 4, 3) [N].
        nominal_joint_velocities: (N, 12) [rad/s].
        grid: Indices into the reference grid of the knots (N + 1,).
        external_wrench: The estimated unmodelled wrench on the torso, held constant over the horizon
            (:mod:`controller.control.external_wrench`), or ``None`` for none.
        reference_rate: The reference clock's rate, in [0, 1]: the knots sample the motion this much
            slower than the simulation runs, so its velocities are scaled by it
            (:mod:`controller.control.reference_clock`).
    """

    t0: float
    dt: float
    measured: KnotStates
    nominal: KnotStates
    nominal_forces: np.ndarray
    nominal_joint_velocities: np.ndarray
    grid: np.ndarray
    external_wrench: ExternalWrench | None = None
    reference_rate: float = 1.0

    def __post_init__(self) -> None:
        n = len(self.nominal) - 1
        if len(self.measured) != 1 or n < 1:
            raise ValueError("Horizon: one measured state and at least two nominal knots expected")
        if np.shape(self.nominal_forces) != (n, 4, 3) or np.shape(self.nominal_joint_velocities) != (n, 12):
            raise ValueError("Horizon: nominal inputs must be (N, 4, 3) forces and (N, 12) joint velocities")
        if np.shape(self.grid) != (n + 1,):
            raise ValueError("Horizon: grid must have N + 1 indices")


@dataclass(frozen=True)
class MpcQP(SparseQP):
    """``min 1/2 y'Py + q'y  s.t.  lower <= A y <= upper``, with ``z = scale * y`` (a :class:`SparseQP`).

    ``P`` is upper triangular; both matrices are CSC with a pattern fixed by the layout.

    Attributes:
        rows: Named row ranges of ``A`` (``"dynamics"``, ``"friction"``, ``"stance_velocity"``, ...).
        linearization: The model at the nominal knots (for reading the solution back).
        horizon: What the QP was built about.
        nominal: The linearization states (the horizon's, with knot 0 the measured state).
        stance: Per stage and foot, the contact schedule (N, 4).
        scale: The variables' scaling: the QP's solution times ``scale`` is ``z`` (forces are solved for in
            units of the robot's weight).
        layout: The fixed structure the QP was assembled in.
        data: The iteration's data the terms were written from.
        costs: The cost terms (each with ``value(data, columns, z)``).
    """

    rows: dict[str, slice]
    linearization: Linearization
    horizon: Horizon
    nominal: KnotStates
    stance: np.ndarray
    scale: np.ndarray
    layout: QpLayout
    data: IterationData
    costs: tuple

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.scale.shape != self.q.shape:
            raise ValueError(f"MpcQP.scale: expected shape {self.q.shape}, got {self.scale.shape}")

    def cost_terms(self, z: np.ndarray) -> dict[str, float]:
        """Each cost term's value at the deviation ``z`` (unscaled: a solution's ``scale * x``).

        The terms' sum is the QP's objective at ``z`` plus the constant the QP leaves out
        (``1/2 sum w |target|^2``): the full tracking cost of the trajectory ``z`` describes, 0 for a
        trajectory on the reference.

        Raises:
            ValueError: ``z`` is not of the QP's size.
        """
        if np.shape(z) != self.q.shape:
            raise ValueError(f"MpcQP.cost_terms: expected z of shape {self.q.shape}, got {np.shape(z)}")
        columns = self.layout.columns
        return {term.name: term.value(self.data, columns, np.asarray(z, dtype=float)) for term in self.costs}


def mpc_terms(settings: MpcSettings, terrain: Terrain) -> tuple[list, list]:
    """The MPC's cost terms and constraint terms (the rows of ``A`` in this order), on a planned terrain."""
    costs = [
        StateTrackingCost(settings.state_weights, settings.terminal_factor),
        SwingFootCost(settings.w_foot),
        ForceCost(settings.w_force),
        JointVelocityCost(settings.w_joint_velocity),
        Regularization(1e-6),
    ]
    constraints = [
        DynamicsConstraint(),
        ContactForceConstraint(settings.contact),
        StanceVelocityConstraint(),
        SwingHeightConstraint(settings.swing_clearance),
        TouchdownConstraint.on(terrain, settings.touchdown_margin),
        JointLimitConstraint(),
        JointVelocityLimitConstraint(),
    ]
    return costs, constraints


def iteration_data(
    body: BodyModel,
    legs: LegKinematics,
    reference: MpcReference,
    terrain: Terrain,
    horizon: Horizon,
    settings: MpcSettings,
) -> IterationData:
    """Linearizes the model about the horizon and samples the reference at its knots.

    Knot 0 is linearized at the measured state itself, so ``dx_0 = 0`` is not a variable; the mismatch with
    the shifted solution goes into the first interval's dynamics residual.
    """
    n, dt, grid = len(horizon.nominal) - 1, horizon.dt, horizon.grid
    nominal, measured = horizon.nominal, horizon.measured
    nominal = KnotStates(
        np.concatenate([measured.com, nominal.com[1:]]),
        np.concatenate([measured.rotation, nominal.rotation[1:]]),
        np.concatenate([measured.com_velocity, nominal.com_velocity[1:]]),
        np.concatenate([measured.angular_velocity, nominal.angular_velocity[1:]]),
        np.concatenate([measured.joint_positions, nominal.joint_positions[1:]]),
    )
    external, force_target = None, reference.forces[grid[:-1]]
    if horizon.external_wrench is not None:
        external = _external_about_com(body, measured, horizon.external_wrench)
        force_target = _force_target_with(force_target, reference.contact[grid[:-1]], external[0])
    # Linearize at every knot (the last knot's A, B are unused but its feet are).
    forces_all = np.concatenate([horizon.nominal_forces, horizon.nominal_forces[-1:]])
    lin = linearize(body, legs, nominal, forces_all, dt, None if external is None else external[1])
    next_states = step(
        body,
        legs,
        nominal.take(slice(0, n)),
        horizon.nominal_forces,
        horizon.nominal_joint_velocities,
        dt,
        feet_base=lin.feet_base[:-1],
        external=external,
        turns=lin.A[:-1, TH, TH],
    )
    return IterationData(
        body=body,
        legs=legs,
        contact=settings.contact,
        terrain=terrain,
        dt=dt,
        nominal=nominal,
        nominal_forces=horizon.nominal_forces,
        nominal_joint_velocities=horizon.nominal_joint_velocities,
        linearization=lin,
        sensitivity=lin.foot_sensitivity(),
        residual=difference(next_states, nominal.take(slice(1, n + 1))),
        schedule=reference.contact[grid],
        state_target=difference(_at_rate(reference.states.take(grid), horizon.reference_rate), nominal),
        feet_target=reference.feet_world[grid] - lin.feet_world,
        force_target=force_target - horizon.nominal_forces,
        joint_velocity_target=horizon.reference_rate * reference.joint_velocities[grid[:-1]]
        - horizon.nominal_joint_velocities,
        terrain_height=reference.terrain_height[grid],
        box=reference.box[grid],
    )


def _at_rate(states: KnotStates, rate: float) -> KnotStates:
    """Reference states whose velocities are scaled by the reference clock's rate."""
    if rate == 1.0:
        return states
    return KnotStates(
        states.com,
        states.rotation,
        rate * states.com_velocity,
        rate * states.angular_velocity,
        states.joint_positions,
    )


def _external_about_com(
    body: BodyModel, measured: KnotStates, wrench: ExternalWrench
) -> tuple[np.ndarray, np.ndarray]:
    """The wrench as the model takes it: the force and the torque about the measured COM [N, N m], world."""
    torso, _ = torso_from_states(body, measured)
    return wrench.force_world.copy(), wrench.torque_about(measured.com[0], torso[0])


def _force_target_with(forces: np.ndarray, stance: np.ndarray, external_force: np.ndarray) -> np.ndarray:
    """The static forces (N, 4, 3) [N] with ``-external_force`` shared evenly by each stage's stance feet."""
    count = stance.sum(axis=1, keepdims=True)
    share = np.where(stance, 1.0 / np.maximum(count, 1), 0.0)  # (N, 4)
    return forces - share[..., None] * external_force


# Forces in units of the robot's weight (variables and friction rows), so every row's residual is of order
# one and OSQP's relative tolerance does not let a position row be off by a force's size in N.
_FORCE_ROWS = ("friction",)
_LAYOUTS: dict[tuple[int, float, tuple[str, ...]], QpLayout] = {}


def build_mpc_qp(
    body: BodyModel,
    legs: LegKinematics,
    reference: MpcReference,
    terrain: Terrain,
    horizon: Horizon,
    settings: MpcSettings,
    layout: QpLayout | None = None,
    terms: tuple[list, list] | None = None,
) -> MpcQP:
    """Builds the QP of one MPC iteration (no solver involved).

    Args:
        body: The rigid body.
        legs: The leg kinematics.
        reference: The offline motion on its grid.
        terrain: The planned terrain (swing heights and touchdown regions).
        horizon: The knot times, the measured state and the linearization trajectory.
        settings: Weights and limits.
        layout: The QP's structure; ``None`` uses the one recorded for this horizon length (recording it
            on the first build).
        terms: ``mpc_terms(settings, terrain)``, if the caller keeps them; else made here.

    Returns:
        The QP in the deviations from the linearization trajectory.
    """
    data = iteration_data(body, legs, reference, terrain, horizon, settings)
    costs, constraints = terms if terms is not None else mpc_terms(settings, terrain)
    weight = body.mass * GRAVITY
    if layout is None:
        key = (data.n, weight, tuple(term.name for term in costs + constraints))
        layout = _LAYOUTS.get(key)
        if layout is None:
            layout = _LAYOUTS[key] = create_layout(costs, constraints, data, weight, _FORCE_ROWS)
    qp = assemble(costs, constraints, data, layout)
    return MpcQP(
        qp.P,
        qp.q,
        qp.A,
        qp.lower,
        qp.upper,
        layout.rows,
        data.linearization,
        horizon,
        data.nominal,
        data.stance,
        layout.scale,
        layout,
        data,
        tuple(costs),
    )


def fresh_layout(
    body: BodyModel,
    legs: LegKinematics,
    reference: MpcReference,
    terrain: Terrain,
    horizon: Horizon,
    settings: MpcSettings,
) -> QpLayout:
    """A layout recorded anew from this horizon (not cached): for checking the cached value-update path."""
    data = iteration_data(body, legs, reference, terrain, horizon, settings)
    costs, constraints = mpc_terms(settings, terrain)
    return create_layout(costs, constraints, data, body.mass * GRAVITY, _FORCE_ROWS)
