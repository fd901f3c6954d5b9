"""The MPC's kinodynamic model: a single rigid body with massless legs (Bjelonic et al., IJRR 2022).

The whole robot is one rigid body with its mass, its composite inertia about its centre of mass (COM)
and its COM at a fixed point of the base frame, all taken from the Pinocchio model at the standing
posture. The legs are massless kinematic chains: their joint velocities are inputs and the feet follow
from the Pinocchio forward kinematics of the base pose and the joints.

State ``x`` (24): COM position ``c`` [m] (world), orientation ``R`` (world from base; perturbed as a
rotation vector ``theta`` in the world frame, ``R = Exp(theta) R_bar``), COM velocity ``c_dot`` [m/s]
(world), angular velocity ``omega`` [rad/s] (world) and the 12 joint positions [rad]. Input ``u`` (24):
the four foot forces [N] (world, ``FOOT_NAMES`` order) and the 12 joint velocities [rad/s]. Joint
vectors are in the robot model's joint order.

Dynamics (explicit Euler over ``dt``; the gyroscopic term ``omega x I omega`` is neglected, as it is
in quadruped MPCs at walking speeds)::

    c+     = c + dt c_dot
    R+     = Exp(dt omega) R
    c_dot+ = c_dot + dt (sum f / m + g)
    omega+ = omega + dt R I_b^-1 R^T sum (r_i - c) x f_i,    r_i = c + R (fk_i(q) - c_b)
    q+     = q + dt q_dot

:func:`linearize` gives the Jacobians of this step in the error state ``[dc, dtheta, dc_dot, domega, dq]``
about a point; :func:`step` is the nonlinear step they are tested against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from library.robot import RobotModel

NX = 24
NU = 24
GRAVITY_WORLD = np.array([0.0, 0.0, -9.81])
# Slices of the error state and of the input.
C, TH, CD, OM, Q = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 24)
F, QD = slice(0, 12), slice(12, 24)


def skew(v: np.ndarray) -> np.ndarray:
    """``[v]x`` for one vector (3,) or a stack (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


@dataclass(frozen=True)
class BodyModel:
    """The rigid body of the kinodynamic model.

    Attributes:
        mass: Total mass [kg].
        inertia_base: Composite inertia about the COM, base frame [kg m^2], (3, 3).
        com_base: The COM in the base frame [m], (3,).
    """

    mass: float
    inertia_base: np.ndarray
    com_base: np.ndarray

    def __post_init__(self) -> None:
        if not self.mass > 0:
            raise ValueError(f"BodyModel.mass must be > 0 kg, got {self.mass}")
        if np.shape(self.inertia_base) != (3, 3) or np.shape(self.com_base) != (3,):
            raise ValueError("BodyModel: inertia_base must be (3, 3) and com_base (3,)")


@dataclass(frozen=True)
class KnotStates:
    """States at ``K`` knots (world frame; see the module docstring).

    Attributes:
        com: (K, 3) [m].
        rotation: (K, 3, 3) world from base.
        com_velocity: (K, 3) [m/s].
        angular_velocity: (K, 3) [rad/s].
        joint_positions: (K, 12) [rad].
    """

    com: np.ndarray
    rotation: np.ndarray
    com_velocity: np.ndarray
    angular_velocity: np.ndarray
    joint_positions: np.ndarray

    def __post_init__(self) -> None:
        k = len(self.com)
        shapes = {
            "com": (k, 3),
            "rotation": (k, 3, 3),
            "com_velocity": (k, 3),
            "angular_velocity": (k, 3),
            "joint_positions": (k, 12),
        }
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(
                    f"KnotStates.{name}: expected shape {shape}, got {np.shape(getattr(self, name))}"
                )

    def __len__(self) -> int:
        return len(self.com)

    def take(self, index: np.ndarray | slice) -> KnotStates:
        """The states at some knots."""
        return KnotStates(
            self.com[index],
            self.rotation[index],
            self.com_velocity[index],
            self.angular_velocity[index],
            self.joint_positions[index],
        )


def body_model(robot: RobotModel) -> BodyModel:
    """The rigid body of the robot at its standing posture (Pinocchio's composite inertia).

    Args:
        robot: The robot model.

    Returns:
        Mass, inertia about the COM (base frame) and COM (base frame).
    """
    model, data = robot.model, robot.create_data()
    q = robot.configuration(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), robot.standing_joint_positions)
    pin.ccrba(model, data, q, np.zeros(model.nv))
    com = np.array(data.com[0])
    inertia = np.array(data.Ig.inertia)  # about the COM, axes of the world (= base) frame
    return BodyModel(float(data.Ig.mass), inertia, com)


