"""The simulated world: the MuJoCo model of the robot and the scenario's terrain, and the state conventions.

:func:`build_world` loads the robot from the same URDF as the Pinocchio model
(:func:`robots.model.load_robot`), drops its visuals, adds a free joint to its root link (the base), torque
motors on its joints and the scenario's ground plane and boxes. It builds any packaged robot from its
:class:`~robots.model.RobotModel`.

Collision geometry. The URDF's primitives stay as they are. Its meshes stay too: MuJoCo collides a mesh's
convex hull, as the planner's coal shapes do (:mod:`robots.shapes`). Their ``package://`` paths are
resolved in the robot's installed distribution (MuJoCo does not resolve them), relative paths next to the
URDF. A mesh file that is missing, or that MuJoCo cannot read, is a :class:`~controller.errors.WorldError`
naming the file and the link.

Feet. Each foot touches the terrain with one sphere: the robot's contact sphere
(``robot.contact_spheres[leg]``: its radius, its centre in the foot frame). The URDF's foot collision that the
robot model picked as the contact shape (:attr:`LegShape.is_foot <robots.shapes.LegShape.is_foot>`) is
replaced by it: a URDF sphere on the foot link is kept and given the contact sphere's centre and radius (the
URDF's, to a nanometre); a mesh foot (Go2), or a shape on another link, is deleted and a sphere geom added on
the foot link. Either is aligned with the foot frame, so the sphere geom's frame is the foot frame moved to
the centre, and the simulator finds the foot frame from it
(:meth:`~controller.sim.simulator.Simulator.foot_positions`). A mesh no geom uses any more is dropped.

Inertias. MuJoCo checks every URDF link's inertia (the triangle inequality of its principal moments) before it
fuses fixed links, and a few sensor links of the ANYmal C description fail that check although the rigid
bodies they are welded to are fine. So this module lumps the inertia of every fixed link into the moving body
it is welded to (the base or the link after a revolute joint) with the parallel-axis theorem, exactly as
Pinocchio does when it merges fixed joints, and MuJoCo then fuses the emptied links (``fusestatic``). The
model has one body per Pinocchio joint: ``world``, the base (the URDF's root link, Pinocchio's base frame)
and the 12 leg bodies.

Contact groups (``contype`` / ``conaffinity`` bits). Only robot-terrain pairs collide:

================  =========  =============  ===============================================
geoms             contype    conaffinity    collides with
================  =========  =============  ===============================================
terrain           0          0b1110         every robot geom
foot spheres      0b0010     0              the terrain
torso (base)      0b0100     0              the terrain (a ``body_contact`` failure)
other leg geoms   0b1000     0              the terrain (counted, not a failure)
payload marker    0          0              nothing (drawn only)
================  =========  =============  ===============================================

Robot geoms have ``conaffinity = 0`` and the terrain ``contype = 0``, so neither robot-robot (no self
collision) nor terrain-terrain pairs ever pass MuJoCo's filter. The terrain geoms have ``priority = 1`` so the
scenario's friction coefficient is the one of every contact. The foot spheres are named after the foot
frames (``robot.foot_names``: ``LF_FOOT_sphere`` on ANYmal C, ``FL_foot_sole_sphere`` on Go2), the ground
``ground``, box ``i`` ``box_<i>``, the ``terrain_patch`` disturbances' boxes (terrain geoms like the boxes,
in the simulated world only, not in :attr:`World.terrain`) ``patch_<i>``, and every other robot geom
``<URDF link>_<k>``: its link's ``k``-th collision element, as Pinocchio names it. A torso geom is one on a
link welded to the base; a leg geom any other. A foot's sphere is on the URDF link of its foot
(``robot.foot_links``), placed and turned by ``robot.foot_in_link``.

A ``model_error`` disturbance changes the robot as MuJoCo simulates it (the Pinocchio model is untouched):
every body's mass and inertia scaled by ``mass_scale`` (after the fixed links are lumped, before a payload
is added), the torso's centre of mass moved by ``com_offset`` (base frame, its inertia about it kept) and
every motor's gain and force limit scaled by ``torque_scale`` (the control range stays the URDF's).

State conventions, converted here and nowhere else:

* Quaternions: cairn and Pinocchio store ``x, y, z, w``; MuJoCo stores ``w, x, y, z``
  (:func:`mj_quat_from_xyzw`, :func:`xyzw_from_mj_quat`).
* Joint order: Pinocchio's ``q[7:]`` / ``v[6:]`` are in ``robot.joint_names`` order (ANYmal C: LF, LH, RF,
  RH); MuJoCo's are in the URDF's order. :attr:`World.qpos_index` / :attr:`World.dof_index` map one to the
  other. The actuators are created in Pinocchio order: ``ctrl[k]`` is the torque of ``robot.joint_names[k]``.
* Base velocity: MuJoCo's free joint ``qvel[0:3]`` is the linear velocity of the base origin in the WORLD
  frame and ``qvel[3:6]`` the angular velocity in the BASE frame; Pinocchio's ``v[0:3]`` and ``v[3:6]`` are
  both in the BASE frame. So ``v_mj = T v_pin`` with ``T = blockdiag(R_world_base, I3, P)``
  (:meth:`World.velocity_transform`).

``MUJOCO_GL`` must be set before the first ``import mujoco`` of the process (MuJoCo picks its OpenGL backend
on import); ``controller.sim`` (this package's ``__init__``) sets ``MUJOCO_GL=osmesa`` unless it is already
set.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from controller.errors import ControllerInputError, WorldError
from controller.sim.disturbances import DEFAULT_FRICTION, BoxOffsets, ResolvedDisturbances  # noqa: F401
from controller.state import rotation_from_xyzw
from scenarios.disturbances import Payload, TerrainPatch
from scenarios.terrain import Box, Terrain

if TYPE_CHECKING:
    import pinocchio

    from robots.model import RobotModel
    from robots.shapes import ContactSphere
    from scenarios.model import Scenario

MAX_TIMESTEP = 0.001
"""The coarsest physics step allowed [s]: 1 kHz or finer."""

IMPRATIO = 100.0
"""MuJoCo's ratio of frictional to normal constraint impedance: friction as hard as the normal contact, so a
foot in stance does not creep under a varying tangential force (``docs/architecture.md``)."""

CAMERA_NAME = "track"
"""The camera that follows the torso's centre of mass (MuJoCo ``trackcom`` mode)."""

GROUND_NAME = "ground"
"""The geom name of the ground plane."""

FREE_JOINT_NAME = "root"
"""The name of the free joint added to the base."""

CONTYPE_FOOT = 0b0010
CONTYPE_TORSO = 0b0100
CONTYPE_LEG = 0b1000
TERRAIN_CONAFFINITY = CONTYPE_FOOT | CONTYPE_TORSO | CONTYPE_LEG

