"""The robot model: ANYmal C from the installed ``example-robot-data`` package, loaded with Pinocchio.

The URDF is found inside the installed package (never copied into this repository) and loaded with a
free-flyer base: ``q = [base position (3, world), base quaternion (x, y, z, w), 12 joint positions]``
and ``v = [base linear velocity (3, base frame), base angular velocity (3, base frame), 12 joint
velocities]`` (Pinocchio's conventions).

Joint order is the model's: ``LF, LH, RF, RH`` legs, each ``HAA, HFE, KFE``. Foot order is the motion
format's: ``LF_FOOT, RF_FOOT, LH_FOOT, RH_FOOT``. A ``*_FOOT`` frame sits at the sole: the contact
sphere (radius 3 cm) is centred 2.25 cm above it along the frame's z axis.

Collision shapes (the URDF's ``<collision>`` elements, as coal geometries): ``torso_shapes`` are those fixed
to the base, ``leg_shapes`` those of the legs, each labelled with its leg and *link group*
(:data:`LINK_GROUPS`): ``hip`` (the HFE drive on the hip), ``thigh`` (the HFE output flange and the thigh
bar), ``knee`` (the KFE drive at the thigh's lower end and the shank's knee flange, both about the KFE
axis), ``shank`` (the shank's bracket below the knee and the foot adapter tube, whose lower end lies inside
the foot sphere) and ``foot`` (the contact sphere).

Threads: :func:`load_robot` gives one model per robot and process, shared by every caller, and safe to use
from several threads at once. Nothing of it changes after loading (the collision shapes' local bounding
boxes are computed then, once), and Pinocchio's work space (``pin.Data``, written by every algorithm) is
never shared: :meth:`RobotModel.foot_positions` and :meth:`RobotModel.center_of_mass` use a data of their
own per thread unless given one, and code that runs Pinocchio's algorithms itself takes its own with
:meth:`RobotModel.create_data` (one per object or call, never stored on the model).
"""

from __future__ import annotations

import functools
import importlib.metadata
import threading
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from library.errors import RobotModelError

FOOT_NAMES: tuple[str, ...] = ("LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT")
LEG_NAMES: tuple[str, ...] = ("LF", "RF", "LH", "RH")
KNOWN_ROBOTS: tuple[str, ...] = ("anymal_c",)
LINK_GROUPS: tuple[str, ...] = ("hip", "thigh", "knee", "shank", "foot")
"""The link groups of the leg collision shapes, from the base outwards; ``foot`` is the contact shape."""

_URDF_SUFFIX = {"anymal_c": "example-robot-data/robots/anymal_c_simple_description/urdf/anymal.urdf"}

# The SRDF's "standing" posture, base height 0.528 m over flat ground [rad].
_STANDING = {
    "anymal_c": {
        "LF_HAA": -0.1,
        "LF_HFE": 0.7,
        "LF_KFE": -1.0,
        "RF_HAA": 0.1,
        "RF_HFE": 0.7,
        "RF_KFE": -1.0,
        "LH_HAA": -0.1,
        "LH_HFE": -0.7,
        "LH_KFE": 1.0,
        "RH_HAA": 0.1,
        "RH_HFE": -0.7,
        "RH_KFE": 1.0,
    }
}
_STANDING_BASE_HEIGHT = {"anymal_c": 0.528}
_FOOT_SPHERE = {"anymal_c": (0.03, 0.0225)}  # radius [m], centre height above the foot frame [m]
# The link group of each leg collision shape, by its name without the leg prefix (Pinocchio names a
# collision element ``<link>_<index>``, e.g. ``LF_KFE_0``).
_LEG_SHAPE_GROUPS = {
    "anymal_c": {
        "HFE_0": "hip",  # the HFE drive, fixed to the hip (moves with HAA)
        "thigh_fixed_0": "thigh",  # the HFE output flange (cylinder about the HFE axis)
        "thigh_fixed_1": "thigh",  # the thigh bar (box)
        "KFE_0": "knee",  # the KFE drive at the thigh's lower end (cylinder about the KFE axis)
        "shank_fixed_0": "knee",  # the shank's knee flange (cylinder about the KFE axis)
        "shank_fixed_1": "shank",  # the shank's bracket from the knee to the foot adapter (box)
        "FOOT_0": "shank",  # the foot adapter tube, the lower shank (cylinder, lower end inside the sphere)
        "FOOT_1": "foot",  # the contact sphere
    }
}


