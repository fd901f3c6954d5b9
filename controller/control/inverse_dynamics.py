"""Whole-body inverse dynamics as a QP solved with OSQP: joint accelerations, contact forces, torques.

Decision variables ``x = [a (18), f (12)]``: the joint-space acceleration (Pinocchio's convention: base
linear and angular acceleration in the base frame, then the 12 joints) and one force per foot (world
frame [N], ``LEG_NAMES`` order). The torques follow from the actuated rows of the equations of motion,
``tau = M_j a + h_j - J_j^T f``, so they are not variables.

The QP is assembled from small named terms (:mod:`controller.control.wbc_terms`), listed by a
:class:`Formulation`. Constraints:

* :class:`~controller.control.wbc_terms.FloatingBaseDynamics`: ``M_b a + h_b = J_b^T f`` (the six
  unactuated rows);
* :class:`~controller.control.wbc_terms.StanceFootAcceleration`: no acceleration of stance feet,
  ``J_c a + Jdot_c v = -K_d v_c`` (a little damping of foot drift);
* :class:`~controller.control.wbc_terms.ContactForces`: the friction pyramids and normal-force bounds of
  the :class:`~controller.control.contact_model.ContactModel` for stance feet, ``f = 0`` for swing feet;
* :class:`~controller.control.wbc_terms.TorqueLimits`: ``|tau| <= tau_max`` (the URDF's effort limits).
  When the QP is infeasible with them (after a hard impact, or with a late state), it is solved again
  without them and the torques are clipped, as the drives would (``Solution.torque_limits_relaxed``).

Cost, each task ``1/2 w |J a + Jdot v - a_des|^2`` with ``a_des`` a PD law plus feed-forward:

======================  ======  ==========  ==========
task                    weight  Kp [1/s^2]  Kd [1/s]
======================  ======  ==========  ==========
torso position          100     400         40
torso orientation       100     400         40
swing foot position     100     900         60
joint posture           1       100         20
force regularization    1e-3    (toward ``targets.contact_forces`` or an even split of the weight)
======================  ======  ==========  ==========

plus ``1e-8 |x|^2`` so the cost is strictly convex.

:func:`build_qp` builds the QP (no solver involved: testable on its own); :class:`WholeBodyController`
keeps one :class:`~controller.control.qp_solver.OsqpSolver` with the QP's fixed sparsity pattern
(:func:`qp_sparsity`: which entries the kinematic tree lets be nonzero), updates its values and warm
starts it every tick.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import sparse

from controller.control.contact_model import ContactModel
from controller.control.external_wrench import ExternalWrench, ObserverSettings, WrenchObserver
from controller.control.qp_solver import OsqpSettings, OsqpSolver, SparseQP
from controller.control.targets import Targets
from controller.control.wbc_terms import (
    FORCES,
    N_F,
    N_V,
    N_X,
    Constraint,
    ContactForces,
    FloatingBaseDynamics,
    ForceRegularizationTask,
    JointPostureTask,
    Kinematics,
    StanceFootAcceleration,
    SwingFootTask,
    Task,
    TorqueLimits,
    TorsoOrientationTask,
    TorsoPositionTask,
    compute_kinematics,
    joint_torque_map,
    structural_kinematics,
)
from controller.errors import ControllerError, ControllerInputError
from controller.scaling import RobotScale
from controller.trusted import trusted
from robots.model import RobotModel

__all__ = [
    "N_F",
    "N_V",
    "N_X",
    "OSQP_SETTINGS",
    "QP",
    "TORQUE_LIMITS",
    "Formulation",
    "Gains",
    "Kinematics",
    "QpPattern",
    "Solution",
    "WholeBodyController",
    "build_qp",
    "qp_sparsity",
]

HESSIAN_REGULARIZATION = 1e-8
"""Added to the Hessian's diagonal so the cost is strictly convex."""
TORQUE_LIMITS = "torque limits"
"""The name of the rows that are dropped when the QP is infeasible with them."""
OSQP_SETTINGS = OsqpSettings(eps_abs=1e-5, eps_rel=1e-5, max_iter=4000, polishing=False, scaling=2)
"""OSQP's settings for the inverse dynamics."""


