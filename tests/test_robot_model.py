"""``robots.model``, ``robots.legs``, ``robots.shapes``: each packaged robot loads from its description."""

from __future__ import annotations

import dataclasses

import coal
import numpy as np
import pinocchio as pin
import pytest

from robots.description import LEG_NAMES, read_description
from robots.errors import RobotModelError
from robots.joint_ranges import planning_joint_limits
from robots.model import RobotModel, load_robot
from robots.registry import robot_description, robot_ids

# ANYmal C's link groups, as its clearance work measured them by hand (the collision names without the leg).
ANYMAL_C_GROUPS = {
    "HFE_0": "hip",
    "thigh_fixed_0": "thigh",
    "thigh_fixed_1": "thigh",
    "KFE_0": "knee",
    "shank_fixed_0": "knee",
    "shank_fixed_1": "shank",
    "FOOT_0": "shank",
    "FOOT_1": "foot",
}
# ANYmal C's SRDF standing posture, as the planner was built with it.
ANYMAL_C_STANDING = {
    "HAA": (-0.1, 0.1, -0.1, 0.1),
    "HFE": (0.7, 0.7, -0.7, -0.7),
    "KFE": (-1.0, -1.0, 1.0, 1.0),
}


def test_the_packaged_robots_are_the_descriptions():
    assert {"anymal_c", "anymal_b", "go2"} <= set(robot_ids())
    for robot_id in robot_ids():
        assert robot_description(robot_id).robot_id == robot_id


def test_an_unknown_robot_is_refused_naming_the_known_ones():
    with pytest.raises(RobotModelError, match="unknown robot 'spot'") as caught:
        load_robot("spot")
    assert all(robot_id in str(caught.value) for robot_id in robot_ids())
    assert caught.value.exit_code == 2


@pytest.mark.parametrize("robot_id", ["anymal_c", "anymal_b", "go2"])
def test_each_robot_has_four_three_joint_legs_in_canonical_order(robot_id):
    robot = load_robot(robot_id)
    assert robot.foot_links == robot.description.feet and robot.leg_names == LEG_NAMES
    assert len(robot.joint_names) == 12 and robot.model.nq == 19 and robot.model.nv == 18
    for leg, indices, hip in zip(LEG_NAMES, robot.leg_joint_indices, robot.hip_positions_base, strict=True):
        assert len(indices) == 3
        assert (hip[0] > 0) == (leg[1] == "F") and (hip[1] > 0) == (leg[0] == "L")
    assert sorted(i for leg in robot.leg_joint_indices for i in leg) == list(range(12))
    assert robot.mass > 10.0 and robot.leg_length > 0.3


def test_anymal_c_is_what_the_hand_written_model_was():
    robot = load_robot("anymal_c")
    assert robot.joint_names[:3] == ("LF_HAA", "LF_HFE", "LF_KFE")
    for kind, values in ANYMAL_C_STANDING.items():
        got = [robot.standing_joint_positions[robot.joint_names.index(f"{leg}_{kind}")] for leg in LEG_NAMES]
        assert got == list(values)
    assert (robot.foot_radius, robot.foot_sphere_height) == (0.03, 0.0225)
    assert robot.foot_frame_height == pytest.approx(0.0075, abs=1e-15)
    groups = {shape.name.removeprefix(f"{shape.leg}_"): shape.group for shape in robot.leg_shapes}
    assert groups == ANYMAL_C_GROUPS
    assert len(robot.leg_shapes) == 4 * len(ANYMAL_C_GROUPS)


def test_anymal_c_plans_within_the_ranges_it_was_built_with():
    robot = load_robot("anymal_c")
    lower, upper = planning_joint_limits(robot)
    front = {"HFE": (-0.6, 2.0), "KFE": (-2.6, -0.25)}
    hind = {"HFE": (-2.0, 0.6), "KFE": (0.25, 2.6)}
    for leg, (haa, hfe, kfe) in zip(LEG_NAMES, robot.leg_joint_indices, strict=True):
        ranges = front if leg[1] == "F" else hind
        assert (lower[hfe], upper[hfe]) == ranges["HFE"] and (lower[kfe], upper[kfe]) == ranges["KFE"]
        assert lower[haa] == robot.joint_lower[haa] + 0.05 and upper[haa] == robot.joint_upper[haa] - 0.05


@pytest.mark.parametrize("robot_id", ["anymal_c", "anymal_b", "go2"])
def test_the_standing_posture_is_inside_the_planning_ranges(robot_id):
    robot = load_robot(robot_id)
    lower, upper = planning_joint_limits(robot)
    assert np.all(lower <= robot.standing_joint_positions) and np.all(robot.standing_joint_positions <= upper)
    assert np.all(robot.joint_lower <= lower) and np.all(upper <= robot.joint_upper)