@dataclass(frozen=True)
class TorsoShape:
    """One collision shape of the torso, fixed to the base.

    Attributes:
        name: The URDF collision name (e.g. ``base_0``).
        geometry: The coal geometry.
        placement_base: Its pose in the base frame.
    """

    name: str
    geometry: coal.CollisionGeometry
    placement_base: pin.SE3


@dataclass(frozen=True)
class LegShape:
    """One collision shape of a leg, fixed to one of its links.

    Attributes:
        name: The URDF collision name as Pinocchio gives it (e.g. ``LF_KFE_0``).
        leg: The leg, one of :data:`LEG_NAMES`.
        group: The link group, one of :data:`LINK_GROUPS`.
        geometry: The coal geometry (shared with the collision model and between threads; its local AABB is
            computed when the model is loaded, and it is never to be mutated).
        parent_joint: The Pinocchio joint id the shape moves with.
        parent_frame: The Pinocchio frame id of the link it belongs to.
        placement_joint: Its pose in the parent joint's frame (what forward kinematics composes with).
        placement_frame: Its pose in the parent frame.
    """

    name: str
    leg: str
    group: str
    geometry: coal.CollisionGeometry
    parent_joint: int
    parent_frame: int
    placement_joint: pin.SE3
    placement_frame: pin.SE3

    def __post_init__(self) -> None:
        if self.leg not in LEG_NAMES:
            raise ValueError(f"LegShape.leg: expected one of {', '.join(LEG_NAMES)}, got {self.leg!r}")
        if self.group not in LINK_GROUPS:
            raise ValueError(f"LegShape.group: expected one of {', '.join(LINK_GROUPS)}, got {self.group!r}")
        if not isinstance(self.geometry, coal.CollisionGeometry):
            raise ValueError(
                f"LegShape.geometry: expected a coal geometry, got {type(self.geometry).__name__}"
            )
        for name in ("placement_joint", "placement_frame"):
            if not isinstance(getattr(self, name), pin.SE3):
                raise ValueError(f"LegShape.{name}: expected a pinocchio SE3")

    @property
    def is_foot(self) -> bool:
        """Whether this is the foot's contact shape (allowed to touch the terrain while the foot stands)."""
        return self.group == "foot"