@dataclass(frozen=True)
class Gains:
    """Task weights and PD gains of the inverse dynamics (see the module docstring).

    The contact model (friction, force bounds) is not a gain: it is the controller's
    :class:`~controller.control.contact_model.ContactModel`.
    """

    w_base: float = 100.0
    w_swing: float = 100.0
    w_posture: float = 1.0
    w_force: float = 1e-3
    kp_base: float = 400.0
    kd_base: float = 40.0
    kp_orientation: float = 400.0
    kd_orientation: float = 40.0
    kp_swing: float = 900.0
    kd_swing: float = 60.0
    kp_posture: float = 100.0
    kd_posture: float = 20.0
    kd_stance: float = 10.0
    full_gain_age_s: float = 0.015

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if name != "full_gain_age_s" and not (math.isfinite(value) and value >= 0.0):
                raise ControllerInputError(f"Gains.{name}: expected a finite number >= 0, got {value}")
        if not (math.isfinite(self.full_gain_age_s) and self.full_gain_age_s > 0.0):
            raise ControllerInputError(f"full_gain_age_s: expected > 0 s, got {self.full_gain_age_s}")

    @classmethod
    def for_robot(cls, robot: RobotModel) -> Gains:
        """The gains of a robot: those tuned on ANYmal C, scaled (``controller/scaling.py``)."""
        scale = RobotScale.of(robot)
        tuned = cls()
        return cls(
            w_force=scale.per_force2(tuned.w_force),
            **{
                name: (scale.stiffness_per_s2 if name.startswith("kp") else scale.rate_per_s)(
                    getattr(tuned, name)
                )
                for name in (
                    "kp_base",
                    "kd_base",
                    "kp_orientation",
                    "kd_orientation",
                    "kp_swing",
                    "kd_swing",
                    "kp_posture",
                    "kd_posture",
                    "kd_stance",
                )
            },
        )

    def for_measurement_age(self, age_s: float) -> Gains:
        """The gains for a measured state ``age_s`` [s] old.

        Feedback on a late state loses phase in proportion to the loop's bandwidth times the delay; the
        swing-foot loop (about 30 rad/s, critically damped) oscillated at 30 ms. Up to ``full_gain_age_s``
        the gains apply as set; beyond it every loop's bandwidth scales by ``s = full_gain_age_s / age_s``
        (``kd`` by ``s``, ``kp`` by ``s**2``, the damping ratio kept), so bandwidth times delay stays what
        it is at ``full_gain_age_s``.

        Raises:
            ControllerInputError: On a negative or non-finite age.
        """
        if not (math.isfinite(age_s) and age_s >= 0.0):
            raise ControllerInputError(f"measurement age: expected >= 0 s, got {age_s}")
        if age_s <= self.full_gain_age_s:
            return self
        s = self.full_gain_age_s / age_s
        return replace(
            self,
            kp_base=self.kp_base * s**2,
            kd_base=self.kd_base * s,
            kp_orientation=self.kp_orientation * s**2,
            kd_orientation=self.kd_orientation * s,
            kp_swing=self.kp_swing * s**2,
            kd_swing=self.kd_swing * s,
            kp_posture=self.kp_posture * s**2,
            kd_posture=self.kd_posture * s,
            kd_stance=self.kd_stance * s,
        )


@dataclass(frozen=True, eq=False)
class Formulation:
    """The terms of the inverse-dynamics QP: the tasks summed into the cost and the constraints stacked.

    Attributes:
        tasks: The cost terms.
        constraints: The constraint terms, in row order.
    """

    tasks: tuple[Task, ...]
    constraints: tuple[Constraint, ...]

    @classmethod
    def standard(
        cls, robot: RobotModel, gains: Gains, contact_model: ContactModel | None = None
    ) -> Formulation:
        """The tasks and constraints of the module docstring with ``gains`` and ``contact_model``.

        The contact model is the robot's (:meth:`ContactModel.for_robot`) when ``None``.
        """
        contact_model = contact_model or ContactModel.for_robot(robot)
        return cls(
            tasks=(
                TorsoPositionTask(gains.w_base, gains.kp_base, gains.kd_base),
                TorsoOrientationTask(gains.w_base, gains.kp_orientation, gains.kd_orientation),
                SwingFootTask(gains.w_swing, gains.kp_swing, gains.kd_swing),
                JointPostureTask(gains.w_posture, gains.kp_posture, gains.kd_posture),
                ForceRegularizationTask(gains.w_force, robot.mass, contact_model),
            ),
            constraints=(
                FloatingBaseDynamics(),
                StanceFootAcceleration(gains.kd_stance),
                ContactForces(contact_model),
                TorqueLimits(np.asarray(robot.effort_limit, dtype=float)),
            ),
        )


