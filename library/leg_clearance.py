"""Clearance of the legs' collision shapes to the terrain, with coal.

Every leg collision shape of the URDF (``RobotModel.leg_shapes``: hip, thigh, knee, shank and foot shapes
of each leg) is measured against every terrain box and the ground plane; the result is, per leg and link
group (:data:`robots.model.LINK_GROUPS`), the smallest signed distance [m] (negative: penetration depth).

Exclusions: the ``foot`` shape (the contact sphere) of a foot in contact is not measured; a swing foot's
sphere is, under the group ``foot``. Every other shape is measured, also on a stance leg, with one
exception: the lower shank next to the foot (the shape of the foot's link whose bounding-box centre is
nearest the sphere's: ANYmal C's adapter tube, which ends inside the foot sphere 5.2 mm above its centre;
ANYmal B's, which reaches down to the foot frame, 7.8 mm above the sole; Go2's lower calf) is not
measured against the top its foot stands on or is at (the box whose footprint holds the sphere's centre
with its top within ``SUPPORT_BAND`` of the sphere's bottom, or the ground): in stance, and while a swing
foot is that close, lifting off or touching down. The tube is part of the foot assembly: a shank tilted by
40 degrees brings its rim within 8 mm of that top, which is no collision to guard against. What a shank
must clear is the edge or riser of another box, and that is measured.

Broadphase: for each shape and obstacle a lower bound of their distance is computed for all samples at
once: the largest gap between their projections on the obstacle's face normals (for the ground, the exact
distance), and the distance of the shape's bounding sphere. Coal runs only where the bound cannot settle
the answer (branch and bound over the shapes of a group and the obstacles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from library.errors import LibraryError
from robots.description import LEG_NAMES
from robots.model import RobotModel
from robots.shapes import LINK_GROUPS
from scenarios.terrain import Terrain

GROUND: int = -1
"""The obstacle index of the ground plane in ``nearest`` arrays (boxes are ``terrain.boxes`` indices)."""
NOT_CHECKED: int = -2
"""The obstacle index of a cell with no measured shape (the foot of a foot in contact)."""

_FOOT_GROUP = LINK_GROUPS.index("foot")
SUPPORT_BAND = 0.02
"""How far a top may lie from a contact sphere's bottom and still be the top that foot stands on [m]."""


def _check_distances(distances: np.ndarray, nearest: np.ndarray, leading: int, owner: str) -> None:
    shape = (len(LEG_NAMES), len(LINK_GROUPS))
    if distances.ndim != leading + 2 or distances.shape[leading:] != shape:
        raise ValueError(
            f"{owner}.distances: expected shape (..., {shape[0]}, {shape[1]}), got {distances.shape}"
        )
    if nearest.shape != distances.shape:
        raise ValueError(f"{owner}.nearest: expected shape {distances.shape}, got {nearest.shape}")
    if np.any(np.isnan(distances) != (nearest == NOT_CHECKED)):
        raise ValueError(f"{owner}: expected NaN distances exactly where nearest is NOT_CHECKED")


def _nanmin(values: np.ndarray) -> float:
    finite = values[~np.isnan(values)]
    return float(finite.min()) if finite.size else math.nan


