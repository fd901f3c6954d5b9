"""The MuJoCo world of every packaged robot: it compiles, and it is the robot Pinocchio models."""

from __future__ import annotations

import copy
import os

os.environ.setdefault("MUJOCO_GL", "osmesa")  # before mujoco is first imported (by any module)

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from controller.errors import WorldError
from controller.sim.simulator import Simulator
from controller.sim.world import (
    CONTYPE_FOOT,
    CONTYPE_LEG,
    CONTYPE_TORSO,
    FREE_JOINT_NAME,
    build_world,
    foot_geom_name,
)
from robots.legs import joint_axis
from robots.model import load_robot
from robots.registry import robot_ids
from tests.conftest import make_scenario

ROBOT_IDS = robot_ids()
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def flat_ground():
    return make_scenario(ground="ground_height = 0.0\nground_steppable = true")


@pytest.fixture(scope="module", params=ROBOT_IDS)
def robot_world(request, flat_ground):
    robot = load_robot(request.param)
    return robot, build_world(robot, flat_ground)


def random_configuration(robot, rng: np.random.Generator) -> np.ndarray:
    quaternion = rng.normal(size=4)
    lower = np.maximum(robot.joint_lower, -math.pi)
    upper = np.minimum(robot.joint_upper, math.pi)
    return np.concatenate(
        [rng.uniform(-1.0, 1.0, 3), quaternion / np.linalg.norm(quaternion), rng.uniform(lower, upper)]
    )


def robot_geoms(world) -> list[int]:
    return [g for g in range(world.mjmodel.ngeom) if world.mjmodel.geom_bodyid[g] != 0]


# --- the model ----------------------------------------------------------------------------------------------


def test_the_world_compiles_with_one_body_per_pinocchio_joint(robot_world) -> None:
    robot, world = robot_world
    model = world.mjmodel
    assert (model.nq, model.nv, model.nu) == (robot.model.nq, robot.model.nv, len(robot.joint_names))
    assert model.nbody == robot.model.njoints  # world, the base and one body per leg joint
    base = robot.model.frames[robot.model.getFrameId(world.body_name(world.base_body_id))]
    assert base.parentJoint == 1  # the MuJoCo base is Pinocchio's (the root link)
    assert model.jnt_bodyid[0] == world.base_body_id and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, 0) == FREE_JOINT_NAME


def test_total_mass_equals_pinocchio(robot_world) -> None:
    robot, world = robot_world
    assert float(world.mjmodel.body_mass.sum()) == pytest.approx(robot.mass, rel=1e-12)


def test_joint_order_and_axes_match_pinocchio(robot_world) -> None:
    """Every joint is where Pinocchio has it and turns about the same axis, at random configurations."""
    robot, world = robot_world
    model, data = world.mjmodel, world.make_data()
    pin_data = robot.model.createData()
    rng = np.random.default_rng(11)
    for _ in range(3):
        q = random_configuration(robot, rng)
        data.qpos[:] = world.mj_from_pin_q(q)
        mujoco.mj_kinematics(model, data)
        pin.forwardKinematics(robot.model, pin_data, q)
        for k, name in enumerate(robot.joint_names):
            joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            assert model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_HINGE, name
            assert model.jnt_qposadr[joint] == world.qpos_index[k], name
            assert model.jnt_dofadr[joint] == world.dof_index[k], name
            assert model.actuator_trnid[world.actuator_index[k], 0] == joint, name
            pin_joint = robot.model.getJointId(name)
            placement = pin_data.oMi[pin_joint]
            axis = placement.rotation @ joint_axis(robot.model.joints[pin_joint])
            assert data.xanchor[joint] == pytest.approx(placement.translation, abs=1e-12), name
            assert data.xaxis[joint] == pytest.approx(axis, abs=1e-12), name


def test_foot_positions_are_pinocchios_foot_frames(robot_world) -> None:
    """At random configurations (and velocities), the simulator's feet are Pinocchio's foot frames."""
    robot, world = robot_world
    simulator = Simulator(world)
    rng = np.random.default_rng(12)
    for _ in range(5):
        q = random_configuration(robot, rng)
        v = rng.normal(size=robot.model.nv)
        simulator.reset(q[:3], q[3:7], q[7:], v=v, place_on_terrain=False)
        assert simulator.foot_positions() == pytest.approx(robot.foot_positions(q), abs=1e-12)