_XYZW_OF_QPOS = np.array([4, 5, 6, 3])  # qpos indices of the base quaternion's x, y, z, w

GEOM_PART_FOOT = 1
"""A foot sphere, in :attr:`World.geom_tables`."""
GEOM_PART_TORSO = 2
"""A geom of the torso (the base body)."""
GEOM_PART_LEG = 3
"""Any other robot geom."""

_FOOT_SPHERE_SUFFIX = "_sphere"
_TERRAIN_PRIORITY = 1
_GEOM_GROUP_TERRAIN = 0
_GEOM_GROUP_ROBOT = 1
_GEOM_GROUP_MARKER = 2
_RGBA_TORSO = (0.25, 0.25, 0.28, 1.0)
_RGBA_LEG = (0.85, 0.45, 0.1, 1.0)
_RGBA_FOOT = (0.1, 0.1, 0.1, 1.0)
_RGBA_PAYLOAD = (0.2, 0.4, 0.9, 0.6)
_RGBA_BOX = (0.62, 0.66, 0.72, 1.0)
_RGBA_OBSTACLE = (0.8, 0.25, 0.2, 1.0)
_RGBA_PATCH = (0.55, 0.5, 0.3, 1.0)
_CAMERA_OFFSET = (0.9, -2.6, 0.9)  # from the torso's centre of mass, world frame [m]
_PAYLOAD_MARKER_RADIUS = 0.04  # [m]


def box_geom_name(index: int) -> str:
    """The geom name of terrain box ``index`` (its index into ``terrain.boxes``)."""
    return f"box_{index}"


def patch_geom_name(index: int) -> str:
    """The geom name of terrain patch ``index`` (its index into ``ResolvedDisturbances.patches``)."""
    return f"patch_{index}"


def foot_geom_name(foot: str) -> str:
    """The geom name of a foot's contact sphere, e.g. ``LF_FOOT_sphere`` for the foot frame ``LF_FOOT``."""
    return f"{foot}{_FOOT_SPHERE_SUFFIX}"


