"""The robot model: the URDF and SRDF of a robot's description, from the installed distribution, in Pinocchio.

The URDF is found inside the installed package (never copied into this repository) and loaded with a
free-flyer base: ``q = [base position (3, world), base quaternion (x, y, z, w), joint positions]`` and ``v =
[base linear velocity (3, base frame), base angular velocity (3, base frame), joint velocities]`` (Pinocchio's
conventions). Joint order is the model's; foot order is canonical (:data:`LEG_NAMES`: left front, right
front, left hind, right hind), each foot the URDF frame the description names, or a frame added at its contact
sphere's lowest point (the description's ``foot_point``). The standing posture is the
SRDF's group state the description names; limits are the URDF's.

Threads: :func:`load_robot` gives one model per robot and process, shared by every caller, and safe to use
from several threads at once. Nothing of it changes after loading (the collision shapes' local bounding
boxes are computed then, once), and Pinocchio's work space (``pin.Data``, written by every algorithm) is
never shared: :meth:`RobotModel.foot_positions` and :meth:`RobotModel.center_of_mass` use a data of their
own per thread unless given one, and code that runs Pinocchio's algorithms itself takes its own with
:meth:`RobotModel.create_data` (one per object or call, never stored on the model).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.metadata
import threading
from pathlib import Path

import numpy as np
import pinocchio as pin

from robots.description import LEG_NAMES, RobotDescription
from robots.errors import RobotModelError
from robots.legs import JOINTS_PER_LEG, check_sides, find_legs
from robots.registry import robot_description
from robots.shapes import LINK_GROUPS, ContactSphere, LegShape, TorsoShape, leg_shapes, torso_shapes
from robots.urdf_meshes import check_collision_meshes, mesh_load_error

__all__ = ["LEG_NAMES", "LINK_GROUPS", "LegShape", "RobotModel", "TorsoShape", "load_robot", "model_files"]


class RobotModel:
    """A legged robot's kinematic and inertial model, with the facts the planner and controller need.

    Build it with :func:`load_robot`; one instance is shared, between threads too: it is never mutated after
    loading, and its methods that run Pinocchio use a ``pin.Data`` of the calling thread (see the module
    docstring).

    Attributes:
        robot_id: The robot's id.
        description: Its description.
        urdf_path: The URDF file.
        srdf_path: The SRDF file.
        model_sha256: The sha256 of the URDF's and SRDF's bytes, and of the foot point when it is not the
            URDF's frame: what the model is.
        package_root: The folder the URDF's ``package://`` paths resolve in.
        base_frame_id: The Pinocchio frame of the URDF's root link (the torso), on the free-flyer joint.
        joint_names: The joints in the model's order (``q[7:]``, ``v[6:]``).
        foot_links: The URDF's foot frames (the description's), canonical order: the links that carry
            the feet.
        foot_names: The frames of ``foot_frame_ids``, canonical order: the feet's names in motions and in
            the simulated world (the URDF's unless the description's ``foot_point`` adds frames).
        leg_joint_indices: Per foot, the indices of its three joints in ``joint_names``, from the base out.
        contact_spheres: Per foot, its contact sphere in its frame.
        foot_radius: The contact spheres' radius [m] (the same on every foot).
        foot_sphere_height: The sphere centre's height along the foot frame's z axis [m].
        foot_frame_height: How far the foot frame is above the sole's contact point on flat ground when the
            frame's z axis is vertical [m] (``foot_radius - foot_sphere_height``).
        standing_base_height: The base height over flat ground at which the standing posture's lowest
            contact sphere touches it [m].
        leg_length: The mean over the legs of hip-flexion-to-knee plus knee-to-foot-frame distances [m] (the
            URDF's foot frames: a robot's size does not depend on its ``foot_point``).
        foot_frame_ids: The Pinocchio frames of the feet, canonical order: the URDF's foot frames, or with
            the description's ``foot_point = "sphere_bottom"`` frames ``<foot>_sole`` added at the contact
            spheres' lowest points (:data:`robots.description.FOOT_POINTS`).
        foot_in_link: Per foot, its frame in the URDF's foot frame (the identity unless ``foot_point`` moves
            it).
    """

    def __init__(self, description: RobotDescription) -> None:
        self.description = description
        self.robot_id = robot_id = description.robot_id
        self.urdf_path, self.srdf_path, package_root = model_files(description)
        self.model_sha256 = _model_sha256(description, self.urdf_path, self.srdf_path)
        meshes = check_collision_meshes(self.urdf_path, Path(package_root))
        try:
            self.model: pin.Model = pin.buildModelFromUrdf(str(self.urdf_path), pin.JointModelFreeFlyer())
            collision_model = pin.buildGeomFromUrdf(
                self.model, str(self.urdf_path), pin.COLLISION, package_dirs=[package_root]
            )
            pin.loadReferenceConfigurations(self.model, str(self.srdf_path), False)
        except (ValueError, RuntimeError, OSError) as error:
            named = mesh_load_error(self.urdf_path, meshes, error)
            raise named or RobotModelError(
                f"cannot load the model of {robot_id!r} ({self.urdf_path}): {error}"
            ) from error
        model = self.model
        self.package_root = Path(package_root)
        self.base_frame_id: int = _base_frame_id(robot_id, model)
        legs = find_legs(robot_id, model, description.feet)
        self.joint_names: tuple[str, ...] = tuple(model.names[2:])
        if model.nq != 7 + len(self.joint_names) or model.nv != 6 + len(self.joint_names):
            raise RobotModelError(f"{robot_id}: expected one position per joint on a free-flyer base")
        self.foot_links: tuple[str, ...] = description.feet
        self.foot_names: tuple[str, ...] = description.feet
        self.leg_names: tuple[str, ...] = LEG_NAMES
        self.foot_frame_ids: tuple[int, ...] = tuple(leg.foot_frame_id for leg in legs)
        self.leg_joint_indices: tuple[tuple[int, ...], ...] = tuple(
            tuple(self.joint_names.index(name) for name in leg.joint_names) for leg in legs
        )
        self.joint_lower: np.ndarray = np.array(model.lowerPositionLimit[7:])
        self.joint_upper: np.ndarray = np.array(model.upperPositionLimit[7:])
        self.effort_limit: np.ndarray = np.array(model.effortLimit[6:])
        self.velocity_limit: np.ndarray = np.array(model.velocityLimit[6:])
        self.mass: float = float(sum(inertia.mass for inertia in model.inertias))
        self.standing_joint_positions: np.ndarray = _standing(robot_id, model, description.source.standing)
        self._per_thread = threading.local()
        data = self.create_data()
        q = self.configuration(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), self.standing_joint_positions)
        self.standing_foot_positions_base: np.ndarray = self.foot_positions(q, data)
        self.hip_positions_base: np.ndarray = np.array(
            [data.oMi[leg.joint_ids[1]].translation for leg in legs]
        )
        check_sides(robot_id, legs, self.hip_positions_base)
        knees = np.array([data.oMi[leg.joint_ids[2]].translation for leg in legs])
        self.leg_length: float = float(
            np.mean(
                np.linalg.norm(self.hip_positions_base - knees, axis=1)
                + np.linalg.norm(knees - self.standing_foot_positions_base, axis=1)
            )
        )
        self.torso_shapes: tuple[TorsoShape, ...] = torso_shapes(collision_model)
        self.leg_shapes, self.contact_spheres = _shapes(
            robot_id, model, collision_model, legs, q, self.leg_length
        )
        self.foot_in_link: tuple[pin.SE3, ...] = tuple(pin.SE3.Identity() for _ in legs)
        if description.foot_point == "sphere_bottom":
            self.foot_frame_ids, self.foot_in_link = _add_sphere_bottom_frames(
                robot_id, model, data, self.foot_frame_ids, self.contact_spheres
            )
            legs = tuple(
                dataclasses.replace(leg, foot_frame=f"{leg.foot_frame}_sole", foot_frame_id=frame_id)
                for leg, frame_id in zip(legs, self.foot_frame_ids, strict=True)
            )
            self.foot_names = tuple(model.frames[frame_id].name for frame_id in self.foot_frame_ids)
            data = self.create_data()
            self.leg_shapes, self.contact_spheres = _shapes(
                robot_id, model, collision_model, legs, q, self.leg_length
            )
            self.standing_foot_positions_base = self.foot_positions(q, data)
        sphere = self.contact_spheres[0]
        self.foot_radius: float = sphere.radius
        self.foot_sphere_height: float = float(sphere.centre_foot[2])
        self.foot_frame_height: float = self.foot_radius - self.foot_sphere_height
        self.standing_base_height: float = _standing_base_height(
            model, data, self.foot_frame_ids, self.contact_spheres
        )

    @property
    def joints_per_leg(self) -> int:
        """The joints of each leg (three: hip abduction, hip flexion, knee)."""
        return JOINTS_PER_LEG

    @property
    def weight(self) -> float:
        """The robot's weight [N]."""
        return self.mass * 9.81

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
            joint_positions: Joint positions in ``joint_names`` order [rad], shape (J,).

        Returns:
            The configuration ``q``, shape (7 + J,).
        """
        return np.concatenate([base_position_world, base_quaternion_xyzw, joint_positions])

    def foot_positions(self, q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
        """Forward kinematics of the four foot frames.

        Args:
            q: Configuration, shape (7 + J,).
            data: Pinocchio data to use; the calling thread's (:meth:`thread_data`) when ``None``.

        Returns:
            Foot frame positions in the world frame [m], shape (4, 3), canonical order (a new array).
        """
        data = self.thread_data() if data is None else data
        pin.framesForwardKinematics(self.model, data, q)
        return np.array([data.oMf[fid].translation for fid in self.foot_frame_ids])

    def center_of_mass(self, q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
        """The whole-body centre of mass in the world frame [m], shape (3,).

        Args:
            q: Configuration, shape (7 + J,).
            data: Pinocchio data to use; the calling thread's (:meth:`thread_data`) when ``None``.

        Returns:
            The centre of mass (a new array).
        """
        data = self.thread_data() if data is None else data
        return np.array(pin.centerOfMass(self.model, data, q))


def _model_sha256(description: RobotDescription, urdf: Path, srdf: Path) -> str:
    """The sha256 of the URDF's and SRDF's bytes, and of the foot point when it is not the URDF's frame."""
    content = urdf.read_bytes() + srdf.read_bytes()
    if description.foot_point != "frame":
        content += f"\nfoot_point={description.foot_point}".encode()
    return hashlib.sha256(content).hexdigest()


