"""The MPC's QP as small named terms: each cost and constraint writes its own entries.

The QP is posed in the deviations ``z = [dx_1 .. dx_N, du_0 .. du_{N-1}]`` from the linearization
trajectory (see :mod:`controller.control.mpc_problem`). A term has one method, ``write``, that adds its
entries through a :class:`QpWriter`: blocks of ``(rows, columns, values)`` of ``P`` (cost terms, with
their part of ``q``) or of ``A`` (constraint terms, with their rows' bounds). The rows and columns a term
writes depend only on the horizon's length ``N``, never on the data, so :class:`QpLayout` records them
once (the first build for an ``N``), with the map of every entry to its place in the CSC data arrays;
later builds only compute values and sum them into preallocated data arrays (``np.bincount``).

Every constraint row exists at every knot (inactive rows get infinite bounds), so the sparsity pattern is
fixed and OSQP is set up once per run.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse

from controller.control.contact_model import ROWS_PER_FOOT, ContactModel
from controller.control.kinodynamics import (
    A_STRUCTURE,
    B_STRUCTURE,
    NU,
    NX,
    QD,
    BodyModel,
    KnotStates,
    LegKinematics,
    Linearization,
    Q,
)
from scenarios.terrain import Terrain

SENSITIVITY_STRUCTURE = np.concatenate([np.eye(3), np.ones((3, 6))], axis=1).astype(bool)
"""The entries of a foot sensitivity ``[I, -[l]x, R J]`` (3, 9) that can be nonzero (the skew's diagonal
counts: the pattern is the one the MPC always had)."""


_DYNAMICS_STRUCTURE = np.concatenate([A_STRUCTURE, np.eye(NX, dtype=bool), B_STRUCTURE], axis=1)
"""The dynamics rows' entries on ``[dx_k, dx_k+1, du_k]`` that can be nonzero (24, 72)."""


def x_index(k: int | np.ndarray, n: int) -> np.ndarray:
    """Columns of ``dx_k`` in ``z``; ``-1`` for knot 0, which is not a variable (``dx_0 = 0``)."""
    k = np.asarray(k)[..., None]
    return np.where(k >= 1, (k - 1) * NX + np.arange(NX), -1)


def u_index(k: int | np.ndarray, n: int) -> np.ndarray:
    """Columns of ``du_k`` in ``z``."""
    return n * NX + np.asarray(k)[..., None] * NU + np.arange(NU)


@dataclass(frozen=True)
class Columns:
    """The columns of ``z`` the terms use, for a horizon of ``n`` intervals (computed once per ``n``).

    Attributes:
        n: Intervals.
        x: Columns of ``dx_k`` at the knots 0..N (N + 1, 24) (knot 0: -1).
        u: Columns of ``du_k`` at the stages 0..N-1 (N, 24).
        feet: Per knot and foot, the columns of ``[dc, dtheta, dq_leg]`` (N + 1, 4, 9), the columns of
            :meth:`Linearization.foot_sensitivity`.
        foot_velocity: Per stage and foot, the columns of ``[c_dot, omega]`` at the stage's knot and the
            leg's joint velocities (N, 4, 9).
    """

    n: int
    x: np.ndarray
    u: np.ndarray
    feet: np.ndarray
    foot_velocity: np.ndarray

    @classmethod
    def of(cls, n: int, leg_joints: list[np.ndarray]) -> Columns:
        """The columns of a horizon of ``n`` intervals."""
        x, u = x_index(np.arange(n + 1), n), u_index(np.arange(n), n)
        joints = np.stack(leg_joints)  # (4, 3)
        feet = np.concatenate([np.broadcast_to(x[:, None, 0:6], (n + 1, 4, 6)), x[:, 12 + joints]], axis=-1)
        velocity = np.concatenate(
            [np.broadcast_to(x[:-1, None, 6:12], (n, 4, 6)), u[:, 12 + joints]], axis=-1
        )
        return cls(n, x, u, feet, velocity)

    @property
    def n_z(self) -> int:
        """The number of variables."""
        return self.n * (NX + NU)


