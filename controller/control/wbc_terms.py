"""The terms of the whole-body inverse dynamics QP: tasks (the cost) and constraints, one small object each.

The QP's variables are ``x = [a (18), f (12)]``: the joint-space acceleration (Pinocchio's convention: the
base's linear and angular acceleration in the base frame, then the 12 joints) and one contact force per
foot (world frame [N], canonical ``LEG_NAMES`` order).

A *task* (:class:`Task`) is a weighted least-squares wish ``1/2 w |J x[columns] - b|^2`` with ``b`` the
desired acceleration less the drift ``Jdot v`` (a PD law plus feed-forward); it returns a
:class:`TaskResidual`, which knows its contribution ``(P, q)`` to the cost ``1/2 x'Px + q'x``. A
*constraint* (:class:`Constraint`) returns :class:`ConstraintRows`: full-width rows over ``x`` and their
bounds. :func:`controller.control.inverse_dynamics.build_qp` assembles them.

Every term reads the robot's state from one :class:`Kinematics` (Pinocchio's quantities at ``(q, v)``,
computed once per tick by :func:`compute_kinematics`) and the controller's
:class:`~controller.control.inverse_dynamics.Targets`. All frames are ``LOCAL_WORLD_ALIGNED``: world
orientation, at the frame's origin.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Protocol

import numpy as np
import pinocchio as pin

from controller.control.contact_model import ROWS_PER_FOOT, ContactModel
from controller.errors import ControllerInputError
from controller.trusted import trusted

if TYPE_CHECKING:
    from controller.control.targets import Targets
    from robots.model import RobotModel

N_FEET = 4
N_V = 18
"""Joint-space velocity dimension (6 base + 12 joints)."""
N_J = 12
"""Actuated joints."""
N_F = 3 * N_FEET
"""Contact-force variables (3 per foot)."""
N_X = N_V + N_F
"""QP variables ``x = [a, f]``."""
ACCELERATION = slice(0, N_V)
"""The columns of ``x`` holding ``a``."""
FORCES = slice(N_V, N_X)
"""The columns of ``x`` holding ``f``."""
_FRAME = pin.LOCAL_WORLD_ALIGNED
_DEFAULT_CONTACT_MODEL = ContactModel()
_INDEX = np.arange(N_V)
_SYMMETRIC_INDEX_OF_TRANSPOSE = np.maximum.outer(_INDEX, _INDEX) * N_V + np.minimum.outer(_INDEX, _INDEX)
"""Flat indices into the transpose ``M'`` of an (18, 18) matrix that read ``M``'s upper triangle as a
symmetric matrix: ``[i, j]`` is ``M[min(i, j), max(i, j)] = M'[max(i, j), min(i, j)]``."""


def _check_shapes(owner: str, arrays: dict[str, tuple[np.ndarray, tuple[int, ...]]]) -> None:
    for name, (value, shape) in arrays.items():
        if np.shape(value) != shape:
            raise ControllerInputError(f"{owner}.{name}: expected shape {shape}, got {np.shape(value)}")


_KINEMATICS_SHAPES = (
    ("joint_positions", (N_J,)),
    ("velocity", (N_V,)),
    ("mass_matrix", (N_V, N_V)),
    ("nonlinear", (N_V,)),
    ("foot_jacobians", (N_FEET, 3, N_V)),
    ("foot_drift", (N_FEET, 3)),
    ("foot_positions", (N_FEET, 3)),
    ("foot_velocities", (N_FEET, 3)),
    ("base_jacobian", (6, N_V)),
    ("base_drift", (6,)),
    ("base_rotation", (3, 3)),
    ("base_position", (3,)),
    ("base_velocity", (6,)),
)