@dataclass(frozen=True, eq=False)
class QP:
    """``min 1/2 x'Px + q'x  s.t.  lower <= Ax <= upper`` over ``x = [a, f]``, dense.

    Attributes:
        P: The Hessian, symmetric, (30, 30).
        q: (30,).
        A: The constraint rows, (m, 30).
        lower: (m,).
        upper: (m,).
        torque_map: ``(T, t)`` with the joint torques ``tau = T x + t`` [N m], (12, 30) and (12,).
        row_blocks: Each constraint's name and rows of ``A``, in order.
    """

    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    torque_map: tuple[np.ndarray, np.ndarray]
    row_blocks: tuple[tuple[str, slice], ...] = ()

    def __post_init__(self) -> None:
        n = self.P.shape[0]
        if self.P.shape != (n, n) or self.q.shape != (n,) or self.A.ndim != 2 or self.A.shape[1] != n:
            raise ControllerInputError(
                f"QP: expected P (n, n), q (n,) and A (m, n), got {self.P.shape}, {self.q.shape} and "
                f"{self.A.shape}"
            )
        if not (self.A.shape[0] == self.lower.shape[0] == self.upper.shape[0]):
            raise ControllerInputError(
                f"QP: expected as many bounds as rows of A ({self.A.shape[0]}), got {self.lower.shape} and "
                f"{self.upper.shape}"
            )

    def rows_of(self, name: str) -> slice:
        """The rows of the constraint ``name``.

        Raises:
            ControllerInputError: When the QP has no such constraint.
        """
        for block, rows in self.row_blocks:
            if block == name:
                return rows
        names = ", ".join(block for block, _ in self.row_blocks)
        raise ControllerInputError(f"the QP has no constraint {name!r} (expected one of: {names})")


def build_qp(kin: Kinematics, targets: Targets, formulation: Formulation) -> QP:
    """Builds the inverse-dynamics QP at one state (see the module docstring).

    The tasks' rows are stacked into one weighted least-squares system ``W^(1/2) (J x - b)``, so the cost
    is ``P = J'WJ``, ``q = -J'Wb`` with one product.

    Args:
        kin: Kinematics and dynamics at the state (:func:`~controller.control.wbc_terms.compute_kinematics`).
        targets: The controller's targets.
        formulation: The tasks and constraints (:meth:`Formulation.standard`).

    Returns:
        The QP over ``x = [a, f]``.
    """
    residuals = [task.residual(kin, targets) for task in formulation.tasks]
    counts = [r.target.shape[0] for r in residuals]  # TaskResidual.rows, without the property call
    jacobian = np.zeros((sum(counts), N_X))
    stacked, weights, row = [], [], 0
    for r, count in zip(residuals, counts, strict=True):
        jacobian[row : row + count, r.columns] = r.jacobian
        stacked.append(r.target)
        weights.append(r.weight)
        row += count
    target = np.concatenate(stacked, dtype=float)
    weighted = jacobian.T * np.array(weights, dtype=float).repeat(counts)
    P = weighted @ jacobian
    P.ravel()[:: N_X + 1] += HESSIAN_REGULARIZATION  # a view: matmul's result is C-contiguous
    q = -(weighted @ target)
    matrices, lower, upper, row_blocks, row = [], [], [], [], 0
    for constraint in formulation.constraints:
        block = constraint.rows(kin, targets)
        count = block.lower.shape[0]  # ConstraintRows.rows
        row_blocks.append((block.name, slice(row, row + count)))
        matrices.append(block.matrix)
        lower.append(block.lower)
        upper.append(block.upper)
        row += count
    # The shapes hold by construction (every term's rows have theirs): no QP.__post_init__.
    return trusted(
        QP,
        P=P,
        q=q,
        A=np.concatenate(matrices),
        lower=np.concatenate(lower),
        upper=np.concatenate(upper),
        torque_map=joint_torque_map(kin),
        row_blocks=tuple(row_blocks),
    )