@dataclass(frozen=True)
class IterationData:
    """Everything the terms read in one MPC iteration (the linearization and the reference at the knots).

    Attributes:
        body: The rigid body.
        legs: The leg kinematics.
        contact: The contact model (friction and force bounds).
        terrain: The planned terrain.
        dt: The interval [s].
        nominal: The linearization states at the N + 1 knots (knot 0: the measured state).
        nominal_forces: (N, 4, 3) [N], world.
        nominal_joint_velocities: (N, 12) [rad/s].
        linearization: The model at the N + 1 knots.
        sensitivity: ``linearization.foot_sensitivity()`` (N + 1, 4, 3, 9).
        residual: ``step(x_bar_k, u_bar_k) - x_bar_k+1`` (N, 24).
        schedule: The contact schedule at the knots (N + 1, 4) (stage k: the schedule at its start).
        state_target: ``x_ref - x_bar`` at the knots (N + 1, 24).
        feet_target: ``r_ref - r_bar`` at the knots (N + 1, 4, 3) [m], world.
        force_target: ``f_ref - f_bar`` (N, 4, 3) [N], world.
        joint_velocity_target: ``q_dot_ref - q_dot_bar`` (N, 12) [rad/s].
        terrain_height: Terrain height under the planned feet at the knots (N + 1, 4) [m].
        box: The planned stone under each stance foot at the knots, -1 for none (N + 1, 4).
    """

    body: BodyModel
    legs: LegKinematics
    contact: ContactModel
    terrain: Terrain
    dt: float
    nominal: KnotStates
    nominal_forces: np.ndarray
    nominal_joint_velocities: np.ndarray
    linearization: Linearization
    sensitivity: np.ndarray
    residual: np.ndarray
    schedule: np.ndarray
    state_target: np.ndarray
    feet_target: np.ndarray
    force_target: np.ndarray
    joint_velocity_target: np.ndarray
    terrain_height: np.ndarray
    box: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.nominal) - 1
        shapes = {
            "nominal_forces": (n, 4, 3),
            "nominal_joint_velocities": (n, 12),
            "sensitivity": (n + 1, 4, 3, 9),
            "residual": (n, NX),
            "schedule": (n + 1, 4),
            "state_target": (n + 1, NX),
            "feet_target": (n + 1, 4, 3),
            "force_target": (n, 4, 3),
            "joint_velocity_target": (n, 12),
            "terrain_height": (n + 1, 4),
            "box": (n + 1, 4),
        }
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(
                    f"IterationData.{name}: expected shape {shape}, got {np.shape(getattr(self, name))}"
                )

    @property
    def n(self) -> int:
        """Intervals."""
        return len(self.nominal) - 1

    @property
    def stance(self) -> np.ndarray:
        """Per stage and foot, in stance (N, 4)."""
        return self.schedule[:-1]