@dataclass(frozen=True, eq=False)
class Kinematics:
    """Pinocchio's kinematics and dynamics of the robot at one state ``(q, v)``.

    Attributes:
        joint_positions: The joints' positions [rad], (12,), the model's joint order.
        velocity: The generalized velocity ``v``, Pinocchio convention, (18,).
        mass_matrix: The joint-space mass matrix ``M`` (symmetric), (18, 18).
        nonlinear: Coriolis, centrifugal and gravity terms ``h`` [N, N m], (18,).
        foot_jacobians: The feet's linear Jacobians, world-aligned at the foot [m/s per v], (4, 3, 18).
        foot_drift: The feet's classical acceleration at ``a = 0`` (``Jdot v``), world [m/s^2], (4, 3).
        foot_positions: World [m], (4, 3).
        foot_velocities: World [m/s], (4, 3).
        base_jacobian: The base frame's Jacobian, world-aligned (linear, then angular), (6, 18).
        base_drift: The base's classical acceleration at ``a = 0``, world-aligned [m/s^2, rad/s^2], (6,).
        base_rotation: Base-to-world rotation, (3, 3).
        base_position: World [m], (3,).
        base_velocity: World-aligned linear [m/s], then angular [rad/s], (6,).
    """

    joint_positions: np.ndarray
    velocity: np.ndarray
    mass_matrix: np.ndarray
    nonlinear: np.ndarray
    foot_jacobians: np.ndarray
    foot_drift: np.ndarray
    foot_positions: np.ndarray
    foot_velocities: np.ndarray
    base_jacobian: np.ndarray
    base_drift: np.ndarray
    base_rotation: np.ndarray
    base_position: np.ndarray
    base_velocity: np.ndarray

    def __post_init__(self) -> None:
        for name, shape in _KINEMATICS_SHAPES:
            value = getattr(self, name)
            if getattr(value, "shape", None) != shape:
                raise ControllerInputError(
                    f"Kinematics.{name}: expected shape {shape}, got {np.shape(value)}"
                )

    @cached_property
    def contact_jacobian(self) -> np.ndarray:
        """The four feet's linear Jacobians stacked, (12, 18) (rows foot by foot)."""
        return self.foot_jacobians.reshape(N_F, N_V)

    @cached_property
    def dynamics_rows(self) -> np.ndarray:
        """``[M, -J_c']`` over ``x``, (18, 30), read-only: the equations of motion's matrix.

        ``M a + h = S' tau + J_c' f`` reads ``[M, -J_c'] x + h = S' tau``. The six base rows are the
        floating-base dynamics, the twelve joint rows the torque map (:attr:`torque_map`).
        """
        matrix = np.empty((N_V, N_X))
        matrix[:, ACCELERATION] = self.mass_matrix
        np.negative(self.contact_jacobian.T, out=matrix[:, FORCES])
        matrix.setflags(write=False)
        return matrix

    @cached_property
    def torque_map(self) -> tuple[np.ndarray, np.ndarray]:
        """``(T, t)``, (12, 30) and (12,), read-only: the joint torques ``tau = T x + t`` [N m].

        From the actuated rows of the equations of motion ``M a + h = S' tau + J_c' f``:
        ``tau = M_j a + h_j - J_c,j' f``.
        """
        offset = self.nonlinear[6:].copy()
        offset.setflags(write=False)
        return self.dynamics_rows[6:], offset