@dataclass(frozen=True)
class LegClearance:
    """The smallest signed distances of the legs' link groups to the terrain, at one configuration.

    Attributes:
        distances: Per leg (:data:`LEG_NAMES` order, which is canonical ``LEG_NAMES`` order) and link group
            (:data:`LINK_GROUPS` order) the smallest signed distance of its shapes to any box or the ground
            [m], negative when penetrating; NaN where no shape is measured (the foot of a foot in contact).
            Shape (4, 5).
        nearest: The obstacle of each distance: :data:`GROUND`, a ``terrain.boxes`` index, or
            :data:`NOT_CHECKED`; shape (4, 5).
    """

    distances: np.ndarray
    nearest: np.ndarray

    def __post_init__(self) -> None:
        distances = np.array(self.distances, dtype=float)
        nearest = np.array(self.nearest, dtype=int)
        _check_distances(distances, nearest, 0, "LegClearance")
        distances.flags.writeable = False
        nearest.flags.writeable = False
        object.__setattr__(self, "distances", distances)
        object.__setattr__(self, "nearest", nearest)

    def group(self, name: str) -> float:
        """The smallest distance of one link group over the legs [m]; NaN when none is measured.

        Raises:
            ValueError: For an unknown group.
        """
        if name not in LINK_GROUPS:
            raise ValueError(f"unknown link group {name!r} (expected one of {', '.join(LINK_GROUPS)})")
        return _nanmin(self.distances[:, LINK_GROUPS.index(name)])

    def leg(self, name: str) -> dict[str, float]:
        """One leg's distance per measured link group [m].

        Raises:
            ValueError: For an unknown leg.
        """
        if name not in LEG_NAMES:
            raise ValueError(f"unknown leg {name!r} (expected one of {', '.join(LEG_NAMES)})")
        row = self.distances[LEG_NAMES.index(name)]
        return {g: float(d) for g, d in zip(LINK_GROUPS, row, strict=True) if not math.isnan(d)}

    def by_group(self) -> dict[str, float]:
        """The smallest distance per measured link group over the legs [m] (``foot``: swing feet only)."""
        values = {name: self.group(name) for name in LINK_GROUPS}
        return {name: value for name, value in values.items() if not math.isnan(value)}

    @property
    def min_non_foot(self) -> float:
        """The smallest distance of every group but ``foot`` [m]."""
        return _nanmin(np.delete(self.distances, _FOOT_GROUP, axis=1))


@dataclass(frozen=True)
class LegClearanceProfile:
    """The legs' clearances at every sample of a motion (or every interval between samples).

    Attributes:
        distances: Per sample, leg and link group the smallest signed distance [m] as in
            :class:`LegClearance`, shape (N, 4, 5). Exact (coal) where ``exact`` is true, otherwise a lower
            bound at least the ``exact_below`` it was computed with; each (leg, group) column's minimum over
            the samples is exact.
        nearest: The obstacle of each distance (:data:`GROUND`, a box index or :data:`NOT_CHECKED`),
            shape (N, 4, 5).
        exact: Whether each distance is coal's, shape (N, 4, 5).
    """

    distances: np.ndarray
    nearest: np.ndarray
    exact: np.ndarray

    def __post_init__(self) -> None:
        distances = np.array(self.distances, dtype=float)
        nearest = np.array(self.nearest, dtype=int)
        exact = np.array(self.exact, dtype=bool)
        _check_distances(distances, nearest, 1, "LegClearanceProfile")
        if exact.shape != distances.shape:
            raise ValueError(
                f"LegClearanceProfile.exact: expected shape {distances.shape}, got {exact.shape}"
            )
        for array in (distances, nearest, exact):
            array.flags.writeable = False
        object.__setattr__(self, "distances", distances)
        object.__setattr__(self, "nearest", nearest)
        object.__setattr__(self, "exact", exact)

    @property
    def n_samples(self) -> int:
        """The number of samples (or intervals)."""
        return len(self.distances)

    def at(self, index: int) -> LegClearance:
        """One sample's clearances (lower bounds where not exact)."""
        return LegClearance(self.distances[index], self.nearest[index])

    def non_foot_per_sample(self) -> np.ndarray:
        """Per sample, the smallest distance of every group but ``foot`` [m], shape (N,) (NaN: none)."""
        rest = np.delete(self.distances, _FOOT_GROUP, axis=2).reshape(self.n_samples, -1)
        out = np.full(self.n_samples, math.nan)
        measured = ~np.isnan(rest).all(axis=1)
        out[measured] = np.nanmin(rest[measured], axis=1)
        return out

    def by_group(self) -> dict[str, float]:
        """The smallest exact distance per measured link group over samples and legs [m].

        ``foot`` is measured on swing feet only; a group never measured is left out.
        """
        out = {}
        for k, name in enumerate(LINK_GROUPS):
            value = _nanmin(self.distances[:, :, k])
            if not math.isnan(value):
                out[name] = value
        return out

    @property
    def min_non_foot(self) -> float:
        """The smallest exact distance of every group but ``foot`` over the samples [m] (NaN: none)."""
        return _nanmin(np.delete(self.distances, _FOOT_GROUP, axis=2))


