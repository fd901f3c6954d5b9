"""A robot's collision shapes as coal geometry: the torso's, the legs' grouped by link, each foot's contact.

The shapes are the URDF's ``<collision>`` elements. A mesh becomes its convex hull (``coal.Convex``: coal's
triangle soup gives wrong penetration depths, and the meshes of the robots here are hulls already).

**Link groups, by rule.** Every leg shape gets one of :data:`LINK_GROUPS` from where it sits, not from its
name: a shape that moves with the hip abduction joint is ``hip``; the foot's contact shape (below) is
``foot``; a shape centred on the knee axis (within :data:`KNEE_AXIS_TOLERANCE` leg lengths of the axis line
and :data:`KNEE_REACH` of the knee) is ``knee``; the others are ``thigh`` (moving with the hip flexion
joint) or ``shank`` (with the knee). On ANYmal C this gives the table its clearance work measured by hand
(``tests/test_robot_shapes.py``).

**The contact shape.** Of the shapes moving with the knee, the one whose centre is nearest the foot frame
(within :data:`FOOT_REACH` leg lengths) is the foot. It is a sphere in the URDF, or it is replaced by the
sphere fitted to its mesh's vertices (least squares), so every layer sees one contact sphere per foot.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from robots.description import LEG_NAMES
from robots.errors import RobotModelError
from robots.legs import Leg, joint_axis

LINK_GROUPS: tuple[str, ...] = ("hip", "thigh", "knee", "shank", "foot")
"""The link groups of the leg collision shapes, from the base outwards; ``foot`` is the contact shape."""
KNEE_AXIS_TOLERANCE = 0.02
"""A shape centred this close to the knee axis line [leg lengths] is a ``knee`` shape."""
KNEE_REACH = 0.2
"""... when its centre is also this close to the knee joint [leg lengths]."""
FOOT_REACH = 0.1
"""The contact shape's centre is at most this far from the foot frame [leg lengths]."""
CENTRE_DECIMALS = 9
"""A contact sphere's centre and radius are kept to a nanometre: [m] decimals."""


@dataclass(frozen=True)
class TorsoShape:
    """One collision shape of the torso, fixed to the base.

    Attributes:
        name: The collision name as Pinocchio gives it (e.g. ``base_0``).
        geometry: The coal geometry (local AABB computed; never to be mutated).
        placement_base: Its pose in the base frame.
    """

    name: str
    geometry: coal.CollisionGeometry
    placement_base: pin.SE3


@dataclass(frozen=True)
class LegShape:
    """One collision shape of a leg, fixed to one of its links.

    Attributes:
        name: The collision name as Pinocchio gives it (e.g. ``LF_KFE_0``).
        leg: The canonical leg, one of :data:`robots.description.LEG_NAMES`.
        group: The link group, one of :data:`LINK_GROUPS`.
        geometry: The coal geometry (shared with every thread; its local AABB is computed when the model is
            loaded, and it is never to be mutated).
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


@dataclass(frozen=True)
class ContactSphere:
    """A foot's contact sphere in its foot frame.

    Attributes:
        radius: [m].
        centre_foot: Its centre in the foot frame [m], shape (3,).
        fitted: Whether it was fitted to a mesh (else it is the URDF's sphere).
    """

    radius: float
    centre_foot: np.ndarray
    fitted: bool


def box_corners_local(geometry: coal.CollisionGeometry) -> np.ndarray:
    """The eight corners of a shape's local bounding box, in its own frame [m], shape (8, 3).

    Corner ``i`` takes the box's maximum on axis ``a`` where bit ``a`` of ``i`` is set, its minimum elsewhere.
    """
    aabb = geometry.aabb_local  # computed when the model was loaded: the shapes are never mutated after
    return np.array(
        [[(aabb.min_ if (i >> a) & 1 == 0 else aabb.max_)[a] for a in range(3)] for i in range(8)],
        dtype=float,
    )


def torso_shapes(collision_model: pin.GeometryModel) -> tuple[TorsoShape, ...]:
    """The shapes fixed to the base (joint 1), as convex coal geometry."""
    return tuple(
        TorsoShape(g.name, _convex(g.geometry), pin.SE3(g.placement))
        for g in collision_model.geometryObjects
        if g.parentJoint == 1
    )


def leg_shapes(
    robot_id: str,
    model: pin.Model,
    collision_model: pin.GeometryModel,
    legs: tuple[Leg, ...],
    standing_q: np.ndarray,
    leg_length: float,
) -> tuple[tuple[LegShape, ...], tuple[ContactSphere, ...]]:
    """The legs' collision shapes with their link groups, and each foot's contact sphere.

    Args:
        robot_id: The robot, for errors.
        model: The Pinocchio model.
        collision_model: Its collision geometry (URDF ``<collision>`` elements).
        legs: The legs, canonical order.
        standing_q: A configuration to measure the shapes' positions in (the standing posture).
        leg_length: The legs' length [m], the unit of the rule's distances.

    Returns:
        The shapes in the collision model's order (each foot's contact shape as its sphere), and the contact
        sphere of each foot, canonical order.

    Raises:
        RobotModelError: A leg has no contact shape near its foot frame, or one that is neither a sphere nor a
            mesh; a shape hangs from a joint of no leg.
    """
    data = model.createData()
    pin.forwardKinematics(model, data, standing_q)
    pin.updateFramePlacements(model, data)
    level_of = {j: (leg, k) for leg in legs for k, j in enumerate(leg.joint_ids)}
    objects = [g for g in collision_model.geometryObjects if g.parentJoint > 1]
    for g in objects:
        if g.parentJoint not in level_of:
            raise RobotModelError(f"{robot_id}: collision shape {g.name!r} hangs from a joint of no leg")
    feet = {leg.name: _contact_object(robot_id, model, data, leg, objects, leg_length) for leg in legs}
    spheres = []
    for leg in legs:
        g = feet[leg.name]
        spheres.append(_contact_sphere(robot_id, model, leg, g))
    shapes = []
    for g in objects:
        leg, level = level_of[int(g.parentJoint)]
        frame = model.frames[g.parentFrame]
        if g is feet[leg.name] and spheres[LEG_NAMES.index(leg.name)].fitted:
            sphere = spheres[LEG_NAMES.index(leg.name)]
            foot_frame = model.frames[leg.foot_frame_id]
            placement_joint = foot_frame.placement * pin.SE3(np.eye(3), sphere.centre_foot)
            geometry: coal.CollisionGeometry = coal.Sphere(sphere.radius)
            geometry.computeLocalAABB()
            group = "foot"
        elif g is feet[leg.name]:
            placement_joint = pin.SE3(g.placement)
            geometry = _convex(g.geometry)
            group = "foot"
        else:
            placement_joint = pin.SE3(g.placement)
            geometry = _convex(g.geometry)
            group = _group(model, data, leg, level, g, leg_length)
        shapes.append(
            LegShape(
                name=g.name,
                leg=leg.name,
                group=group,
                geometry=geometry,
                parent_joint=int(g.parentJoint),
                parent_frame=int(g.parentFrame),
                placement_joint=placement_joint,
                placement_frame=frame.placement.inverse() * placement_joint,
            )
        )
    return tuple(shapes), tuple(spheres)


def _convex(geometry: coal.CollisionGeometry) -> coal.CollisionGeometry:
    """A mesh's convex hull (other shapes as they are), its local AABB computed."""
    if isinstance(geometry, coal.BVHModelBase):
        geometry.buildConvexRepresentation(False)
        geometry = geometry.convex
    geometry.computeLocalAABB()
    return geometry