def _add_sphere_bottom_frames(
    robot_id: str,
    model: pin.Model,
    data: pin.Data,
    foot_frame_ids: tuple[int, ...],
    spheres: tuple[ContactSphere, ...],
) -> tuple[tuple[int, ...], tuple[pin.SE3, ...]]:
    """Adds a frame at each contact sphere's lowest point in the standing posture, its axes the world's there.

    ``data`` holds the standing posture's frame placements (base at the origin, level); the model has more
    frames after, so make a new data. Each frame is named ``<foot>_sole`` and hangs from the foot's frame.

    Returns:
        The new frames' ids, and each in its URDF foot frame, canonical order.
    """
    ids, in_link = [], []
    for frame_id, sphere in zip(foot_frame_ids, spheres, strict=True):
        rotation = np.array(data.oMf[frame_id].rotation).T  # the world's axes in the URDF foot frame
        bottom = np.asarray(sphere.centre_foot) + rotation @ np.array([0.0, 0.0, -sphere.radius])
        offset = pin.SE3(rotation, bottom)
        frame = model.frames[frame_id]
        if model.existFrame(f"{frame.name}_sole"):
            raise RobotModelError(
                f"{robot_id}: the URDF already has a frame {frame.name}_sole: expected that name free for "
                'the foot point that foot_point = "sphere_bottom" adds'
            )
        ids.append(
            model.addFrame(
                pin.Frame(
                    f"{frame.name}_sole", frame.parentJoint, frame_id, frame.placement * offset, pin.OP_FRAME
                )
            )
        )
        in_link.append(offset)
    return tuple(ids), tuple(in_link)


