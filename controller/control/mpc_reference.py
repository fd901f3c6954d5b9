"""The offline motion as the MPC sees it: on a fine time grid, in the kinodynamic model's state.

Everything the MPC needs from the motion at a knot time is precomputed once per run on a grid of
``GRID_DT`` (the inverse-dynamics period): the model state (COM, orientation, COM velocity, angular
velocity, joints), joint velocities, foot positions and the contact schedule, the static force
distribution (vertical forces that carry the weight with no moment about the COM), the terrain height
under each foot and, per stance foot, the planned box it stands on (its touchdown region).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from controller.control.contact_model import GRAVITY_WORLD
from controller.control.kinodynamics import BodyModel, KnotStates
from controller.control.reference import MotionReference
from scenarios.terrain import Terrain

GRID_DT = 0.01  # [s]


def static_forces(
    body: BodyModel, com_world: np.ndarray, feet_world: np.ndarray, contact: np.ndarray
) -> np.ndarray:
    """The least-norm vertical forces of the stance feet that carry the weight with no moment about the COM.

    Args:
        body: The rigid body (its mass).
        com_world: (K, 3) [m].
        feet_world: (K, 4, 3) [m].
        contact: (K, 4) bool.

    Returns:
        Forces, world frame [N], (K, 4, 3): zero for swing feet; vertical components clipped at >= 0.
    """
    count = len(com_world)
    weight = -body.mass * GRAVITY_WORLD[2]
    # Rows: sum f_z = weight; sum f_z (x_i - c_x) = 0; sum f_z (y_i - c_y) = 0.
    matrix = np.ones((count, 3, 4))
    matrix[:, 1, :] = feet_world[:, :, 0] - com_world[:, None, 0]
    matrix[:, 2, :] = feet_world[:, :, 1] - com_world[:, None, 1]
    matrix *= contact[:, None, :]
    rhs = np.zeros((count, 3))
    rhs[:, 0] = weight
    fz = np.einsum("kab,kb->ka", np.linalg.pinv(matrix), rhs)
    fz = np.clip(fz, 0.0, None) * contact
    forces = np.zeros((count, 4, 3))
    forces[:, :, 2] = fz
    return forces


class MpcReference:
    """The motion sampled every ``GRID_DT`` seconds in the MPC's terms (see the module docstring).

    Attributes:
        duration: The motion's duration [s].
        states: Model states at the grid times.
        joint_velocities: (G, 12) [rad/s].
        feet_world: (G, 4, 3) [m].
        contact: (G, 4) bool.
        forces: Static force distribution (G, 4, 3) [N].
        terrain_height: Terrain height under each foot (G, 4) [m] (planned terrain; tops above the
            planned foot, such as a bar it passes under, do not count).
        box: The planned steppable box index under each foot, -1 for none (G, 4).
    """

    def __init__(self, reference: MotionReference, body: BodyModel, terrain: Terrain) -> None:
        self.duration = reference.duration
        times = np.arange(0.0, self.duration + GRID_DT / 2, GRID_DT)
        samples = [reference.at(t) for t in times]
        rotation = np.array([_rotation(s.base_quaternion_xyzw) for s in samples])
        position = np.array([s.base_position for s in samples])
        velocity = np.array([s.base_linear_velocity for s in samples])
        omega = np.array([s.base_angular_velocity for s in samples])
        offset = rotation @ body.com_base
        self.states = KnotStates(
            position + offset,
            rotation,
            velocity + np.cross(omega, offset),
            omega,
            np.array([s.joint_positions for s in samples]),
        )
        self.joint_velocities = np.array([s.joint_velocities for s in samples])
        self.feet_world = np.array([s.foot_positions for s in samples])
        self.contact = np.array([s.contact for s in samples], dtype=bool)
        self.forces = static_forces(body, self.states.com, self.feet_world, self.contact)
        feet_xy = self.feet_world.reshape(-1, 3)
        # The terrain under each planned foot: a bar the foot passes under is not under it.
        self.terrain_height = terrain.heights_below(feet_xy).reshape(self.contact.shape)
        # The first steppable box containing each stance foot, for every sample at once.
        inside = terrain.footprints_contain(feet_xy).reshape(*self.contact.shape, -1)
        on_steppable = inside & np.array([box.steppable for box in terrain.boxes], dtype=bool)
        first = np.argmax(on_steppable, axis=-1) if terrain.boxes else np.zeros(self.contact.shape, dtype=int)
        self.box = np.where(on_steppable.any(axis=-1) & self.contact, first, -1)

    def indices(self, times_s: np.ndarray) -> np.ndarray:
        """The grid index nearest to each time (held at the ends)."""
        index = np.rint(np.asarray(times_s, dtype=float) / GRID_DT).astype(int)
        return np.clip(index, 0, len(self.contact) - 1)


def _rotation(quaternion_xyzw: np.ndarray) -> np.ndarray:
    return pin.Quaternion(np.asarray(quaternion_xyzw, dtype=float)).normalized().toRotationMatrix()