def mj_quat_from_xyzw(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """Converts a quaternion from cairn's (Pinocchio's) order to MuJoCo's.

    Args:
        quaternion_xyzw: Unit quaternion ``x, y, z, w``, shape (4,).

    Returns:
        The same quaternion ``w, x, y, z``, shape (4,).
    """
    q = np.asarray(quaternion_xyzw, dtype=float)
    return np.array([q[3], q[0], q[1], q[2]])


def xyzw_from_mj_quat(quaternion_wxyz: np.ndarray) -> np.ndarray:
    """Converts a quaternion from MuJoCo's order to cairn's (Pinocchio's).

    Args:
        quaternion_wxyz: Unit quaternion ``w, x, y, z``, shape (4,).

    Returns:
        The same quaternion ``x, y, z, w``, shape (4,).
    """
    q = np.asarray(quaternion_wxyz, dtype=float)
    return np.array([q[1], q[2], q[3], q[0]])


def _unit_quaternion(quaternion: np.ndarray) -> np.ndarray:
    q = np.asarray(quaternion, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(f"expected a finite quaternion of shape (4,), got {q!r}")
    norm = float(np.linalg.norm(q))
    if norm < 1e-9:
        raise ValueError("expected a unit quaternion, got the zero vector")
    return q / norm


def _vector(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: expected finite values, got {array!r}")
    return array


def _index_array(value: object, length: int, name: str) -> np.ndarray:
    array = np.asarray(value)
    if array.shape != (length,) or not np.issubdtype(array.dtype, np.integer):
        raise ValueError(f"{name}: expected {length} integer indices, got shape {array.shape}")
    array = array.astype(np.int64)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class World:
    """The MuJoCo model of one scenario with the maps between MuJoCo's and Pinocchio's state vectors.

    Build it with :func:`build_world`; worlds compare by identity. The arrays are read-only; ``mjmodel`` must
    not be modified (create one ``mujoco.MjData`` per simulation with :meth:`make_data`).

    Attributes:
        robot: The robot model (Pinocchio) the MuJoCo model was built from.
        scenario: The scenario as the planner knows it.
        mjmodel: The compiled MuJoCo model.
        terrain: The simulated terrain: the scenario's with the box offsets applied (world frame).
        timestep: The physics step [s].
        disturbances: The disturbances resolved once (:mod:`controller.sim.disturbances`): the world applies
            the friction, box offsets and payload; the simulator the pushes; the sensor noise and latency.
        qpos_index: For Pinocchio joint ``k`` (``robot.joint_names[k]``), its MuJoCo ``qpos`` address, (12,).
        dof_index: For Pinocchio joint ``k``, its MuJoCo ``qvel`` address, (12,).
        actuator_index: For Pinocchio joint ``k``, the id of its motor, (12,) (``arange(12)``, by design).
        base_body_id: The MuJoCo body id of the torso.
        foot_geom_ids: The foot sphere geom ids in ``robot.foot_names`` order, (4,).
        torso_geom_ids: The robot geoms on the torso (contype ``CONTYPE_TORSO``).
        leg_geom_ids: The robot geoms on the legs other than the foot spheres (contype ``CONTYPE_LEG``).
        ground_geom_id: The ground plane's geom id.
        box_geom_ids: The geom id of each terrain box, in ``terrain.boxes`` order.
        camera_name: The name of the camera following the torso.
        use_disturbances: Whether ``disturbances`` came from the scenario's (``build_world(use_disturbances=
            False)`` resolves the scenario as if it had none).
        patch_geom_ids: The geom id of each terrain patch, in ``disturbances.patches`` order (empty
            without patches).
    """

    robot: RobotModel
    scenario: Scenario
    mjmodel: mujoco.MjModel
    terrain: Terrain
    timestep: float
    disturbances: ResolvedDisturbances
    qpos_index: np.ndarray
    dof_index: np.ndarray
    actuator_index: np.ndarray
    base_body_id: int
    foot_geom_ids: np.ndarray
    torso_geom_ids: tuple[int, ...]
    leg_geom_ids: tuple[int, ...]
    ground_geom_id: int
    box_geom_ids: np.ndarray
    camera_name: str = CAMERA_NAME
    use_disturbances: bool = True
    patch_geom_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    _geom_foot: np.ndarray = field(init=False, repr=False, compare=False)
    _geom_box: np.ndarray = field(init=False, repr=False, compare=False)
    _geom_terrain: np.ndarray = field(init=False, repr=False, compare=False)
    _geom_part: np.ndarray = field(init=False, repr=False, compare=False)
    _box_top_z: np.ndarray = field(init=False, repr=False, compare=False)
    _box_steppable: np.ndarray = field(init=False, repr=False, compare=False)
    _q_from_qpos: np.ndarray = field(init=False, repr=False, compare=False)
    _v_from_qvel: np.ndarray = field(init=False, repr=False, compare=False)
    _geom_patch: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        njoints = len(self.robot.joint_names)
        for name in ("qpos_index", "dof_index", "actuator_index"):
            object.__setattr__(self, name, _index_array(getattr(self, name), njoints, name))
        object.__setattr__(
            self,
            "foot_geom_ids",
            _index_array(self.foot_geom_ids, len(self.robot.foot_names), "foot_geom_ids"),
        )
        object.__setattr__(
            self, "box_geom_ids", _index_array(self.box_geom_ids, len(self.terrain.boxes), "box_geom_ids")
        )
        if self.mjmodel.nq != self.robot.model.nq or self.mjmodel.nv != self.robot.model.nv:
            raise ValueError(
                f"MuJoCo model has nq={self.mjmodel.nq}, nv={self.mjmodel.nv}; "
                f"expected Pinocchio's nq={self.robot.model.nq}, nv={self.robot.model.nv}"
            )
        if not 0.0 < self.timestep <= MAX_TIMESTEP + 1e-15:
            raise ValueError(f"timestep: expected (0, {MAX_TIMESTEP}] s, got {self.timestep}")
        geom_foot = np.full(self.mjmodel.ngeom, -1, dtype=np.int64)
        geom_foot[self.foot_geom_ids] = np.arange(len(self.foot_geom_ids))
        geom_box = np.full(self.mjmodel.ngeom, -1, dtype=np.int64)
        geom_box[self.box_geom_ids] = np.arange(len(self.box_geom_ids))
        patches = self.disturbances.patches
        object.__setattr__(
            self, "patch_geom_ids", _index_array(self.patch_geom_ids, len(patches), "patch_geom_ids")
        )
        geom_patch = np.full(self.mjmodel.ngeom, -1, dtype=np.int64)
        geom_patch[self.patch_geom_ids] = np.arange(len(self.patch_geom_ids))
        geom_patch.setflags(write=False)
        object.__setattr__(self, "_geom_patch", geom_patch)
        geom_terrain = geom_box >= 0
        geom_terrain[self.ground_geom_id] = True
        geom_terrain[self.patch_geom_ids] = True
        geom_part = np.where(
            geom_foot >= 0,
            GEOM_PART_FOOT,
            np.where(self.mjmodel.geom_bodyid == self.base_body_id, GEOM_PART_TORSO, GEOM_PART_LEG),
        ).astype(np.int64)
        box_top_z = np.array([box.top_z for box in self.terrain.boxes], dtype=float)
        box_steppable = np.array([box.steppable for box in self.terrain.boxes], dtype=bool)
        tables = {
            "_geom_foot": geom_foot,
            "_geom_box": geom_box,
            "_geom_terrain": geom_terrain,
            "_geom_part": geom_part,
            "_box_top_z": box_top_z,
            "_box_steppable": box_steppable,
            "_q_from_qpos": np.concatenate([[0, 1, 2], _XYZW_OF_QPOS, self.qpos_index]).astype(np.int64),
            "_v_from_qvel": np.concatenate([[0, 1, 2, 3, 4, 5], self.dof_index]).astype(np.int64),
        }
        for name, array in tables.items():
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    @property
    def friction(self) -> float:
        """The Coulomb friction coefficient of every robot-terrain contact."""
        return self.disturbances.friction

    @property
    def box_offsets(self) -> BoxOffsets:
        """The applied box displacements ``(box index, offset [m], world frame)``, by index."""
        return self.disturbances.box_offsets_m

    @property
    def payload(self) -> Payload | None:
        """The point mass added to the torso (mass [kg], offset [m] base frame), or ``None``."""
        return self.disturbances.payload

    @property
    def patches(self) -> tuple[TerrainPatch, ...]:
        """The unmapped boxes of the simulated world (``terrain_patch``), not in :attr:`terrain`."""
        return self.disturbances.patches

    @property
    def geom_patches(self) -> np.ndarray:
        """Per geom id, its terrain patch index or -1, read-only, shape (ngeom,)."""
        return self._geom_patch

    def patch_of_geom(self, geom_id: int) -> int | None:
        """The terrain patch index of a patch geom, else ``None``."""
        patch = int(self._geom_patch[geom_id])
        return None if patch < 0 else patch

    def support_height_at(self, xy: np.ndarray) -> float:
        """The height of the simulated terrain under a horizontal point [m]: ``terrain`` and the patches.

        Without patches this is ``terrain.height_at(xy)``; a patch counts where its top face is over the
        point (:meth:`TerrainPatch.top_height_at`).
        """
        height = self.terrain.height_at(xy)
        for patch in self.patches:
            top = patch.top_height_at(xy)
            if top is not None and top > height:
                height = top
        return height

    # --- identification of geoms -------------------------------------------------------------------------

    def foot_of_geom(self, geom_id: int) -> int | None:
        """The foot index (``robot.foot_names`` order) of a foot sphere geom, else ``None``."""
        foot = int(self._geom_foot[geom_id])
        return None if foot < 0 else foot

    def box_of_geom(self, geom_id: int) -> int | None:
        """The terrain box index of a box geom, else ``None``."""
        box = int(self._geom_box[geom_id])
        return None if box < 0 else box

    def is_terrain_geom(self, geom_id: int) -> bool:
        """Whether a geom is the ground plane or a terrain box."""
        return bool(self._geom_terrain[geom_id])

    @property
    def geom_tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per geom id: its foot index (or -1), its box index (or -1), whether it is terrain and its part.

        The part is :data:`GEOM_PART_FOOT`, :data:`GEOM_PART_TORSO` (a geom of the base body) or
        :data:`GEOM_PART_LEG` (meaningful for robot geoms only). Read-only arrays of shape (ngeom,), for
        classifying many contacts at once.
        """
        return self._geom_foot, self._geom_box, self._geom_terrain, self._geom_part

    @property
    def box_tops(self) -> tuple[np.ndarray, np.ndarray]:
        """Per simulated box: its top face's height [m] (world frame) and whether it is steppable."""
        return self._box_top_z, self._box_steppable

    def geom_name(self, geom_id: int) -> str:
        """A geom's name."""
        return mujoco.mj_id2name(self.mjmodel, mujoco.mjtObj.mjOBJ_GEOM, geom_id) or f"geom_{geom_id}"

    def body_name(self, body_id: int) -> str:
        """A body's name (the URDF link after the joint that moves it, or the root link: the base)."""
        return mujoco.mj_id2name(self.mjmodel, mujoco.mjtObj.mjOBJ_BODY, body_id) or f"body_{body_id}"

    def make_data(self) -> mujoco.MjData:
        """A new MuJoCo data for this model, at the model's reference configuration."""
        return mujoco.MjData(self.mjmodel)

    # --- state conversions (the one place) ---------------------------------------------------------------

    def mj_from_pin_q(self, q: np.ndarray) -> np.ndarray:
        """Converts a Pinocchio configuration to MuJoCo's ``qpos``.

        Args:
            q: ``[base position (3, world) [m], base quaternion x, y, z, w (4), joints (12, joint_names order)
                [rad]]``, shape (19,). The quaternion is normalised.

        Returns:
            ``qpos``: ``[base position (3), quaternion w, x, y, z (4), joints (MuJoCo order)]``, shape (19,).
        """
        q = _vector(q, (self.robot.model.nq,), "q")
        qpos = np.zeros(self.mjmodel.nq)
        qpos[0:3] = q[0:3]
        qpos[3:7] = mj_quat_from_xyzw(_unit_quaternion(q[3:7]))
        qpos[self.qpos_index] = q[7:]
        return qpos

    def pin_from_mj_q(self, qpos: np.ndarray) -> np.ndarray:
        """Converts MuJoCo's ``qpos`` to a Pinocchio configuration (inverse of :meth:`mj_from_pin_q`).

        Args:
            qpos: MuJoCo positions, shape (19,).

        Returns:
            ``q``, shape (19,), quaternion ``x, y, z, w``, joints in ``joint_names`` order.
        """
        qpos = _vector(qpos, (self.mjmodel.nq,), "qpos")
        q = np.zeros(self.robot.model.nq)
        q[0:3] = qpos[0:3]
        q[3:7] = xyzw_from_mj_quat(_unit_quaternion(qpos[3:7]))
        q[7:] = qpos[self.qpos_index]
        return q

    def velocity_transform(self, q: np.ndarray) -> np.ndarray:
        """The matrix ``T`` with ``qvel = T v`` at a configuration.

        Args:
            q: Pinocchio configuration, shape (19,).

        Returns:
            ``T = blockdiag(R_world_base, I3, P)``, shape (18, 18), where ``P`` scatters the joints from
            Pinocchio's order to MuJoCo's.
        """
        q = _vector(q, (self.robot.model.nq,), "q")
        transform = np.zeros((self.mjmodel.nv, self.robot.model.nv))
        transform[0:3, 0:3] = rotation_from_xyzw(q[3:7])
        transform[3:6, 3:6] = np.eye(3)
        transform[self.dof_index, 6 + np.arange(len(self.dof_index))] = 1.0
        return transform

    def mj_from_pin_v(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Converts a Pinocchio velocity to MuJoCo's ``qvel``.

        Args:
            q: Pinocchio configuration, shape (19,) (for the base orientation).
            v: ``[base linear velocity (3, base frame) [m/s], base angular velocity (3, base frame) [rad/s],
                joints (12) [rad/s]]``, shape (18,).

        Returns:
            ``qvel``: ``[base linear velocity (3, WORLD frame), base angular velocity (3, base frame),
            joints (MuJoCo order)]``, shape (18,).
        """
        q = _vector(q, (self.robot.model.nq,), "q")
        v = _vector(v, (self.robot.model.nv,), "v")
        qvel = np.zeros(self.mjmodel.nv)
        qvel[0:3] = rotation_from_xyzw(q[3:7]) @ v[0:3]
        qvel[3:6] = v[3:6]
        qvel[self.dof_index] = v[6:]
        return qvel

    def pin_from_mj_v(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """Converts MuJoCo's ``qvel`` to a Pinocchio velocity (inverse of :meth:`mj_from_pin_v`).

        Args:
            qpos: MuJoCo positions, shape (19,) (for the base orientation).
            qvel: MuJoCo velocities, shape (18,).

        Returns:
            ``v``, shape (18,), base velocities in the base frame, joints in ``joint_names`` order.
        """
        qpos = _vector(qpos, (self.mjmodel.nq,), "qpos")
        qvel = _vector(qvel, (self.mjmodel.nv,), "qvel")
        rotation = rotation_from_xyzw(xyzw_from_mj_quat(qpos[3:7]))
        v = np.zeros(self.robot.model.nv)
        v[0:3] = rotation.T @ qvel[0:3]
        v[3:6] = qvel[3:6]
        v[6:] = qvel[self.dof_index]
        return v

    def pin_state_from_mj(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both state conversions at once: ``(pin_from_mj_q(qpos), pin_from_mj_v(qpos, qvel))``.

        The same arithmetic as the two methods (the same numbers, bit for bit), without their repeated
        checks: the simulator calls it every control tick on MuJoCo's own (finite, checked) arrays.

        Args:
            qpos: MuJoCo positions, shape (19,).
            qvel: MuJoCo velocities, shape (18,).

        Returns:
            Pinocchio's ``q`` (19,) and ``v`` (18,).

        Raises:
            ValueError: On a zero or non-finite quaternion.
        """
        # np.linalg.norm of a vector is sqrt(x . x): the same number, without its Python-level wrapper.
        wxyz = qpos[3:7]
        norm = math.sqrt(float(wxyz.dot(wxyz)))
        if not (norm >= 1e-9 and math.isfinite(norm)):
            raise ValueError(f"expected a finite unit quaternion, got {np.array(wxyz)!r}")
        q = qpos[self._q_from_qpos]  # base position, quaternion x, y, z, w, joints in Pinocchio order
        # rotation_from_xyzw, inlined (the same operations on the same numbers): its norm is of x, y, z, w.
        xyzw = q[3:7]
        norm_xyzw = math.sqrt(float(xyzw.dot(xyzw)))
        x, y, z, w = (c / norm_xyzw for c in xyzw.tolist())
        xyzw /= norm
        rotation = np.array(
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - z * w),
                2.0 * (x * z + y * w),
                2.0 * (x * y + z * w),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - x * w),
                2.0 * (x * z - y * w),
                2.0 * (y * z + x * w),
                1.0 - 2.0 * (x * x + y * y),
            ]
        ).reshape(3, 3)
        v = qvel[self._v_from_qvel]  # base velocities as MuJoCo has them, joints in Pinocchio order
        v[0:3] = rotation.T @ qvel[0:3]
        return q, v

    def torques_to_ctrl(self, torques: np.ndarray) -> np.ndarray:
        """Orders joint torques as MuJoCo's ``ctrl``.

        Args:
            torques: Joint torques in ``joint_names`` order [N m], shape (12,).

        Returns:
            ``ctrl``, shape (12,).
        """
        torques = _vector(torques, (len(self.robot.joint_names),), "torques")
        ctrl = np.zeros(self.mjmodel.nu)
        ctrl[self.actuator_index] = torques
        return ctrl


def build_world(
    robot: RobotModel,
    scenario: Scenario,
    *,
    timestep: float = MAX_TIMESTEP,
    friction: float | None = None,
    box_offsets: Mapping[int, np.ndarray | tuple[float, float, float]] | None = None,
    payload: Payload | tuple[float, np.ndarray | tuple[float, float, float]] | None = None,
    use_disturbances: bool = True,
    disturbances: ResolvedDisturbances | None = None,
) -> World:
    """Builds the MuJoCo world of a scenario.

    The scenario's ``friction``, ``box_offset`` and ``payload`` disturbances change the world; they are
    resolved with the scenario's other disturbances into one
    :class:`~controller.sim.disturbances.ResolvedDisturbances` (``World.disturbances``), which the simulator
    (pushes) and its sensor (noise, latency) read. An explicit argument overrides what the disturbances
    say; or pass ``disturbances`` already resolved.

    Args:
        robot: The robot model (:func:`robots.model.load_robot`).
        scenario: The scenario (terrain and disturbances).
        timestep: The physics step [s], in (0, 0.001].
        friction: The Coulomb friction coefficient (> 0) of every robot-terrain contact; ``None``: the
            scenario's last ``friction`` disturbance, else :data:`DEFAULT_FRICTION`.
        box_offsets: Box index -> displacement [m], world frame, of the simulated box (a misplaced stone);
            ``None``: the scenario's ``box_offset`` disturbances (summed per box).
        payload: A point mass on the torso, ``(mass [kg], offset [m] base frame)`` or a
            :class:`~scenarios.disturbances.Payload`; ``None``: the scenario's ``payload`` disturbances
            (several are lumped into one point mass at their centre of mass).
        use_disturbances: ``False`` ignores the scenario's disturbances (the arguments still apply).
        disturbances: The disturbances already resolved (:meth:`ResolvedDisturbances.resolve`); then
            ``friction``, ``box_offsets`` and ``payload`` must be ``None``.

    Returns:
        The world.

    Raises:
        ControllerInputError: On a bad option (timestep, friction, box index or offset, payload).
        WorldError: When the robot description cannot be loaded or compiled by MuJoCo.
    """
    timestep = _checked_timestep(timestep)
    if disturbances is None:
        disturbances = ResolvedDisturbances.resolve(
            scenario,
            friction=friction,
            box_offsets=box_offsets,
            payload=payload,
            use_disturbances=use_disturbances,
        )
    elif friction is not None or box_offsets is not None or payload is not None:
        raise ControllerInputError(
            "build_world: pass either resolved disturbances or friction / box_offsets / payload, not both"
        )
    elif not isinstance(disturbances, ResolvedDisturbances):
        raise ControllerInputError(
            f"disturbances: expected ResolvedDisturbances, got {type(disturbances).__name__}"
        )
    nboxes = len(scenario.terrain.boxes)
    for index, _ in disturbances.box_offsets_m:
        if not 0 <= index < nboxes:
            raise ControllerInputError(
                f"box_offsets: box {index} does not exist, the terrain has {nboxes} boxes"
            )
    friction = disturbances.friction
    payload_value = disturbances.payload
    terrain = _offset_terrain(scenario.terrain, disturbances.box_offsets_m)

    spec, root = _robot_spec(robot)
    if disturbances.has_model_error:
        _apply_model_error(spec, root, disturbances.mass_scale, disturbances.com_offset_m)
    _configure_robot_geoms(spec, robot, root, friction)
    mesh_users = _resolve_mesh_files(spec, robot)
    spec.body(root).add_freejoint(name=FREE_JOINT_NAME)
    _add_motors(spec, robot)
    if disturbances.torque_scale != 1.0:
        _scale_motors(spec, disturbances.torque_scale)
    _add_terrain(spec, terrain, friction)
    if disturbances.patches:
        _add_patches(spec, disturbances.patches, friction)
    if payload_value is not None:
        _add_payload(spec, root, payload_value)
    _add_camera_and_light(spec, root)
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = IMPRATIO
    spec.visual.global_.offwidth = 1920
    spec.visual.global_.offheight = 1080
    mjmodel = _compile(spec, robot, mesh_users)
    world = _assemble(robot, scenario, mjmodel, terrain, timestep, disturbances, root)
    object.__setattr__(world, "use_disturbances", bool(use_disturbances))
    return world


# --- option resolution --------------------------------------------------------------------------------------


def _checked_timestep(timestep: float) -> float:
    if not (isinstance(timestep, int | float) and math.isfinite(timestep)):
        raise ControllerInputError(f"timestep: expected a number of seconds, got {timestep!r}")
    if not 0.0 < timestep <= MAX_TIMESTEP:
        raise ControllerInputError(
            f"timestep: got {timestep} s, expected (0, {MAX_TIMESTEP}] (physics at 1 kHz or finer)"
        )
    return float(timestep)


def _offset_terrain(terrain: Terrain, offsets: BoxOffsets) -> Terrain:
    moved = dict(offsets)
    boxes = []
    for i, box in enumerate(terrain.boxes):
        if i in moved:
            center = tuple(c + o for c, o in zip(box.center, moved[i], strict=True))
            box = Box(center=center, size=box.size, yaw=box.yaw, steppable=box.steppable)
        boxes.append(box)
    return Terrain(
        ground_height=terrain.ground_height, ground_steppable=terrain.ground_steppable, boxes=boxes
    )


# --- the robot ----------------------------------------------------------------------------------------------


def _robot_spec(robot: RobotModel) -> tuple[mujoco.MjSpec, str]:
    """Parses the URDF without its visuals, with the fixed links' inertias lumped into the moving bodies.

    Returns:
        The spec and the name of its root link (the base).
    """
    try:
        text = robot.urdf_path.read_text()
    except OSError as error:
        raise WorldError(
            f"cannot read the URDF of {robot.robot_id!r} at {robot.urdf_path}: {error}"
        ) from error
    text = re.sub(r"<visual\b.*?</visual>", "", text, flags=re.DOTALL)
    try:
        spec = mujoco.MjSpec.from_string(text)
    except ValueError as error:
        raise WorldError(f"MuJoCo cannot parse the URDF {robot.urdf_path}: {error}") from error
    spec.strippath = False  # the mesh files are given by absolute paths (_resolve_mesh_files)
    spec.compiler.fusestatic = True
    spec.compiler.discardvisual = False  # the visuals are stripped above; True would drop the materials
    spec.compiler.balanceinertia = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    root = _root_link(spec, robot)
    _lump_fixed_link_inertias(spec, root)
    return spec, root


def _root_link(spec: mujoco.MjSpec, robot: RobotModel) -> str:
    """The URDF's root link, checked to be Pinocchio's base (the body of its free-flyer joint)."""
    roots = [body.name for body in spec.worldbody.bodies]
    if len(roots) != 1:
        raise WorldError(f"{robot.urdf_path}: expected one root link, MuJoCo found {roots}")
    (root,) = roots
    model = robot.model
    if not model.existFrame(root) or model.frames[model.getFrameId(root)].parentJoint != 1:
        raise WorldError(
            f"{robot.urdf_path}: the root link {root!r} is not the base of the Pinocchio model of "
            f"{robot.robot_id!r} (the link its free-flyer joint moves)"
        )
    return root


def _is_moving(body: mujoco.MjsBody, root: str) -> bool:
    return body.name == root or len(body.joints) > 0


def _link_inertia(body: mujoco.MjsBody) -> tuple[float, np.ndarray, np.ndarray]:
    """A link's mass, centre of mass and inertia about it, in the link frame."""
    mass = float(body.mass)
    if mass == 0.0 and not body.explicitinertial:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    full = np.asarray(body.fullinertia, dtype=float)
    if np.all(np.isfinite(full)):
        ixx, iyy, izz, ixy, ixz, iyz = full
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    else:
        inertia = np.diag(np.asarray(body.inertia, dtype=float))
    frame = _rotation_wxyz(body.iquat)
    return mass, np.asarray(body.ipos, dtype=float), frame @ inertia @ frame.T


def _rotation_wxyz(quaternion_wxyz: np.ndarray) -> np.ndarray:
    q = np.asarray(quaternion_wxyz, dtype=float)
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, q / np.linalg.norm(q))
    return rotation.reshape(3, 3)