def _centre_world(data: pin.Data, g: pin.GeometryObject) -> np.ndarray:
    geometry = g.geometry
    geometry.computeLocalAABB()
    box = geometry.aabb_local
    centre_local = 0.5 * (np.asarray(box.min_) + np.asarray(box.max_))
    return (data.oMi[g.parentJoint] * g.placement).act(centre_local)


def _contact_object(
    robot_id: str, model: pin.Model, data: pin.Data, leg: Leg, objects: list, leg_length: float
) -> pin.GeometryObject:
    foot = data.oMf[leg.foot_frame_id].translation
    candidates = [g for g in objects if g.parentJoint == leg.joint_ids[-1]]
    best = min(candidates, key=lambda g: np.linalg.norm(_centre_world(data, g) - foot), default=None)
    if best is None or np.linalg.norm(_centre_world(data, best) - foot) > FOOT_REACH * leg_length:
        raise RobotModelError(
            f"{robot_id}: no collision shape of the {leg.name} leg's last link lies within "
            f"{FOOT_REACH * leg_length:.3f} m of its foot frame {leg.foot_frame!r}: expected the foot's "
            "contact shape (a sphere or a mesh) there"
        )
    return best


def _contact_sphere(robot_id: str, model: pin.Model, leg: Leg, g: pin.GeometryObject) -> ContactSphere:
    in_foot = model.frames[leg.foot_frame_id].placement.inverse() * pin.SE3(g.placement)
    geometry = g.geometry
    if isinstance(geometry, coal.Sphere):
        # The URDF's offset, without the round-off of composing it with the frame's placement and back.
        centre = np.round(np.array(in_foot.translation), CENTRE_DECIMALS)
        return ContactSphere(float(geometry.radius), centre, fitted=False)
    if isinstance(geometry, coal.BVHModelBase):
        vertices = np.asarray(geometry.vertices(), dtype=float)
        if vertices.ndim != 2 or vertices.shape[0] < 4:
            raise RobotModelError(f"{robot_id}: the mesh of the {leg.name} foot ({g.name!r}) has no vertices")
        centre, radius = _fit_sphere(vertices @ in_foot.rotation.T + in_foot.translation)
        return ContactSphere(round(radius, CENTRE_DECIMALS), np.round(centre, CENTRE_DECIMALS), fitted=True)
    raise RobotModelError(
        f"{robot_id}: the {leg.name} foot's contact shape {g.name!r} is a {type(geometry).__name__}: "
        "expected a sphere or a mesh"
    )


def _fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The least-squares sphere through ``points`` (N, 3): ``|p - c|^2 = r^2`` solved as a linear system."""
    design = np.hstack([2.0 * points, np.ones((points.shape[0], 1))])
    solution, *_ = np.linalg.lstsq(design, np.einsum("ij,ij->i", points, points), rcond=None)
    centre = solution[:3]
    return centre, float(np.sqrt(solution[3] + centre @ centre))


def _group(
    model: pin.Model, data: pin.Data, leg: Leg, level: int, g: pin.GeometryObject, leg_length: float
) -> str:
    if level == 0:
        return "hip"
    knee = leg.joint_ids[2]
    origin = data.oMi[knee].translation
    axis = data.oMi[knee].rotation @ joint_axis(model.joints[knee])
    offset = _centre_world(data, g) - origin
    off_axis = np.linalg.norm(offset - axis * float(offset @ axis))
    on_knee = (
        off_axis <= KNEE_AXIS_TOLERANCE * leg_length and np.linalg.norm(offset) <= KNEE_REACH * leg_length
    )
    if on_knee:
        return "knee"
    return "thigh" if level == 1 else "shank"