def _base_frame_id(robot_id: str, model: pin.Model) -> int:
    for index, frame in enumerate(model.frames):
        if frame.parentJoint == 1 and frame.type == pin.FrameType.BODY:
            return index
    raise RobotModelError(f"{robot_id}: no link is fixed to the free-flyer base: expected the torso's")


def _standing(robot_id: str, model: pin.Model, state: str) -> np.ndarray:
    if state not in model.referenceConfigurations:
        known = ", ".join(sorted(str(k) for k in model.referenceConfigurations)) or "none"
        raise RobotModelError(f"{robot_id}: the SRDF has no group state {state!r} (it has {known})")
    return np.array(model.referenceConfigurations[state][7:], dtype=float)


def _shapes(
    robot_id: str,
    model: pin.Model,
    collision_model: pin.GeometryModel,
    legs: tuple,
    q: np.ndarray,
    leg_length: float,
) -> tuple[tuple[LegShape, ...], tuple[ContactSphere, ...]]:
    shapes, spheres = leg_shapes(robot_id, model, collision_model, legs, q, leg_length)
    first = spheres[0]
    for leg, sphere in zip(LEG_NAMES, spheres, strict=True):
        if (
            abs(sphere.radius - first.radius) > 1e-6
            or abs(sphere.centre_foot[2] - first.centre_foot[2]) > 1e-6
        ):
            raise RobotModelError(
                f"{robot_id}: the {leg} foot's contact sphere (radius {sphere.radius:.4f} m, centre "
                f"{sphere.centre_foot[2]:.4f} m along its frame's z) differs from the LF foot's: expected "
                "four alike feet"
            )
    return shapes, spheres