def _lump_fixed_link_inertias(spec: mujoco.MjSpec, root: str) -> None:
    """Moves every fixed link's inertia into the moving body it is welded to (parallel-axis theorem).

    Afterwards the fixed links are massless, so MuJoCo's per-link inertia checks pass and ``fusestatic`` only
    moves their geoms. The result equals Pinocchio's merging of fixed joints.
    """
    parts: dict[str, list[tuple[float, np.ndarray, np.ndarray]]] = {}
    for body in spec.bodies:
        if body.name == "world" or body.parent is None:
            continue
        rotation, translation = np.eye(3), np.zeros(3)  # link frame in the anchor frame
        anchor = body
        while not _is_moving(anchor, root):
            parent_rotation = _rotation_wxyz(anchor.quat)
            translation = parent_rotation @ translation + np.asarray(anchor.pos, dtype=float)
            rotation = parent_rotation @ rotation
            anchor = anchor.parent
            if anchor is None or anchor.name == "world":
                raise WorldError(f"URDF link {body.name!r} is not attached to the base")
        mass, com, inertia = _link_inertia(body)
        if mass > 0.0:
            parts.setdefault(anchor.name, []).append(
                (mass, rotation @ com + translation, rotation @ inertia @ rotation.T)
            )
    for body in spec.bodies:
        if body.name == "world" or body.parent is None:
            continue
        members = parts.get(body.name, []) if _is_moving(body, root) else []
        mass = sum(m for m, _, _ in members)
        if mass > 0.0:
            com = sum(m * c for m, c, _ in members) / mass
            inertia = np.zeros((3, 3))
            for m, c, i in members:
                d = c - com
                inertia += i + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
        else:
            com, inertia = np.zeros(3), np.zeros((3, 3))
        body.mass = mass
        body.ipos = com
        body.iquat = [1.0, 0.0, 0.0, 0.0]
        if mass > 0.0:
            body.fullinertia = [
                inertia[0, 0],
                inertia[1, 1],
                inertia[2, 2],
                inertia[0, 1],
                inertia[0, 2],
                inertia[1, 2],
            ]
        else:  # MuJoCo rejects a zero full inertia; NaN means "use the diagonal", zero here
            body.fullinertia = [math.nan] * 6
            body.inertia = [0.0, 0.0, 0.0]
        body.explicitinertial = True


