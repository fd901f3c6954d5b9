"""``planner.leg_corners``: the upper legs' bounding-box corners in CasADi, against Pinocchio."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from planner.leg_corners import (
    UPPER_LEG_GROUPS,
    upper_leg_corners_function,
    upper_leg_corners_joint,
    upper_leg_shape_legs,
)
from robots.model import load_robot


@pytest.mark.parametrize("robot_id", ["anymal_c", "go2"])
def test_the_corners_are_pinocchios_forward_kinematics(robot_id):
    robot = load_robot(robot_id)
    corners = upper_leg_corners_function(robot)
    data = robot.create_data()
    rng = np.random.default_rng(7)
    for _ in range(5):
        p, rpy = rng.uniform(-1.0, 1.0, 3), rng.uniform(-0.3, 0.3, 3)
        q = robot.standing_joint_positions + rng.normal(0.0, 0.3, 12)
        quaternion = pin.Quaternion(pin.rpy.rpyToMatrix(rpy)).coeffs()
        pin.forwardKinematics(robot.model, data, robot.configuration(p, quaternion, q))
        boxes = upper_leg_corners_joint(robot)
        expected = np.hstack([np.array([data.oMi[joint].act(c) for c in box]).T for joint, box in boxes])
        assert np.array(corners(p, rpy, q)) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("robot_id", ["anymal_c", "go2"])
def test_every_upper_leg_shape_has_its_box_and_leg(robot_id):
    robot = load_robot(robot_id)
    upper = [s for s in robot.leg_shapes if s.group in UPPER_LEG_GROUPS]
    boxes, legs = upper_leg_corners_joint(robot), upper_leg_shape_legs(robot)
    assert len(boxes) == len(legs) == len(upper) > 0
    assert sorted(set(legs)) == [0, 1, 2, 3]
    for shape, (joint, _), leg in zip(upper, boxes, legs, strict=True):
        assert joint == shape.parent_joint and robot.leg_names[leg] == shape.leg


def test_the_corners_enclose_the_urdfs_collision_meshes():
    # Go2's upper legs are meshes: every vertex, placed as a fresh Pinocchio collision model places it (not
    # through the shapes the corners came from), lies inside its shape's corner box.
    robot = load_robot("go2")
    urdf_model = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelFreeFlyer())
    collision = pin.buildGeomFromUrdf(
        urdf_model, str(robot.urdf_path), pin.COLLISION, package_dirs=[str(robot.urdf_path.parents[4])]
    )
    by_name = {g.name: g for g in collision.geometryObjects}
    upper = [s for s in robot.leg_shapes if s.group in UPPER_LEG_GROUPS]
    checked = 0
    for shape, (joint, corners) in zip(upper, upper_leg_corners_joint(robot), strict=True):
        g = by_name[shape.name]
        assert g.parentJoint == joint
        vertices = np.array([g.placement.act(v) for v in np.asarray(g.geometry.vertices())])
        rotation = shape.placement_joint.rotation  # the corner box's axes, in the joint frame
        local = (vertices - shape.placement_joint.translation) @ rotation
        box = (corners - shape.placement_joint.translation) @ rotation
        assert np.all(local >= box.min(axis=0) - 1e-9) and np.all(local <= box.max(axis=0) + 1e-9)
        checked += 1
    assert checked == len(upper) > 0


def test_the_function_takes_symbols():
    robot = load_robot("go2")
    x = ca.MX.sym("x", 18)
    out = upper_leg_corners_function(robot)(x[0:3], x[3:6], x[6:18])
    assert out.shape == (3, 8 * len(upper_leg_corners_joint(robot)))