def compute_kinematics(robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray) -> Kinematics:
    """Pinocchio's quantities at ``(q, v)`` with one pass of ``computeAllTerms``.

    ``computeAllTerms`` runs the forward kinematics (placements, velocities, and accelerations at
    ``a = 0``, which are the drifts ``Jdot v``), the joint Jacobians, CRBA (``M``) and the nonlinear
    effects at once; the frames are then read from ``data``.

    Args:
        robot: The robot model.
        data: Pinocchio data of ``robot.model`` (overwritten).
        q: Configuration, Pinocchio convention, (19,).
        v: Velocity, Pinocchio convention, (18,).
    """
    model = robot.model
    pin.computeAllTerms(model, data, q, v)
    pin.updateFramePlacements(model, data)
    feet = robot.foot_frame_ids
    base_id = robot.base_frame_id
    placements = data.oMf
    linear, drift, positions = [], [], []
    for frame_id in feet:
        linear.append(pin.getFrameJacobian(model, data, frame_id, _FRAME)[:3])
        drift.append(pin.getFrameClassicalAcceleration(model, data, frame_id, _FRAME).linear)
        positions.append(placements[frame_id].translation)
    jacobians = np.array(linear)
    base_jacobian = pin.getFrameJacobian(model, data, base_id, _FRAME)
    placement = placements[base_id]
    # Pinocchio's arrays of a RobotModel (18 velocities by construction): their shapes hold.
    return trusted(
        Kinematics,
        joint_positions=np.array(q[7:], dtype=float),
        velocity=np.array(v, dtype=float),
        # CRBA fills the upper triangle. Eigen's column-major M is a Fortran-ordered array: read its
        # transpose (C-ordered), whose entry [j, i] is M[i, j], so numpy takes without a copy first.
        mass_matrix=data.M.T.take(_SYMMETRIC_INDEX_OF_TRANSPOSE),
        nonlinear=data.nle.copy(),
        foot_jacobians=jacobians,
        foot_drift=np.array(drift),
        foot_positions=np.array(positions),
        foot_velocities=jacobians @ v,
        base_jacobian=base_jacobian,
        base_drift=pin.getFrameClassicalAcceleration(model, data, base_id, _FRAME).vector,
        base_rotation=placement.rotation.copy(),
        base_position=placement.translation.copy(),
        base_velocity=base_jacobian @ v,
    )


def structural_kinematics(robot: RobotModel) -> Kinematics:
    """A :class:`Kinematics` with 1 at every entry the kinematic tree lets be nonzero, 0 elsewhere.

    A foot's Jacobian depends on the velocities of the joints that support it (the base and its leg), and
    ``M[i, j]`` is nonzero only when one of the two joints supports the other. Building the QP on these
    values gives the sparsity pattern that holds at every state
    (:func:`controller.control.inverse_dynamics.qp_sparsity`).
    """
    model = robot.model
    supports = []
    for joint_id in range(1, model.njoints):
        mask = np.zeros(N_V, dtype=bool)
        for support in model.supports[joint_id]:
            if support > 0:
                start = model.joints[support].idx_v
                mask[start : start + model.joints[support].nv] = True
        supports.append(mask)

    def frame_mask(frame_id: int) -> np.ndarray:
        return supports[model.frames[frame_id].parentJoint - 1]

    coupling = np.zeros((N_V, N_V), dtype=bool)
    for mask in supports:
        coupling |= np.outer(mask, mask)
    feet = np.array([np.tile(frame_mask(fid), (3, 1)) for fid in robot.foot_frame_ids], dtype=float)
    base = np.tile(frame_mask(robot.base_frame_id), (6, 1)).astype(float)
    return Kinematics(
        joint_positions=np.zeros(N_J),
        velocity=np.zeros(N_V),
        mass_matrix=coupling.astype(float),
        nonlinear=np.zeros(N_V),
        foot_jacobians=feet,
        foot_drift=np.zeros((N_FEET, 3)),
        foot_positions=np.zeros((N_FEET, 3)),
        foot_velocities=np.zeros((N_FEET, 3)),
        base_jacobian=base,
        base_drift=np.zeros(6),
        base_rotation=np.eye(3),
        base_position=np.zeros(3),
        base_velocity=np.zeros(6),
    )


def orientation_error(rotation: np.ndarray, target_quaternion_xyzw: np.ndarray) -> np.ndarray:
    """The rotation vector taking ``rotation`` (base to world) to the target orientation, world [rad]."""
    target = pin.Quaternion(np.asarray(target_quaternion_xyzw, dtype=float)).normalized().toRotationMatrix()
    return pin.log3(target.dot(rotation.T))


def _contact_key(contact: np.ndarray) -> bytes:
    """A dictionary key of a contact state (4 booleans)."""
    if type(contact) is np.ndarray and contact.dtype == np.bool_:
        return contact.tobytes()
    return np.asarray(contact, dtype=bool).tobytes()


_SWING_FEET: dict[bytes, np.ndarray] = {}