class LegKinematics:
    """Foot positions and Jacobians in the base frame, from Pinocchio (base at the origin)."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self._data = robot.create_data()
        self._q = robot.configuration(
            np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), robot.standing_joint_positions
        )
        self._legs = [np.array(ix) for ix in robot.leg_joint_indices]
        # Pinocchio velocity columns of each leg's joints (after the 6 base columns).
        self._columns = [6 + ix for ix in self._legs]

    def __call__(self, joint_positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Feet at each knot.

        Args:
            joint_positions: (K, 12) [rad].

        Returns:
            ``(positions (K, 4, 3) [m], jacobians (K, 4, 3, 3))``, base frame; ``jacobians[k, i]`` is the
            derivative of foot ``i`` with respect to its leg's three joints (``robot.leg_joint_indices[i]``).
        """
        joint_positions = np.asarray(joint_positions, dtype=float)
        count = len(joint_positions)
        positions = np.zeros((count, 4, 3))
        jacobians = np.zeros((count, 4, 3, 3))
        model, data, q = self.robot.model, self._data, self._q
        frame = pin.LOCAL_WORLD_ALIGNED
        for k in range(count):
            q[7:] = joint_positions[k]
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            for i, fid in enumerate(self.robot.foot_frame_ids):
                positions[k, i] = data.oMf[fid].translation
                jacobians[k, i] = pin.getFrameJacobian(model, data, fid, frame)[:3, self._columns[i]]
        return positions, jacobians

    @property
    def leg_joints(self) -> list[np.ndarray]:
        """Per foot, the indices of its leg's joints in the 12-vector."""
        return self._legs


def foot_positions_world(body: BodyModel, states: KnotStates, feet_base: np.ndarray) -> np.ndarray:
    """``r_i = c + R (fk_i - c_b)`` at each knot [m], (K, 4, 3)."""
    lever_base = feet_base - body.com_base
    return states.com[:, None, :] + np.einsum("kab,kib->kia", states.rotation, lever_base)


def step(
    body: BodyModel,
    legs: LegKinematics,
    states: KnotStates,
    forces: np.ndarray,
    joint_velocities: np.ndarray,
    dt: float,
    feet_base: np.ndarray | None = None,
) -> KnotStates:
    """The nonlinear Euler step of the model at each knot.

    Args:
        body: The rigid body.
        legs: The leg kinematics.
        states: The states, K knots.
        forces: Foot forces, world frame [N], (K, 4, 3).
        joint_velocities: (K, 12) [rad/s].
        dt: [s].
        feet_base: The feet in the base frame at ``states`` (K, 4, 3) [m], if known; else computed.

    Returns:
        The states ``dt`` later.
    """
    if feet_base is None:
        feet_base, _ = legs(states.joint_positions)
    levers = foot_positions_world(body, states, feet_base) - states.com[:, None, :]
    torque = np.cross(levers, forces).sum(axis=1)
    inverse_base = np.linalg.inv(body.inertia_base)
    alpha = np.einsum("kab,bc,kdc,kd->ka", states.rotation, inverse_base, states.rotation, torque)
    rotation = np.array(
        [pin.exp3(dt * w) @ r for w, r in zip(states.angular_velocity, states.rotation, strict=True)]
    )
    return KnotStates(
        states.com + dt * states.com_velocity,
        rotation,
        states.com_velocity + dt * (forces.sum(axis=1) / body.mass + GRAVITY_WORLD),
        states.angular_velocity + dt * alpha,
        states.joint_positions + dt * joint_velocities,
    )


def difference(a: KnotStates, b: KnotStates) -> np.ndarray:
    """``a - b`` in the error state, (K, 24) (rotations: ``log(R_a R_b^T)``, world frame)."""
    out = np.zeros((len(a), NX))
    out[:, C] = a.com - b.com
    out[:, TH] = [pin.log3(ra @ rb.T) for ra, rb in zip(a.rotation, b.rotation, strict=True)]
    out[:, CD] = a.com_velocity - b.com_velocity
    out[:, OM] = a.angular_velocity - b.angular_velocity
    out[:, Q] = a.joint_positions - b.joint_positions
    return out


def retract(b: KnotStates, delta: np.ndarray) -> KnotStates:
    """``b + delta`` (rotations: ``Exp(dtheta) R_b``)."""
    delta = np.asarray(delta, dtype=float).reshape(len(b), NX)
    rotation = np.array([pin.exp3(d) @ r for d, r in zip(delta[:, TH], b.rotation, strict=True)])
    return KnotStates(
        b.com + delta[:, C],
        rotation,
        b.com_velocity + delta[:, CD],
        b.angular_velocity + delta[:, OM],
        b.joint_positions + delta[:, Q],
    )


