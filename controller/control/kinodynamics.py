"""The MPC's kinodynamic model: a single rigid body with massless legs (Bjelonic et al., IJRR 2022).

The whole robot is one rigid body with its mass, its composite inertia about its centre of mass (COM)
and its COM at a fixed point of the base frame, all taken from the Pinocchio model at the standing
posture. The legs are massless kinematic chains: their joint velocities are inputs and the feet follow
from the Pinocchio forward kinematics of the base pose and the joints.

State ``x`` (24): COM position ``c`` [m] (world), orientation ``R`` (world from base; perturbed as a
rotation vector ``theta`` in the world frame, ``R = Exp(theta) R_bar``), COM velocity ``c_dot`` [m/s]
(world), angular velocity ``omega`` [rad/s] (world) and the 12 joint positions [rad]. Input ``u`` (24):
the four foot forces [N] (world, canonical ``LEG_NAMES`` order) and the 12 joint velocities [rad/s]. Joint
vectors are in the robot model's joint order.

``f_ext, tau_ext`` (world, the torque about the COM) are a constant external wrench, the observer's
estimate (:mod:`controller.control.external_wrench`), zero by default.

Dynamics (explicit Euler over ``dt``; the gyroscopic term ``omega x I omega`` is neglected, as it is
in quadruped MPCs at walking speeds)::

    c+     = c + dt c_dot
    R+     = Exp(dt omega) R
    c_dot+ = c_dot + dt ((sum f + f_ext) / m + g)
    omega+ = omega + dt R I_b^-1 R^T (sum (r_i - c) x f_i + tau_ext),    r_i = c + R (fk_i(q) - c_b)
    q+     = q + dt q_dot

:func:`linearize` gives the Jacobians of this step in the error state ``[dc, dtheta, dc_dot, domega, dq]``
about a point; :func:`step` is the nonlinear step they are tested against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from controller.control.contact_model import GRAVITY_WORLD
from robots.model import RobotModel

__all__ = ["GRAVITY_WORLD"]  # re-exported: the shared gravity of :mod:`controller.control.contact_model`

NX = 24
NU = 24
# Slices of the error state and of the input.
C, TH, CD, OM, Q = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 24)
F, QD = slice(0, 12), slice(12, 24)


def _structure() -> tuple[np.ndarray, np.ndarray]:
    a = np.zeros((NX, NX), dtype=bool)
    b = np.zeros((NX, NU), dtype=bool)
    eye3 = np.eye(3, dtype=bool)
    for rows, cols in ((C, C), (C, CD), (CD, CD), (OM, OM)):
        a[rows, cols] = eye3
    a[TH, TH] = a[TH, OM] = a[OM, TH] = a[OM, Q] = True
    a[Q, Q] = np.eye(12, dtype=bool)
    b[CD, F] = np.tile(eye3, (1, 4))
    b[OM, F] = True
    b[Q, QD] = np.eye(12, dtype=bool)
    return a, b


A_STRUCTURE, B_STRUCTURE = _structure()
"""The entries of :func:`linearize`'s ``A`` and ``B`` (24, 24) that can be nonzero."""


def skew(v: np.ndarray) -> np.ndarray:
    """``[v]x`` for one vector (3,) or a stack (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` over the last axis (3) of broadcast stacks (``np.cross`` without its overhead)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


_SMALL_ANGLE = 1e-4  # [rad]: below it, the series of the SO(3) maps' coefficients are exact to rounding


def _angle_coefficients(
    phi: np.ndarray, third: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
    """``sin t / t``, ``(1 - cos t) / t^2``, ``(t - sin t) / t^3`` (if ``third``) and ``t^2``, ``t = |phi|``.

    ``phi`` (..., 3) -> each (...,); below ``_SMALL_ANGLE`` their series.
    """
    theta2 = (phi * phi).sum(axis=-1)
    theta = np.sqrt(theta2)
    small = theta < _SMALL_ANGLE
    any_small = bool(small.any())
    safe = np.where(small, 1.0, theta) if any_small else theta
    sin, cos = np.sin(safe), np.cos(safe)
    a, b = sin / safe, (1.0 - cos) / (safe * safe)
    c = (safe - sin) / (safe * safe * safe) if third else None
    if any_small:
        a = np.where(small, 1.0 - theta2 / 6.0, a)
        b = np.where(small, 0.5 - theta2 / 24.0, b)
        if third:
            c = np.where(small, 1.0 / 6.0 - theta2 / 120.0, c)
    return a, b, c, theta2


def _skew_and_square(phi: np.ndarray, theta2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``[phi]x`` and ``[phi]x^2 = phi phi^T - |phi|^2 I``."""
    square = phi[..., :, None] * phi[..., None, :] - theta2[..., None, None] * np.eye(3)
    return skew(phi), square