def _configure_robot_geoms(spec: mujoco.MjSpec, robot: RobotModel, root: str, friction: float) -> None:
    """Names the robot's collision geoms, puts them in their contact groups and makes each foot's sphere.

    The contact shape of each foot (:func:`_contact_geoms`) becomes its contact sphere: kept if it is a
    sphere on the foot link, else replaced by a new sphere geom there. Meshes no geom uses any more (a mesh
    foot's) are dropped.
    """
    moving = {body.name: body for body in spec.bodies if body.name != "world" and _is_moving(body, root)}
    contact_legs = _contact_geoms(spec, robot)
    replaced: list[tuple[int, mujoco.MjsGeom]] = []
    found: dict[str, int] = {}
    for body in spec.bodies:
        if body.name == "world":
            continue
        anchor = body
        while anchor.name not in moving:
            anchor = anchor.parent
        for k, geom in enumerate(body.geoms):
            _set_contact_properties(geom, friction)
            leg = contact_legs.get((body.name, k))
            if leg is not None:
                foot = robot.foot_names[leg]
                if geom.type == mujoco.mjtGeom.mjGEOM_SPHERE and body.name == robot.foot_links[leg]:
                    _make_foot_sphere(geom, foot, robot.contact_spheres[leg], robot.foot_in_link[leg])
                    found[foot] = found.get(foot, 0) + 1
                else:
                    replaced.append((leg, geom))
                continue
            geom.name = f"{body.name}_{k}"
            geom.conaffinity = 0
            if anchor.name == root:
                geom.contype, geom.rgba = CONTYPE_TORSO, _RGBA_TORSO
            else:
                geom.contype, geom.rgba = CONTYPE_LEG, _RGBA_LEG
    for leg, geom in replaced:
        foot = robot.foot_names[leg]
        spec.delete(geom)
        sphere = spec.body(robot.foot_links[leg]).add_geom()
        _set_contact_properties(sphere, friction)
        _make_foot_sphere(sphere, foot, robot.contact_spheres[leg], robot.foot_in_link[leg])
        found[foot] = found.get(foot, 0) + 1
    for foot in robot.foot_names:
        if found.get(foot) != 1:
            raise WorldError(
                f"{robot.urdf_path}: expected one contact sphere on {foot}, found {found.get(foot, 0)}"
            )
    used = {geom.meshname for geom in spec.geoms if geom.type == mujoco.mjtGeom.mjGEOM_MESH}
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            spec.delete(mesh)


