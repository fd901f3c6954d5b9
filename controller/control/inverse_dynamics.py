"""Whole-body inverse dynamics as a QP solved with OSQP: joint accelerations, contact forces, torques.

Decision variables ``x = [a (18), f (12)]``: the joint-space acceleration (Pinocchio's convention:
base linear and angular acceleration in the base frame, then the 12 joints) and one force per foot
(world frame [N], ``FOOT_NAMES`` order). The torques follow from the actuated rows of the equations of
motion, ``tau = M_j a + h_j - J_j^T f``, so they are not variables.

Constraints:

* floating-base equations of motion: ``M_b a + h_b = J_b^T f`` (the six unactuated rows);
* no acceleration of stance feet: ``J_c a + Jdot_c v = -K_d v_c`` (a little damping of foot drift);
* friction pyramids ``|f_x|, |f_y| <= mu f_z / sqrt(2)`` (inscribed), ``f_min <= f_z <= f_max`` for stance
  feet and ``f = 0`` for swing feet;
* torque limits ``|tau| <= tau_max`` (the URDF's effort limits). When the QP is infeasible with them
  (after a hard impact, or with a late state), it is solved again without them and the torques are
  clipped, as the drives would (``Solution.torque_limits_relaxed``).

Cost, each task ``|J a + Jdot v - a_des|^2`` with ``a_des`` a PD law plus feed-forward:

======================  ======  ==========  ==========
task                    weight  Kp [1/s^2]  Kd [1/s]
======================  ======  ==========  ==========
torso position          100     400         40
torso orientation       100     400         40
swing foot position     100     900         60
joint posture           1       100         20
force regularization    1e-3    (toward ``targets.contact_forces`` or an even split of the weight)
======================  ======  ==========  ==========

:func:`build_qp` builds the QP (no solver involved: testable on its own); :class:`WholeBodyController`
keeps an OSQP instance with a fixed sparsity pattern, updates it and warm starts it every tick.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import osqp
import pinocchio as pin
from scipy import sparse

from controller.errors import ControllerError, ControllerInputError
from library.robot import RobotModel

N_V = 18
N_F = 12
N_X = N_V + N_F
GRAVITY = 9.81


@dataclass(frozen=True)
class Gains:
    """Task weights and PD gains of the inverse dynamics (see the module docstring)."""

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
    friction: float = 0.6
    f_min: float = 5.0
    f_max: float = 600.0
    full_gain_age_s: float = 0.015

    def __post_init__(self) -> None:
        if not (math.isfinite(self.full_gain_age_s) and self.full_gain_age_s > 0.0):
            raise ControllerInputError(f"full_gain_age_s: expected > 0 s, got {self.full_gain_age_s}")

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


@dataclass(frozen=True)
class Targets:
    """What the controller asks of the inverse dynamics at one instant (world frame unless stated).

    Attributes:
        base_position: Torso position [m], (3,).
        base_quaternion_xyzw: Torso orientation, (4,).
        base_linear_velocity: [m/s], (3,).
        base_angular_velocity: [rad/s], (3,).
        base_linear_acceleration: Feed-forward [m/s^2], (3,).
        base_angular_acceleration: Feed-forward [rad/s^2], (3,).
        joint_positions: [rad], (12,), the model's joint order.
        joint_velocities: [rad/s], (12,).
        foot_positions: [m], (4, 3), ``FOOT_NAMES`` order.
        foot_velocities: [m/s], (4, 3).
        foot_accelerations: [m/s^2], (4, 3).
        contact: Which feet bear weight, (4,).
        contact_forces: Reference forces [N], (4, 3), or ``None`` for an even split of the weight.
    """

    base_position: np.ndarray
    base_quaternion_xyzw: np.ndarray
    base_linear_velocity: np.ndarray
    base_angular_velocity: np.ndarray
    base_linear_acceleration: np.ndarray
    base_angular_acceleration: np.ndarray
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    foot_positions: np.ndarray
    foot_velocities: np.ndarray
    foot_accelerations: np.ndarray
    contact: np.ndarray
    contact_forces: np.ndarray | None = None

    def __post_init__(self) -> None:
        shapes = {
            "base_position": (3,),
            "base_quaternion_xyzw": (4,),
            "base_linear_velocity": (3,),
            "base_angular_velocity": (3,),
            "base_linear_acceleration": (3,),
            "base_angular_acceleration": (3,),
            "joint_positions": (12,),
            "joint_velocities": (12,),
            "foot_positions": (4, 3),
            "foot_velocities": (4, 3),
            "foot_accelerations": (4, 3),
            "contact": (4,),
        }
        for name, shape in shapes.items():
            value = np.asarray(getattr(self, name))
            if value.shape != shape:
                raise ValueError(f"Targets.{name}: expected shape {shape}, got {value.shape}")
        if self.contact_forces is not None and np.asarray(self.contact_forces).shape != (4, 3):
            raise ValueError("Targets.contact_forces: expected shape (4, 3)")


@dataclass(frozen=True)
class QP:
    """``min 1/2 x'Px + q'x  s.t.  lower <= Ax <= upper`` (dense; OSQP gets a fixed dense pattern)."""

    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    torque_map: tuple[np.ndarray, np.ndarray]  # tau = Ta @ x + tb

    def __post_init__(self) -> None:
        n = self.P.shape[0]
        if self.P.shape != (n, n) or self.q.shape != (n,) or self.A.shape[1] != n:
            raise ValueError("QP: inconsistent shapes")
        if not (self.A.shape[0] == self.lower.shape[0] == self.upper.shape[0]):
            raise ValueError("QP: A, lower and upper must have as many rows")


@dataclass(frozen=True)
class Solution:
    """One inverse-dynamics solution.

    Attributes:
        acceleration: Joint-space acceleration, Pinocchio convention, (18,).
        forces: Contact forces, world frame [N], (4, 3).
        torques: Joint torques [N m], (12,), within the effort limits.
        status: OSQP's status.
        solve_time_s: Wall time of the whole solve [s].
        pinocchio_s: Of which Pinocchio's kinematics and dynamics [s].
        osqp_s: Of which OSQP's update and solve [s] (the rest builds the QP in numpy).
        torque_limits_relaxed: Whether the QP was infeasible with the torque limits and was solved
            without them (the torques are then clipped to the limits).
    """

    acceleration: np.ndarray
    forces: np.ndarray
    torques: np.ndarray
    status: str
    solve_time_s: float
    pinocchio_s: float = 0.0
    osqp_s: float = 0.0
    torque_limits_relaxed: bool = False


@dataclass
class _Kinematics:
    mass_matrix: np.ndarray
    nonlinear: np.ndarray
    foot_jacobians: np.ndarray  # (4, 3, 18), linear, LOCAL_WORLD_ALIGNED
    foot_drift: np.ndarray  # (4, 3), Jdot v
    foot_positions: np.ndarray  # (4, 3)
    foot_velocities: np.ndarray  # (4, 3)
    base_jacobian: np.ndarray  # (6, 18), LOCAL_WORLD_ALIGNED
    base_drift: np.ndarray  # (6,)
    base_rotation: np.ndarray
    base_position: np.ndarray
    base_velocity: np.ndarray  # (6,) world linear, world angular
    extra: dict = field(default_factory=dict)


def _kinematics(robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray) -> _Kinematics:
    model = robot.model
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    pin.computeJointJacobians(model, data, q)
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    nonlinear = pin.nonLinearEffects(model, data, q, v)
    frame = pin.LOCAL_WORLD_ALIGNED
    jac = np.zeros((4, 3, N_V))
    drift = np.zeros((4, 3))
    positions = np.zeros((4, 3))
    velocities = np.zeros((4, 3))
    for i, fid in enumerate(robot.foot_frame_ids):
        jac[i] = pin.getFrameJacobian(model, data, fid, frame)[:3]
        drift[i] = pin.getFrameClassicalAcceleration(model, data, fid, frame).linear
        positions[i] = data.oMf[fid].translation
        velocities[i] = pin.getFrameVelocity(model, data, fid, frame).linear
    base_id = model.getFrameId("base")
    base_jac = pin.getFrameJacobian(model, data, base_id, frame)
    base_drift = pin.getFrameClassicalAcceleration(model, data, base_id, frame).vector
    base_velocity = pin.getFrameVelocity(model, data, base_id, frame).vector
    placement = data.oMf[base_id]
    return _Kinematics(
        mass,
        nonlinear,
        jac,
        drift,
        positions,
        velocities,
        base_jac,
        base_drift,
        placement.rotation.copy(),
        placement.translation.copy(),
        base_velocity,
    )


def _orientation_error(rotation: np.ndarray, target_quaternion_xyzw: np.ndarray) -> np.ndarray:
    """The rotation vector taking the current orientation to the target, world frame [rad]."""
    target = pin.Quaternion(np.asarray(target_quaternion_xyzw, dtype=float)).normalized().toRotationMatrix()
    return pin.log3(target @ rotation.T)


def build_qp(robot: RobotModel, kin: _Kinematics, v: np.ndarray, targets: Targets, gains: Gains) -> QP:
    """Builds the inverse-dynamics QP at one state (see the module docstring).

    Args:
        robot: The robot model.
        kin: Kinematics and dynamics at the state (from Pinocchio).
        v: The generalized velocity, Pinocchio convention, (18,).
        targets: The controller's targets.
        gains: Weights and gains.

    Returns:
        The QP over ``x = [a, f]``.
    """
    contact = np.asarray(targets.contact, dtype=bool)
    P = np.zeros((N_X, N_X))
    q = np.zeros(N_X)

    def task(jacobian: np.ndarray, drift: np.ndarray, desired: np.ndarray, weight: float) -> None:
        nonlocal P, q
        P[:N_V, :N_V] += weight * jacobian.T @ jacobian
        q[:N_V] += weight * jacobian.T @ (drift - desired)

    # Torso position and orientation (world frame).
    position_error = targets.base_position - kin.base_position
    velocity_error = targets.base_linear_velocity - kin.base_velocity[:3]
    linear = (
        targets.base_linear_acceleration + gains.kp_base * position_error + gains.kd_base * velocity_error
    )
    rotation_error = _orientation_error(kin.base_rotation, targets.base_quaternion_xyzw)
    angular_error = targets.base_angular_velocity - kin.base_velocity[3:]
    angular = (
        targets.base_angular_acceleration
        + gains.kp_orientation * rotation_error
        + gains.kd_orientation * angular_error
    )
    task(kin.base_jacobian, kin.base_drift, np.concatenate([linear, angular]), gains.w_base)
    # Swing feet.
    for i in np.flatnonzero(~contact):
        desired = (
            targets.foot_accelerations[i]
            + gains.kp_swing * (targets.foot_positions[i] - kin.foot_positions[i])
            + gains.kd_swing * (targets.foot_velocities[i] - kin.foot_velocities[i])
        )
        task(kin.foot_jacobians[i], kin.foot_drift[i], desired, gains.w_swing)
    # Joint posture.
    joint_selection = np.zeros((12, N_V))
    joint_selection[:, 6:] = np.eye(12)
    q_joints = targets.joint_positions - kin.extra["joint_positions"]
    posture = gains.kp_posture * q_joints + gains.kd_posture * (targets.joint_velocities - v[6:])
    task(joint_selection, np.zeros(12), posture, gains.w_posture)
    # Force regularization toward the reference (or an even split of the weight over stance feet).
    reference = targets.contact_forces
    if reference is None:
        reference = np.zeros((4, 3))
        n_stance = max(int(contact.sum()), 1)
        reference[contact, 2] = robot.mass * GRAVITY / n_stance
    P[N_V:, N_V:] += gains.w_force * np.eye(N_F)
    q[N_V:] -= gains.w_force * np.asarray(reference, dtype=float).ravel()
    P[np.diag_indices(N_X)] += 1e-8  # strictly convex

    rows, lower, upper = [], [], []
    jac_all = kin.foot_jacobians.reshape(12, N_V)
    # Floating-base dynamics: M_b a - J_b^T f = -h_b.
    dyn = np.zeros((6, N_X))
    dyn[:, :N_V] = kin.mass_matrix[:6]
    dyn[:, N_V:] = -jac_all[:, :6].T
    rows.append(dyn)
    lower.append(-kin.nonlinear[:6])
    upper.append(-kin.nonlinear[:6])
    # Stance feet: J a = -Jdot v - kd * v_foot; swing feet rows stay (zero matrix, free bounds).
    for i in range(4):
        row = np.zeros((3, N_X))
        row[:, :N_V] = kin.foot_jacobians[i]
        rows.append(row)
        if contact[i]:
            bound = -kin.foot_drift[i] - gains.kd_stance * kin.foot_velocities[i]
            lower.append(bound)
            upper.append(bound)
        else:
            lower.append(np.full(3, -np.inf))
            upper.append(np.full(3, np.inf))
    # Friction pyramids and normal-force bounds; zero force on swing feet.
    mu = gains.friction / np.sqrt(2.0)
    for i in range(4):
        block = np.zeros((5, N_X))
        c = N_V + 3 * i
        block[0, [c, c + 2]] = [1.0, -mu]
        block[1, [c, c + 2]] = [-1.0, -mu]
        block[2, [c + 1, c + 2]] = [1.0, -mu]
        block[3, [c + 1, c + 2]] = [-1.0, -mu]
        block[4, c + 2] = 1.0
        rows.append(block)
        if contact[i]:
            lower.append(np.array([-np.inf] * 4 + [gains.f_min]))
            upper.append(np.array([0.0] * 4 + [gains.f_max]))
        else:
            lower.append(np.array([-np.inf] * 4 + [0.0]))
            upper.append(np.array([0.0] * 4 + [0.0]))
        bounds = np.zeros((2, N_X))
        bounds[0, c] = bounds[1, c + 1] = 1.0
        rows.append(bounds)
        if contact[i]:
            lower.append(np.full(2, -np.inf))
            upper.append(np.full(2, np.inf))
        else:
            lower.append(np.zeros(2))
            upper.append(np.zeros(2))
    # Torque limits: tau = M_j a + h_j - J_j^T f.
    torque_a = np.zeros((12, N_X))
    torque_a[:, :N_V] = kin.mass_matrix[6:]
    torque_a[:, N_V:] = -jac_all[:, 6:].T
    torque_b = kin.nonlinear[6:].copy()
    rows.append(torque_a)
    lower.append(-robot.effort_limit - torque_b)
    upper.append(robot.effort_limit - torque_b)
    return QP(P, q, np.vstack(rows), np.concatenate(lower), np.concatenate(upper), (torque_a, torque_b))


def _solved(result) -> bool:
    return (
        result.x is not None
        and bool(np.all(np.isfinite(result.x)))
        and "solved" in str(result.info.status).lower()
    )


class WholeBodyController:
    """Solves the inverse-dynamics QP every tick with one warm-started OSQP instance."""

    def __init__(self, robot: RobotModel, gains: Gains | None = None) -> None:
        self.robot = robot
        self.gains = gains or Gains()
        self._data = robot.create_data()
        self._solver: osqp.OSQP | None = None
        self._pattern_P: sparse.csc_matrix | None = None
        self._pattern_A: sparse.csc_matrix | None = None
        self._p_index: tuple[np.ndarray, np.ndarray] = (np.zeros(0, int), np.zeros(0, int))
        self._a_index: tuple[np.ndarray, np.ndarray] = (np.zeros(0, int), np.zeros(0, int))

    def kinematics(self, q: np.ndarray, v: np.ndarray) -> _Kinematics:
        """Pinocchio's kinematics and dynamics at ``(q, v)``."""
        kin = _kinematics(self.robot, self._data, q, v)
        kin.extra["joint_positions"] = q[7:]
        return kin

    def solve(
        self, q: np.ndarray, v: np.ndarray, targets: Targets, *, measurement_age_s: float = 0.0
    ) -> Solution:
        """Torques that realize the targets as well as the constraints allow.

        Args:
            q: Configuration, Pinocchio convention, (19,).
            v: Velocity, Pinocchio convention, (18,).
            targets: The controller's targets.
            measurement_age_s: How old ``q, v`` are [s]; past ``Gains.full_gain_age_s`` the feedback gains
                are lowered (:meth:`Gains.for_measurement_age`).

        Returns:
            The solution.

        Raises:
            ControllerError: When OSQP fails to produce a solution.
        """
        began = time.perf_counter()
        kin = self.kinematics(q, v)
        kinematics_done = time.perf_counter()
        qp = build_qp(self.robot, kin, v, targets, self.gains.for_measurement_age(measurement_age_s))
        built = time.perf_counter()
        try:
            if self._solver is None or self._pattern_A.shape != qp.A.shape:
                self._setup(qp)
            self._solver.update(
                Px=qp.P[self._p_index], q=qp.q, Ax=qp.A[self._a_index], l=qp.lower, u=qp.upper
            )
            result = self._solver.solve(raise_error=False)
            relaxed = False
            if not _solved(result):
                # The torque limits cannot all be met (after a hard impact, or a late state): solve
                # without them and clip the torques, as the drives would.
                lower, upper = qp.lower.copy(), qp.upper.copy()
                lower[-12:], upper[-12:] = -np.inf, np.inf
                self._solver.update(l=lower, u=upper)
                result = self._solver.solve(raise_error=False)
                relaxed = True
            solved = time.perf_counter()
        except (ValueError, RuntimeError, osqp.OSQPException) as error:
            raise ControllerError(f"OSQP failed on the inverse-dynamics QP: {error!r}") from error
        status = str(result.info.status)
        if not _solved(result):
            raise ControllerError(f"the inverse-dynamics QP is not solved (OSQP: {status})")
        x = result.x
        torques = qp.torque_map[0] @ x + qp.torque_map[1]
        torques = np.clip(torques, -self.robot.effort_limit, self.robot.effort_limit)
        return Solution(
            x[:N_V].copy(),
            x[N_V:].reshape(4, 3).copy(),
            torques,
            status,
            time.perf_counter() - began,
            pinocchio_s=kinematics_done - began,
            osqp_s=solved - built,
            torque_limits_relaxed=relaxed,
        )

    def _setup(self, qp: QP) -> None:
        """Sets OSQP up with dense patterns (upper triangle of P), fixed from then on."""
        self._pattern_P = sparse.csc_matrix(np.triu(np.ones(qp.P.shape)))
        self._pattern_A = sparse.csc_matrix(np.ones(qp.A.shape))
        self._p_index = self._indices(self._pattern_P)
        self._a_index = self._indices(self._pattern_A)
        self._solver = osqp.OSQP()
        self._solver.setup(
            sparse.csc_matrix(
                (qp.P[self._p_index], self._pattern_P.indices, self._pattern_P.indptr), qp.P.shape
            ),
            qp.q,
            sparse.csc_matrix(
                (qp.A[self._a_index], self._pattern_A.indices, self._pattern_A.indptr), qp.A.shape
            ),
            qp.lower,
            qp.upper,
            verbose=False,
            warm_starting=True,
            eps_abs=1e-5,
            eps_rel=1e-5,
            max_iter=4000,
            polishing=True,
        )

    @staticmethod
    def _indices(pattern: sparse.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
        """Row and column of each stored entry of a CSC pattern, in storage order."""
        columns = np.repeat(np.arange(pattern.shape[1]), np.diff(pattern.indptr))
        return pattern.indices.copy(), columns
