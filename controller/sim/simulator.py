"""The simulator: steps the MuJoCo world under joint torques and reports its state and contacts.

States cross this boundary in Pinocchio's conventions only (:class:`RobotState`: ``q`` (19) with an
``x, y, z, w`` quaternion, ``v`` (18) with base velocities in the base frame, joints in ``robot.joint_names``
order); the conversions are :class:`~controller.sim.world.World`'s.

The physics runs at the world's timestep (1 kHz by default); :meth:`Simulator.step` holds the torques for
``n_substeps`` steps, so a 400 Hz controller on 1 kHz physics is not an integer ratio and should pick
``n_substeps`` per tick from the time it wants to reach. Torques beyond the URDF effort limits are clamped by
MuJoCo (the motors' ``ctrlrange``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np

from controller.errors import ControllerInputError, SimulationError
from controller.sim.sensing import Sensor
from controller.sim.world import GEOM_PART_LEG, GEOM_PART_TORSO, World
from controller.state import RobotState, frozen_array
from scenarios.disturbances import TerrainPatch

TOP_FACE_TOLERANCE = 0.03
"""How far below a box's top face [m] a contact point may lie and still count as on the top face."""
TOP_FACE_MIN_NORMAL_Z = 0.7
"""The least upward component of a contact's normal (terrain to robot) on a top face (about 45 deg)."""
CONTACT_MIN_NORMAL_FORCE = 10.0
"""The normal force [N] from which a foot counts as in contact (``RobotState.foot_contact``): about a fiftieth
of the robot's weight, above what a grazing swing foot transmits."""

RobotPart = Literal["foot", "torso", "leg"]
Surface = Literal["ground", "box", "patch"]


@dataclass(frozen=True, eq=False)
class Contact:
    """One active contact between the robot and the terrain (compared by identity: it holds arrays).

    Attributes:
        part: ``foot`` (a foot sphere), ``torso`` (a geom of the base) or ``leg`` (any other leg geom).
        foot: The foot index in ``robot.foot_names`` order for a foot contact, else ``None``.
        robot_geom: The robot geom's name (``LF_FOOT_sphere``, ``base_0``, ``LF_THIGH_1``, ...).
        robot_body: The MuJoCo body of that geom (``base``, ``LF_SHANK``, ...).
        surface: ``ground``, ``box`` or ``patch`` (a ``terrain_patch`` disturbance's box).
        box: The box index (into ``terrain.boxes``) for a box contact, else ``None``.
        steppable: Whether that surface is steppable (``ground_steppable`` or the box's ``steppable``; a
            patch always is).
        on_top_face: For a box, whether the contact is on its top face: the normal points up (at least
            :data:`TOP_FACE_MIN_NORMAL_Z`) and the point is at most :data:`TOP_FACE_TOLERANCE` below the
            top; for a patch the same in the patch's own (tilted) frame; always true for the ground.
        position: The contact point, world frame [m], shape (3,).
        normal: The contact normal pointing from the terrain into the robot, world frame, shape (3,).
        force: The force of the terrain on the robot, world frame [N], shape (3,).
        penetration: How deep the geoms overlap [m] (>= 0 when touching).
        patch: The patch index (into ``World.patches``) for a patch contact, else ``None``.
    """

    part: RobotPart
    foot: int | None
    robot_geom: str
    robot_body: str
    surface: Surface
    box: int | None
    steppable: bool
    on_top_face: bool
    position: np.ndarray
    normal: np.ndarray
    force: np.ndarray
    penetration: float
    patch: int | None = None

    def __post_init__(self) -> None:
        if self.part not in ("foot", "torso", "leg"):
            raise ValueError(f"part: expected foot, torso or leg, got {self.part!r}")
        if (self.part == "foot") != (self.foot is not None):
            raise ValueError("foot: expected a foot index exactly for a foot contact")
        if self.surface not in ("ground", "box", "patch"):
            raise ValueError(f"surface: expected ground, box or patch, got {self.surface!r}")
        if (self.surface == "box") != (self.box is not None):
            raise ValueError("box: expected a box index exactly for a box contact")
        if (self.surface == "patch") != (self.patch is not None):
            raise ValueError("patch: expected a patch index exactly for a patch contact")
        for name in ("position", "normal", "force"):
            object.__setattr__(self, name, frozen_array(getattr(self, name), (3,), name))

    @property
    def allowed_for_foot(self) -> bool:
        """Whether a foot may stand here: a steppable surface, on its top face."""
        return self.steppable and self.on_top_face