def _swing_feet(contact: np.ndarray) -> np.ndarray:
    """The indices of the feet out of contact, cached per contact state (read-only)."""
    key = _contact_key(contact)
    swing = _SWING_FEET.get(key)
    if swing is None:
        flags = np.frombuffer(key, dtype=bool)
        if flags.shape != (N_FEET,):
            raise ControllerInputError(f"contact: expected {N_FEET} booleans, got shape {np.shape(contact)}")
        swing = np.flatnonzero(~flags)
        swing.setflags(write=False)
        _SWING_FEET[key] = swing
    return swing


# --- tasks ------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TaskResidual:
    """One task's weighted residual ``r(x) = J x[columns] - b``; its cost is ``1/2 w |r(x)|^2``.

    Attributes:
        name: The task's name (for messages and tests).
        jacobian: ``J`` over the columns, (k, width of ``columns``).
        target: ``b``: the desired acceleration less the drift ``Jdot v`` (or a reference force [N]), (k,).
        weight: ``w`` >= 0.
        columns: The columns of ``x`` the task acts on (:data:`ACCELERATION` or :data:`FORCES`).
    """

    name: str
    jacobian: np.ndarray
    target: np.ndarray
    weight: float
    columns: slice = field(default_factory=lambda: ACCELERATION)

    def __post_init__(self) -> None:
        columns = self.columns
        width = N_V if columns is ACCELERATION else N_F if columns is FORCES else len(range(N_X)[columns])
        rows = self.target.shape[0] if self.target.ndim == 1 else -1
        if self.jacobian.shape != (rows, width):
            raise ControllerInputError(
                f"task {self.name}: expected a Jacobian of shape (k, {width}) and a target of shape (k,), "
                f"got {self.jacobian.shape} and {self.target.shape}"
            )
        if not self.weight >= 0.0:
            raise ControllerInputError(f"task {self.name}: expected a weight >= 0, got {self.weight}")

    @classmethod
    def _trusted(
        cls, name: str, jacobian: np.ndarray, target: np.ndarray, weight: float, columns: slice = ACCELERATION
    ) -> TaskResidual:
        """A standard task's residual, right by construction: not checked again (``trusted``)."""
        return trusted(cls, name=name, jacobian=jacobian, target=target, weight=weight, columns=columns)

    @property
    def rows(self) -> int:
        """``k``, the residual's dimension."""
        return int(self.target.shape[0])

    def cost(self, x: np.ndarray) -> float:
        """``1/2 w |J x[columns] - b|^2`` at ``x`` (shape (30,))."""
        residual = self.jacobian @ x[self.columns] - self.target
        return 0.5 * self.weight * float(residual @ residual)

    def contribution(self) -> tuple[np.ndarray, np.ndarray]:
        """``(P, q)`` over ``x``, shapes (30, 30) and (30,): the cost is ``1/2 x'Px + q'x + 1/2 w b'b``."""
        P = np.zeros((N_X, N_X))
        q = np.zeros(N_X)
        P[self.columns, self.columns] = self.weight * self.jacobian.T @ self.jacobian
        q[self.columns] = -self.weight * self.jacobian.T @ self.target
        return P, q


class Task(Protocol):
    """A cost term: its residual at a state."""

    def residual(self, kin: Kinematics, targets: Targets) -> TaskResidual:
        """The task's residual at ``kin`` for ``targets``."""
        ...


def _check_gains(name: str, weight: float, kp: float, kd: float) -> None:
    for label, value in (("weight", weight), ("kp", kp), ("kd", kd)):
        if not (np.isfinite(value) and value >= 0.0):
            raise ControllerInputError(f"{name}.{label}: expected a finite number >= 0, got {value}")


@dataclass(frozen=True)
class _PdTask:
    """A task whose desired acceleration is a PD law: its weight and gains, checked once.

    Attributes:
        weight: Task weight.
        kp: Position gain [1/s^2].
        kd: Velocity gain [1/s].
    """

    weight: float
    kp: float
    kd: float

    def __post_init__(self) -> None:
        _check_gains(type(self).__name__, self.weight, self.kp, self.kd)