def test_exactly_one_contact_sphere_per_foot(robot_world) -> None:
    """Four foot spheres, each the robot's contact sphere: radius, centre in the foot frame, contact bits."""
    robot, world = robot_world
    model, data = world.mjmodel, world.make_data()
    spheres = [g for g in robot_geoms(world) if model.geom_contype[g] == CONTYPE_FOOT]
    assert sorted(spheres) == sorted(world.foot_geom_ids.tolist())
    assert len(spheres) == len(robot.foot_names) == 4
    q = random_configuration(robot, np.random.default_rng(13))
    data.qpos[:] = world.mj_from_pin_q(q)
    mujoco.mj_kinematics(model, data)
    pin_data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, pin_data, q)
    for leg, (foot, geom) in enumerate(zip(robot.foot_names, world.foot_geom_ids, strict=True)):
        sphere = robot.contact_spheres[leg]
        assert world.geom_name(geom) == foot_geom_name(foot)
        assert model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert model.geom_size[geom, 0] == sphere.radius
        assert model.geom_conaffinity[geom] == 0
        centre = pin_data.oMf[robot.foot_frame_ids[leg]].act(sphere.centre_foot)
        assert data.geom_xpos[geom] == pytest.approx(centre, abs=1e-12)
        frame = pin_data.oMf[robot.foot_frame_ids[leg]].rotation  # the sphere geom is aligned with it
        assert data.geom_xmat[geom].reshape(3, 3) == pytest.approx(frame, abs=1e-12)


def test_the_other_geoms_are_pinocchios_collision_shapes(robot_world) -> None:
    """Every other robot geom is one of the URDF's torso or leg collisions, named as Pinocchio names it."""
    robot, world = robot_world
    model = world.mjmodel
    others = [g for g in robot_geoms(world) if g not in world.foot_geom_ids]
    torso = {shape.name for shape in robot.torso_shapes}
    legs = {shape.name for shape in robot.leg_shapes if not shape.is_foot}
    assert sorted(world.geom_name(g) for g in world.torso_geom_ids) == sorted(torso)
    assert sorted(world.geom_name(g) for g in world.leg_geom_ids) == sorted(legs)
    assert sorted(others) == sorted([*world.torso_geom_ids, *world.leg_geom_ids])
    assert all(model.geom_bodyid[g] == world.base_body_id for g in world.torso_geom_ids)
    assert all(model.geom_bodyid[g] != world.base_body_id for g in world.leg_geom_ids)
    assert all(model.geom_conaffinity[g] == 0 for g in others)


def test_every_go2_geom_but_the_feet_is_a_mesh_of_the_torso_or_a_leg(flat_ground) -> None:
    robot = load_robot("go2")
    world = build_world(robot, flat_ground)
    model = world.mjmodel
    others = [g for g in robot_geoms(world) if g not in world.foot_geom_ids]
    assert len(others) == 15  # the trunk, two hind hips, four thighs, eight calf halves
    for g in others:
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH, world.geom_name(g)
        on_torso = model.geom_bodyid[g] == world.base_body_id
        assert model.geom_contype[g] == (CONTYPE_TORSO if on_torso else CONTYPE_LEG), world.geom_name(g)
        assert model.geom_conaffinity[g] == 0
    assert world.torso_geom_ids == (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "base_0"),)
    used = {int(model.geom_dataid[g]) for g in others}
    assert used == set(range(model.nmesh))  # the foot mesh is not loaded


# --- standing -----------------------------------------------------------------------------------------------