@dataclass(frozen=True)
class ContactReport:
    """Every active robot-terrain contact at one instant, classified.

    Attributes:
        time: Simulated time [s].
        contacts: The contacts (several per geom pair are possible, e.g. a box on a box face).
    """

    time: float
    contacts: tuple[Contact, ...] = field(default=())

    def __post_init__(self) -> None:
        contacts = tuple(self.contacts)
        for i, contact in enumerate(contacts):
            if not isinstance(contact, Contact):
                raise ValueError(f"contacts[{i}]: expected a Contact, got {type(contact).__name__}")
        object.__setattr__(self, "contacts", contacts)

    @property
    def foot_contacts(self) -> tuple[Contact, ...]:
        """The contacts of the foot spheres."""
        return tuple(c for c in self.contacts if c.part == "foot")

    @property
    def torso_contacts(self) -> tuple[Contact, ...]:
        """The contacts of the torso (a ``body_contact`` failure)."""
        return tuple(c for c in self.contacts if c.part == "torso")

    @property
    def leg_contacts(self) -> tuple[Contact, ...]:
        """The contacts of leg geoms other than the foot spheres (counted, not a failure)."""
        return tuple(c for c in self.contacts if c.part == "leg")

    @property
    def foot_violations(self) -> tuple[Contact, ...]:
        """Foot contacts where no foot may be (``off_terrain``).

        That is a non-steppable surface (the pit floor, an obstacle) or the side of a box.
        """
        return tuple(c for c in self.foot_contacts if not c.allowed_for_foot)

    @property
    def feet_in_contact(self) -> tuple[bool, bool, bool, bool]:
        """Per foot (``robot.foot_names`` order), whether its sphere touches the terrain."""
        touching = {c.foot for c in self.foot_contacts}
        return tuple(i in touching for i in range(4))  # type: ignore[return-value]

    @property
    def foot_forces(self) -> np.ndarray:
        """Per foot, the total terrain force on its sphere, world frame [N], shape (4, 3)."""
        forces = np.zeros((4, 3))
        for c in self.foot_contacts:
            forces[c.foot] += c.force
        return forces


@dataclass(frozen=True, eq=False)
class ContactSummary:
    """What the closed loop checks every tick about the contacts, without classifying each one.

    The same verdicts as the full :class:`ContactReport` (:meth:`Simulator.contacts`), computed from MuJoCo's
    contact arrays at once; ask for the report only to describe a failure.

    Attributes:
        time: Simulated time [s].
        foot_normal_force: Per foot (``robot.foot_names`` order), the summed normal force of the terrain
            on its sphere [N], shape (4,) (``Contact.force @ Contact.normal`` summed, up to rounding).
        feet_touching: Per foot, whether its sphere touches the terrain, shape (4,) (``feet_in_contact``).
        torso_contact: Whether a torso geom touches the terrain (``body_contact``).
        leg_contact: Whether another leg geom touches the terrain (counted).
        foot_violation: Whether a foot touches where no foot may be (``foot_violations``: ``off_terrain``).
    """

    time: float
    foot_normal_force: np.ndarray
    feet_touching: np.ndarray
    torso_contact: bool
    leg_contact: bool
    foot_violation: bool

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "foot_normal_force", frozen_array(self.foot_normal_force, (4,), "foot_normal_force")
        )
        touching = np.array(self.feet_touching, dtype=bool)
        if touching.shape != (4,):
            raise ValueError(f"feet_touching: expected shape (4,), got {touching.shape}")
        touching.setflags(write=False)
        object.__setattr__(self, "feet_touching", touching)

    @property
    def feet_pressing(self) -> np.ndarray:
        """Per foot, whether the terrain pushes on it with at least ``CONTACT_MIN_NORMAL_FORCE``, (4,)."""
        return self.foot_normal_force >= CONTACT_MIN_NORMAL_FORCE