class RobotModel:
    """A legged robot's kinematic and inertial model, with the facts the planner and controller need.

    Build it with :func:`load_robot`; one instance is shared, between threads too: it is never mutated after
    loading, and its methods that run Pinocchio use a ``pin.Data`` of the calling thread (see the module
    docstring).
    """

    def __init__(self, robot_id: str, urdf_path: Path) -> None:
        self.robot_id = robot_id
        self.urdf_path = urdf_path
        package_root = str(urdf_path).split("/example-robot-data/")[0]
        try:
            self.model: pin.Model = pin.buildModelFromUrdf(str(urdf_path), pin.JointModelFreeFlyer())
            self.collision_model: pin.GeometryModel = pin.buildGeomFromUrdf(
                self.model, str(urdf_path), pin.COLLISION, package_dirs=[package_root]
            )
        except (ValueError, RuntimeError) as error:
            raise RobotModelError(f"cannot load the URDF of {robot_id!r} at {urdf_path}: {error}") from error
        model = self.model
        self.joint_names: tuple[str, ...] = tuple(model.names[2:])
        if len(self.joint_names) != 12 or model.nq != 19 or model.nv != 18:
            raise RobotModelError(f"{robot_id}: expected 12 revolute joints on a free-flyer base")
        self.foot_names = FOOT_NAMES
        self.foot_frame_ids: tuple[int, ...] = tuple(model.getFrameId(name) for name in FOOT_NAMES)
        # Per foot (motion order), the indices of its three joints in the 12-vector of joint positions.
        self.leg_joint_indices: tuple[tuple[int, ...], ...] = tuple(
            tuple(self.joint_names.index(f"{leg}_{j}") for j in ("HAA", "HFE", "KFE")) for leg in LEG_NAMES
        )
        self.joint_lower: np.ndarray = np.array(model.lowerPositionLimit[7:])
        self.joint_upper: np.ndarray = np.array(model.upperPositionLimit[7:])
        self.effort_limit: np.ndarray = np.array(model.effortLimit[6:])
        self.velocity_limit: np.ndarray = np.array(model.velocityLimit[6:])
        self.mass: float = float(sum(inertia.mass for inertia in model.inertias))
        self.foot_radius, self.foot_sphere_height = _FOOT_SPHERE[robot_id]
        standing = _STANDING[robot_id]
        self.standing_joint_positions: np.ndarray = np.array([standing[name] for name in self.joint_names])
        self.standing_base_height: float = _STANDING_BASE_HEIGHT[robot_id]
        self.torso_shapes: tuple[TorsoShape, ...] = tuple(
            TorsoShape(g.name, g.geometry, g.placement)
            for g in self.collision_model.geometryObjects
            if g.parentJoint == 1
        )
        self.leg_shapes: tuple[LegShape, ...] = _leg_shapes(robot_id, model, self.collision_model)
        for geometry_object in self.collision_model.geometryObjects:
            geometry_object.geometry.computeLocalAABB()  # once, here: readers never write the shared shapes
        self._per_thread = threading.local()
        data = self.create_data()
        q = self.configuration(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), self.standing_joint_positions)
        self.standing_foot_positions_base: np.ndarray = self.foot_positions(q, data)
        self.hip_positions_base: np.ndarray = np.array(
            [data.oMi[model.getJointId(f"{leg}_HFE")].translation for leg in LEG_NAMES]
        )

    def create_data(self) -> pin.Data:
        """Returns a new Pinocchio data for this model, for a caller that runs Pinocchio's algorithms itself.

        Returns:
            The data; keep it to one thread (an object that holds one is not thread safe).
        """
        return self.model.createData()

    def thread_data(self) -> pin.Data:
        """The calling thread's own Pinocchio data for this model (made on its first use in the thread).

        What :meth:`foot_positions` and :meth:`center_of_mass` use when given no data: a result read from it
        is overwritten by the thread's next call of either.

        Returns:
            The data.
        """
        data = getattr(self._per_thread, "data", None)
        if data is None:
            data = self._per_thread.data = self.create_data()
        return data

    def configuration(
        self, base_position_world: np.ndarray, base_quaternion_xyzw: np.ndarray, joint_positions: np.ndarray
    ) -> np.ndarray:
        """Assembles a Pinocchio configuration vector.

        Args:
            base_position_world: Base position [m], shape (3,).
            base_quaternion_xyzw: Base orientation, unit quaternion x, y, z, w, shape (4,).
            joint_positions: Joint positions in ``joint_names`` order [rad], shape (12,).

        Returns:
            The configuration ``q``, shape (19,).
        """
        return np.concatenate([base_position_world, base_quaternion_xyzw, joint_positions])

    def foot_positions(self, q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
        """Forward kinematics of the four foot frames.

        Args:
            q: Configuration, shape (19,).
            data: Pinocchio data to use; the calling thread's (:meth:`thread_data`) when ``None``.

        Returns:
            Foot frame positions in the world frame [m], shape (4, 3), in ``FOOT_NAMES`` order (a new array).
        """
        data = self.thread_data() if data is None else data
        pin.framesForwardKinematics(self.model, data, q)
        return np.array([data.oMf[fid].translation for fid in self.foot_frame_ids])

    def center_of_mass(self, q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
        """The whole-body centre of mass in the world frame [m], shape (3,).

        Args:
            q: Configuration, shape (19,).
            data: Pinocchio data to use; the calling thread's (:meth:`thread_data`) when ``None``.

        Returns:
            The centre of mass (a new array).
        """
        data = self.thread_data() if data is None else data
        return np.array(pin.centerOfMass(self.model, data, q))


def _leg_shapes(robot_id: str, model: pin.Model, collision_model: pin.GeometryModel) -> tuple[LegShape, ...]:
    """The collision shapes of the legs, in the collision model's order.

    Raises:
        RobotModelError: When a leg shape has no known link group, or a leg has no single foot sphere of
            the expected radius and height.
    """
    groups = _LEG_SHAPE_GROUPS[robot_id]
    radius, height = _FOOT_SPHERE[robot_id]
    shapes = []
    for g in collision_model.geometryObjects:
        if g.parentJoint <= 1:
            continue
        leg = model.names[g.parentJoint].split("_")[0]
        suffix = g.name.removeprefix(f"{leg}_")
        if leg not in LEG_NAMES or suffix not in groups:
            raise RobotModelError(f"{robot_id}: leg collision shape {g.name!r} has no known link group")
        frame = model.frames[g.parentFrame]
        shapes.append(
            LegShape(
                name=g.name,
                leg=leg,
                group=groups[suffix],
                geometry=g.geometry,
                parent_joint=int(g.parentJoint),
                parent_frame=int(g.parentFrame),
                placement_joint=pin.SE3(g.placement),
                placement_frame=frame.placement.inverse() * g.placement,
            )
        )
    for leg in LEG_NAMES:
        feet = [s for s in shapes if s.leg == leg and s.is_foot]
        ok = len(feet) == 1 and isinstance(feet[0].geometry, coal.Sphere)
        ok = ok and abs(feet[0].geometry.radius - radius) < 1e-9
        ok = ok and np.allclose(feet[0].placement_frame.translation, [0.0, 0.0, height], atol=1e-9)
        ok = ok and model.frames[feet[0].parent_frame].name == f"{leg}_FOOT"
        if not ok:
            raise RobotModelError(
                f"{robot_id}: expected one foot sphere of radius {radius} m, {height} m above {leg}_FOOT"
            )
    return tuple(shapes)


def urdf_path(robot_id: str) -> Path:
    """Finds a robot's URDF inside the installed ``example-robot-data`` package.

    Args:
        robot_id: A known robot id (``anymal_c``).

    Returns:
        The URDF's path.

    Raises:
        RobotModelError: For an unknown robot id or when the package or file is missing.
    """
    if robot_id not in KNOWN_ROBOTS:
        raise RobotModelError(f"unknown robot {robot_id!r} (expected one of {', '.join(KNOWN_ROBOTS)})")
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as error:
        raise RobotModelError("the example-robot-data package is not installed") from error
    suffix = _URDF_SUFFIX[robot_id]
    for file in dist.files or ():
        if str(file).endswith(suffix):
            path = Path(str(dist.locate_file(file)))
            if path.is_file():
                return path
    raise RobotModelError(f"{suffix} is not in the installed example-robot-data package")


@functools.cache
def load_robot(robot_id: str = "anymal_c") -> RobotModel:
    """Loads (once per process) the model of a known robot.

    Args:
        robot_id: A known robot id (``anymal_c``).

    Returns:
        The shared robot model.

    Raises:
        RobotModelError: For an unknown robot id or an unloadable description.
    """
    return RobotModel(robot_id, urdf_path(robot_id))


def yaw_quaternion_xyzw(yaw: float) -> np.ndarray:
    """A rotation about the world z axis by ``yaw`` [rad] as a quaternion x, y, z, w."""
    return np.array([0.0, 0.0, np.sin(yaw / 2.0), np.cos(yaw / 2.0)])


def quaternion_xyzw_to_rpy(quaternion_xyzw: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (ZYX Euler angles) [rad] of a quaternion x, y, z, w."""
    rotation = pin.Quaternion(np.asarray(quaternion_xyzw, dtype=float)).normalized().toRotationMatrix()
    return np.array(pin.rpy.matrixToRpy(rotation))


def rpy_to_quaternion_xyzw(rpy: np.ndarray) -> np.ndarray:
    """A quaternion x, y, z, w of roll, pitch, yaw (ZYX Euler angles) [rad]."""
    rotation = pin.rpy.rpyToMatrix(np.asarray(rpy, dtype=float))
    return np.array(pin.Quaternion(rotation).coeffs())