@dataclass(frozen=True)
class Linearization:
    """The model linearized at K knots: ``dx+ = A dx + B du + residual`` and the feet there.

    Attributes:
        A: (K, 24, 24).
        B: (K, 24, 24).
        feet_world: Foot positions at the points, world [m], (K, 4, 3).
        levers_world: ``r_i - c``, world [m], (K, 4, 3).
        foot_jacobians_world: ``R J_i``: foot velocity per joint velocity of its leg, world, (K, 4, 3, 3).
        feet_base: Foot positions in the base frame [m], (K, 4, 3).
    """

    A: np.ndarray
    B: np.ndarray
    feet_world: np.ndarray
    levers_world: np.ndarray
    foot_jacobians_world: np.ndarray
    feet_base: np.ndarray


def linearize(
    body: BodyModel,
    legs: LegKinematics,
    states: KnotStates,
    forces: np.ndarray,
    dt: float,
) -> Linearization:
    """Jacobians of :func:`step` in the error state at each knot (derivation in the module source).

    With ``R = Exp(dtheta) R_bar`` and ``R+ = Exp(dtheta+) Exp(dt omega_bar) R_bar``::

        dtheta+ = Exp(dt omega_bar) dtheta + dt J_l(dt omega_bar) domega
        domega+ = domega + dt (d alpha / d(dtheta, dq, df))

    with ``alpha = R I_b^-1 R^T tau``, ``tau = sum l_i x f_i``, ``l_i = R (fk_i - c_b)``.

    Args:
        body: The rigid body.
        legs: The leg kinematics.
        states: The linearization points, K knots.
        forces: The forces there, world [N], (K, 4, 3).
        dt: [s].

    Returns:
        The linearization (the step's joint velocities enter linearly, so they are not needed).
    """
    count = len(states)
    feet_base, jac_base = legs(states.joint_positions)
    feet_world = foot_positions_world(body, states, feet_base)
    levers = feet_world - states.com[:, None, :]
    rotations = states.rotation
    jac_world = np.einsum("kab,kibc->kiac", rotations, jac_base)
    inverse_base = np.linalg.inv(body.inertia_base)
    inverse_world = np.einsum("kab,bc,kdc->kad", rotations, inverse_base, rotations)
    torque = np.cross(levers, forces).sum(axis=1)
    alpha = np.einsum("kab,kb->ka", inverse_world, torque)
    skew_f, skew_l = skew(forces), skew(levers)
    d_torque_d_theta = np.einsum("kiab,kibc->kac", skew_f, skew_l)
    d_alpha_d_theta = -skew(alpha) + inverse_world @ skew(torque) + inverse_world @ d_torque_d_theta

    A = np.zeros((count, NX, NX))
    B = np.zeros((count, NX, NU))
    eye3 = np.eye(3)
    A[:, C, C] = eye3
    A[:, C, CD] = dt * eye3
    for k in range(count):
        phi = dt * states.angular_velocity[k]
        A[k, TH, TH] = pin.exp3(phi)
        A[k, TH, OM] = dt * pin.Jexp3(-phi)  # J_l(phi) = J_r(-phi)
    A[:, CD, CD] = eye3
    A[:, OM, OM] = eye3
    A[:, OM, TH] = dt * d_alpha_d_theta
    A[:, Q, Q] = np.eye(12)
    for i, joints in enumerate(legs.leg_joints):
        # d tau / d q_leg = -[f_i]x R J_i ;  d tau / d f_i = [l_i]x
        A[:, OM, 12 + joints] = dt * inverse_world @ (-skew_f[:, i] @ jac_world[:, i])
        B[:, OM, 3 * i : 3 * i + 3] = dt * inverse_world @ skew_l[:, i]
        B[:, CD, 3 * i : 3 * i + 3] = (dt / body.mass) * eye3
    B[:, Q, QD] = dt * np.eye(12)
    return Linearization(A, B, feet_world, levers, jac_world, feet_base)


def states_from_pinocchio(body: BodyModel, q: np.ndarray, v: np.ndarray) -> KnotStates:
    """The model's state (one knot) from a Pinocchio ``q`` and ``v`` (base velocities in the base frame)."""
    rotation = pin.Quaternion(np.asarray(q[3:7], dtype=float)).normalized().toRotationMatrix()
    offset = rotation @ body.com_base
    omega = rotation @ v[3:6]
    return KnotStates(
        (q[0:3] + offset)[None],
        rotation[None],
        (rotation @ v[0:3] + np.cross(omega, offset))[None],
        omega[None],
        np.asarray(q[7:], dtype=float)[None],
    )


def torso_from_states(body: BodyModel, states: KnotStates) -> tuple[np.ndarray, np.ndarray]:
    """Torso (base frame origin) position [m] and linear velocity [m/s], world, at each knot, (K, 3) each."""
    offset = np.einsum("kab,b->ka", states.rotation, body.com_base)
    return states.com - offset, states.com_velocity - np.cross(states.angular_velocity, offset)