def _standing_base_height(
    model: pin.Model, data: pin.Data, foot_frame_ids: tuple[int, ...], spheres: tuple[ContactSphere, ...]
) -> float:
    """The base height at which the standing posture's lowest contact sphere touches flat ground [m]."""
    lowest = min(
        float(data.oMf[fid].act(sphere.centre_foot)[2]) - sphere.radius
        for fid, sphere in zip(foot_frame_ids, spheres, strict=True)
    )
    return -lowest


def model_files(description: RobotDescription) -> tuple[Path, Path, str]:
    """Finds a robot's URDF and SRDF inside the installed distribution its description names.

    Returns:
        The URDF's path, the SRDF's path and the package root the URDF's ``package://`` paths resolve in.

    Raises:
        RobotModelError: The distribution or a file is missing.
    """
    source = description.source
    try:
        dist = importlib.metadata.distribution(source.distribution)
    except importlib.metadata.PackageNotFoundError as error:
        raise RobotModelError(
            f"{description.robot_id}: the {source.distribution} package is not installed"
        ) from error
    found: dict[str, Path] = {}
    for file in dist.files or ():
        for suffix in (source.urdf, source.srdf):
            if str(file).endswith(suffix):
                path = Path(str(dist.locate_file(file)))
                if path.is_file():
                    found[suffix] = path
    for suffix in (source.urdf, source.srdf):
        if suffix not in found:
            raise RobotModelError(
                f"{description.robot_id}: {suffix} is not in the installed {source.distribution} package"
            )
    urdf = found[source.urdf]
    # ``package://example-robot-data/robots/...`` resolves in the folder that holds the distribution's data.
    distribution_data = Path(str(urdf)[: -len(source.urdf)])
    return urdf, found[source.srdf], str(distribution_data.parent)


@functools.cache
def load_robot(robot_id: str) -> RobotModel:
    """Loads (once per process) the model of a known robot.

    Args:
        robot_id: A robot id (``cairn robots`` lists them).

    Returns:
        The shared robot model.

    Raises:
        RobotModelError: For an unknown robot id or an unloadable description.
    """
    return RobotModel(robot_description(robot_id))