@pytest.mark.parametrize("robot_id", ["anymal_c", "anymal_b", "go2"])
def test_the_standing_height_puts_the_lowest_sole_on_the_ground(robot_id):
    robot = load_robot(robot_id)
    q = robot.configuration(
        np.array([0.0, 0.0, robot.standing_base_height]),
        np.array([0.0, 0.0, 0.0, 1.0]),
        robot.standing_joint_positions,
    )
    data = robot.create_data()
    pin.framesForwardKinematics(robot.model, data, q)
    soles = [
        data.oMf[fid].act(sphere.centre_foot)[2] - sphere.radius
        for fid, sphere in zip(robot.foot_frame_ids, robot.contact_spheres, strict=True)
    ]
    assert min(soles) == pytest.approx(0.0, abs=1e-12)
    assert max(soles) < 0.01  # the standing posture is level


def test_go2s_mesh_feet_become_fitted_spheres_and_its_meshes_convex_hulls():
    robot = load_robot("go2")
    assert robot.joint_names[:3] == ("FL_hip_joint", "FL_thigh_joint", "FL_calf_joint")
    assert all(sphere.fitted for sphere in robot.contact_spheres)
    assert 0.018 < robot.foot_radius < 0.026
    feet = [s for s in robot.leg_shapes if s.is_foot]
    assert len(feet) == 4 and all(isinstance(s.geometry, coal.Sphere) for s in feet)
    others = [s for s in robot.leg_shapes if not s.is_foot] + list(robot.torso_shapes)
    assert others and all(isinstance(s.geometry, coal.Convex) for s in others)
    groups = {s.group for s in robot.leg_shapes}
    assert groups == {"hip", "thigh", "shank", "foot"}  # no shape sits on Go2's knee axis


def test_the_fitted_sole_is_where_the_foot_mesh_ends():
    robot = load_robot("go2")
    urdf_model = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelFreeFlyer())
    collision = pin.buildGeomFromUrdf(
        urdf_model, str(robot.urdf_path), pin.COLLISION, package_dirs=[str(robot.urdf_path.parents[4])]
    )
    (mesh,) = [g for g in collision.geometryObjects if g.name == "FL_foot_0"]
    frame = robot.model.frames[robot.foot_frame_ids[0]]  # the sole frame, on the foot's joint
    in_sole = frame.placement.inverse() * mesh.placement
    vertices = np.asarray(mesh.geometry.vertices()) @ in_sole.rotation.T + in_sole.translation
    sphere = robot.contact_spheres[0]
    distances = np.linalg.norm(vertices - sphere.centre_foot, axis=1)
    assert np.all(np.abs(distances - sphere.radius) < 0.005)
    # Go2's foot point is the ball's lowest point standing: the sphere right above it, the mesh ending there.
    assert sphere.centre_foot == pytest.approx([0.0, 0.0, sphere.radius], abs=1e-9)
    assert robot.foot_frame_height == pytest.approx(0.0, abs=1e-9)
    assert vertices[:, 2].min() == pytest.approx(0.0, abs=2.5e-3)  # a faceted ball: its lowest vertex 2 mm up


def test_a_sphere_bottom_foot_point_is_the_lowest_point_of_each_standing_ball():
    robot = load_robot("go2")
    data = robot.create_data()
    q = robot.configuration(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), robot.standing_joint_positions)
    pin.framesForwardKinematics(robot.model, data, q)
    assert robot.foot_names == tuple(f"{link}_sole" for link in robot.foot_links)  # the motions' feet
    for leg, frame_id in enumerate(robot.foot_frame_ids):
        foot = data.oMf[frame_id]
        assert np.allclose(foot.rotation, np.eye(3), atol=1e-9)  # the world's axes, standing
        urdf_frame = data.oMf[robot.model.getFrameId(robot.foot_links[leg])]
        assert np.allclose((urdf_frame * robot.foot_in_link[leg]).homogeneous, foot.homogeneous, atol=1e-12)
        centre = foot.act(robot.contact_spheres[leg].centre_foot)
        assert centre - foot.translation == pytest.approx([0.0, 0.0, robot.foot_radius], abs=1e-9)
    # The size of a robot is its URDF's: the foot point does not change it.
    assert robot.leg_length == pytest.approx(0.426, abs=1e-6)