class QpWriter:
    """What the terms write into: blocks of ``P`` or ``A`` entries, the gradient, the rows' bounds.

    While ``recording``, the rows and columns of each block are kept (for :class:`QpLayout`); otherwise
    only the values, whose shapes are checked against the recording's.
    """

    def __init__(self, recording: bool, shapes: list[tuple[int, ...]] | None = None) -> None:
        self.recording = recording
        self.shapes: list[tuple[int, ...]] = [] if shapes is None else shapes
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.values: list[np.ndarray] = []
        self.gradient_cols: list[np.ndarray] = []
        self.gradient: list[np.ndarray] = []
        self.lower: list[np.ndarray] = []
        self.upper: list[np.ndarray] = []
        self.row_count = 0

    def _append(self, shape: tuple[int, ...], rows, cols, values, structure=None) -> None:
        if self.recording:
            self.shapes.append(shape)
            rows = np.broadcast_to(rows, shape)
            if structure is not None:  # entries the structure has zero are not part of the pattern
                rows = np.where(np.broadcast_to(structure, shape), rows, -1)
            self.rows.append(rows.ravel())
            self.cols.append(np.broadcast_to(cols, shape).ravel())
        elif self.shapes[len(self.values)] != shape:
            raise RuntimeError(
                f"the MPC's QP layout changed between builds: block {len(self.values)} has shape {shape}, "
                f"expected {self.shapes[len(self.values)]}"
            )
        values = np.asarray(values, dtype=float)
        self.values.append((values if values.shape == shape else np.broadcast_to(values, shape)).ravel())

    def block(
        self,
        rows: np.ndarray,
        cols: np.ndarray,
        values: np.ndarray | float,
        structure: np.ndarray | None = None,
    ) -> None:
        """Blocks: ``rows`` (K, a), ``cols`` (K, b), ``values`` (K, a, b) (broadcast).

        ``structure`` (broadcast to (K, a, b)), if given, marks the entries that can be nonzero; the
        others stay out of the sparsity pattern (their values must be zero).
        """
        shape = (rows.shape[0], rows.shape[1], cols.shape[1])
        self._append(shape, rows[:, :, None], cols[:, None, :], values, structure)

    def diagonal(self, rows: np.ndarray, cols: np.ndarray, values: np.ndarray | float) -> None:
        """Paired entries: ``rows``, ``cols`` of one shape, ``values`` of it (broadcast)."""
        self._append(tuple(rows.shape), rows, cols, values)

    def add_gradient(self, cols: np.ndarray, values: np.ndarray) -> None:
        """``q[cols] += values`` (columns -1 ignored, duplicates summed)."""
        if self.recording:
            self.gradient_cols.append(np.ravel(cols))
        self.gradient.append(np.ravel(np.broadcast_to(values, np.shape(cols))))

    def rows_of(self, count: int, width: int) -> np.ndarray:
        """``count * width`` new constraint rows, as a (count, width) index array."""
        rows = self.row_count + np.arange(count * width).reshape(count, width)
        self.row_count += count * width
        return rows

    def bounds(self, lower: np.ndarray, upper: np.ndarray) -> None:
        """The bounds of the rows the term took (in its order)."""
        self.lower.append(np.ravel(lower))
        self.upper.append(np.ravel(upper))


# ---- cost terms: blocks of P (full blocks; QpLayout keeps the upper triangle) and q ----


@dataclass(frozen=True)
class StateTrackingCost:
    """``sum_k |x_k - x_ref,k|^2_Q`` (the last knot's weight times ``terminal_factor``; knot 0 is fixed).

    Attributes:
        weights: ``Q``'s diagonal over the error state (24,): [1/m^2], [1/rad^2], [s^2/m^2], [s^2/rad^2],
            [1/rad^2].
        terminal_factor: The last knot's weight relative to the others.
    """

    weights: np.ndarray
    terminal_factor: float
    name: str = "state_tracking"

    def __post_init__(self) -> None:
        if np.shape(self.weights) != (NX,):
            raise ValueError(
                f"StateTrackingCost.weights: expected shape ({NX},), got {np.shape(self.weights)}"
            )

    def write(self, data: IterationData, columns: Columns, out: QpWriter) -> None:
        """Adds the diagonal of ``P`` and ``-Q (x_ref - x_bar)`` to ``q``."""
        weights = np.tile(self.weights, (columns.n + 1, 1))
        weights[0] = 0.0  # dx_0 is fixed by the measurement
        weights[-1] *= self.terminal_factor
        out.diagonal(columns.x, columns.x, weights)
        out.add_gradient(columns.x, -weights * data.state_target)

    def value(self, data: IterationData, columns: Columns, z: np.ndarray) -> float:
        """The term at the deviation ``z`` (unscaled): ``1/2 sum_k |dx_k - (x_ref - x_bar)_k|^2_Q``."""
        weights = np.tile(self.weights, (columns.n + 1, 1))
        weights[0] = 0.0
        weights[-1] *= self.terminal_factor
        dx = np.where(columns.x >= 0, z[np.maximum(columns.x, 0)], 0.0)
        return 0.5 * float(np.sum(weights * (dx - data.state_target) ** 2))