def test_standing_on_flat_ground_the_lowest_sphere_touches_it(robot_world) -> None:
    robot, world = robot_world
    simulator = Simulator(world)
    state = simulator.reset(np.array([0.2, -0.1, 1.0]), IDENTITY, robot.standing_joint_positions)
    model, data = world.mjmodel, simulator.data
    assert state.base_position[2] == pytest.approx(robot.standing_base_height, abs=1e-12)
    assert simulator.foot_positions() == pytest.approx(robot.foot_positions(state.q), abs=1e-12)
    fromto = np.zeros(6)
    gaps = [
        mujoco.mj_geomDistance(model, data, g, world.ground_geom_id, 0.5, fromto) for g in robot_geoms(world)
    ]
    feet = [gaps[robot_geoms(world).index(g)] for g in world.foot_geom_ids]
    assert min(feet) == pytest.approx(0.0, abs=1e-12)
    others = [gap for g, gap in zip(robot_geoms(world), gaps, strict=True) if g not in world.foot_geom_ids]
    assert min(others) > 0.004  # only the feet touch the ground


def test_standing_posture_holds_on_four_feet(robot_world) -> None:
    """A joint PD towards the standing posture (gains in proportion to the mass) stands for half a second."""
    robot, world = robot_world
    simulator = Simulator(world)
    state = simulator.reset(np.zeros(3), IDENTITY, robot.standing_joint_positions)
    kp, kd = 6.0 * robot.mass, 0.15 * robot.mass  # [N m/rad], [N m s/rad]
    for _ in range(500):
        torques = kp * (robot.standing_joint_positions - state.joint_positions) - kd * state.joint_velocities
        state = simulator.step(torques)
    report = simulator.contacts()
    assert report.feet_in_contact == (True, True, True, True)
    assert not report.torso_contacts and not report.leg_contacts and not report.foot_violations
    assert state.base_position[2] > 0.9 * robot.standing_base_height
    assert report.foot_forces.sum(axis=0)[2] == pytest.approx(robot.weight, rel=0.05)


# --- URDFs the builder resolves or refuses ------------------------------------------------------------------


def _go2_with_urdf(tmp_path, edit) -> object:
    """Go2's model with its URDF copied to ``tmp_path/urdf`` and edited (the Pinocchio model unchanged)."""
    robot = load_robot("go2")
    (tmp_path / "urdf").mkdir()
    urdf = tmp_path / "urdf" / "go2.urdf"
    urdf.write_text(edit(robot.urdf_path.read_text()))
    moved = copy.copy(robot)
    moved.urdf_path = urdf
    return moved


def test_relative_mesh_paths_resolve_next_to_the_urdf(tmp_path, flat_ground) -> None:
    robot = load_robot("go2")
    (tmp_path / "meshes").symlink_to(robot.urdf_path.parent.parent / "collisions")
    prefix = "package://example-robot-data/robots/go2_description/collisions/"
    moved = _go2_with_urdf(tmp_path, lambda text: text.replace(prefix, "../meshes/"))
    world = build_world(moved, flat_ground)
    assert world.mjmodel.nmesh == build_world(robot, flat_ground).mjmodel.nmesh


def test_a_missing_mesh_is_named_with_its_link(tmp_path, flat_ground) -> None:
    moved = _go2_with_urdf(tmp_path, lambda text: text.replace("hip_convex.stl", "no_such_hip.stl"))
    with pytest.raises(WorldError, match=r"no_such_hip\.stl.*RL_hip"):
        build_world(moved, flat_ground)


def test_a_mesh_mujoco_cannot_read_is_named_with_its_link(tmp_path, flat_ground) -> None:
    (tmp_path / "thigh.dae").write_text("<COLLADA/>")
    moved = _go2_with_urdf(
        tmp_path,
        lambda text: text.replace(
            "package://example-robot-data/robots/go2_description/collisions/thigh_convex.stl",
            str(tmp_path / "thigh.dae"),
        ),
    )
    with pytest.raises(WorldError, match=r"thigh\.dae \(the collision mesh of link FL_thigh, RL_thigh\)"):
        build_world(moved, flat_ground)


def test_a_root_link_that_is_not_pinocchios_base_is_refused(tmp_path, flat_ground) -> None:
    moved = _go2_with_urdf(tmp_path, lambda text: text.replace('"base"', '"trunk"'))
    with pytest.raises(WorldError, match="root link 'trunk' is not the base"):
        build_world(moved, flat_ground)