def test_a_frame_foot_point_leaves_the_urdf_frames():
    robot = load_robot("anymal_c")
    assert robot.description.foot_point == "frame"
    assert [robot.model.frames[i].name for i in robot.foot_frame_ids] == list(robot.foot_names)
    assert robot.foot_names == robot.foot_links == robot.description.feet
    assert all(np.allclose(p.homogeneous, np.eye(4)) for p in robot.foot_in_link)


def test_a_convex_hull_gives_the_penetration_depth():
    robot = load_robot("go2")
    (thigh,) = [s for s in robot.leg_shapes if s.name == "FL_thigh_0"]
    data = robot.create_data()
    q = robot.configuration(np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), robot.standing_joint_positions)
    pin.forwardKinematics(robot.model, data, q)
    pose = data.oMi[thigh.parent_joint] * thigh.placement_joint
    lowest = float((np.asarray(thigh.geometry.points()) @ pose.rotation.T + pose.translation)[:, 2].min())
    box = coal.Box(1.0, 1.0, 0.4)  # its top 1 cm above the thigh's lowest point
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    depth = coal.distance(
        thigh.geometry, _transform(pose), box, _translation(0, 0, lowest - 0.19), request, result
    )
    assert depth == pytest.approx(-0.01, abs=1e-4)


def _transform(pose: pin.SE3) -> coal.Transform3s:
    return coal.Transform3s(pose.rotation, pose.translation)


def _translation(x: float, y: float, z: float) -> coal.Transform3s:
    return coal.Transform3s(np.eye(3), np.array([x, y, z]))


def _with_feet(robot_id: str, **feet: str) -> RobotModel:
    description = robot_description(robot_id)
    names = dict(zip(LEG_NAMES, description.feet, strict=True)) | feet
    return RobotModel(dataclasses.replace(description, feet=tuple(names[leg] for leg in LEG_NAMES)))


def test_a_missing_foot_frame_is_named():
    with pytest.raises(RobotModelError, match="LF foot frame 'LF_TOE' is not in the URDF"):
        _with_feet("anymal_c", LF="LF_TOE")


def test_a_foot_on_the_wrong_side_is_named():
    with pytest.raises(
        RobotModelError, match=r"hip of the LF leg \(foot 'RF_FOOT'\).*expected x > 0 and y > 0"
    ):
        _with_feet("anymal_c", LF="RF_FOOT", RF="LF_FOOT")


def test_a_foot_that_is_not_a_leg_end_is_named():
    with pytest.raises(RobotModelError, match=r"hangs from 2 joints.*expected 3 revolute joints"):
        _with_feet("anymal_c", LF="LF_THIGH")


def test_a_foot_frame_without_a_contact_shape_is_named():
    with pytest.raises(RobotModelError, match="contact shape 'LF_shank_fixed_0' is a Cylinder"):
        _with_feet("anymal_c", LF="LF_SHANK")


def test_a_description_names_a_bad_foot_point(tmp_path):
    text = robot_description("go2").path.read_text().replace('"sphere_bottom"', '"ankle"')
    path = tmp_path / "go2.toml"
    path.write_text(text)
    with pytest.raises(RobotModelError, match=r"foot_point: expected one of frame, sphere_bottom, got 'ank"):
        read_description(path)


def test_a_description_without_a_foot_point_plans_the_urdf_frame(tmp_path):
    text = robot_description("go2").path.read_text().replace('foot_point = "sphere_bottom"\n', "")
    path = tmp_path / "go2.toml"
    path.write_text(text)
    description = read_description(path)
    assert description.foot_point == "frame"
    robot = RobotModel(description)
    assert [robot.model.frames[i].name for i in robot.foot_frame_ids] == list(robot.foot_names)
    assert robot.model_sha256 != load_robot("go2").model_sha256  # the foot point is part of what a model is
    assert robot.foot_frame_height == pytest.approx(load_robot("go2").foot_radius, abs=1e-3)


def test_a_urdf_that_already_has_a_sole_frame_is_refused_naming_it(tmp_path, monkeypatch):
    import robots.model as robot_model
    from robots.model import model_files

    urdf, srdf, root = model_files(robot_description("go2"))
    extra = (
        '<link name="FL_foot_sole"/><joint name="FL_foot_sole_joint" type="fixed">'
        '<parent link="FL_foot"/><child link="FL_foot_sole"/><origin xyz="0 0 0"/></joint></robot>'
    )
    changed = tmp_path / "go2.urdf"
    changed.write_text(urdf.read_text().replace("</robot>", extra, 1))
    monkeypatch.setattr(robot_model, "model_files", lambda description: (changed, srdf, root))
    with pytest.raises(RobotModelError, match=r"go2: the URDF already has a frame FL_foot_sole"):
        RobotModel(robot_description("go2"))