class _DataViews:
    """Views of the MuJoCo data's arrays the simulator reads and writes every tick.

    MuJoCo allocates an ``MjData``'s arrays once, so a view stays valid (and current) for the data's life;
    taking them once spares the bindings' attribute lookups every tick.
    """

    def __init__(self, data: mujoco.MjData) -> None:
        self.qpos, self.qvel, self.qacc, self.ctrl = data.qpos, data.qvel, data.qacc, data.ctrl
        self.warning_number = data.warning.number
        self.geom_xpos = data.geom_xpos
        # The columns of the flattened rotations: the geoms' x (elements 0, 3, 6), y and z axes.
        self.geom_axes = (data.geom_xmat[:, 0::3], data.geom_xmat[:, 1::3], data.geom_xmat[:, 2::3])


@dataclass
class _Push:
    force_world: np.ndarray
    start_time: float
    end_time: float


class Simulator:
    """Steps one world in lockstep with its caller (deterministic: the same calls give the same states).

    Attributes:
        world: The world.
        data: The MuJoCo data (for rendering; change it only through this class).
    """

    def __init__(self, world: World) -> None:
        """Creates the simulator at the model's reference configuration; call :meth:`reset` before stepping.

        Args:
            world: The world to simulate.
        """
        self.world = world
        self.data = world.make_data()
        self._pushes: list[_Push] = []
        self._placement_offset = 0.0
        self.sensor = Sensor(world.disturbances)
        self._contacts: ContactReport | None = None  # of the current data, until it changes
        self._summary: ContactSummary | None = None  # likewise
        self._feet: np.ndarray | None = None  # likewise
        self._wrench = np.zeros(6)
        self._torques_shape = (len(world.robot.joint_names),)
        if world.mjmodel.nu != len(world.robot.joint_names):
            raise ControllerInputError(f"the world has {world.mjmodel.nu} motors, expected one per joint")
        self._actuators = world.actuator_index
        spheres = world.robot.contact_spheres
        self._foot_radii = [float(sphere.radius) for sphere in spheres]
        centres = np.array([sphere.centre_foot for sphere in spheres], dtype=float)  # (4, 3), foot frames
        # The foot frame is the sphere centre less its offset along the sphere geom's axes (the foot frame's);
        # an axis along which every centre is at 0 is left out (z first: ANYmal's centres are on it alone).
        self._foot_offsets = tuple(
            (axis, centres[:, [axis]]) for axis in (2, 0, 1) if np.any(centres[:, axis] != 0.0)
        )
        geom_foot, geom_box, geom_terrain, geom_part = world.geom_tables
        box_top_z, box_steppable = world.box_tops
        self._tables = tuple(
            a.tolist() for a in (geom_foot, geom_box, geom_terrain, geom_part, box_top_z, box_steppable)
        )
        # Per geom, its terrain patch or -1; None without patches (the contact loop then never asks).
        self._geom_patch = world.geom_patches.tolist() if world.patches else None
        kinds = (
            mujoco.mjtWarning.mjWARN_BADQACC,
            mujoco.mjtWarning.mjWARN_BADQPOS,
            mujoco.mjtWarning.mjWARN_BADQVEL,
        )
        self._warning_kinds = np.array([int(k) for k in kinds])
        self._pushes_begin_s = math.inf  # the earliest start of a scheduled push [s]
        self._views = _DataViews(self.data)
        mujoco.mj_forward(world.mjmodel, self.data)

    @property
    def time(self) -> float:
        """Simulated time since the last reset [s]."""
        return float(self.data.time)

    @property
    def placement_offset_z(self) -> float:
        """How far the last :meth:`reset` moved the torso up (negative: down) to land a foot [m]."""
        return self._placement_offset

    def reset(
        self,
        base_position: np.ndarray,
        base_quaternion_xyzw: np.ndarray,
        joint_positions: np.ndarray,
        *,
        v: np.ndarray | None = None,
        place_on_terrain: bool = True,
        clearance: float = 0.0,
    ) -> RobotState:
        """Resets time to 0 and sets the state, e.g. a motion's first sample.

        With ``place_on_terrain`` the torso is shifted vertically so that the foot sphere nearest to the
        terrain below it (its lowest point: its centre less its radius, whatever the foot's orientation)
        rests exactly ``clearance`` above it (the terrain height under a sphere is the highest top face of
        the simulated boxes whose footprint contains the sphere centre, else the ground; with
        ``terrain_patch`` disturbances also a patch's top face over it), so the robot neither falls onto nor
        starts inside the terrain. :attr:`placement_offset_z` says by how much.

        Args:
            base_position: Torso position, world frame [m], shape (3,).
            base_quaternion_xyzw: Torso orientation, unit quaternion ``x, y, z, w``, shape (4,).
            joint_positions: Joint positions in ``joint_names`` order [rad], shape (12,).
            v: Pinocchio velocity (18,), base velocities in the base frame; ``None``: at rest.
            place_on_terrain: Whether to put the lowest foot on the terrain.
            clearance: The gap left under that foot [m], >= 0.

        Returns:
            The state after the reset.

        Raises:
            ControllerInputError: On a bad shape or a non-finite value.
        """
        world, model, data = self.world, self.world.mjmodel, self.data
        try:
            q = world.robot.configuration(
                _input(base_position, (3,), "base_position"),
                _input(base_quaternion_xyzw, (4,), "base_quaternion_xyzw"),
                _input(joint_positions, (len(world.robot.joint_names),), "joint_positions"),
            )
            qpos = world.mj_from_pin_q(q)
            qvel = world.mj_from_pin_v(q, np.zeros(18) if v is None else _input(v, (18,), "v"))
        except ValueError as error:
            raise ControllerInputError(f"reset: {error}") from error
        if not (math.isfinite(clearance) and clearance >= 0.0):
            raise ControllerInputError(f"reset: clearance must be >= 0 m, got {clearance}")
        mujoco.mj_resetData(model, data)
        self._pushes.clear()
        self._pushes_begin_s = math.inf
        for push in world.disturbances.pushes:
            self._schedule_push(np.array(push.force, dtype=float), push.at, push.duration)
        data.qpos[:] = qpos
        data.qvel[:] = qvel
        self._placement_offset = 0.0
        if place_on_terrain:
            mujoco.mj_kinematics(model, data)
            height_at = world.support_height_at if world.patches else world.terrain.height_at
            gaps = [
                data.geom_xpos[g][2] - radius - height_at(data.geom_xpos[g][:2])
                for g, radius in zip(world.foot_geom_ids, self._foot_radii, strict=True)
            ]
            self._placement_offset = clearance - float(min(gaps))
            data.qpos[2] += self._placement_offset
        mujoco.mj_forward(model, data)
        self._forget_derived()
        state = self.state()
        self.sensor.reset(state)
        return state

    def _forget_derived(self) -> None:
        """Drops what was derived from the data (contacts, feet): it changed."""
        self._contacts = None
        self._summary = None
        self._feet = None

    def state(self) -> RobotState:
        """The current state in Pinocchio's conventions, with the feet's contact estimate.

        Raises:
            SimulationError: On a contact between two robot geoms or two terrain geoms (a bug in the world).
        """
        views = self._views
        try:
            q, v = self.world.pin_state_from_mj(views.qpos, views.qvel)
        except ValueError as error:
            raise SimulationError(f"the simulated state is not valid: {error}") from error
        return RobotState.owning(float(self.data.time), q, v, self.contact_summary().feet_pressing)

    def step(self, torques: np.ndarray, n_substeps: int = 1) -> RobotState:
        """Applies joint torques for ``n_substeps`` physics steps (time advances ``n_substeps * timestep``).

        Args:
            torques: Joint torques in ``joint_names`` order [N m], shape (12,); clamped to the effort limits.
            n_substeps: The number of physics steps, >= 1.

        Returns:
            The state after the steps.

        Raises:
            ControllerInputError: On a bad shape, a non-finite torque or ``n_substeps < 1``.
            SimulationError: When the physics became unstable (MuJoCo reset the state) or non-finite.
        """
        if not isinstance(n_substeps, int | np.integer) or n_substeps < 1:
            raise ControllerInputError(f"step: n_substeps must be an integer >= 1, got {n_substeps!r}")
        torques = np.asarray(torques, dtype=float)
        # A sum is finite when every torque is (one that overflows takes the checked path, which passes).
        if torques.shape != self._torques_shape or not math.isfinite(float(torques.sum())):
            # The checked conversion names what is wrong.
            try:
                self.world.torques_to_ctrl(torques)
            except ValueError as error:
                raise ControllerInputError(f"step: {error}") from error
        model, data = self.world.mjmodel, self.data
        self._views.ctrl[self._actuators] = torques  # ctrl[k] is the torque of joint_names[k] (nu == 12)
        warnings = self._instability_warnings()
        n_substeps = int(n_substeps)
        if self._pushes_touch(n_substeps):
            for _ in range(n_substeps):
                if self._pushes:
                    self._apply_pushes()
                mujoco.mj_step(model, data)
        else:  # no push acts on (or ends in) these steps: the loop in C
            mujoco.mj_step(model, data, nstep=n_substeps)
        # Checked once per call: MuJoCo counts its warnings, and a NaN stays a NaN.
        if self._instability_warnings() != warnings or not math.isfinite(float(self._views.qacc.sum())):
            raise SimulationError(
                f"the physics became unstable by t = {data.time:.4f} s "
                "(MuJoCo reported bad accelerations, positions or velocities)"
            )
        # Positions, contacts and forces of the data at the new state (mj_step leaves those of the old one).
        mujoco.mj_forward(model, data)
        self._forget_derived()
        state = self.state()
        self.sensor.record(state)
        return state

    def _pushes_touch(self, n_substeps: int) -> bool:
        """Whether a scheduled push may act on, or end in, the next ``n_substeps`` physics steps.

        A push starts half a timestep before its time, so one that starts after the last of these steps
        begins neither acts on them nor changes ``xfrc_applied`` (zero once the last push has ended).
        """
        if not self._pushes:
            return False
        last_step_begins = float(self.data.time) + (n_substeps - 1) * self.world.timestep
        return self._pushes_begin_s <= last_step_begins

    def measured_state(self) -> RobotState:
        """The state a controller receives, with its ``time`` the time at which it was true.

        The true state delayed and made noisy by the world's resolved ``latency_s`` and ``sensor_noise``
        (:mod:`controller.sim.sensing`); the true state without them.
        """
        return self.sensor.measure()

    def apply_base_force(self, force_world: np.ndarray, duration: float) -> None:
        """Pushes the torso: a force at its origin (no torque), world frame, from now for ``duration``.

        The force acts on the next ``round(duration / timestep)`` physics steps; pushes add up.

        Args:
            force_world: The force, world frame [N], shape (3,).
            duration: How long [s], > 0.

        Raises:
            ControllerInputError: On a bad shape, a non-finite force or a duration that is not positive.
        """
        force = _input(force_world, (3,), "force_world")
        if not (math.isfinite(duration) and duration > 0.0):
            raise ControllerInputError(f"apply_base_force: duration must be > 0 s, got {duration}")
        self._schedule_push(force, float(self.data.time), duration)

    def _schedule_push(self, force_world: np.ndarray, start_s: float, duration: float) -> None:
        # The force acts on the physics steps that begin in [start, start + duration).
        steps = max(1, round(duration / self.world.timestep))
        start = start_s - 0.5 * self.world.timestep
        self._pushes.append(_Push(force_world, start, start + steps * self.world.timestep))
        self._pushes_begin_s = min(self._pushes_begin_s, start)

    def applied_torques(self) -> np.ndarray:
        """The joint torques of the last step after clamping, ``joint_names`` order [N m], shape (12,)."""
        return np.array(self.data.actuator_force[self.world.actuator_index])

    def foot_positions(self) -> np.ndarray:
        """The foot frames' positions (Pinocchio's), world frame [m], shape (4, 3), ``foot_names`` order.

        Each is its contact sphere's centre less the centre's offset in the foot frame
        (``robot.contact_spheres``), rotated as the sphere geom (aligned with the foot frame).
        """
        if self._feet is None:
            views, ids = self._views, self.world.foot_geom_ids
            feet = views.geom_xpos[ids]
            for axis, offset in self._foot_offsets:
                feet = feet - offset * views.geom_axes[axis][ids]
            self._feet = feet
        return self._feet.copy()

    def contact_summary(self) -> ContactSummary:
        """The contacts' verdicts at the current state (once per state), as :meth:`contacts` would give them.

        Returns:
            The summary.

        Raises:
            SimulationError: On a contact between two robot geoms or two terrain geoms (a bug in the world).
        """
        if self._summary is not None:
            return self._summary
        world, model, data = self.world, self.world.mjmodel, self.data
        normal = [0.0, 0.0, 0.0, 0.0]
        touching = [False, False, False, False]
        torso = leg = violation = False
        ncon = data.ncon
        if ncon:
            # Python lists of MuJoCo's few contacts: cheaper than numpy on arrays of 4 to 10 elements.
            tables = self._tables
            geom_foot, geom_box, geom_terrain, geom_part, box_top_z, box_steppable = tables
            contact = data.contact
            geoms = contact.geom.tolist()  # per contact [geom1, geom2]
            excluded, efc = contact.exclude.tolist(), contact.efc_address.tolist()
            frames = points = None
            wrench = self._wrench
            for i in range(ncon):
                if excluded[i] != 0 or efc[i] < 0:
                    continue
                g1, g2 = geoms[i]
                robot_is_second = geom_terrain[g1]
                if robot_is_second == geom_terrain[g2]:
                    self.contacts()  # raises, naming the geoms
                robot, terrain = (g2, g1) if robot_is_second else (g1, g2)
                part = geom_part[robot]
                if part == GEOM_PART_TORSO:
                    torso = True
                elif part == GEOM_PART_LEG:
                    leg = True
                else:
                    foot = geom_foot[robot]
                    touching[foot] = True
                    mujoco.mj_contactForce(model, data, i, wrench)
                    normal[foot] += float(wrench[0])  # the normal force, in the contact frame
                    box = geom_box[terrain]
                    patch = self._geom_patch[terrain] if self._geom_patch is not None else -1
                    if patch >= 0:
                        if frames is None:
                            frames, points = contact.frame.tolist(), contact.pos.tolist()
                        sign = 1.0 if robot_is_second else -1.0
                        allowed = _on_patch_top(
                            world.patches[patch], np.array(points[i]), sign * np.array(frames[i][:3])
                        )
                    elif box < 0:
                        allowed = world.terrain.ground_steppable
                    else:
                        if frames is None:
                            frames, points = contact.frame.tolist(), contact.pos.tolist()
                        # The contact normal (terrain to robot) is +-frame[0]; its z component:
                        normal_z = frames[i][2] if robot_is_second else -frames[i][2]
                        allowed = (
                            box_steppable[box]
                            and normal_z >= TOP_FACE_MIN_NORMAL_Z
                            and points[i][2] >= box_top_z[box] - TOP_FACE_TOLERANCE
                        )
                    violation = violation or not allowed
        self._summary = ContactSummary(
            time=float(data.time),
            foot_normal_force=normal,
            feet_touching=touching,
            torso_contact=torso,
            leg_contact=leg,
            foot_violation=violation,
        )
        return self._summary

    def contacts(self) -> ContactReport:
        """Classifies every active robot-terrain contact at the current state (once per state).

        Returns:
            The report.

        Raises:
            SimulationError: On a contact between two robot geoms or two terrain geoms (the contact groups
                exclude them; it would be a bug in the world).
        """
        if self._contacts is not None:
            return self._contacts
        world, model, data = self.world, self.world.mjmodel, self.data
        result = []
        wrench = np.zeros(6)
        for i in range(data.ncon):
            contact = data.contact[i]
            if contact.exclude != 0 or contact.efc_address < 0:
                continue
            g1, g2 = int(contact.geom1), int(contact.geom2)
            if world.is_terrain_geom(g1) == world.is_terrain_geom(g2):
                raise SimulationError(
                    f"unexpected contact between {world.geom_name(g1)!r} and {world.geom_name(g2)!r}"
                )
            robot_is_second = world.is_terrain_geom(g1)
            terrain_geom, robot_geom = (g1, g2) if robot_is_second else (g2, g1)
            mujoco.mj_contactForce(model, data, i, wrench)
            frame = contact.frame.reshape(3, 3)  # rows: normal (geom1 -> geom2), tangents
            sign = 1.0 if robot_is_second else -1.0
            result.append(
                self._classify(
                    robot_geom,
                    terrain_geom,
                    position=np.array(contact.pos),
                    normal=sign * frame[0],
                    force=sign * (frame.T @ wrench[:3]),
                    penetration=-float(contact.dist),
                )
            )
        self._contacts = ContactReport(time=float(data.time), contacts=tuple(result))
        return self._contacts

    def _classify(
        self,
        robot_geom: int,
        terrain_geom: int,
        *,
        position: np.ndarray,
        normal: np.ndarray,
        force: np.ndarray,
        penetration: float,
    ) -> Contact:
        world = self.world
        foot = world.foot_of_geom(robot_geom)
        body = int(world.mjmodel.geom_bodyid[robot_geom])
        part: RobotPart = "foot" if foot is not None else "torso" if body == world.base_body_id else "leg"
        box = world.box_of_geom(terrain_geom)
        patch = world.patch_of_geom(terrain_geom) if world.patches else None
        if patch is not None:
            surface: Surface = "patch"
            steppable, on_top = True, _on_patch_top(world.patches[patch], position, normal)
        elif box is None:
            surface = "ground"
            steppable, on_top = world.terrain.ground_steppable, True
        else:
            surface = "box"
            steppable = world.terrain.boxes[box].steppable
            # On the top face: pushed up by the box (not by a side) and near the top's height. MuJoCo's
            # contact point lies mid-way into a soft contact, so a hard landing puts it below the top.
            top = world.terrain.boxes[box].top_z
            on_top = bool(normal[2] >= TOP_FACE_MIN_NORMAL_Z and position[2] >= top - TOP_FACE_TOLERANCE)
        return Contact(
            part=part,
            foot=foot,
            robot_geom=world.geom_name(robot_geom),
            robot_body=world.body_name(body),
            surface=surface,
            box=box,
            steppable=steppable,
            on_top_face=on_top,
            position=position,
            normal=normal,
            force=force,
            penetration=penetration,
            patch=patch,
        )

    def _apply_pushes(self) -> None:
        data, base = self.data, self.world.base_body_id
        now = float(data.time)
        self._pushes = [p for p in self._pushes if now < p.end_time]
        self._pushes_begin_s = min((p.start_time for p in self._pushes), default=math.inf)
        force = sum((p.force_world for p in self._pushes if p.start_time <= now), start=np.zeros(3))
        # (When the last push ends the force written here is zero, and no push is left to apply.)
        # xfrc_applied acts at the body's centre of mass: add the torque that moves it to the base origin.
        lever = data.xpos[base] - data.xipos[base]
        data.xfrc_applied[base, 0:3] = force
        data.xfrc_applied[base, 3:6] = np.cross(lever, force)

    def _instability_warnings(self) -> tuple[int, ...]:
        return tuple(self._views.warning_number[self._warning_kinds].tolist())


def _on_patch_top(patch: TerrainPatch, point: np.ndarray, normal: np.ndarray) -> bool:
    """Whether a contact is on a terrain patch's top face, the box test in the patch's own frame.

    The normal (patch to robot, world frame) within 45 degrees of the patch's up axis (its cosine at least
    :data:`TOP_FACE_MIN_NORMAL_Z`) and the point at most :data:`TOP_FACE_TOLERANCE` below the top face.
    """
    up = patch.rotation[:, 2]
    local_z = float(patch.to_local(point)[2])
    return bool(
        float(np.dot(normal, up)) >= TOP_FACE_MIN_NORMAL_Z
        and local_z >= 0.5 * patch.size[2] - TOP_FACE_TOLERANCE
    )


def _input(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise ControllerInputError(f"{name}: expected {shape} finite numbers, got {value!r}")
    return array