@dataclass(frozen=True)
class _Obstacle:
    """A box or the ground: its coal geometry and pose, and what the broadphase needs."""

    geometry: coal.CollisionGeometry
    transform: coal.Transform3s
    center: np.ndarray  # world frame [m], shape (3,)
    axes: np.ndarray  # the face normals, world frame, rows, shape (3, 3)
    half: np.ndarray  # half extents along the axes [m], shape (3,)


class LegTerrainClearance:
    """Signed distances from the legs' collision shapes to one terrain's boxes and ground.

    Holds its own Pinocchio data and coal objects; not thread safe (one instance per thread).

    Args:
        robot: The robot model (its ``leg_shapes``).
        terrain: The terrain.
    """

    def __init__(self, robot: RobotModel, terrain: Terrain) -> None:
        self._model = robot.model
        self._data = robot.create_data()
        shapes = robot.leg_shapes
        if not shapes:
            raise ValueError(f"{robot.robot_id}: the robot model has no leg collision shapes")
        self.shape_names: tuple[str, ...] = tuple(s.name for s in shapes)
        self._geometries = [s.geometry for s in shapes]
        joints = sorted({s.parent_joint for s in shapes})
        self._joints = joints
        self._joint_of = np.array([joints.index(s.parent_joint) for s in shapes])
        self._rotation = np.array([s.placement_joint.rotation for s in shapes])  # (S, 3, 3), joint frame
        self._translation = np.array([s.placement_joint.translation for s in shapes])  # (S, 3)
        self._leg = np.array([LEG_NAMES.index(s.leg) for s in shapes])
        self._group = np.array([LINK_GROUPS.index(s.group) for s in shapes])
        self._is_foot = np.array([s.is_foot for s in shapes])
        # Per leg: its foot sphere and the shape whose centre lies nearest it (the adapter tube, the lower
        # calf): the centres of the shapes' bounding boxes in their joints' frames (a mesh's origin is its
        # link's, not its own).
        centres = np.array(
            [
                s.placement_joint.act(
                    0.5 * (np.asarray(s.geometry.aabb_local.min_) + s.geometry.aabb_local.max_)
                )
                for s in shapes
            ]
        )
        self._sphere_of_leg = np.full(len(LEG_NAMES), -1)
        self._tube_of_leg = np.full(len(LEG_NAMES), -1)
        for leg in range(len(LEG_NAMES)):
            spheres = np.flatnonzero((self._leg == leg) & self._is_foot)
            others = np.flatnonzero(
                (self._leg == leg) & ~self._is_foot & (self._joint_of == self._joint_of[spheres[0]])
            )
            if len(spheres) == 1 and len(others):
                self._sphere_of_leg[leg] = spheres[0]
                gaps = np.linalg.norm(centres[others] - centres[spheres[0]], axis=1)
                self._tube_of_leg[leg] = others[int(np.argmin(gaps))]
        self._sphere_radius = np.array(
            [float(shapes[i].geometry.radius) if i >= 0 else 0.0 for i in self._sphere_of_leg]
        )
        self._terrain = terrain
        self._cells = [
            [np.flatnonzero((self._leg == leg) & (self._group == group)) for group in range(len(LINK_GROUPS))]
            for leg in range(len(LEG_NAMES))
        ]
        self._support = [_support_parameters(g) for g in self._geometries]
        # Radius of a sphere about each shape's origin enclosing it [m].
        self._radius = np.array([_bounding_radius(g) for g in self._geometries])
        obstacles = [
            _Obstacle(
                coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0),
                coal.Transform3s(np.eye(3), np.array([0.0, 0.0, terrain.ground_height])),
                np.array([0.0, 0.0, terrain.ground_height]),
                np.array([[0.0, 0.0, 1.0]]),
                np.array([0.0]),
            )
        ]
        for box in terrain.boxes:
            rotation = box.rotation
            obstacles.append(
                _Obstacle(
                    coal.Box(*box.size),
                    coal.Transform3s(rotation, np.array(box.center, dtype=float)),
                    np.array(box.center, dtype=float),
                    rotation.T.copy(),
                    0.5 * np.array(box.size, dtype=float),
                )
            )
        self._obstacles = obstacles
        # Boxes of equal yaw share face normals: (axes (3, 3) as rows, obstacle indices) per yaw.
        families: dict[float, list[int]] = {}
        for k, box in enumerate(terrain.boxes):
            families.setdefault(float(box.yaw), []).append(k + 1)
        self._box_families = [(obstacles[index[0]].axes, np.array(index)) for index in families.values()]
        self._request = coal.DistanceRequest()
        self._result = coal.DistanceResult()

    # --- public queries -----------------------------------------------------------------------------------

    def clearance(self, q: np.ndarray, contact: np.ndarray) -> LegClearance:
        """The exact clearances at one configuration.

        Args:
            q: Pinocchio configuration (free-flyer base, quaternion x, y, z, w), shape (19,).
            contact: Whether each foot is in contact, canonical ``LEG_NAMES`` order, shape (4,).

        Returns:
            The smallest distance per leg and link group [m], every value coal's.

        Raises:
            ValueError: For arrays of the wrong shape or non-finite values.
            LibraryError: When Pinocchio or coal fail.
        """
        q = self._configurations(q, single=True)
        contact = self._contacts(contact, len(q), single=True)
        return self._profile(q, contact, math.inf).at(0)

    def clears(self, q: np.ndarray, contact: np.ndarray, threshold: float) -> np.ndarray:
        """Per leg, whether its shapes keep ``threshold`` [m] from the terrain at one configuration.

        The feet in contact and each stance foot's lower shank against its own top are not counted, as in
        :meth:`clearance`; coal runs only for the pairs whose bound is below the threshold, the nearest
        first, until one is closer.

        Args:
            q: Pinocchio configuration, shape (19,).
            contact: Whether each foot is in contact, canonical ``LEG_NAMES`` order, shape (4,).
            threshold: The clearance [m].

        Returns:
            Shape (4,) booleans.

        Raises:
            ValueError: For arrays of the wrong shape or non-finite values.
            LibraryError: When coal fails.
        """
        q = self._configurations(q, single=True)
        contact = self._contacts(contact, len(q), single=True)
        rotation, center = self._shape_poses(q)
        bounds = self._lower_bounds(rotation, center)
        bounds[self._is_foot[None, :] & contact[:, self._leg]] = np.inf
        self._exclude_support(bounds, center)
        clear = np.ones(len(LEG_NAMES), dtype=bool)
        close = np.argwhere(bounds[0] < threshold)  # (pairs, 2): shape, obstacle
        for s, o in close[np.argsort(bounds[0][close[:, 0], close[:, 1]], kind="stable")]:
            leg = self._leg[s]
            if not clear[leg]:
                continue
            d = self._distance(s, coal.Transform3s(rotation[0, s], center[0, s]), o)
            if d < threshold:
                clear[leg] = False
        return clear

    def profile(
        self, q: np.ndarray, contact: np.ndarray, exact_below: float = math.inf
    ) -> LegClearanceProfile:
        """The clearances at every sample of a motion.

        Args:
            q: Pinocchio configurations, shape (N, 19).
            contact: Whether each foot is in contact per sample, canonical ``LEG_NAMES`` order, shape (N, 4).
            exact_below: Distances below this value are coal's [m]; above it a lower bound (at least this
                value) may stand in, except for each (leg, group) column's minimum, which is always exact.
                A threshold check needs nothing more exact than its threshold.

        Returns:
            The profile.

        Raises:
            ValueError: For arrays of the wrong shape or non-finite values.
            LibraryError: When Pinocchio or coal fail.
        """
        q = self._configurations(q, single=False)
        contact = self._contacts(contact, len(q), single=False)
        return self._profile(q, contact, float(exact_below))

    def between(
        self,
        q0: np.ndarray,
        q1: np.ndarray,
        contact0: np.ndarray,
        contact1: np.ndarray,
        max_step: float | None = 0.01,
    ) -> LegClearance:
        """The exact clearances between two configurations: the smallest at configurations in between.

        Configurations are interpolated on the configuration manifold (``pin.interpolate``). A foot counts
        as in contact only when it is at both ends.

        Args:
            q0: The first configuration, shape (19,).
            q1: The second configuration, shape (19,).
            contact0: The contact flags at ``q0``, shape (4,).
            contact1: The contact flags at ``q1``, shape (4,).
            max_step: How far any point of a shape may move between two checked configurations, as
                estimated from the ends [m]; ``None`` checks the midpoint only.

        Returns:
            Per leg and link group the smallest distance over the interior configurations [m].

        Raises:
            ValueError: For arrays of the wrong shape or non-finite values, or ``max_step`` <= 0.
            LibraryError: When Pinocchio or coal fail.
        """
        q = self._configurations(np.stack([np.asarray(q0), np.asarray(q1)]), single=False)
        contact = self._contacts(np.stack([np.asarray(contact0), np.asarray(contact1)]), 2, single=False)
        return self._between(q, contact, max_step, math.inf).at(0)

    def profile_between(
        self,
        q: np.ndarray,
        contact: np.ndarray,
        max_step: float | None = 0.01,
        exact_below: float = math.inf,
    ) -> LegClearanceProfile:
        """The clearances between consecutive samples of a motion, as :meth:`between` for each interval.

        Args:
            q: Pinocchio configurations, shape (N, 19), N >= 2.
            contact: Contact flags per sample, canonical ``LEG_NAMES`` order, shape (N, 4).
            max_step: As in :meth:`between` [m]; ``None`` checks each interval's midpoint only.
            exact_below: As in :meth:`profile` [m].

        Returns:
            A profile of N - 1 intervals: interval ``i`` is between samples ``i`` and ``i + 1``.

        Raises:
            ValueError: For arrays of the wrong shape or non-finite values, or ``max_step`` <= 0.
            LibraryError: When Pinocchio or coal fail.
        """
        q = self._configurations(q, single=False)
        contact = self._contacts(contact, len(q), single=False)
        return self._between(q, contact, max_step, float(exact_below))

    # --- inputs ---------------------------------------------------------------------------------------------

    def _configurations(self, q: np.ndarray, single: bool) -> np.ndarray:
        q = np.array(q, dtype=float)
        nq = self._model.nq
        expected = f"({nq},)" if single else f"(N, {nq})"
        if (single and q.shape != (nq,)) or (not single and (q.ndim != 2 or q.shape[1] != nq)):
            raise ValueError(f"q: expected shape {expected}, got {q.shape}")
        q = q.reshape(-1, nq)
        if not np.isfinite(q).all():
            raise ValueError("q: expected finite values")
        norm = np.linalg.norm(q[:, 3:7], axis=1)
        if np.any(norm < 1e-9):
            raise ValueError("q: the base quaternion (q[3:7]) is zero")
        q[:, 3:7] /= norm[:, None]
        return q

    @staticmethod
    def _contacts(contact: np.ndarray, n: int, single: bool) -> np.ndarray:
        contact = np.asarray(contact)
        legs = len(LEG_NAMES)
        expected = (legs,) if single else (n, legs)
        if contact.shape != expected:
            raise ValueError(f"contact: expected shape {expected}, got {contact.shape}")
        if contact.dtype != bool and not np.isin(contact, (0, 1)).all():
            raise ValueError("contact: expected booleans")
        return contact.astype(bool).reshape(-1, legs)

    # --- kinematics and bounds ------------------------------------------------------------------------------

    def _shape_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (N, S, 3, 3) and positions (N, S, 3) of every shape."""
        n, joints = len(q), self._joints
        rotations = np.empty((n, len(joints), 3, 3))
        translations = np.empty((n, len(joints), 3))
        model, data = self._model, self._data
        try:
            for i in range(n):
                pin.forwardKinematics(model, data, q[i])
                for k, j in enumerate(joints):
                    placement = data.oMi[j]
                    rotations[i, k] = placement.rotation
                    translations[i, k] = placement.translation
        except (RuntimeError, ValueError) as error:
            raise LibraryError(f"leg clearance: forward kinematics failed: {error}") from error
        r = rotations[:, self._joint_of]  # (N, S, 3, 3)
        world_rotation = r @ self._rotation
        world_translation = np.einsum("nsij,sj->nsi", r, self._translation) + translations[:, self._joint_of]
        return world_rotation, world_translation

    def _lower_bounds(self, rotation: np.ndarray, center: np.ndarray) -> np.ndarray:
        """Lower bounds of the signed distance of every shape to every obstacle, shape (N, S, O) [m]."""
        n, s = center.shape[:2]
        bounds = np.empty((n, s, len(self._obstacles)))
        # The ground: the distance to the half space below (exact for primitive shapes).
        up = self._support_along(rotation[:, :, 2:3, :])[:, :, 0]  # rows of R are R^T e_k
        bounds[:, :, 0] = center[:, :, 2] - self._obstacles[0].center[2] - up
        for axes, index in self._box_families:
            # Separating-axis gaps along the boxes' face normals: valid lower bounds, also when negative.
            support = self._support_along(axes @ rotation)  # (N, S, 3), the axes in each shape's frame
            shape_along = center @ axes.T  # (N, S, 3)
            box_along = np.array([self._obstacles[o].center for o in index]) @ axes.T  # (B, 3)
            half = np.array([self._obstacles[o].half for o in index])  # (B, 3)
            gap = np.full((n, s, len(index)), -np.inf)
            outside = np.zeros((n, s, len(index)))
            for k in range(3):
                offset = np.abs(shape_along[:, :, k, None] - box_along[:, k]) - half[:, k]  # (N, S, B)
                gap = np.maximum(gap, offset - support[:, :, k, None])
                outside += np.maximum(offset, 0.0) ** 2
            # The bounding sphere's distance, a valid bound where the sphere does not reach the box.
            outside = np.sqrt(outside) - self._radius[:, None]
            bounds[:, :, index] = np.where(outside > 0.0, np.maximum(gap, outside), gap)
        return bounds

    def _support_along(self, local: np.ndarray) -> np.ndarray:
        """Each shape's support (half width) along unit directions in its own frame, (N, S, A) [m]."""
        out = np.empty(local.shape[:3])
        for k, (kind, a, b, c) in enumerate(self._support):
            w = local[:, k]  # (N, A, 3)
            if kind == "box":
                out[:, k] = np.abs(w) @ np.array([a, b, c])
            elif kind == "cylinder":  # radius a, half length b, axis z
                out[:, k] = b * np.abs(w[..., 2]) + a * np.sqrt(np.maximum(1.0 - w[..., 2] ** 2, 0.0))
            elif kind == "capsule":  # radius a, half length b, axis z
                out[:, k] = b * np.abs(w[..., 2]) + a
            else:  # a sphere of radius a about the shape's origin (exact for spheres, a bound otherwise)
                out[:, k] = a
        return out

    # --- the computation ------------------------------------------------------------------------------------

    def _profile(self, q: np.ndarray, contact: np.ndarray, exact_below: float) -> LegClearanceProfile:
        rotation, center = self._shape_poses(q)
        bounds = self._lower_bounds(rotation, center)  # (N, S, O)
        bounds[self._is_foot[None, :] & contact[:, self._leg]] = np.inf  # the feet in contact
        self._exclude_support(bounds, center)
        n, legs, groups = len(q), len(LEG_NAMES), len(LINK_GROUPS)
        distances = np.full((n, legs, groups), math.nan)
        nearest = np.full((n, legs, groups), NOT_CHECKED)
        exact = np.zeros((n, legs, groups), dtype=bool)
        for leg in range(legs):
            for group in range(groups):
                shapes = self._cells[leg][group]
                if not len(shapes):
                    continue
                cell = bounds[:, shapes, :].reshape(n, -1)  # (N, shapes x obstacles)
                lowest = cell.min(axis=1)
                measured = np.isfinite(lowest)
                column = (distances[:, leg, group], nearest[:, leg, group], exact[:, leg, group])
                column[0][measured] = lowest[measured]
                column[1][measured] = cell[measured].argmin(axis=1) % len(self._obstacles) - 1
                best = math.inf
                for i in np.flatnonzero(measured & (lowest < exact_below)):
                    best = min(best, self._exact_cell(i, shapes, cell[i], rotation, center, column))
                # The column's minimum: make cells exact in increasing bound order until no bound is lower.
                for i in np.argsort(np.where(measured & ~column[2], lowest, np.inf), kind="stable"):
                    if lowest[i] >= best or column[2][i]:
                        break
                    best = min(best, self._exact_cell(i, shapes, cell[i], rotation, center, column))
        return LegClearanceProfile(distances, nearest, exact)

    def _distance(self, shape: int, pose: coal.Transform3s, obstacle_index: int) -> float:
        """Coal's signed distance of one leg shape at ``pose`` to one obstacle [m]."""
        obstacle = self._obstacles[obstacle_index]
        self._result.clear()
        try:
            return coal.distance(
                self._geometries[shape],
                pose,
                obstacle.geometry,
                obstacle.transform,
                self._request,
                self._result,
            )
        except RuntimeError as error:
            raise LibraryError(f"leg clearance: coal failed on {self.shape_names[shape]}: {error}") from error

    def _exclude_support(self, bounds: np.ndarray, center: np.ndarray) -> None:
        """Drops each foot's adapter tube against the top the foot stands on or is at (see the module)."""
        terrain = self._terrain
        for leg in range(len(LEG_NAMES)):
            sphere, tube = self._sphere_of_leg[leg], self._tube_of_leg[leg]
            if sphere < 0 or tube < 0:
                continue
            # A stance foot's sphere is on its top; a swing foot's is at one while it lifts off and touches
            # down: both are found by the band below.
            samples = np.arange(center.shape[0])
            bottom = center[samples, sphere, 2] - self._sphere_radius[leg]
            if terrain.boxes:
                inside = terrain.footprints_contain(center[samples, sphere, :2])  # (M, B)
                tops = np.array([box.top_z for box in terrain.boxes])
                on_top = inside & (np.abs(tops[None, :] - bottom[:, None]) <= SUPPORT_BAND)
                rows, boxes = np.nonzero(on_top)
                bounds[samples[rows], tube, boxes + 1] = np.inf
            on_ground = np.abs(bottom - terrain.ground_height) <= SUPPORT_BAND
            bounds[samples[on_ground], tube, 0] = np.inf

    def _exact_cell(
        self,
        i: int,
        shapes: np.ndarray,
        bounds: np.ndarray,
        rotation: np.ndarray,
        center: np.ndarray,
        column: tuple[np.ndarray, np.ndarray, np.ndarray],
    ) -> float:
        """Branch and bound over one cell's (shape, obstacle) pairs at sample ``i``.

        Writes the exact minimum, its obstacle and the exact flag into ``column`` (views of the profile's
        arrays for one leg and group) and returns the minimum [m].
        """
        n_obstacles = len(self._obstacles)
        best, best_obstacle = math.inf, NOT_CHECKED
        transforms: dict[int, coal.Transform3s] = {}
        for flat in np.argsort(bounds, kind="stable"):
            if bounds[flat] >= best:
                break
            s, o = int(shapes[flat // n_obstacles]), int(flat % n_obstacles)
            if s not in transforms:
                transforms[s] = coal.Transform3s(rotation[i, s], center[i, s])
            d = self._distance(s, transforms[s], o)
            if d < best:
                best, best_obstacle = float(d), o - 1
        column[0][i], column[1][i], column[2][i] = best, best_obstacle, True
        return best

    def _between(
        self, q: np.ndarray, contact: np.ndarray, max_step: float | None, exact_below: float
    ) -> LegClearanceProfile:
        if len(q) < 2:
            raise ValueError(f"q: expected at least two configurations, got {len(q)}")
        if max_step is not None and not (math.isfinite(max_step) and max_step > 0.0):
            raise ValueError(f"max_step: expected a number > 0 or None, got {max_step!r}")
        if max_step is None:
            steps = np.full(len(q) - 1, 2)
        else:
            rotation, center = self._shape_poses(q)
            relative = np.einsum("nsji,nsjk->nsik", rotation[:-1], rotation[1:])
            cos = np.clip((np.trace(relative, axis1=2, axis2=3) - 1.0) / 2.0, -1.0, 1.0)
            travel = np.linalg.norm(center[1:] - center[:-1], axis=2) + self._radius * np.arccos(cos)
            steps = np.maximum(np.ceil(travel.max(axis=1) / max_step).astype(int), 2)
        interior, interval, flags = [], [], []
        try:
            for i, k in enumerate(steps):
                for j in range(1, k):
                    interior.append(pin.interpolate(self._model, q[i], q[i + 1], j / k))
                    interval.append(i)
                    flags.append(contact[i] & contact[i + 1])
        except (RuntimeError, ValueError) as error:
            raise LibraryError(f"leg clearance: interpolation failed: {error}") from error
        profile = self._profile(np.array(interior), np.array(flags), exact_below)
        starts = np.concatenate([[0], np.cumsum(steps - 1)[:-1]])
        return _reduce_min(profile, starts)


def _reduce_min(profile: LegClearanceProfile, starts: np.ndarray) -> LegClearanceProfile:
    """Per block of consecutive samples (starting at ``starts``), the smallest distance of each cell."""
    d = np.where(np.isnan(profile.distances), np.inf, profile.distances)
    ends = np.append(starts[1:], len(d))
    index = np.array([s + np.argmin(d[s:e], axis=0) for s, e in zip(starts, ends, strict=True)])  # (B, 4, G)
    legs, groups = np.indices(index.shape[1:])
    return LegClearanceProfile(
        profile.distances[index, legs, groups],
        profile.nearest[index, legs, groups],
        profile.exact[index, legs, groups],
    )


def _support_parameters(geometry: coal.CollisionGeometry) -> tuple[str, float, float, float]:
    """How to compute a shape's support function: a kind and up to three sizes [m]."""
    if isinstance(geometry, coal.Box):
        return ("box", *(float(h) for h in geometry.halfSide))
    if isinstance(geometry, coal.Cylinder):
        return ("cylinder", float(geometry.radius), float(geometry.halfLength), 0.0)
    if isinstance(geometry, coal.Capsule):
        return ("capsule", float(geometry.radius), float(geometry.halfLength), 0.0)
    if isinstance(geometry, coal.Sphere):
        return ("sphere", float(geometry.radius), 0.0, 0.0)
    return ("sphere", _bounding_radius(geometry), 0.0, 0.0)


def _bounding_radius(geometry: coal.CollisionGeometry) -> float:
    """The radius of a sphere about a geometry's origin that encloses it [m] (its local AABB is computed)."""
    return float(np.linalg.norm(np.array(geometry.aabb_center)) + geometry.aabb_radius)