def _rodrigues(k: np.ndarray, k2: np.ndarray, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """``I + first [phi]x + second [phi]x^2`` (the SO(3) maps' common form), (..., 3, 3)."""
    return np.eye(3) + first[..., None, None] * k + second[..., None, None] * k2


_EYE3 = np.eye(3)
_EYE3.flags.writeable = False


def exp_so3(phi: np.ndarray) -> np.ndarray:
    """``Exp(phi)``: the rotations of rotation vectors ``phi`` [rad], (..., 3) -> (..., 3, 3) (Rodrigues)."""
    phi = np.asarray(phi, dtype=float)
    a, b, _, theta2 = _angle_coefficients(phi, third=False)
    return _rodrigues(*_skew_and_square(phi, theta2), a, b)


def exp_so3_vector(phi: np.ndarray) -> np.ndarray:
    """``Exp(phi)`` of one rotation vector (3,) [rad] -> (3, 3): :func:`exp_so3` with scalar coefficients.

    The same formula and operations as :func:`exp_so3` (so the same result), without the overhead of its
    stacked arrays: for a loop that needs one rotation per tick.
    """
    x, y, z = float(phi[0]), float(phi[1]), float(phi[2])
    theta2 = x * x + y * y + z * z
    if math.sqrt(theta2) < _SMALL_ANGLE:
        a, b = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    else:
        theta = math.sqrt(theta2)
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / (theta * theta)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    k2 = np.array([[x * x, x * y, x * z], [y * x, y * y, y * z], [z * x, z * y, z * z]]) - theta2 * _EYE3
    return _EYE3 + a * k + b * k2


def left_jacobian_so3(phi: np.ndarray) -> np.ndarray:
    """``J_l(phi)`` (Pinocchio's ``Jexp3(-phi)``), (..., 3) -> (..., 3, 3).

    To first order ``Exp(phi + d) = Exp(J_l(phi) d) Exp(phi)``.
    """
    phi = np.asarray(phi, dtype=float)
    _, b, c, theta2 = _angle_coefficients(phi)
    return _rodrigues(*_skew_and_square(phi, theta2), b, c)


def exp_and_left_jacobian_so3(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(Exp(phi), J_l(phi))``: :func:`exp_so3` and :func:`left_jacobian_so3` sharing their coefficients."""
    phi = np.asarray(phi, dtype=float)
    a, b, c, theta2 = _angle_coefficients(phi)
    k, k2 = _skew_and_square(phi, theta2)
    return _rodrigues(k, k2, a, b), _rodrigues(k, k2, b, c)


def log_so3(rotation: np.ndarray) -> np.ndarray:
    """``Log(R)``: the rotation vectors [rad] of rotations (..., 3, 3) -> (..., 3), angles in [0, pi].

    Angles within 1e-3 rad of ``pi`` (where the closed form loses its axis) go through ``pin.log3``.
    """
    rotation = np.asarray(rotation, dtype=float)
    vee = 0.5 * np.stack(
        [
            rotation[..., 2, 1] - rotation[..., 1, 2],
            rotation[..., 0, 2] - rotation[..., 2, 0],
            rotation[..., 1, 0] - rotation[..., 0, 1],
        ],
        axis=-1,
    )
    sin = np.linalg.norm(vee, axis=-1)
    cos = 0.5 * (np.trace(rotation, axis1=-2, axis2=-1) - 1.0)
    theta = np.arctan2(sin, cos)
    small = sin < _SMALL_ANGLE
    factor = np.where(small, 1.0 + theta**2 / 6.0, theta / np.where(small, 1.0, sin))
    out = factor[..., None] * vee
    near_pi = theta > np.pi - 1e-3
    if np.any(near_pi):
        out[near_pi] = [pin.log3(r) for r in rotation[near_pi]]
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

    @cached_property
    def inverse_inertia_base(self) -> np.ndarray:
        """``inertia_base`` inverted [1/(kg m^2)], (3, 3) (computed once)."""
        return np.linalg.inv(self.inertia_base)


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
        actual = (
            np.shape(self.com),
            np.shape(self.rotation),
            np.shape(self.com_velocity),
            np.shape(self.angular_velocity),
            np.shape(self.joint_positions),
        )
        expected = ((k, 3), (k, 3, 3), (k, 3), (k, 3), (k, 12))
        if actual != expected:  # one comparison on the hot path; the message names the field
            names = ("com", "rotation", "com_velocity", "angular_velocity", "joint_positions")
            for name, got, shape in zip(names, actual, expected, strict=True):
                if got != shape:
                    raise ValueError(f"KnotStates.{name}: expected shape {shape}, got {got}")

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
    """Foot positions and Jacobians in the base frame (base at the origin), in closed form over knots.

    The chains (placements, joint axes, foot frames) are read from the Pinocchio model once; each call
    evaluates them for all knots with vectorized numpy. :meth:`pinocchio_feet` is the same through
    Pinocchio, knot by knot (the reference the tests compare with).
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self._data = robot.create_data()
        self._q = robot.configuration(
            np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), robot.standing_joint_positions
        )
        self._legs = [np.array(ix) for ix in robot.leg_joint_indices]
        # Pinocchio velocity columns of each leg's joints (after the 6 base columns).
        self._columns = [6 + ix for ix in self._legs]
        chains = [
            self._chain(fid, joints) for fid, joints in zip(robot.foot_frame_ids, self._legs, strict=True)
        ]
        # Stacked by level (joint 0, 1, 2 of every leg, then the foot frame): (4 levels, 4 legs, ...).
        rotations = np.array([[chain[level][0] for chain in chains] for level in range(4)])
        translations = np.array([[chain[level][1] for chain in chains] for level in range(4)])
        axes = np.array([[chain[level][2] for chain in chains] for level in range(3)])
        self._stacked = (rotations, translations, axes, skew(axes), skew(axes) @ skew(axes))
        self._joint_table = np.stack(self._legs)  # (4 legs, 3 joints) into the 12-vector

    def _chain(self, frame_id: int, joints: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per joint from the base to the foot: its placement in its parent (rotation, translation), its axis.

        The last entry is the foot frame's placement in the last joint (axis zero).

        Raises:
            ValueError: The foot's chain is not three revolute joints on the floating base, in the order of
                the leg's joints.
        """
        model = self.robot.model
        frame = model.frames[frame_id]
        chain_joints = []
        joint = frame.parentJoint
        while model.parents[joint] != 0:
            chain_joints.append(joint)
            joint = model.parents[joint]
        chain_joints.reverse()
        columns = [model.joints[j].idx_v - 6 for j in chain_joints]
        if columns != list(joints) or any(model.joints[j].nv != 1 for j in chain_joints):
            raise ValueError(
                f"LegKinematics: foot frame {frame.name!r}: expected a chain of 1-dof joints {list(joints)} "
                f"on the floating base, got joints {columns}"
            )
        # Each joint's axis in its own frame: the angular part of its local motion subspace.
        data, q = self._data, self._q
        pin.computeJointJacobians(model, data, q)
        chain = []
        for j in chain_joints:
            placement = model.jointPlacements[j]
            local = pin.getJointJacobian(model, data, j, pin.LOCAL)[:, model.joints[j].idx_v]
            if np.linalg.norm(local[:3]) > 1e-12 or abs(np.linalg.norm(local[3:]) - 1.0) > 1e-9:
                raise ValueError(f"LegKinematics: joint {model.names[j]!r}: expected a revolute joint")
            chain.append((np.array(placement.rotation), np.array(placement.translation), np.array(local[3:])))
        chain.append((np.array(frame.placement.rotation), np.array(frame.placement.translation), np.zeros(3)))
        return chain

    def __call__(self, joint_positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Feet at each knot.

        Args:
            joint_positions: (K, 12) [rad].

        Returns:
            ``(positions (K, 4, 3) [m], jacobians (K, 4, 3, 3))``, base frame; ``jacobians[k, i]`` is the
            derivative of foot ``i`` with respect to its leg's three joints (``robot.leg_joint_indices[i]``).

        Raises:
            ValueError: ``joint_positions`` is not (K, 12).
        """
        joint_positions = np.asarray(joint_positions, dtype=float)
        if joint_positions.ndim != 2 or joint_positions.shape[1] != 12:
            raise ValueError(f"LegKinematics: expected joint positions (K, 12), got {joint_positions.shape}")
        count = len(joint_positions)
        fixed_rotation, fixed_translation, axes, axes_skew, axes_skew2 = self._stacked
        rotation = np.broadcast_to(np.eye(3), (count, 4, 3, 3))
        origin = np.zeros((count, 4, 3))
        axes_world, origins = [], []
        for level in range(3):  # the three joints of every leg at once, (K, 4, ...)
            origin = origin + (rotation @ fixed_translation[level][..., None])[..., 0]
            rotation = rotation @ fixed_rotation[level]
            axes_world.append((rotation @ axes[level][..., None])[..., 0])
            origins.append(origin)
            angle = joint_positions[:, self._joint_table[:, level]]  # (K, 4)
            turn = (
                np.eye(3)
                + np.sin(angle)[..., None, None] * axes_skew[level]
                + (1.0 - np.cos(angle))[..., None, None] * axes_skew2[level]
            )
            rotation = rotation @ turn
        feet = origin + (rotation @ fixed_translation[3][..., None])[..., 0]
        # Column j: axis_j x (foot - origin_j), the three joints at once (3, K, 4, 3) -> (K, 4, 3, 3).
        jacobians = np.moveaxis(cross(np.stack(axes_world), feet - np.stack(origins)), 0, -1)
        return feet, jacobians

    def pinocchio_feet(self, joint_positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`__call__` through Pinocchio's kinematics, knot by knot (slow; the reference)."""
        joint_positions = np.asarray(joint_positions, dtype=float)
        count = len(joint_positions)
        positions = np.zeros((count, 4, 3))
        jacobians = np.zeros((count, 4, 3, 3))
        model, data, q = self.robot.model, self._data, self._q.copy()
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
    return states.com[:, None, :] + lever_base @ np.swapaxes(states.rotation, -1, -2)


def step(
    body: BodyModel,
    legs: LegKinematics,
    states: KnotStates,
    forces: np.ndarray,
    joint_velocities: np.ndarray,
    dt: float,
    feet_base: np.ndarray | None = None,
    external: tuple[np.ndarray, np.ndarray] | None = None,
    turns: np.ndarray | None = None,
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
        external: A constant external wrench: force [N] and torque about the COM [N m], world (3,) each,
            added to the feet's (the estimate of :mod:`controller.control.external_wrench`); ``None``: none.
        turns: ``exp_so3(dt * states.angular_velocity)`` (K, 3, 3), if known (:func:`linearize`'s
            ``A[:, TH, TH]``); else computed.

    Returns:
        The states ``dt`` later.
    """
    if feet_base is None:
        feet_base, _ = legs(states.joint_positions)
    levers = foot_positions_world(body, states, feet_base) - states.com[:, None, :]
    torque = cross(levers, forces).sum(axis=1)
    external_force = np.zeros(3)
    if external is not None:
        external_force = np.asarray(external[0], dtype=float)
        torque = torque + np.asarray(external[1], dtype=float)
    inverse_base = body.inverse_inertia_base
    rotation = states.rotation
    alpha = (rotation @ (inverse_base @ (np.swapaxes(rotation, -1, -2) @ torque[..., None])))[..., 0]
    return KnotStates(
        states.com + dt * states.com_velocity,
        (exp_so3(dt * states.angular_velocity) if turns is None else turns) @ states.rotation,
        states.com_velocity + dt * ((forces.sum(axis=1) + external_force) / body.mass + GRAVITY_WORLD),
        states.angular_velocity + dt * alpha,
        states.joint_positions + dt * joint_velocities,
    )


def difference(a: KnotStates, b: KnotStates) -> np.ndarray:
    """``a - b`` in the error state, (K, 24) (rotations: ``log(R_a R_b^T)``, world frame)."""
    out = np.empty((len(a), NX))
    out[:, C] = a.com - b.com
    out[:, TH] = log_so3(a.rotation @ np.swapaxes(b.rotation, -1, -2))
    out[:, CD] = a.com_velocity - b.com_velocity
    out[:, OM] = a.angular_velocity - b.angular_velocity
    out[:, Q] = a.joint_positions - b.joint_positions
    return out


def retract(b: KnotStates, delta: np.ndarray) -> KnotStates:
    """``b + delta`` (rotations: ``Exp(dtheta) R_b``)."""
    delta = np.asarray(delta, dtype=float).reshape(len(b), NX)
    return KnotStates(
        b.com + delta[:, C],
        exp_so3(delta[:, TH]) @ b.rotation,
        b.com_velocity + delta[:, CD],
        b.angular_velocity + delta[:, OM],
        b.joint_positions + delta[:, Q],
    )


FOOT_SENSITIVITY_COLUMNS = 9
"""Columns of :meth:`Linearization.foot_sensitivity`: ``[dc (3), dtheta (3), dq of the foot's leg (3)]``."""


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

    def __post_init__(self) -> None:
        k = len(self.A)
        shapes = {
            "A": (k, NX, NX),
            "B": (k, NX, NU),
            "feet_world": (k, 4, 3),
            "levers_world": (k, 4, 3),
            "foot_jacobians_world": (k, 4, 3, 3),
            "feet_base": (k, 4, 3),
        }
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(
                    f"Linearization.{name}: expected shape {shape}, got {np.shape(getattr(self, name))}"
                )

    def foot_sensitivity(self) -> np.ndarray:
        """Each foot's world position per error state: ``dr_i = M_i [dc, dtheta, dq_leg_i]`` (K, 4, 3, 9).

        ``M_i = [I, -[l_i]x, R J_i]`` (translation, rotation about the COM, the leg's joints). The same
        matrix maps ``[c_dot, omega, q_dot_leg_i]`` to the foot's world velocity [m/s].
        """
        k = len(self.A)
        out = np.empty((k, 4, 3, FOOT_SENSITIVITY_COLUMNS))
        out[..., 0:3] = np.eye(3)
        out[..., 3:6] = -skew(self.levers_world)
        out[..., 6:9] = self.foot_jacobians_world
        return out

    def foot_displacements(self, dx: np.ndarray, leg_joints: list[np.ndarray]) -> np.ndarray:
        """``dr`` of every foot for error states ``dx`` (K, 24), world [m], (K, 4, 3) (first order)."""
        dx = np.asarray(dx, dtype=float)
        if dx.shape != (len(self.A), NX):
            raise ValueError(
                f"Linearization.foot_displacements: expected dx ({len(self.A)}, {NX}), got {dx.shape}"
            )
        stacked = foot_state_columns(dx, leg_joints)  # (K, 4, 9)
        return np.einsum("kiab,kib->kia", self.foot_sensitivity(), stacked)


def foot_state_columns(values: np.ndarray, leg_joints: list[np.ndarray]) -> np.ndarray:
    """``[v_C, v_TH, v_Q[leg_i]]`` per foot from vectors over the error state (..., 24) -> (..., 4, 9)."""
    values = np.asarray(values)
    joints = values[..., Q][..., np.stack(leg_joints)]  # (..., 4, 3)
    head = np.broadcast_to(values[..., None, 0:6], (*values.shape[:-1], 4, 6))
    return np.concatenate([head, joints], axis=-1)


def linearize(
    body: BodyModel,
    legs: LegKinematics,
    states: KnotStates,
    forces: np.ndarray,
    dt: float,
    external_torque: np.ndarray | None = None,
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
        external_torque: The external torque about the COM [N m], world (3,), as :func:`step` takes it (a
            constant external force does not change the Jacobians); ``None``: none.

    Returns:
        The linearization (the step's joint velocities enter linearly, so they are not needed).
    """
    count = len(states)
    feet_base, jac_base = legs(states.joint_positions)
    feet_world = foot_positions_world(body, states, feet_base)
    levers = feet_world - states.com[:, None, :]
    rotations = states.rotation
    jac_world = rotations[:, None] @ jac_base
    inverse_base = body.inverse_inertia_base
    inverse_world = rotations @ inverse_base @ np.swapaxes(rotations, -1, -2)
    torque = cross(levers, forces).sum(axis=1)
    if external_torque is not None:
        torque = torque + np.asarray(external_torque, dtype=float)
    alpha = (inverse_world @ torque[..., None])[..., 0]
    skew_f, skew_l = skew(forces), skew(levers)
    d_torque_d_theta = (skew_f @ skew_l).sum(axis=1)
    d_alpha_d_theta = -skew(alpha) + inverse_world @ skew(torque) + inverse_world @ d_torque_d_theta

    A = np.zeros((count, NX, NX))
    B = np.zeros((count, NX, NU))
    eye3 = np.eye(3)
    A[:, C, C] = eye3
    A[:, C, CD] = dt * eye3
    phi = dt * states.angular_velocity
    turn, left_jacobian = exp_and_left_jacobian_so3(phi)
    A[:, TH, TH] = turn
    A[:, TH, OM] = dt * left_jacobian
    A[:, CD, CD] = eye3
    A[:, OM, OM] = eye3
    A[:, OM, TH] = dt * d_alpha_d_theta
    A[:, Q, Q] = np.eye(12)
    # d tau / d q_leg = -[f_i]x R J_i ;  d tau / d f_i = [l_i]x
    d_alpha_d_q = -dt * (inverse_world[:, None] @ (skew_f @ jac_world))  # (K, 4, 3, 3)
    d_alpha_d_f = dt * (inverse_world[:, None] @ skew_l)
    for i, joints in enumerate(legs.leg_joints):
        A[:, OM, 12 + joints] = d_alpha_d_q[:, i]
        B[:, OM, 3 * i : 3 * i + 3] = d_alpha_d_f[:, i]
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
    return states.com - offset, states.com_velocity - cross(states.angular_velocity, offset)