@dataclass(frozen=True)
class SwingFootCost:
    """``sum_k sum_(i swinging at k) |r_i,k - r_ref,i,k|^2_W`` with ``r = r_bar + M dx`` (knots 1..N).

    Attributes:
        weight: [1/m^2].
    """

    weight: float
    name: str = "swing_foot"

    def write(self, data: IterationData, columns: Columns, out: QpWriter) -> None:
        """Adds ``w M'M`` per swing foot and knot to ``P`` and ``-w M' (r_ref - r_bar)`` to ``q``."""
        swing = ~data.schedule
        swing[0] = False
        w = self.weight * swing  # (N + 1, 4)
        m = data.sensitivity  # (N + 1, 4, 3, 9)
        count = (columns.n + 1) * 4
        cols = columns.feet.reshape(count, 9)
        m_t = np.swapaxes(m, -1, -2)
        hessian = w[..., None, None] * (m_t @ m)
        out.block(cols, cols, hessian.reshape(count, 9, 9))
        gradient = -w[..., None] * (m_t @ data.feet_target[..., None])[..., 0]
        out.add_gradient(cols, gradient.reshape(count, 9))

    def value(self, data: IterationData, columns: Columns, z: np.ndarray) -> float:
        """The term at the deviation ``z``: ``1/2 sum w |M dx - (r_ref - r_bar)|^2`` over the swing feet."""
        swing = ~data.schedule
        swing[0] = False
        cols = columns.feet
        dz = np.where(cols >= 0, z[np.maximum(cols, 0)], 0.0)  # (N + 1, 4, 9)
        error = (data.sensitivity @ dz[..., None])[..., 0] - data.feet_target
        return 0.5 * self.weight * float(np.sum(swing[..., None] * error**2))


@dataclass(frozen=True)
class ForceCost:
    """``sum_k |f_k - f_ref,k|^2_W``: the forces toward the reference's static distribution.

    Attributes:
        weight: [1/N^2].
    """

    weight: float
    name: str = "force"

    def write(self, data: IterationData, columns: Columns, out: QpWriter) -> None:
        """Adds its diagonal and gradient."""
        cols = columns.u[:, 0:12]
        out.diagonal(cols, cols, self.weight)
        out.add_gradient(cols, -self.weight * data.force_target.reshape(columns.n, 12))

    def value(self, data: IterationData, columns: Columns, z: np.ndarray) -> float:
        """The term at the deviation ``z`` [N, unscaled]."""
        error = z[columns.u[:, 0:12]] - data.force_target.reshape(columns.n, 12)
        return 0.5 * self.weight * float(np.sum(error**2))


@dataclass(frozen=True)
class JointVelocityCost:
    """``sum_k |q_dot_k - q_dot_ref,k|^2_W``: the joint velocities toward the motion's.

    Attributes:
        weight: [s^2/rad^2].
    """

    weight: float
    name: str = "joint_velocity"

    def write(self, data: IterationData, columns: Columns, out: QpWriter) -> None:
        """Adds its diagonal and gradient."""
        cols = columns.u[:, QD]
        out.diagonal(cols, cols, self.weight)
        out.add_gradient(cols, -self.weight * data.joint_velocity_target)

    def value(self, data: IterationData, columns: Columns, z: np.ndarray) -> float:
        """The term at the deviation ``z``."""
        error = z[columns.u[:, QD]] - data.joint_velocity_target
        return 0.5 * self.weight * float(np.sum(error**2))


@dataclass(frozen=True)
class Regularization:
    """``eps |z|^2``: makes the cost strictly convex.

    Attributes:
        weight: ``eps`` (units of the variables' squares' inverse).
    """

    weight: float = 1e-6
    name: str = "regularization"

    def write(self, data: IterationData, columns: Columns, out: QpWriter) -> None:
        """Adds ``eps`` to the whole diagonal."""
        every = np.arange(columns.n_z)[None]
        out.diagonal(every, every, self.weight)

    def value(self, data: IterationData, columns: Columns, z: np.ndarray) -> float:
        """The term at the deviation ``z``."""
        return 0.5 * self.weight * float(np.sum(z**2))


# ---- constraint terms: rows of A and their bounds ----


