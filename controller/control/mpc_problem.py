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
feasible, or a state away from it, still gives a solution. Every constraint row exists at every knot (inactive
rows get infinite bounds), so the sparsity pattern is fixed and OSQP is set up once per run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from controller.control.kinodynamics import (
    CD,
    GRAVITY_WORLD,
    NU,
    NX,
    OM,
    QD,
    TH,
    BodyModel,
    C,
    KnotStates,
    LegKinematics,
    Linearization,
    Q,
    difference,
    linearize,
    skew,
    step,
)
from controller.control.mpc_reference import MpcReference
from scenarios.terrain import Terrain

GRAVITY = -float(GRAVITY_WORLD[2])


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
        friction: The friction coefficient the MPC assumes (inscribed pyramid).
        f_min: Least normal force of a stance foot [N].
        f_max: Largest normal force [N].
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
    rate_hz: float = 50.0
    w_position: float = 2e4
    w_orientation: float = 1e4
    w_linear_velocity: float = 1e3
    w_angular_velocity: float = 300.0
    w_joints: float = 100.0
    w_foot: float = 1e4
    w_force: float = 1e-4
    w_joint_velocity: float = 10.0
    terminal_factor: float = 5.0
    friction: float = 0.6
    f_min: float = 5.0
    f_max: float = 600.0
    touchdown_margin: float = 0.04
    swing_clearance: float = 0.0
    measurement_gain_pose: float = 0.5
    measurement_gain_velocity: float = 0.3
    osqp_max_iter: int = 200
    osqp_eps: float = 1e-3

    def __post_init__(self) -> None:
        if not self.horizon_s > 0:
            raise ValueError(f"MpcSettings.horizon_s must be > 0 s, got {self.horizon_s}")
        if int(self.intervals) != self.intervals or self.intervals < 20:
            raise ValueError(f"MpcSettings.intervals must be an integer >= 20, got {self.intervals}")
        if not self.rate_hz > 0:
            raise ValueError(f"MpcSettings.rate_hz must be > 0 Hz, got {self.rate_hz}")
        if not 0 < self.f_min < self.f_max:
            raise ValueError("MpcSettings: expected 0 < f_min < f_max")
        if not self.friction > 0:
            raise ValueError(f"MpcSettings.friction must be > 0, got {self.friction}")
        for name in ("measurement_gain_pose", "measurement_gain_velocity"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"MpcSettings.{name} must be in (0, 1], got {getattr(self, name)}")

    @property
    def dt(self) -> float:
        """The interval [s]."""
        return self.horizon_s / self.intervals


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
    """

    t0: float
    dt: float
    measured: KnotStates
    nominal: KnotStates
    nominal_forces: np.ndarray
    nominal_joint_velocities: np.ndarray
    grid: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.nominal) - 1
        if len(self.measured) != 1 or n < 1:
            raise ValueError("Horizon: one measured state and at least two nominal knots expected")
        if np.shape(self.nominal_forces) != (n, 4, 3) or np.shape(self.nominal_joint_velocities) != (n, 12):
            raise ValueError("Horizon: nominal inputs must be (N, 4, 3) forces and (N, 12) joint velocities")
        if np.shape(self.grid) != (n + 1,):
            raise ValueError("Horizon: grid must have N + 1 indices")


@dataclass(frozen=True)
class MpcQP:
    """``min 1/2 y'Py + q'y  s.t.  lower <= A y <= upper``, with ``z = scale * y``.

    ``P`` is upper triangular; both matrices are CSC with a pattern fixed by the layout.

    Attributes:
        P: (n, n) sparse, upper triangle.
        q: (n,).
        A: (m, n) sparse.
        lower: (m,).
        upper: (m,).
        rows: Named row ranges of ``A`` (``"dynamics"``, ``"friction"``, ``"stance_velocity"``, ...).
        linearization: The model at the nominal knots (for reading the solution back).
        horizon: What the QP was built about.
        nominal: The linearization states (the horizon's, with knot 0 the measured state).
        stance: Per stage and foot, the contact schedule (N, 4).
        scale: The variables' scaling: the QP's solution times ``scale`` is ``z`` (forces are solved for in
            units of the robot's weight).
    """

    P: sparse.csc_matrix
    q: np.ndarray
    A: sparse.csc_matrix
    lower: np.ndarray
    upper: np.ndarray
    rows: dict[str, slice]
    linearization: Linearization
    horizon: Horizon
    nominal: KnotStates
    stance: np.ndarray
    scale: np.ndarray

    def __post_init__(self) -> None:
        n = self.P.shape[0]
        if self.P.shape != (n, n) or self.q.shape != (n,) or self.A.shape[1] != n:
            raise ValueError("MpcQP: inconsistent shapes")
        if not (self.A.shape[0] == self.lower.shape[0] == self.upper.shape[0]):
            raise ValueError("MpcQP: A, lower and upper must have as many rows")


def x_index(k: int | np.ndarray, n: int) -> np.ndarray:
    """Columns of ``dx_k`` in ``z``; ``-1`` for knot 0, which is not a variable (``dx_0 = 0``)."""
    k = np.asarray(k)[..., None]
    return np.where(k >= 1, (k - 1) * NX + np.arange(NX), -1)


def u_index(k: int | np.ndarray, n: int) -> np.ndarray:
    """Columns of ``du_k`` in ``z``."""
    return n * NX + np.asarray(k)[..., None] * NU + np.arange(NU)


def _add(vector: np.ndarray, columns: np.ndarray, values: np.ndarray) -> None:
    """``vector[columns] += values`` over the columns that are variables (>= 0), duplicates summed."""
    columns, values = np.ravel(columns), np.ravel(np.broadcast_to(values, np.shape(columns)))
    keep = columns >= 0
    np.add.at(vector, columns[keep], values[keep])


@dataclass
class _Layout:
    """Where the entries of one matrix go: recorded by the first build for a horizon, reused after."""

    shapes: list[tuple[int, ...]]
    rows: list[np.ndarray]
    cols: list[np.ndarray]
    keep: np.ndarray | None = None
    inverse: np.ndarray | None = None
    indices: np.ndarray | None = None
    indptr: np.ndarray | None = None


_LAYOUTS: dict[tuple[str, int, int], _Layout] = {}


class _Triplets:
    """Collects ``(row, col, value)`` blocks, vectorized over knots.

    The blocks a build adds depend only on the horizon's length, never on the data; so the rows and
    columns are computed by the first build of a layout (``key``) and only the values afterwards.
    """

    def __init__(self, key: tuple[str, int, int]) -> None:
        self.layout = _LAYOUTS.get(key)
        self.recording = self.layout is None or self.layout.indptr is None
        if self.recording:
            self.layout = _LAYOUTS[key] = _Layout([], [], [])
        self.values: list[np.ndarray] = []

    def _add(
        self, shape: tuple[int, ...], rows: Callable[[], np.ndarray], cols: Callable[[], np.ndarray], values
    ) -> None:
        layout = self.layout
        if self.recording:
            layout.shapes.append(shape)
            layout.rows.append(rows().ravel())
            layout.cols.append(cols().ravel())
        elif layout.shapes[len(self.values)] != shape:
            raise RuntimeError("the MPC's QP layout changed between builds")
        values = np.asarray(values, dtype=float)
        if values.shape != shape:
            values = np.broadcast_to(values, shape)
        self.values.append(values.ravel())

    def block(self, rows: np.ndarray, cols: np.ndarray, values: np.ndarray) -> None:
        """``rows`` (K, a), ``cols`` (K, b), ``values`` (K, a, b) (broadcast)."""
        shape = (rows.shape[0], rows.shape[1], cols.shape[1])
        self._add(
            shape,
            lambda: np.broadcast_to(rows[:, :, None], shape),
            lambda: np.broadcast_to(cols[:, None, :], shape),
            values,
        )

    def diagonal(self, rows: np.ndarray, cols: np.ndarray, values: np.ndarray) -> None:
        """``rows``, ``cols`` (K, a) paired, ``values`` (K, a) (broadcast)."""
        self._add(tuple(rows.shape), lambda: rows, lambda: cols, values)

    def csc(self, shape: tuple[int, int], upper_triangle: bool = False) -> sparse.csc_matrix:
        """The matrix (duplicates summed; explicit zeros kept, so the pattern depends only on the layout).

        With ``upper_triangle`` only the entries on or above the diagonal are kept.
        """
        layout = self.layout
        if self.recording:
            rows, cols = np.concatenate(layout.rows), np.concatenate(layout.cols)
            keep = (rows >= 0) & (cols >= 0)  # knot 0's state is not a variable
            if upper_triangle:
                keep &= rows <= cols
            keys, inverse = np.unique(cols[keep] * shape[0] + rows[keep], return_inverse=True)
            counts = np.bincount(keys // shape[0], minlength=shape[1])
            layout.keep, layout.inverse = keep, inverse
            layout.indices = (keys % shape[0]).astype(np.int64)
            layout.indptr = np.concatenate([[0], np.cumsum(counts)])
            layout.rows, layout.cols = [], []
        values = np.concatenate(self.values)[layout.keep]
        data = np.bincount(layout.inverse, weights=values, minlength=len(layout.indices))
        return sparse.csc_matrix((data, layout.indices, layout.indptr), shape=shape)


def _half_spaces(terrain: Terrain, boxes: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Per box index (-1: none), the 4 half-spaces ``n . xy <= b`` of its top shrunk by ``margin``."""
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


def build_mpc_qp(
    body: BodyModel,
    legs: LegKinematics,
    reference: MpcReference,
    terrain: Terrain,
    horizon: Horizon,
    settings: MpcSettings,
) -> MpcQP:
    """Builds the QP of one MPC iteration (no solver involved).

    Args:
        body: The rigid body.
        legs: The leg kinematics.
        reference: The offline motion on its grid.
        terrain: The planned terrain (swing heights and touchdown regions).
        horizon: The knot times, the measured state and the linearization trajectory.
        settings: Weights and limits.

    Returns:
        The QP in the deviations from the linearization trajectory.
    """
    n, dt = len(horizon.nominal) - 1, horizon.dt
    # Knot 0 is linearized at the measured state itself, so dx_0 = 0 is not a variable; the mismatch with
    # the shifted solution goes into the first interval's dynamics residual.
    nominal = horizon.nominal
    measured = horizon.measured
    nominal = KnotStates(
        np.concatenate([measured.com, nominal.com[1:]]),
        np.concatenate([measured.rotation, nominal.rotation[1:]]),
        np.concatenate([measured.com_velocity, nominal.com_velocity[1:]]),
        np.concatenate([measured.angular_velocity, nominal.angular_velocity[1:]]),
        np.concatenate([measured.joint_positions, nominal.joint_positions[1:]]),
    )
    knots = np.arange(n + 1)
    stages = np.arange(n)
    n_z = n * NX + n * NU
    grid = horizon.grid
    contact = reference.contact[grid]  # (N + 1, 4), at the knot times
    stance = contact[:-1]  # stage k spans [t_k, t_k+1]: the schedule at its start

    # Linearize at every knot (the last knot's A, B are unused but its feet are).
    forces_all = np.concatenate([horizon.nominal_forces, horizon.nominal_forces[-1:]])
    lin = linearize(body, legs, nominal, forces_all, dt)
    next_states = step(
        body,
        legs,
        nominal.take(slice(0, n)),
        horizon.nominal_forces,
        horizon.nominal_joint_velocities,
        dt,
        feet_base=lin.feet_base[:-1],
    )
    residual = difference(next_states, nominal.take(slice(1, n + 1)))  # (N, 24)

    # ---- cost ----
    cost = _Triplets(("cost", n, n_z))
    q_vec = np.zeros(n_z)
    weights = np.zeros(NX)
    weights[C] = settings.w_position
    weights[TH] = settings.w_orientation
    weights[CD] = settings.w_linear_velocity
    weights[OM] = settings.w_angular_velocity
    weights[Q] = settings.w_joints
    state_weights = np.tile(weights, (n + 1, 1))
    state_weights[0] = 0.0  # dx_0 is fixed by the measurement
    state_weights[-1] *= settings.terminal_factor
    target = difference(reference.states.take(grid), nominal)  # x_ref - x_bar
    cols_x = x_index(knots, n)
    cost.diagonal(cols_x, cols_x, state_weights)
    _add(q_vec, cols_x, -state_weights * target)

    # Foot positions of swing feet: r = r_bar + M dx, M over (c, theta, q_leg).
    swing_knots = ~contact
    swing_knots[0] = False
    feet_target = reference.feet_world[grid] - lin.feet_world  # (N + 1, 4, 3)
    for i, joints in enumerate(legs.leg_joints):
        m = np.zeros((n + 1, 3, 9))
        m[:, :, 0:3] = np.eye(3)
        m[:, :, 3:6] = -skew(lin.levers_world[:, i])
        m[:, :, 6:9] = lin.foot_jacobians_world[:, i]
        w = settings.w_foot * swing_knots[:, i]
        cols = np.concatenate([cols_x[:, C], cols_x[:, TH], cols_x[:, 12 + joints]], axis=1)  # (N + 1, 9)
        cost.block(cols, cols, w[:, None, None] * np.einsum("kai,kaj->kij", m, m))
        q_vec_block = -w[:, None] * np.einsum("kai,ka->ki", m, feet_target[:, i])
        _add(q_vec, cols, q_vec_block)

    # Inputs: forces toward the static distribution, joint velocities toward the motion's.
    cols_u = u_index(stages, n)
    input_weights = np.zeros((n, NU))
    input_weights[:, 0:12] = settings.w_force
    input_weights[:, QD] = settings.w_joint_velocity
    cost.diagonal(cols_u, cols_u, input_weights)
    input_target = np.zeros((n, NU))
    input_target[:, 0:12] = (reference.forces[grid[:-1]] - horizon.nominal_forces).reshape(n, 12)
    input_target[:, QD] = reference.joint_velocities[grid[:-1]] - horizon.nominal_joint_velocities
    _add(q_vec, cols_u, -input_weights * input_target)
    cost.diagonal(np.arange(n_z)[None], np.arange(n_z)[None], np.full((1, n_z), 1e-6))  # strictly convex
    P = cost.csc((n_z, n_z), upper_triangle=True)

    # ---- constraints ----
    cons = _Triplets(("constraints", n, n_z))
    lower: list[np.ndarray] = []
    upper: list[np.ndarray] = []
    rows: dict[str, slice] = {}
    row = 0

    def rows_of(name: str, count: int, width: int) -> np.ndarray:
        nonlocal row
        index = row + np.arange(count * width).reshape(count, width)
        rows[name] = slice(row, row + count * width)
        row += count * width
        return index

    # Dynamics: dx_k+1 - A_k dx_k - B_k du_k = residual_k.
    r = rows_of("dynamics", n, NX)
    xk, xk1, uk = cols_x[:-1], cols_x[1:], cols_u
    A, B = lin.A[:-1], lin.B[:-1]
    cons.diagonal(r, xk1, np.ones((n, NX)))
    diag_rows = np.concatenate([r[:, C], r[:, CD], r[:, OM], r[:, Q]], axis=1)
    diag_cols = np.concatenate([xk[:, C], xk[:, CD], xk[:, OM], xk[:, Q]], axis=1)
    cons.diagonal(diag_rows, diag_cols, -1.0)
    cons.diagonal(r[:, C], xk[:, CD], -dt)
    cons.block(r[:, TH], xk[:, TH], -A[:, TH, TH])
    cons.block(r[:, TH], xk[:, OM], -A[:, TH, OM])
    cons.block(r[:, OM], xk[:, TH], -A[:, OM, TH])
    cons.block(r[:, OM], xk[:, Q], -A[:, OM, Q])
    force_cols = uk[:, 0:12]
    cons.diagonal(np.tile(r[:, CD], (1, 4)), force_cols, -dt / body.mass)
    cons.block(r[:, OM], force_cols, -B[:, OM, 0:12])
    cons.diagonal(r[:, Q], uk[:, QD], -dt)
    lower.append(residual.ravel())
    upper.append(residual.ravel())

    # Friction pyramids (inscribed) and normal-force bounds; swing feet: f = 0.
    mu = settings.friction / np.sqrt(2.0)
    pyramid = np.array([[1, 0, -mu], [-1, 0, -mu], [0, 1, -mu], [0, -1, -mu], [0, 0, 1]], dtype=float)
    r = rows_of("friction", n * 4, 5).reshape(n, 4, 5)
    nominal_f = horizon.nominal_forces  # (N, 4, 3)
    lo = np.zeros((n, 4, 5))
    hi = np.zeros((n, 4, 5))
    pf = np.einsum("ab,kib->kia", pyramid, nominal_f)
    for i in range(4):
        cons.block(r[:, i], force_cols[:, 3 * i : 3 * i + 3], pyramid)
    lo[..., :4] = -np.inf
    hi[..., :4] = -pf[..., :4]
    lo[..., 4] = np.where(stance, settings.f_min, 0.0) - nominal_f[..., 2]
    hi[..., 4] = np.where(stance, settings.f_max, 0.0) - nominal_f[..., 2]
    lower.append(lo.ravel())
    upper.append(hi.ravel())

    # Stance feet do not move: c_dot + omega x l_i + R J_i q_dot_i = 0 (about the nominal).
    r = rows_of("stance_velocity", n * 4, 3).reshape(n, 4, 3)
    lo = np.full((n, 4, 3), -np.inf)
    hi = np.full((n, 4, 3), np.inf)
    levers = lin.levers_world[:-1]
    jac = lin.foot_jacobians_world[:-1]
    for i, joints in enumerate(legs.leg_joints):
        cons.diagonal(r[:, i], xk[:, CD], 1.0)
        cons.block(r[:, i], xk[:, OM], -skew(levers[:, i]))
        cons.block(r[:, i], uk[:, 12 + joints], jac[:, i])
        velocity = (
            nominal.com_velocity[:-1]
            + np.cross(nominal.angular_velocity[:-1], levers[:, i])
            + np.einsum("kab,kb->ka", jac[:, i], horizon.nominal_joint_velocities[:, joints])
        )
        lo[stance[:, i], i] = -velocity[stance[:, i]]
        hi[stance[:, i], i] = -velocity[stance[:, i]]
    lower.append(lo.ravel())
    upper.append(hi.ravel())

    # Swing feet above the terrain (planned heights under the planned feet), knots 1..N.
    r = rows_of("swing_height", n * 4, 1).reshape(n, 4, 1)
    lo = np.full((n, 4), -np.inf)
    x1 = cols_x[1:]
    for i, joints in enumerate(legs.leg_joints):
        cons.diagonal(r[:, i], x1[:, 2:3], 1.0)
        cons.block(r[:, i], x1[:, TH], -skew(lin.levers_world[1:, i])[:, 2:3, :])
        cons.block(r[:, i], x1[:, 12 + joints], lin.foot_jacobians_world[1:, i, 2:3, :])
    swing = ~contact[1:]
    height = reference.terrain_height[grid[1:]] + settings.swing_clearance - lin.feet_world[1:, :, 2]
    lo[swing] = height[swing]
    lower.append(lo.ravel())
    upper.append(np.full(n * 4, np.inf))

    # Touchdown feet inside their planned stone, knots 1..N where the foot lands.
    r = rows_of("touchdown", n * 4, 4).reshape(n, 4, 4)
    touchdown = contact[1:] & ~contact[:-1]
    boxes = np.where(touchdown, reference.box[grid[1:]], -1)
    normals, offsets = _half_spaces(terrain, boxes, settings.touchdown_margin)  # (N, 4, 4, 2), (N, 4, 4)
    normals_safe = np.where(boxes[..., None, None] >= 0, normals, 0.0)
    for i, joints in enumerate(legs.leg_joints):
        nrm = normals_safe[:, i]  # (N, 4, 2)
        cons.block(r[:, i], x1[:, 0:2], nrm)
        cons.block(r[:, i], x1[:, TH], nrm @ (-skew(lin.levers_world[1:, i])[:, 0:2, :]))
        cons.block(r[:, i], x1[:, 12 + joints], nrm @ lin.foot_jacobians_world[1:, i, 0:2, :])
    hi = offsets - np.einsum("kiab,kib->kia", normals_safe, lin.feet_world[1:, :, 0:2])
    hi = np.where(boxes[..., None] >= 0, hi, np.inf)
    lower.append(np.full(n * 4 * 4, -np.inf))
    upper.append(hi.ravel())

    # Joint limits (knots 1..N) and joint velocity limits (stages).
    robot = legs.robot
    r = rows_of("joint_limits", n, 12)
    cons.diagonal(r, x1[:, Q], 1.0)
    lower.append((robot.joint_lower - nominal.joint_positions[1:]).ravel())
    upper.append((robot.joint_upper - nominal.joint_positions[1:]).ravel())
    r = rows_of("joint_velocity_limits", n, 12)
    cons.diagonal(r, uk[:, QD], 1.0)
    lower.append((-robot.velocity_limit - horizon.nominal_joint_velocities).ravel())
    upper.append((robot.velocity_limit - horizon.nominal_joint_velocities).ravel())

    A_matrix = cons.csc((row, n_z))
    # Forces in units of the robot's weight (variables and friction rows), so every row's residual is of
    # order one and OSQP's relative tolerance does not let a position row be off by a force's size in N.
    weight = body.mass * GRAVITY
    scale = np.ones(n_z)
    scale[cols_u[:, 0:12].ravel()] = weight
    row_scale = np.ones(row)
    row_scale[rows["friction"]] = 1.0 / weight
    _scale(A_matrix, scale, row_scale)
    _scale(P, scale, scale)
    lower_all, upper_all = np.concatenate(lower) * row_scale, np.concatenate(upper) * row_scale
    return MpcQP(
        P,
        q_vec * scale,
        A_matrix,
        lower_all,
        upper_all,
        rows,
        lin,
        horizon,
        nominal,
        stance,
        scale,
    )


def _scale(matrix: sparse.csc_matrix, column_scale: np.ndarray, row_scale: np.ndarray) -> None:
    """``diag(r) M diag(c)`` in place, keeping the stored pattern."""
    columns = np.repeat(np.arange(matrix.shape[1]), np.diff(matrix.indptr))
    matrix.data *= column_scale[columns] * row_scale[matrix.indices]