@dataclass(frozen=True)
class TorsoPositionTask(_PdTask):
    """The torso's linear acceleration, world [m/s^2]: ``a_des = a_ff + kp (p* - p) + kd (v* - v)``.

    Weight and gains: :class:`_PdTask`.
    """

    def residual(self, kin: Kinematics, targets: Targets) -> TaskResidual:
        """Rows ``J_base,lin a = a_des - Jdot_base,lin v``."""
        desired = (
            targets.base_linear_acceleration
            + self.kp * (targets.base_position - kin.base_position)
            + self.kd * (targets.base_linear_velocity - kin.base_velocity[:3])
        )
        return TaskResidual._trusted(
            "torso position", kin.base_jacobian[:3], desired - kin.base_drift[:3], self.weight
        )


@dataclass(frozen=True)
class TorsoOrientationTask(_PdTask):
    """The torso's angular acceleration, world [rad/s^2]: ``a_des = w_ff + kp log(R* R') + kd (w* - w)``.

    Weight and gains: :class:`_PdTask`.
    """

    def residual(self, kin: Kinematics, targets: Targets) -> TaskResidual:
        """Rows ``J_base,ang a = a_des - Jdot_base,ang v``."""
        desired = (
            targets.base_angular_acceleration
            + self.kp * orientation_error(kin.base_rotation, targets.base_quaternion_xyzw)
            + self.kd * (targets.base_angular_velocity - kin.base_velocity[3:])
        )
        return TaskResidual._trusted(
            "torso orientation", kin.base_jacobian[3:], desired - kin.base_drift[3:], self.weight
        )


@dataclass(frozen=True)
class SwingFootTask(_PdTask):
    """Each swing foot's linear acceleration, world [m/s^2]: ``a_des = a_ff + kp (p* - p) + kd (v* - v)``.

    Three rows per foot out of contact (``targets.contact`` false); none when all feet are in stance.

    Weight and gains: :class:`_PdTask`.
    """

    def residual(self, kin: Kinematics, targets: Targets) -> TaskResidual:
        """Rows ``J_i a = a_des,i - Jdot_i v`` for the swing feet ``i``."""
        swing = _swing_feet(targets.contact)
        if not swing.size:
            return TaskResidual._trusted("swing foot", _NO_SWING_JACOBIAN, _NO_SWING_TARGET, self.weight)
        target = (
            targets.foot_accelerations
            + self.kp * (targets.foot_positions - kin.foot_positions)
            + self.kd * (targets.foot_velocities - kin.foot_velocities)
            - kin.foot_drift
        )
        return TaskResidual._trusted(
            "swing foot", kin.foot_jacobians[swing].reshape(-1, N_V), target[swing].ravel(), self.weight
        )


_NO_SWING_JACOBIAN = np.zeros((0, N_V))
_NO_SWING_JACOBIAN.setflags(write=False)
_NO_SWING_TARGET = np.zeros(0)
_NO_SWING_TARGET.setflags(write=False)
_JOINT_SELECTION = np.zeros((N_J, N_V))
_JOINT_SELECTION[:, 6:] = np.eye(N_J)
_JOINT_SELECTION.setflags(write=False)
_FORCE_IDENTITY = np.eye(N_F)
_FORCE_IDENTITY.setflags(write=False)


@dataclass(frozen=True)
class JointPostureTask(_PdTask):
    """The joints' accelerations [rad/s^2]: ``a_des = kp (q* - q) + kd (qd* - qd)``.

    Weight and gains: :class:`_PdTask`.
    """

    def residual(self, kin: Kinematics, targets: Targets) -> TaskResidual:
        """Rows ``S a = a_des`` with ``S`` selecting the joints (no drift)."""
        desired = self.kp * (targets.joint_positions - kin.joint_positions) + self.kd * (
            targets.joint_velocities - kin.velocity[6:]
        )
        return TaskResidual._trusted("joint posture", _JOINT_SELECTION, desired, self.weight)


