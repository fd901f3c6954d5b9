"""Tests of controller.sim.world: the MuJoCo model agrees with Pinocchio's, the terrain and the options."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")  # before mujoco is first imported (by any module)

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from controller.errors import ControllerInputError
from controller.sim.world import (
    CAMERA_NAME,
    CONTYPE_FOOT,
    CONTYPE_LEG,
    CONTYPE_TORSO,
    DEFAULT_FRICTION,
    TERRAIN_CONAFFINITY,
    build_world,
    mj_quat_from_xyzw,
    rotation_from_xyzw,
    xyzw_from_mj_quat,
)
from scenarios.disturbances import BoxOffset, Friction, Payload
from tests.conftest import make_scenario

YAWED_BOXES = """
[[terrain.boxes]]
center = [0.0, 0.0, -0.15]
size = [1.4, 1.2, 0.3]

[[terrain.boxes]]
center = [1.2, 0.3, -0.1]
size = [0.4, 0.2, 0.3]
yaw = 0.6
steppable = false
"""


@pytest.fixture(scope="module")
def world(robot, reference_scenario):
    return build_world(robot, reference_scenario)


@pytest.fixture(scope="module")
def yawed_scenario():
    return make_scenario(boxes=YAWED_BOXES)


def rotation_wxyz(quaternion_wxyz) -> np.ndarray:
    matrix = np.zeros(9)
    mujoco.mju_quat2Mat(matrix, np.asarray(quaternion_wxyz, dtype=float))
    return matrix.reshape(3, 3)


def mj_joint_id(model, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)


def random_configuration(robot, rng: np.random.Generator) -> np.ndarray:
    quaternion = rng.normal(size=4)
    lower = np.maximum(robot.joint_lower, -math.pi)
    upper = np.minimum(robot.joint_upper, math.pi)
    return np.concatenate(
        [rng.uniform(-1.0, 1.0, 3), quaternion / np.linalg.norm(quaternion), rng.uniform(lower, upper)]
    )


def body_of_pinocchio_joint(world, joint_id: int) -> int:
    if joint_id == 1:
        return world.base_body_id
    model = world.mjmodel
    return int(model.jnt_bodyid[mj_joint_id(model, world.robot.model.names[joint_id])])


# --- masses, inertias, kinematic tree -----------------------------------------------------------------------


def test_total_mass_equals_pinocchio(world, robot) -> None:
    pinocchio_mass = sum(inertia.mass for inertia in robot.model.inertias)
    assert float(world.mjmodel.body_mass.sum()) == pytest.approx(pinocchio_mass, abs=1e-9)
    assert pinocchio_mass == pytest.approx(robot.mass, abs=1e-12)


def test_one_body_per_pinocchio_joint(world, robot) -> None:
    assert world.mjmodel.nbody == robot.model.njoints  # world + base + 12 leg bodies
    bodies = {body_of_pinocchio_joint(world, j) for j in range(1, robot.model.njoints)}
    assert bodies == set(range(1, world.mjmodel.nbody))


def test_every_body_mass_com_and_inertia_equal_pinocchio(world, robot) -> None:
    model = world.mjmodel
    for joint_id in range(1, robot.model.njoints):
        body = body_of_pinocchio_joint(world, joint_id)
        expected = robot.model.inertias[joint_id]
        frame = rotation_wxyz(model.body_iquat[body])
        inertia = frame @ np.diag(model.body_inertia[body]) @ frame.T
        name = robot.model.names[joint_id]
        assert model.body_mass[body] == pytest.approx(expected.mass, abs=1e-12), name
        assert model.body_ipos[body] == pytest.approx(expected.lever, abs=1e-12), name
        assert inertia == pytest.approx(expected.inertia, abs=1e-12), name


def test_body_placements_equal_pinocchio_joint_placements(world, robot) -> None:
    model = world.mjmodel
    for joint_id in range(2, robot.model.njoints):
        body = body_of_pinocchio_joint(world, joint_id)
        placement = robot.model.jointPlacements[joint_id]
        assert model.body_pos[body] == pytest.approx(placement.translation, abs=1e-12)
        assert rotation_wxyz(model.body_quat[body]) == pytest.approx(placement.rotation, abs=1e-12)
        parent = robot.model.parents[joint_id]
        assert model.body_parentid[body] == body_of_pinocchio_joint(world, parent)


def test_joint_space_inertia_matrices_agree_at_random_configurations(world, robot) -> None:
    model, data = world.mjmodel, world.make_data()
    pin_data = robot.model.createData()
    rng = np.random.default_rng(4)
    mj_dofs = [model.jnt_dofadr[mj_joint_id(model, name)] for name in robot.joint_names]
    worst = 0.0
    for _ in range(20):
        q = random_configuration(robot, rng)
        m_pin = pin.crba(robot.model, pin_data, q)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        data.qpos[:] = world.mj_from_pin_q(q)
        mujoco.mj_forward(model, data)
        m_mj = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, m_mj)
        # v_mj = T v_pin: the free joint's linear velocity is in the world frame (R v_lin), its angular
        # velocity in the base frame like Pinocchio's; the joints are permuted by name.
        transform = np.zeros((model.nv, robot.model.nv))
        transform[0:3, 0:3] = pin.Quaternion(q[3:7]).toRotationMatrix()
        transform[3:6, 3:6] = np.eye(3)
        for k, dof in enumerate(mj_dofs):
            transform[dof, 6 + k] = 1.0
        assert world.velocity_transform(q) == pytest.approx(transform, abs=1e-15)
        error = np.abs(transform.T @ m_mj @ transform - m_pin).max() / np.abs(m_pin).max()
        worst = max(worst, error)
    assert worst < 1e-8


def test_no_armature_damping_or_friction_loss(world) -> None:
    model = world.mjmodel
    assert np.all(model.dof_armature == 0.0)
    assert np.all(model.dof_damping == 0.0)
    assert np.all(model.dof_frictionloss == 0.0)
    assert model.opt.gravity == pytest.approx([0.0, 0.0, -9.81])


# --- joint order, conversions -------------------------------------------------------------------------------


def test_joint_order_maps_names(world, robot) -> None:
    model = world.mjmodel
    for k, name in enumerate(robot.joint_names):
        joint = mj_joint_id(model, name)
        assert world.qpos_index[k] == model.jnt_qposadr[joint]
        assert world.dof_index[k] == model.jnt_dofadr[joint]
    assert sorted(world.qpos_index) == list(range(7, 19))
    assert sorted(world.dof_index) == list(range(6, 18))
    assert robot.joint_names[:6] == ("LF_HAA", "LF_HFE", "LF_KFE", "LH_HAA", "LH_HFE", "LH_KFE")


def test_quaternion_conversion_round_trip() -> None:
    rng = np.random.default_rng(0)
    for _ in range(10):
        xyzw = rng.normal(size=4)
        xyzw /= np.linalg.norm(xyzw)
        wxyz = mj_quat_from_xyzw(xyzw)
        assert wxyz == pytest.approx([xyzw[3], xyzw[0], xyzw[1], xyzw[2]])
        assert xyzw_from_mj_quat(wxyz) == pytest.approx(xyzw)
        assert rotation_from_xyzw(xyzw) == pytest.approx(pin.Quaternion(xyzw).toRotationMatrix(), abs=1e-12)
        assert rotation_wxyz(wxyz) == pytest.approx(rotation_from_xyzw(xyzw), abs=1e-12)


def test_state_conversions_round_trip(world, robot) -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = random_configuration(robot, rng)
        v = rng.normal(size=18)
        qpos = world.mj_from_pin_q(q)
        assert qpos[3:7] == pytest.approx(mj_quat_from_xyzw(q[3:7]))
        assert world.pin_from_mj_q(qpos) == pytest.approx(q, abs=1e-14)
        qvel = world.mj_from_pin_v(q, v)
        assert qvel == pytest.approx(world.velocity_transform(q) @ v, abs=1e-14)
        assert world.pin_from_mj_v(qpos, qvel) == pytest.approx(v, abs=1e-14)


def test_foot_kinematics_and_velocities_agree(world, robot) -> None:
    """Foot positions and velocities from MuJoCo and Pinocchio: joint order, quaternions, velocity frames."""
    model, data = world.mjmodel, world.make_data()
    pin_data = robot.model.createData()
    rng = np.random.default_rng(2)
    jacobian = np.zeros((3, model.nv))
    for _ in range(5):
        q, v = random_configuration(robot, rng), rng.normal(size=18)
        data.qpos[:], data.qvel[:] = world.mj_from_pin_q(q), world.mj_from_pin_v(q, v)
        mujoco.mj_forward(model, data)
        pin.forwardKinematics(robot.model, pin_data, q, v)
        pin.updateFramePlacements(robot.model, pin_data)
        for foot, frame_id in enumerate(robot.foot_frame_ids):
            geom = world.foot_geom_ids[foot]
            placement = pin_data.oMf[frame_id]
            centre = placement.translation + robot.foot_sphere_height * placement.rotation[:, 2]
            assert data.geom_xpos[geom] == pytest.approx(centre, abs=1e-12)
            mujoco.mj_jac(model, data, jacobian, None, data.geom_xpos[geom], model.geom_bodyid[geom])
            velocity = pin.getFrameVelocity(robot.model, pin_data, frame_id, pin.LOCAL_WORLD_ALIGNED)
            lever = centre - placement.translation
            expected = velocity.linear + np.cross(velocity.angular, lever)
            assert jacobian @ data.qvel == pytest.approx(expected, abs=1e-10)


# --- actuators, contact groups, camera ----------------------------------------------------------------------


def test_actuators_are_torque_motors_limited_to_the_effort_limits(world, robot) -> None:
    model = world.mjmodel
    assert model.nu == 12
    for k, name in enumerate(robot.joint_names):
        actuator = world.actuator_index[k]
        assert model.actuator_trntype[actuator] == mujoco.mjtTrn.mjTRN_JOINT
        assert model.actuator_trnid[actuator, 0] == mj_joint_id(model, name)
        assert model.actuator_gear[actuator, 0] == 1.0
        assert model.actuator_gaintype[actuator] == mujoco.mjtGain.mjGAIN_FIXED
        assert model.actuator_gainprm[actuator, 0] == 1.0
        assert model.actuator_biastype[actuator] == mujoco.mjtBias.mjBIAS_NONE
        limit = robot.effort_limit[k]
        assert model.actuator_ctrllimited[actuator] and model.actuator_forcelimited[actuator]
        assert model.actuator_ctrlrange[actuator] == pytest.approx([-limit, limit])
        assert model.actuator_forcerange[actuator] == pytest.approx([-limit, limit])
    assert world.torques_to_ctrl(np.arange(12.0)) == pytest.approx(
        np.arange(12.0)[np.argsort(world.actuator_index)]
    )


def test_contact_groups(world, robot) -> None:
    model = world.mjmodel
    robot_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    terrain_geoms = [world.ground_geom_id, *world.box_geom_ids]
    assert sorted(robot_geoms) == sorted([*world.foot_geom_ids, *world.torso_geom_ids, *world.leg_geom_ids])
    assert all(model.geom_conaffinity[g] == 0 for g in robot_geoms)  # no self collision
    assert all(model.geom_contype[g] == CONTYPE_FOOT for g in world.foot_geom_ids)
    assert all(model.geom_contype[g] == CONTYPE_TORSO for g in world.torso_geom_ids)
    assert all(model.geom_contype[g] == CONTYPE_LEG for g in world.leg_geom_ids)
    assert all(
        model.geom_contype[g] == 0 and model.geom_conaffinity[g] == TERRAIN_CONAFFINITY for g in terrain_geoms
    )
    assert all(model.geom_bodyid[g] == world.base_body_id for g in world.torso_geom_ids)
    assert len(world.torso_geom_ids) == len(robot.torso_shapes)
    for foot, geom in zip(robot.foot_names, world.foot_geom_ids, strict=True):
        assert world.geom_name(geom) == f"{foot}_sphere"
        assert model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert model.geom_size[geom, 0] == pytest.approx(robot.foot_radius)
    assert world.geom_name(world.ground_geom_id) == "ground"


def test_tracking_camera(world) -> None:
    camera = mujoco.mj_name2id(world.mjmodel, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
    assert camera >= 0
    assert world.mjmodel.cam_mode[camera] == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    assert world.mjmodel.cam_bodyid[camera] == world.base_body_id


# --- terrain and options ------------------------------------------------------------------------------------


def test_boxes_and_ground_placed_with_yaw(robot, yawed_scenario) -> None:
    world = build_world(robot, yawed_scenario)
    model = world.mjmodel
    ground = world.ground_geom_id
    assert model.geom_type[ground] == mujoco.mjtGeom.mjGEOM_PLANE
    assert model.geom_pos[ground] == pytest.approx([0.0, 0.0, -0.6])
    for i, box in enumerate(yawed_scenario.terrain.boxes):
        geom = world.box_geom_ids[i]
        assert world.geom_name(geom) == f"box_{i}"
        assert world.box_of_geom(geom) == i
        assert model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_BOX
        assert model.geom_pos[geom] == pytest.approx(box.center)
        assert model.geom_size[geom] == pytest.approx(0.5 * np.array(box.size))
        assert rotation_wxyz(model.geom_quat[geom]) == pytest.approx(box.rotation, abs=1e-12)
    data = world.make_data()
    mujoco.mj_forward(model, data)
    corner = yawed_scenario.terrain.boxes[1].corners_xy()[2]
    geom = world.box_geom_ids[1]
    local = data.geom_xmat[geom].reshape(3, 3).T @ (np.append(corner, 0.0) - data.geom_xpos[geom])
    assert np.abs(local[:2]) == pytest.approx([0.2, 0.1])


def test_box_offsets_move_the_simulated_box(robot, yawed_scenario) -> None:
    world = build_world(robot, yawed_scenario, box_offsets={1: (0.05, -0.02, 0.01)})
    geom = world.box_geom_ids[1]
    expected = np.array(yawed_scenario.terrain.boxes[1].center) + np.array([0.05, -0.02, 0.01])
    assert world.mjmodel.geom_pos[geom] == pytest.approx(expected)
    assert world.terrain.boxes[1].center == pytest.approx(expected)
    assert world.mjmodel.geom_pos[world.box_geom_ids[0]] == pytest.approx(
        yawed_scenario.terrain.boxes[0].center
    )
    assert world.box_offsets == ((1, (0.05, -0.02, 0.01)),)
    with pytest.raises(ControllerInputError, match="box 5"):
        build_world(robot, yawed_scenario, box_offsets={5: (0.0, 0.0, 0.0)})
    with pytest.raises(ControllerInputError):
        build_world(robot, yawed_scenario, box_offsets={0: (0.0, 0.0)})


def test_box_offset_disturbances_apply_unless_disabled(robot, yawed_scenario) -> None:
    scenario = make_scenario(
        boxes=YAWED_BOXES,
        extra='[[disturbances]]\nkind = "box_offset"\nbox = 1\noffset = [0.1, 0.0, 0.0]\n',
    )
    assert isinstance(scenario.disturbances[0], BoxOffset)
    world = build_world(robot, scenario)
    expected = np.array(scenario.terrain.boxes[1].center) + np.array([0.1, 0.0, 0.0])
    assert world.mjmodel.geom_pos[world.box_geom_ids[1]] == pytest.approx(expected)
    plain = build_world(robot, scenario, use_disturbances=False)
    assert plain.mjmodel.geom_pos[plain.box_geom_ids[1]] == pytest.approx(scenario.terrain.boxes[1].center)


def test_friction_default_disturbance_and_argument(robot, yawed_scenario) -> None:
    def terrain_friction(world) -> set[float]:
        geoms = [world.ground_geom_id, *world.box_geom_ids]
        return {float(world.mjmodel.geom_friction[g, 0]) for g in geoms}

    world = build_world(robot, yawed_scenario)
    assert world.friction == DEFAULT_FRICTION
    assert terrain_friction(world) == {DEFAULT_FRICTION}
    slippery = make_scenario(boxes=YAWED_BOXES, extra='[[disturbances]]\nkind = "friction"\nvalue = 0.3\n')
    assert isinstance(slippery.disturbances[0], Friction)
    world = build_world(robot, slippery)
    assert world.friction == 0.3
    assert terrain_friction(world) == {0.3}
    # The terrain's priority makes its coefficient the contact's, whatever the robot geom's.
    assert all(
        world.mjmodel.geom_priority[g] > world.mjmodel.geom_priority[world.foot_geom_ids[0]]
        for g in world.box_geom_ids
    )
    assert build_world(robot, slippery, friction=1.1).friction == 1.1
    with pytest.raises(ControllerInputError, match="friction"):
        build_world(robot, yawed_scenario, friction=0.0)


def test_payload_adds_mass(robot, yawed_scenario) -> None:
    world = build_world(robot, yawed_scenario, payload=(5.0, (0.1, 0.0, 0.05)))
    assert float(world.mjmodel.body_mass.sum()) == pytest.approx(robot.mass + 5.0)
    assert world.payload == Payload(mass=5.0, offset=(0.1, 0.0, 0.05))
    base = world.base_body_id
    expected_com = robot.model.inertias[1].mass * robot.model.inertias[1].lever + 5.0 * np.array(
        [0.1, 0.0, 0.05]
    )
    expected_com /= robot.model.inertias[1].mass + 5.0
    assert world.mjmodel.body_ipos[base] == pytest.approx(expected_com, abs=1e-12)
    loaded = make_scenario(boxes=YAWED_BOXES, extra='[[disturbances]]\nkind = "payload"\nmass = 3.0\n')
    assert build_world(robot, loaded).payload == Payload(mass=3.0)
    with pytest.raises(ControllerInputError, match="payload"):
        build_world(robot, yawed_scenario, payload=(-1.0, (0.0, 0.0, 0.0)))


def test_timestep(robot, yawed_scenario, world) -> None:
    assert world.timestep == 0.001
    assert world.mjmodel.opt.timestep == 0.001
    assert build_world(robot, yawed_scenario, timestep=0.0005).mjmodel.opt.timestep == 0.0005
    for bad in (0.002, 0.0, -0.001, math.nan):
        with pytest.raises(ControllerInputError, match="timestep"):
            build_world(robot, yawed_scenario, timestep=bad)