def _contact_geoms(spec: mujoco.MjSpec, robot: RobotModel) -> dict[tuple[str, int], int]:
    """The URDF collision element that is each foot's contact shape: ``(link, k) -> leg index``.

    The robot model picked it (its leg shape in group ``foot``), named ``<link>_<k>`` as Pinocchio names the
    ``k``-th collision element of a link; the same element is the link's ``k``-th geom in the spec.
    """
    contact: dict[tuple[str, int], int] = {}
    for leg, (leg_name, foot) in enumerate(zip(robot.leg_names, robot.foot_links, strict=True)):
        if spec.body(foot) is None:
            raise WorldError(f"{robot.urdf_path}: the foot frame {foot!r} is not a URDF link")
        shapes = [shape for shape in robot.leg_shapes if shape.leg == leg_name and shape.is_foot]
        if len(shapes) != 1:
            raise WorldError(
                f"{robot.robot_id}: expected one contact shape of the {leg_name} leg, the model has "
                f"{len(shapes)}"
            )
        (shape,) = shapes
        link = robot.model.frames[shape.parent_frame].name
        body = spec.body(link)
        index = shape.name.removeprefix(f"{link}_")
        if body is None or not index.isdigit() or int(index) >= len(body.geoms):
            raise WorldError(
                f"{robot.urdf_path}: the {leg_name} foot's contact shape {shape.name!r} is not a collision "
                f"element of the URDF link {link!r}"
            )
        contact[(link, int(index))] = leg
    return contact