@dataclass(frozen=True)
class ForceRegularizationTask:
    """Keeps the contact forces near a reference, world [N].

    The reference is ``targets.contact_forces``, or else the weight split evenly over the stance feet
    (:meth:`ContactModel.even_split`).

    Attributes:
        weight: Task weight.
        mass_kg: The robot's mass [kg] (for the even split), > 0.
        contact_model: Gives the even split.
    """

    weight: float
    mass_kg: float
    contact_model: ContactModel = _DEFAULT_CONTACT_MODEL

    def __post_init__(self) -> None:
        _check_gains("ForceRegularizationTask", self.weight, 0.0, 0.0)
        if not (np.isfinite(self.mass_kg) and self.mass_kg > 0.0):
            raise ControllerInputError(
                f"ForceRegularizationTask.mass_kg: expected > 0 kg, got {self.mass_kg}"
            )

    @cached_property
    def _even_splits(self) -> dict[bytes, np.ndarray]:
        return {}

    def residual(self, kin: Kinematics, targets: Targets) -> TaskResidual:
        """Rows ``I f = f_ref``."""
        if targets.contact_forces is not None:
            reference = np.asarray(targets.contact_forces, dtype=float).ravel()
        else:
            key = _contact_key(targets.contact)
            reference = self._even_splits.get(key)
            if reference is None:
                reference = self.contact_model.even_split(self.mass_kg, targets.contact).ravel()
                reference.setflags(write=False)
                self._even_splits[key] = reference
        return TaskResidual._trusted("force regularization", _FORCE_IDENTITY, reference, self.weight, FORCES)


# --- constraints ------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ConstraintRows:
    """Rows ``lower <= A x <= upper`` over ``x = [a, f]``.

    Attributes:
        name: The constraint's name.
        matrix: ``A``, (k, 30).
        lower: (k,), ``-inf`` allowed.
        upper: (k,), ``+inf`` allowed.
    """

    name: str
    matrix: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        rows = self.matrix.shape[0] if self.matrix.ndim == 2 else -1
        if self.matrix.shape != (rows, N_X) or self.lower.shape != (rows,) or self.upper.shape != (rows,):
            raise ControllerInputError(
                f"constraint {self.name}: expected a matrix (k, {N_X}) and bounds (k,), got "
                f"{self.matrix.shape}, {self.lower.shape} and {self.upper.shape}"
            )

    @classmethod
    def _trusted(cls, name: str, matrix: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> ConstraintRows:
        """A standard constraint's rows, right by construction: not checked again (``trusted``)."""
        return trusted(cls, name=name, matrix=matrix, lower=lower, upper=upper)

    @property
    def rows(self) -> int:
        """``k``."""
        return int(self.matrix.shape[0])

    def violation(self, x: np.ndarray) -> float:
        """The largest amount by which ``x`` (shape (30,)) leaves the bounds (0 inside)."""
        value = self.matrix @ x
        return float(max(np.max(self.lower - value, initial=0.0), np.max(value - self.upper, initial=0.0)))


class Constraint(Protocol):
    """A constraint term: its rows at a state."""

    def rows(self, kin: Kinematics, targets: Targets) -> ConstraintRows:
        """The constraint's rows at ``kin`` for ``targets``."""
        ...


_FREE_ROWS: dict[bytes, np.ndarray] = {}


def _free_rows(contact: np.ndarray) -> np.ndarray:
    """``+inf`` on the three rows of each swing foot, 0 on a stance foot's, (12,), cached (read-only)."""
    key = _contact_key(contact)
    free = _FREE_ROWS.get(key)
    if free is None:
        free = np.zeros((N_FEET, 3))
        free[_swing_feet(contact)] = np.inf
        free = free.ravel()
        free.setflags(write=False)
        _FREE_ROWS[key] = free
    return free


def joint_torque_map(kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """The joint torques as an affine function of ``x``: ``tau = T x + t`` [N m] (``kin.torque_map``).

    Returns:
        ``T`` (12, 30) and ``t`` (12,), read-only.
    """
    return kin.torque_map


@dataclass(frozen=True)
class FloatingBaseDynamics:
    """The six unactuated rows of the equations of motion: ``M_b a - J_c,b' f = -h_b + J_base,b' w``.

    ``w`` is ``targets.external_wrench`` (the observer's estimate of the unmodelled wrench on the torso), zero
    when ``None``.
    """

    def rows(self, kin: Kinematics, targets: Targets) -> ConstraintRows:
        """Six equality rows."""
        matrix = kin.dynamics_rows[:6]
        if targets.external_wrench is None:
            bound = -kin.nonlinear[:6]
        else:  # w - h, which is -h + w exactly
            bound = targets.external_wrench.generalized(kin.base_jacobian)[:6] - kin.nonlinear[:6]
        return ConstraintRows._trusted("floating-base dynamics", matrix, bound, bound.copy())


@dataclass(frozen=True)
class StanceFootAcceleration:
    """No acceleration of a stance foot but a little damping of its drift, world [m/s^2].

    ``J_i a = -Jdot_i v - kd v_i`` for a stance foot ``i``.

    Every foot has its three rows (a swing foot's are unbounded), so the pattern does not change with the
    contact state.

    Attributes:
        kd: Damping of a stance foot's velocity [1/s], >= 0.
    """

    kd: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.kd) and self.kd >= 0.0):
            raise ControllerInputError(
                f"StanceFootAcceleration.kd: expected a finite number >= 0, got {self.kd}"
            )

    def rows(self, kin: Kinematics, targets: Targets) -> ConstraintRows:
        """Twelve rows, three per foot; equalities for stance feet, free for swing feet."""
        matrix = np.zeros((N_F, N_X))
        matrix[:, ACCELERATION] = kin.contact_jacobian
        bound = (-kin.foot_drift - self.kd * kin.foot_velocities).ravel()
        free = _free_rows(targets.contact)  # +inf on a swing foot's rows, 0 on a stance foot's
        return ConstraintRows._trusted("stance-foot acceleration", matrix, bound - free, bound + free)