@dataclass(frozen=True)
class DynamicsConstraint:
    """``dx_k+1 - A_k dx_k - B_k du_k = residual_k`` for the stages 0..N-1 (24 rows each).

    Only the entries the model can make nonzero are written (the pattern of :func:`linearize`).
    """

    name: str = "dynamics"

    def write(self, data: IterationData, columns: Columns, out: QpWriter) -> None:
        """Adds the rows and their equality bounds."""
        n = columns.n
        r = out.rows_of(n, NX)
        cols = np.concatenate([columns.x[:-1], columns.x[1:], columns.u], axis=1)  # (N, 72)
        lin = data.linearization
        values = np.concatenate([-lin.A[:-1], np.broadcast_to(np.eye(NX), (n, NX, NX)), -lin.B[:-1]], axis=2)
        out.block(r, cols, values, _DYNAMICS_STRUCTURE)
        out.bounds(data.residual, data.residual)


@dataclass(frozen=True)
class ContactForceConstraint:
    """Per stage and foot, the contact model's five rows ``G (f_bar + df)`` (friction pyramid, ``f_z``).

    Stance feet: pyramid and ``f_min <= f_z <= f_max``; swing feet: ``f = 0``
    (:meth:`ContactModel.force_bounds`).

    Attributes:
        model: The contact model.
    """

    model: ContactModel
    name: str = "friction"

    def write(self, data: IterationData, columns: Columns, out: QpWriter) -> None:
        """Adds ``G`` on each foot's force columns and the bounds minus ``G f_bar``."""
        n = columns.n
        r = out.rows_of(n * 4, ROWS_PER_FOOT).reshape(n * 4, ROWS_PER_FOOT)
        cols = columns.u[:, 0:12].reshape(n * 4, 3)
        rows_g = self.model.force_rows()
        out.block(r, cols, rows_g)
        lower, upper = self.model.force_bounds(data.stance)
        at_nominal = data.nominal_forces @ rows_g.T  # (N, 4, 5)
        out.bounds(lower - at_nominal, upper - at_nominal)


@dataclass(frozen=True)
class StanceVelocityConstraint:
    """Stance feet do not move: ``c_dot + omega x l_i + R J_i q_dot_i = 0`` (3 rows per stage and foot).

    The rows are the foot sensitivity applied to ``[c_dot, omega, q_dot_leg]``; a swing foot's rows are
    free (infinite bounds).
    """

    name: str = "stance_velocity"

    def write(self, data: IterationData, columns: Columns, out: QpWriter) -> None:
        """Adds the rows; bounds minus the nominal foot velocity for stance feet."""
        n = columns.n
        r = out.rows_of(n * 4, 3)
        m = data.sensitivity[:-1]  # (N, 4, 3, 9)
        out.block(r, columns.foot_velocity.reshape(n * 4, 9), m.reshape(n * 4, 3, 9), SENSITIVITY_STRUCTURE)
        nominal = data.nominal
        joints = data.nominal_joint_velocities[:, np.stack(data.legs.leg_joints)]  # (N, 4, 3)
        stacked = np.concatenate(
            [
                np.broadcast_to(nominal.com_velocity[:-1, None], (n, 4, 3)),
                np.broadcast_to(nominal.angular_velocity[:-1, None], (n, 4, 3)),
                joints,
            ],
            axis=-1,
        )
        velocity = (m @ stacked[..., None])[..., 0]  # the nominal foot velocity [m/s]
        bound = np.where(data.stance[..., None], -velocity, np.inf)
        out.bounds(np.where(data.stance[..., None], -velocity, -np.inf), bound)


@dataclass(frozen=True)
class SwingHeightConstraint:
    """Swing feet above the terrain under the planned foot: ``z_i >= h + clearance`` (knots 1..N).

    Attributes:
        clearance: How far above the terrain [m].
    """

    clearance: float
    name: str = "swing_height"

    def write(self, data: IterationData, columns: Columns, out: QpWriter) -> None:
        """Adds the z row of the foot sensitivity per knot and foot."""
        n = columns.n
        r = out.rows_of(n * 4, 1)
        out.block(
            r,
            columns.feet[1:].reshape(n * 4, 9),
            data.sensitivity[1:, :, 2:3].reshape(n * 4, 1, 9),
            SENSITIVITY_STRUCTURE[2:3],
        )
        swing = ~data.schedule[1:]
        height = data.terrain_height[1:] + self.clearance - data.linearization.feet_world[1:, :, 2]
        out.bounds(np.where(swing, height, -np.inf), np.full(n * 4, np.inf))