def _set_contact_properties(geom: mujoco.MjsGeom, friction: float) -> None:
    geom.friction = [friction, 0.005, 0.0001]
    geom.condim = 3
    geom.group = _GEOM_GROUP_ROBOT
    geom.margin = 0.0


def _make_foot_sphere(
    geom: mujoco.MjsGeom, foot: str, sphere: ContactSphere, foot_in_link: pinocchio.SE3
) -> None:
    """Makes a geom on the foot link the foot's contact sphere, aligned with the foot frame.

    ``foot_in_link`` is the foot frame in the URDF link (:attr:`RobotModel.foot_in_link`).
    """
    geom.name = foot_geom_name(foot)
    geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
    geom.size = [float(sphere.radius), 0.0, 0.0]
    geom.pos = [float(c) for c in foot_in_link.act(np.asarray(sphere.centre_foot, dtype=float))]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(foot_in_link.rotation, dtype=float).ravel())
    geom.quat = [float(c) for c in quat]
    geom.contype, geom.conaffinity, geom.rgba = CONTYPE_FOOT, 0, _RGBA_FOOT


def _resolve_mesh_files(spec: mujoco.MjSpec, robot: RobotModel) -> dict[str, tuple[str, ...]]:
    """Points every mesh at its file by an absolute path; the URDF's ``package://`` paths resolved.

    Returns:
        Per mesh file (as now set), the links whose collisions use it, for errors.

    Raises:
        WorldError: A mesh file does not exist.
    """
    links: dict[str, list[str]] = {}
    for body in spec.bodies:
        for geom in body.geoms:
            if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
                links.setdefault(geom.meshname, []).append(body.name)
    users: dict[str, tuple[str, ...]] = {}
    package_root: list[Path] = []  # found once, when a package:// path needs it
    for mesh in spec.meshes:
        where = tuple(links.get(mesh.name, ()))
        candidates = _mesh_candidates(robot, mesh.file, package_root)
        path = next((c for c in candidates if c.is_file()), None)
        if path is None:
            raise WorldError(
                f"{robot.urdf_path}: the collision mesh {mesh.file!r} of link {', '.join(where)} does not "
                f"exist (looked for {', '.join(str(c) for c in candidates)})"
            )
        mesh.file = str(path)
        users[mesh.file] = where
    return users


def _mesh_candidates(robot: RobotModel, filename: str, package_root: list[Path]) -> list[Path]:
    """Where a URDF mesh file may be, in the order to look.

    ``package://<package>/<path>`` in the robot's distribution (or under a folder named ``<package>`` above
    the URDF), ``file://`` and absolute paths as they are, other paths relative to the URDF's folder.
    """
    if filename.startswith("package://"):
        package, _, rest = filename.removeprefix("package://").partition("/")
        if not package_root:
            package_root.append(robot.package_root)
        above = [folder / rest for folder in robot.urdf_path.parents if folder.name == package]
        return [package_root[0] / package / rest, *above]
    path = Path(filename.removeprefix("file://"))
    return [path if path.is_absolute() else robot.urdf_path.parent / path]


def _compile(
    spec: mujoco.MjSpec, robot: RobotModel, mesh_users: dict[str, tuple[str, ...]]
) -> mujoco.MjModel:
    """Compiles the spec; a mesh MuJoCo cannot read is named with the links that use it."""
    try:
        return spec.compile()
    except ValueError as error:
        message = str(error)
        meshes = [
            f"{file} (the collision mesh of link {', '.join(links)})"
            for file, links in mesh_users.items()
            if file in message
        ]
        named = f" ({'; '.join(meshes)})" if meshes else ""
        raise WorldError(f"MuJoCo cannot compile the model of {robot.robot_id!r}{named}: {error}") from error


def _add_motors(spec: mujoco.MjSpec, robot: RobotModel) -> None:
    """One torque motor per joint, in Pinocchio's joint order, limited to the URDF effort limits."""
    for name, limit in zip(robot.joint_names, robot.effort_limit, strict=True):
        spec.add_actuator(
            name=name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            ctrlrange=[-float(limit), float(limit)],
            forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            forcerange=[-float(limit), float(limit)],
        )


def _apply_model_error(
    spec: mujoco.MjSpec, root: str, mass_scale: float, com_offset: tuple[float, float, float]
) -> None:
    """Scales every body's mass and inertia and moves the torso's centre of mass (``model_error``).

    Runs on the lumped bodies (:func:`_lump_fixed_link_inertias`), before the payload is added.
    """
    for body in spec.bodies:
        if body.name == "world" or body.parent is None:
            continue
        body.mass = float(body.mass) * mass_scale
        full = np.asarray(body.fullinertia, dtype=float)
        if np.all(np.isfinite(full)):
            body.fullinertia = (full * mass_scale).tolist()
        else:
            body.inertia = (np.asarray(body.inertia, dtype=float) * mass_scale).tolist()
        if body.name == root:
            body.ipos = (np.asarray(body.ipos, dtype=float) + np.asarray(com_offset, dtype=float)).tolist()


def _scale_motors(spec: mujoco.MjSpec, torque_scale: float) -> None:
    """Scales every motor's gain and force limit (``model_error.torque_scale``); the control range stays."""
    for actuator in spec.actuators:
        gain = np.asarray(actuator.gainprm, dtype=float)
        gain[0] *= torque_scale
        actuator.gainprm = gain.tolist()
        actuator.forcerange = (np.asarray(actuator.forcerange, dtype=float) * torque_scale).tolist()