@dataclass(frozen=True)
class ContactForces:
    """Friction pyramids and normal-force bounds of every foot (:class:`ContactModel`); ``f = 0`` in swing.

    Attributes:
        contact_model: Friction and force bounds.
    """

    contact_model: ContactModel = _DEFAULT_CONTACT_MODEL

    @cached_property
    def matrix(self) -> np.ndarray:
        """The rows ``G`` of each foot over ``x``, block diagonal over the forces, (20, 30), read-only."""
        matrix = np.zeros((N_FEET * ROWS_PER_FOOT, N_X))
        matrix[:, FORCES] = np.kron(np.eye(N_FEET), self.contact_model.force_rows())
        matrix.setflags(write=False)
        return matrix

    @cached_property
    def _bounds(self) -> dict[bytes, tuple[np.ndarray, np.ndarray]]:
        return {}

    def rows(self, kin: Kinematics, targets: Targets) -> ConstraintRows:
        """Twenty rows, five per foot (:meth:`ContactModel.force_rows`)."""
        key = _contact_key(targets.contact)
        bounds = self._bounds.get(key)
        if bounds is None:
            lower, upper = (b.ravel() for b in self.contact_model.force_bounds(targets.contact))
            lower.setflags(write=False)
            upper.setflags(write=False)
            bounds = self._bounds[key] = (lower, upper)
        return ConstraintRows._trusted("contact forces", self.matrix, *bounds)


@dataclass(frozen=True, eq=False)
class TorqueLimits:
    """The drives' effort limits: ``-tau_max <= M_j a + h_j - J_c,j' f <= tau_max`` [N m].

    Attributes:
        effort_limit: ``tau_max`` per joint [N m], (12,), > 0.
    """

    effort_limit: np.ndarray

    def __post_init__(self) -> None:
        _check_shapes("TorqueLimits", {"effort_limit": (self.effort_limit, (N_J,))})
        if not np.all(np.asarray(self.effort_limit) > 0.0):
            raise ControllerInputError(
                f"TorqueLimits.effort_limit: expected limits > 0 N m, got {self.effort_limit}"
            )

    @cached_property
    def _lowest(self) -> np.ndarray:
        """``-tau_max`` [N m], (12,)."""
        return -np.asarray(self.effort_limit)

    def rows(self, kin: Kinematics, targets: Targets) -> ConstraintRows:
        """Twelve rows, one per joint."""
        matrix, offset = joint_torque_map(kin)
        return ConstraintRows._trusted(
            "torque limits", matrix, self._lowest - offset, self.effort_limit - offset
        )