@dataclass(frozen=True)
class TouchdownConstraint:
    """A foot landing at knot k (1..N) stays inside its planned stone.

    The rows are the stone top's four half-spaces ``n . r_xy <= b``, shrunk by ``margin`` (4 rows per knot
    and foot; free where the foot does not land).

    Attributes:
        margin: How far inside the stone's edges [m].
        normals: Per box of the terrain and one more (no box, index -1), the half-spaces' normals
            (B + 1, 4, 2) (zero for no box).
        offsets: Their offsets ``b`` (B + 1, 4) [m] (``inf`` for no box).
    """

    margin: float
    normals: np.ndarray
    offsets: np.ndarray
    name: str = "touchdown"

    def __post_init__(self) -> None:
        count = len(self.normals)
        if count < 1 or np.shape(self.normals) != (count, 4, 2) or np.shape(self.offsets) != (count, 4):
            raise ValueError(
                "TouchdownConstraint: expected normals (B + 1, 4, 2) and offsets (B + 1, 4), got "
                f"{np.shape(self.normals)} and {np.shape(self.offsets)}"
            )

    @classmethod
    def on(cls, terrain: Terrain, margin: float) -> TouchdownConstraint:
        """The constraint on a terrain's boxes (their half-spaces computed once)."""
        normals, offsets = half_spaces(terrain, np.arange(len(terrain.boxes)), margin)
        return cls(
            margin,
            np.concatenate([normals, np.zeros((1, 4, 2))]),
            np.concatenate([offsets, np.full((1, 4), np.inf)]),
        )

    def write(self, data: IterationData, columns: Columns, out: QpWriter) -> None:
        """Adds ``n' M_xy`` per knot and foot; bounds ``b - n . r_bar`` where the foot lands."""
        n = columns.n
        r = out.rows_of(n * 4, 4)
        touchdown = data.schedule[1:] & ~data.schedule[:-1]
        boxes = np.where(touchdown, data.box[1:], -1)  # -1: the "no box" entry
        normals, offsets = self.normals[boxes], self.offsets[boxes]  # (N, 4, 4, 2), (N, 4, 4)
        rows_xy = normals @ data.sensitivity[1:, :, 0:2]  # (N, 4, 4, 9)
        structure = SENSITIVITY_STRUCTURE[0:2].any(axis=0)  # n . (dc_x, dc_y): no dc_z
        out.block(r, columns.feet[1:].reshape(n * 4, 9), rows_xy.reshape(n * 4, 4, 9), structure)
        upper = offsets - (normals @ data.linearization.feet_world[1:, :, 0:2, None])[..., 0]
        out.bounds(np.full(n * 4 * 4, -np.inf), upper)


@dataclass(frozen=True)
class JointLimitConstraint:
    """Joint positions within the robot's limits at knots 1..N (12 rows per knot)."""

    name: str = "joint_limits"

    def write(self, data: IterationData, columns: Columns, out: QpWriter) -> None:
        """Adds identity rows on the joints; bounds the limits minus the nominal."""
        r = out.rows_of(columns.n, 12)
        out.diagonal(r, columns.x[1:, Q], 1.0)
        robot, joints = data.legs.robot, data.nominal.joint_positions[1:]
        out.bounds(robot.joint_lower - joints, robot.joint_upper - joints)


@dataclass(frozen=True)
class JointVelocityLimitConstraint:
    """Joint velocities within the robot's limits at the stages (12 rows per stage)."""

    name: str = "joint_velocity_limits"

    def write(self, data: IterationData, columns: Columns, out: QpWriter) -> None:
        """Adds identity rows on the joint velocities; bounds the limits minus the nominal."""
        r = out.rows_of(columns.n, 12)
        out.diagonal(r, columns.u[:, QD], 1.0)
        limit, nominal = data.legs.robot.velocity_limit, data.nominal_joint_velocities
        out.bounds(-limit - nominal, limit - nominal)