def _add_payload(spec: mujoco.MjSpec, root: str, payload: Payload) -> None:
    """A point mass welded to the torso (a tiny solid sphere's inertia), drawn as a translucent ball."""
    radius = _PAYLOAD_MARKER_RADIUS
    moment = 0.4 * payload.mass * radius**2
    body = spec.body(root).add_body(
        name="payload",
        pos=list(payload.offset),
        mass=payload.mass,
        ipos=[0.0, 0.0, 0.0],
        inertia=[moment, moment, moment],
        explicitinertial=True,
    )
    body.add_geom(
        name="payload",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[radius, 0.0, 0.0],
        contype=0,
        conaffinity=0,
        group=_GEOM_GROUP_MARKER,
        rgba=_RGBA_PAYLOAD,
    )


# --- the terrain, camera and light --------------------------------------------------------------------------


def _add_terrain(spec: mujoco.MjSpec, terrain: Terrain, friction: float) -> None:
    texture = spec.add_texture(
        name="ground_checker",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.32, 0.36, 0.4] if terrain.ground_steppable else [0.35, 0.18, 0.15],
        rgb2=[0.26, 0.3, 0.34] if terrain.ground_steppable else [0.28, 0.14, 0.12],
        width=256,
        height=256,
    )
    spec.add_texture(
        name="sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.62, 0.74, 0.86],
        rgb2=[0.12, 0.16, 0.22],
        width=256,
        height=256,
    )
    material = spec.add_material(name="ground", texrepeat=[8.0, 8.0], texuniform=True)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = texture.name
    common = {
        "contype": 0,
        "conaffinity": TERRAIN_CONAFFINITY,
        "priority": _TERRAIN_PRIORITY,
        "friction": [friction, 0.005, 0.0001],
        "condim": 3,
        "group": _GEOM_GROUP_TERRAIN,
    }
    spec.worldbody.add_geom(
        name=GROUND_NAME,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],
        pos=[0.0, 0.0, terrain.ground_height],
        material="ground",
        **common,
    )
    for i, box in enumerate(terrain.boxes):
        spec.worldbody.add_geom(
            name=box_geom_name(i),
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.5 * s for s in box.size],
            pos=list(box.center),
            quat=[math.cos(0.5 * box.yaw), 0.0, 0.0, math.sin(0.5 * box.yaw)],
            rgba=_RGBA_BOX if box.steppable else _RGBA_OBSTACLE,
            **common,
        )


def _add_patches(spec: mujoco.MjSpec, patches: tuple[TerrainPatch, ...], friction: float) -> None:
    """The ``terrain_patch`` boxes: terrain geoms like the scenario's boxes, tilted as each patch says."""
    for i, patch in enumerate(patches):
        spec.worldbody.add_geom(
            name=patch_geom_name(i),
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.5 * s for s in patch.size],
            pos=list(patch.center),
            quat=list(patch.quaternion_wxyz),
            rgba=_RGBA_PATCH,
            contype=0,
            conaffinity=TERRAIN_CONAFFINITY,
            priority=_TERRAIN_PRIORITY,
            friction=[friction, 0.005, 0.0001],
            condim=3,
            group=_GEOM_GROUP_TERRAIN,
        )


def _add_camera_and_light(spec: mujoco.MjSpec, root: str) -> None:
    """A camera at a fixed world offset from the torso's centre of mass, looking at it; a sun light."""
    position = np.array(_CAMERA_OFFSET)
    forward = -position / np.linalg.norm(position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rotation = np.column_stack([right, up, -forward])  # camera x right, y up, looking along -z
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.flatten())
    spec.body(root).add_camera(
        name=CAMERA_NAME, mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM, pos=position, quat=quat, fovy=45.0
    )
    spec.worldbody.add_light(
        name="sun",
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        pos=[0.0, 0.0, 5.0],
        dir=[0.3, 0.2, -1.0],
        diffuse=[0.7, 0.7, 0.7],
        castshadow=False,
    )


# --- the index maps -----------------------------------------------------------------------------------------


def _assemble(
    robot: RobotModel,
    scenario: Scenario,
    mjmodel: mujoco.MjModel,
    terrain: Terrain,
    timestep: float,
    disturbances: ResolvedDisturbances,
    root: str,
) -> World:
    def object_id(kind: mujoco.mjtObj, name: str) -> int:
        index = mujoco.mj_name2id(mjmodel, kind, name)
        if index < 0:
            raise WorldError(f"the MuJoCo model has no {kind.name.removeprefix('mjOBJ_').lower()} {name!r}")
        return int(index)

    joints = [object_id(mujoco.mjtObj.mjOBJ_JOINT, name) for name in robot.joint_names]
    base_body = object_id(mujoco.mjtObj.mjOBJ_BODY, root)
    if mjmodel.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or mjmodel.jnt_bodyid[0] != base_body:
        raise WorldError("the free joint of the base is not the model's first joint")
    foot_geoms = [object_id(mujoco.mjtObj.mjOBJ_GEOM, foot_geom_name(f)) for f in robot.foot_names]
    box_geoms = [object_id(mujoco.mjtObj.mjOBJ_GEOM, box_geom_name(i)) for i in range(len(terrain.boxes))]
    patch_geoms = [
        object_id(mujoco.mjtObj.mjOBJ_GEOM, patch_geom_name(i)) for i in range(len(disturbances.patches))
    ]
    robot_geoms = [g for g in range(mjmodel.ngeom) if mjmodel.geom_contype[g] != 0]
    torso = tuple(g for g in robot_geoms if mjmodel.geom_contype[g] == CONTYPE_TORSO)
    legs = tuple(g for g in robot_geoms if mjmodel.geom_contype[g] == CONTYPE_LEG)
    return World(
        robot=robot,
        scenario=scenario,
        mjmodel=mjmodel,
        terrain=terrain,
        timestep=timestep,
        disturbances=disturbances,
        qpos_index=np.array([mjmodel.jnt_qposadr[j] for j in joints]),
        dof_index=np.array([mjmodel.jnt_dofadr[j] for j in joints]),
        actuator_index=np.array([object_id(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in robot.joint_names]),
        base_body_id=base_body,
        foot_geom_ids=np.array(foot_geoms),
        torso_geom_ids=torso,
        leg_geom_ids=legs,
        ground_geom_id=object_id(mujoco.mjtObj.mjOBJ_GEOM, GROUND_NAME),
        box_geom_ids=np.array(box_geoms, dtype=np.int64),
        patch_geom_ids=np.array(patch_geoms, dtype=np.int64),
    )