@dataclass(frozen=True, eq=False)
class QpPattern:
    """The fixed sparsity pattern of the inverse-dynamics QP and how to gather a dense QP's values into it.

    Attributes:
        P: The pattern of ``P``'s upper triangle, CSC (its values are unused).
        A: The pattern of ``A``, CSC.
    """

    P: sparse.csc_matrix
    A: sparse.csc_matrix
    _P_flat: np.ndarray = field(init=False, repr=False)  # each stored entry's index in the dense P
    _A_flat: np.ndarray = field(init=False, repr=False)
    _P_shape: tuple[int, int] = field(init=False, repr=False)  # scipy's shape is a Python property
    _A_shape: tuple[int, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.P.shape != (N_X, N_X) or self.A.shape[1] != N_X:
            raise ControllerInputError(
                f"QpPattern: expected P ({N_X}, {N_X}) and A (m, {N_X}), got {self.P.shape} and "
                f"{self.A.shape}"
            )
        for name, matrix in (("P", self.P), ("A", self.A)):
            columns = np.repeat(np.arange(N_X), np.diff(matrix.indptr))
            object.__setattr__(self, f"_{name}_flat", matrix.indices * N_X + columns)
            object.__setattr__(self, f"_{name}_shape", tuple(matrix.shape))

    @classmethod
    def from_masks(cls, hessian: np.ndarray, constraints: np.ndarray) -> QpPattern:
        """The pattern of ``hessian``'s upper triangle (30, 30) and of ``constraints`` (m, 30), booleans."""
        upper = sparse.csc_matrix(np.triu(hessian).astype(float))
        rows = sparse.csc_matrix(np.asarray(constraints, dtype=float))
        upper.sort_indices()
        rows.sort_indices()
        return cls(upper, rows)

    def sparse(self, qp: QP) -> SparseQP:
        """``qp`` in this pattern, in new matrices (entries outside it are dropped: zero by construction)."""
        P, A = self.P.copy(), self.A.copy()
        self.gather(qp, P, A)
        return SparseQP(P, qp.q, A, qp.lower, qp.upper)

    def gather(self, qp: QP, P: sparse.csc_matrix, A: sparse.csc_matrix) -> None:
        """Writes ``qp``'s values into the data of ``P`` and ``A``, matrices of this pattern.

        A controller keeps two such matrices and overwrites them every tick: no scipy constructor (about
        15 us each) and the same index arrays, so OSQP's pattern check is quick.

        Raises:
            ControllerInputError: When ``qp``'s shape or ``P``'s or ``A``'s pattern is not this one's.
        """
        if qp.A.shape != self._A_shape or qp.P.shape != self._P_shape:
            raise ControllerInputError(
                f"QpPattern: expected a QP with P {self.P.shape} and A {self.A.shape}, got {qp.P.shape} and "
                f"{qp.A.shape}"
            )
        if P.data.shape != self._P_flat.shape or A.data.shape != self._A_flat.shape:
            raise ControllerInputError(
                f"QpPattern: expected matrices with {self._P_flat.size} and {self._A_flat.size} entries, got "
                f"{P.data.size} and {A.data.size}"
            )
        # The indices are in range by construction: mode "clip" lets numpy write into ``out`` directly
        # (with "raise" it fills a buffer first).
        qp.P.take(self._P_flat, out=P.data, mode="clip")
        qp.A.take(self._A_flat, out=A.data, mode="clip")

    def outside(self, qp: QP) -> float:
        """The largest magnitude of ``qp``'s entries outside the pattern (0 when the pattern holds)."""
        hessian = np.triu(np.abs(qp.P))
        hessian.ravel()[self._P_flat] = 0.0
        rows = np.abs(qp.A)
        rows.ravel()[self._A_flat] = 0.0
        return float(max(hessian.max(), rows.max()))


def qp_sparsity(robot: RobotModel, formulation: Formulation) -> QpPattern:
    """The entries of the QP that can be nonzero at any state, from the robot's kinematic tree.

    The terms are evaluated on :func:`~controller.control.wbc_terms.structural_kinematics` (1 where the tree
    lets an entry be nonzero) with every foot in swing, so every task's rows are there; a task's Hessian
    pattern is ``|J|'|J|`` (its weight does not matter), the constraints' pattern their nonzero entries.
    """
    kin = structural_kinematics(robot)
    targets = Targets(
        np.zeros(3),
        np.array([0.0, 0.0, 0.0, 1.0]),
        *(np.zeros(3) for _ in range(4)),
        np.zeros(12),
        np.zeros(12),
        *(np.zeros((4, 3)) for _ in range(3)),
        np.zeros(4, dtype=bool),
    )
    hessian = np.eye(N_X, dtype=bool)
    for task in formulation.tasks:
        residual = task.residual(kin, targets)
        jacobian = np.zeros((residual.rows, N_X))
        jacobian[:, residual.columns] = np.abs(residual.jacobian)
        hessian |= (jacobian.T @ jacobian) > 0.0
    rows = np.concatenate([c.rows(kin, targets).matrix for c in formulation.constraints]) != 0.0
    return QpPattern.from_masks(hessian, rows)


@dataclass(frozen=True)
class Solution:
    """One inverse-dynamics solution.

    Attributes:
        acceleration: Joint-space acceleration, Pinocchio convention, (18,).
        forces: Contact forces, world frame [N], (4, 3).
        torques: Joint torques [N m], (12,), within the effort limits.
        status: OSQP's status (:class:`~controller.control.qp_solver.SolveStatus` value, e.g. ``"solved"``).
        solve_time_s: Wall time of the whole solve [s].
        pinocchio_s: Of which Pinocchio's kinematics and dynamics [s].
        osqp_s: Of which OSQP's update and solve [s] (the rest builds the QP in numpy).
        torque_limits_relaxed: Whether the QP was infeasible with the torque limits and was solved
            without them (the torques are then clipped to the limits).
        iterations: OSQP's ADMM iterations (of both solves when the torque limits were relaxed).
    """

    acceleration: np.ndarray
    forces: np.ndarray
    torques: np.ndarray
    status: str
    solve_time_s: float
    pinocchio_s: float = 0.0
    osqp_s: float = 0.0
    torque_limits_relaxed: bool = False
    iterations: int = 0


class WholeBodyController:
    """Solves the inverse-dynamics QP every tick with one warm-started OSQP instance of a fixed pattern.

    Args:
        robot: The robot model.
        gains: Task weights and gains; the robot's (:meth:`Gains.for_robot`) when ``None``.
        contact_model: Friction and force bounds; the robot's (:meth:`ContactModel.for_robot`) when
            ``None``.
        settings: OSQP's settings; :data:`OSQP_SETTINGS` when ``None``.
        observer: The external-wrench observer's settings (:mod:`controller.control.external_wrench`);
            ``None`` for the robot's (:meth:`ObserverSettings.for_robot`), ``False`` for no observer (the
            floating base then counts on no external wrench).
    """

    def __init__(
        self,
        robot: RobotModel,
        gains: Gains | None = None,
        contact_model: ContactModel | None = None,
        settings: OsqpSettings | None = None,
        observer: ObserverSettings | bool | None = None,
    ) -> None:
        self.robot = robot
        self.observer: WrenchObserver | None = None
        if observer is not False:
            legs = 6 + np.array([np.asarray(ix) for ix in robot.leg_joint_indices], dtype=int)
            self.observer = WrenchObserver(
                robot.mass,
                legs,
                observer if isinstance(observer, ObserverSettings) else ObserverSettings.for_robot(robot),
            )
        self.gains = gains or Gains.for_robot(robot)
        self.contact_model = contact_model or ContactModel.for_robot(robot)
        self._data = robot.create_data()
        self._lowest_torques = -robot.effort_limit
        self._solver = OsqpSolver(settings or OSQP_SETTINGS, name="inverse-dynamics QP")
        self._formulation_gains = self.gains
        self._formulation = Formulation.standard(robot, self.gains, self.contact_model)
        self.pattern = qp_sparsity(robot, self._formulation)
        # OSQP's matrices, overwritten every tick (QpPattern.gather).
        self._P = self.pattern.P.copy()
        self._A = self.pattern.A.copy()
        self.last_kinematics: Kinematics | None = None
        """The kinematics of the last :meth:`solve`'s state (the measured one)."""

    def kinematics(self, q: np.ndarray, v: np.ndarray) -> Kinematics:
        """Pinocchio's kinematics and dynamics at ``(q, v)``."""
        return compute_kinematics(self.robot, self._data, q, v)

    def formulation(self, gains: Gains) -> Formulation:
        """The QP's terms with ``gains`` (and the controller's contact model), cached for the last gains."""
        if gains is not self._formulation_gains:
            self._formulation = Formulation.standard(self.robot, gains, self.contact_model)
            self._formulation_gains = gains
        return self._formulation

    @property
    def external_wrench(self) -> ExternalWrench | None:
        """The observer's estimate of the unmodelled wrench on the torso, ``None`` without an observer."""
        return None if self.observer is None else self.observer.estimate

    def solve(
        self,
        q: np.ndarray,
        v: np.ndarray,
        targets: Targets,
        *,
        measurement_age_s: float = 0.0,
        measured_time_s: float | None = None,
        foot_contact: np.ndarray | None = None,
    ) -> Solution:
        """Torques that realize the targets as well as the constraints allow.

        With an observer and ``measured_time_s``, the measured state first updates the external-wrench
        estimate, which the floating-base rows then count on (``targets.external_wrench`` is replaced by
        it), and the torques are recorded from ``measured_time_s + measurement_age_s`` on.

        Args:
            q: Configuration, Pinocchio convention, (19,).
            v: Velocity, Pinocchio convention, (18,).
            targets: The controller's targets.
            measurement_age_s: How old ``q, v`` are [s]; past ``Gains.full_gain_age_s`` the feedback gains
                are lowered (:meth:`Gains.for_measurement_age`).
            measured_time_s: When ``q, v`` were true [s] (the observer's clock); ``None`` leaves the
                observer alone.
            foot_contact: The contact estimate of the measured state (4,), the observer's stance; the
                targets' schedule when ``None``.

        Returns:
            The solution.

        Raises:
            ControllerInputError: On a bad measurement age.
            ControllerError: When OSQP fails or does not solve the QP, with and without the torque limits.
        """
        began = time.perf_counter()
        kin = self.kinematics(q, v)
        self.last_kinematics = kin
        observer = self.observer if measured_time_s is not None else None
        if observer is not None:
            stance = targets.contact if foot_contact is None else foot_contact
            wrench = observer.update(
                measured_time_s,
                v,
                kin.mass_matrix,
                kin.nonlinear,
                kin.contact_jacobian,
                kin.base_jacobian,
                np.asarray(stance, dtype=bool),
            )
            targets = targets.with_external_wrench(wrench)
        kinematics_done = time.perf_counter()
        qp = build_qp(kin, targets, self.formulation(self.gains.for_measurement_age(measurement_age_s)))
        self.pattern.gather(qp, self._P, self._A)
        sparse_qp = SparseQP(self._P, qp.q, self._A, qp.lower, qp.upper)
        built = time.perf_counter()
        result = self._solver.solve(sparse_qp)
        iterations = result.iterations
        relaxed = False
        if not result.solved:
            # The torque limits cannot all be met (after a hard impact, or a late state): solve without
            # them and clip the torques, as the drives would.
            rows = qp.rows_of(TORQUE_LIMITS)
            lower, upper = qp.lower.copy(), qp.upper.copy()
            lower[rows], upper[rows] = -np.inf, np.inf
            first = result.status.value
            result = self._solver.resolve_with_bounds(lower, upper)
            iterations += result.iterations
            relaxed = True
            if not result.solved:
                raise ControllerError(
                    f"the inverse-dynamics QP is not solved (OSQP: {first} with the torque limits, "
                    f"{result.status.value} without them): expected 'solved'"
                )
        solved = time.perf_counter()
        x = result.x
        torques = qp.torque_map[0] @ x + qp.torque_map[1]
        # np.clip's arithmetic, without its Python dispatch: the drives' limits.
        np.maximum(torques, self._lowest_torques, out=torques)
        np.minimum(torques, self.robot.effort_limit, out=torques)
        if observer is not None:
            observer.record_torques(measured_time_s + measurement_age_s, torques)
        return Solution(
            x[:N_V].copy(),
            x[FORCES].reshape(4, 3).copy(),
            torques,
            result.status.value,
            time.perf_counter() - began,
            pinocchio_s=kinematics_done - began,
            osqp_s=solved - built,
            torque_limits_relaxed=relaxed,
            iterations=iterations,
        )