def half_spaces(terrain: Terrain, boxes: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Per box index (-1: none), the 4 half-spaces ``n . xy <= b`` of its top shrunk by ``margin`` [m].

    Returns:
        ``normals (*boxes.shape, 4, 2)`` (zero where no box) and ``offsets (*boxes.shape, 4)`` [m]
        (``inf`` where no box).
    """
    normals = np.zeros((*boxes.shape, 4, 2))
    offsets = np.full((*boxes.shape, 4), np.inf)
    for index in np.unique(boxes[boxes >= 0]):
        box = terrain.boxes[index]
        cos, sin = np.cos(box.yaw), np.sin(box.yaw)
        axis_x, axis_y = np.array([cos, sin]), np.array([-sin, cos])
        half = np.maximum(box.half_extents_xy - margin, 0.0)
        centre = np.asarray(box.center[:2], dtype=float)
        n = np.array([axis_x, -axis_x, axis_y, -axis_y])
        b = n @ centre + np.array([half[0], half[0], half[1], half[1]])
        mask = boxes == index
        normals[mask] = n
        offsets[mask] = b
    return normals, offsets


# ---- assembly ----


def _joined(parts: list[np.ndarray], dtype: type = float) -> np.ndarray:
    """The parts concatenated (empty when there are none)."""
    return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)


@dataclass
class _MatrixMap:
    """Where a matrix's recorded entries go in its CSC data array."""

    shapes: list[tuple[int, ...]]
    keep: np.ndarray
    inverse: np.ndarray
    indices: np.ndarray
    indptr: np.ndarray
    shape: tuple[int, int]
    entry_scale: np.ndarray = field(default_factory=lambda: np.ones(0))
    _template: sparse.csc_matrix | None = None

    @classmethod
    def record(cls, writer: QpWriter, shape: tuple[int, int], upper_triangle: bool) -> _MatrixMap:
        rows, cols = _joined(writer.rows, int), _joined(writer.cols, int)
        keep = (rows >= 0) & (cols >= 0)  # knot 0's state is not a variable
        if upper_triangle:
            keep &= rows <= cols
        keys, inverse = np.unique(cols[keep] * shape[0] + rows[keep], return_inverse=True)
        counts = np.bincount(keys // shape[0], minlength=shape[1])
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls(list(writer.shapes), keep, inverse, (keys % shape[0]).astype(np.int64), indptr, shape)

    def data(self, writer: QpWriter) -> np.ndarray:
        if len(writer.values) != len(self.shapes):
            raise RuntimeError(
                f"the MPC's QP layout changed between builds: {len(writer.values)} blocks written, "
                f"expected {len(self.shapes)}"
            )
        values = _joined(writer.values)[self.keep]
        return np.bincount(self.inverse, weights=values, minlength=len(self.indices)) * self.entry_scale

    def matrix(self, writer: QpWriter) -> sparse.csc_matrix:
        """The CSC matrix of a build's values (its index arrays shared with the layout's, never written)."""
        if self._template is None:
            self._template = sparse.csc_matrix((self.entry_scale, self.indices, self.indptr), self.shape)
        # A shallow copy with new data: scipy's constructor checks the fixed index arrays every time.
        out = copy.copy(self._template)
        out.data = self.data(writer)
        return out


@dataclass
class QpLayout:
    """The fixed structure of the QP for one horizon length: entry maps of ``P`` and ``A``, rows, scaling.

    Attributes:
        columns: The variables' columns.
        rows: Named row ranges of ``A`` (one per constraint term).
        scale: The variables' scaling (the QP's solution times ``scale`` is ``z``) (n_z,).
        row_scale: The rows' scaling (m,).
    """

    columns: Columns
    rows: dict[str, slice]
    scale: np.ndarray
    row_scale: np.ndarray
    _cost: _MatrixMap
    _constraints: _MatrixMap
    _gradient_cols: np.ndarray

    @property
    def n_z(self) -> int:
        """Variables."""
        return self.columns.n_z

    @property
    def n_rows(self) -> int:
        """Constraint rows."""
        return len(self.row_scale)


@dataclass(frozen=True)
class AssembledQp:
    """The matrices and vectors of one build (scaled, ready for OSQP)."""

    P: sparse.csc_matrix
    q: np.ndarray
    A: sparse.csc_matrix
    lower: np.ndarray
    upper: np.ndarray


def _write_all(costs, constraints, data, columns, cost_out, cons_out, rows=None) -> None:
    for term in costs:
        term.write(data, columns, cost_out)
    for term in constraints:
        start = cons_out.row_count
        term.write(data, columns, cons_out)
        if rows is not None:
            rows[term.name] = slice(start, cons_out.row_count)


def create_layout(
    costs: list, constraints: list, data: IterationData, force_scale: float, force_rows: tuple[str, ...]
) -> QpLayout:
    """Records the terms' entries once and maps them to CSC data arrays (the first build for an ``N``).

    Args:
        costs: The cost terms.
        constraints: The constraint terms (their rows in this order).
        data: One iteration's data (only its shapes matter).
        force_scale: The forces' unit in the QP's variables [N] (the robot's weight).
        force_rows: Names of the constraint terms whose rows are divided by ``force_scale``.

    Returns:
        The layout.
    """
    columns = Columns.of(data.n, data.legs.leg_joints)
    cost_out, cons_out = QpWriter(recording=True), QpWriter(recording=True)
    rows: dict[str, slice] = {}
    _write_all(costs, constraints, data, columns, cost_out, cons_out, rows)
    n_z, m = columns.n_z, cons_out.row_count
    cost_map = _MatrixMap.record(cost_out, (n_z, n_z), upper_triangle=True)
    cons_map = _MatrixMap.record(cons_out, (m, n_z), upper_triangle=False)
    scale = np.ones(n_z)
    scale[columns.u[:, 0:12].ravel()] = force_scale
    row_scale = np.ones(m)
    for name in force_rows:
        if name not in rows:
            raise ValueError(
                f"create_layout: force rows {name!r} are not a constraint term's; terms: {list(rows)}"
            )
        row_scale[rows[name]] = 1.0 / force_scale
    for matrix, row_factor in ((cost_map, scale), (cons_map, row_scale)):
        cols = np.repeat(np.arange(n_z), np.diff(matrix.indptr))
        matrix.entry_scale = scale[cols] * row_factor[matrix.indices]
    gradient_cols = _joined(cost_out.gradient_cols, int)
    return QpLayout(columns, rows, scale, row_scale, cost_map, cons_map, gradient_cols)


def assemble(costs: list, constraints: list, data: IterationData, layout: QpLayout) -> AssembledQp:
    """The scaled QP of one iteration: the terms' values summed into the layout's data arrays.

    Raises:
        RuntimeError: A term wrote blocks of other shapes than when the layout was recorded.
        ValueError: The data's horizon is not the layout's.
    """
    if data.n != layout.columns.n:
        raise ValueError(f"assemble: the data has {data.n} intervals, the layout {layout.columns.n}")
    cost_out = QpWriter(recording=False, shapes=layout._cost.shapes)
    cons_out = QpWriter(recording=False, shapes=layout._constraints.shapes)
    _write_all(costs, constraints, data, layout.columns, cost_out, cons_out)
    if cons_out.row_count != layout.n_rows:
        raise RuntimeError(f"the MPC's QP has {cons_out.row_count} rows, its layout {layout.n_rows}")
    n_z = layout.n_z
    P = layout._cost.matrix(cost_out)
    A = layout._constraints.matrix(cons_out)
    cols = layout._gradient_cols
    gradient = _joined(cost_out.gradient)
    keep = cols >= 0
    q = np.bincount(cols[keep], weights=gradient[keep], minlength=n_z) * layout.scale
    lower = _joined(cons_out.lower) * layout.row_scale
    upper = _joined(cons_out.upper) * layout.row_scale
    return AssembledQp(P, q, A, lower, upper)
