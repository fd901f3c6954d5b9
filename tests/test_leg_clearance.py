"""The legs' clearance to the terrain: the leg collision shapes, coal distances and the validator's check."""

from __future__ import annotations

import dataclasses
import json
import math

import coal
import numpy as np
import pinocchio as pin
import pytest

from library.leg_clearance import GROUND, NOT_CHECKED, LegClearance, LegTerrainClearance
from library.validator import ValidationReport, ValidatorSettings, midpoints, validate_motion
from robots.description import LEG_NAMES
from robots.model import load_robot
from robots.shapes import LINK_GROUPS, LegShape
from scenarios.model import Box, Terrain
from scenarios.reader import parse_scenario
from tests.test_validator import SCENARIO_TOML, craft_motion

FLAT = Terrain(ground_height=0.0, ground_steppable=True, boxes=())
PIT = -0.6  # a ground far below the robot [m]
ALL_DOWN = np.ones(4, dtype=bool)
LF, RF = 0, 1  # leg indices (LEG_NAMES order)
KNEE, SHANK, FOOT = (LINK_GROUPS.index(name) for name in ("knee", "shank", "foot"))


SRDF_BASE_HEIGHT = 0.528  # ANYmal C's SRDF standing base height: its foot frames 4 mm below the ground


def _standing(robot, height=None, x=0.0):
    height = SRDF_BASE_HEIGHT if height is None else height
    return robot.configuration(
        np.array([x, 0.0, height]), np.array([0.0, 0.0, 0.0, 1.0]), robot.standing_joint_positions
    )


def _shape_poses(robot, q):
    data = robot.create_data()
    pin.forwardKinematics(robot.model, data, q)
    return [data.oMi[s.parent_joint] * s.placement_joint for s in robot.leg_shapes]


def _brute_force(robot, terrain, q, contact):
    """Per leg and group the smallest coal distance over every shape and obstacle, no broadphase."""
    obstacles = [(coal.Halfspace(np.array([0.0, 0.0, 1.0]), terrain.ground_height), coal.Transform3s())]
    obstacles += [
        (coal.Box(*b.size), coal.Transform3s(b.rotation, np.array(b.center))) for b in terrain.boxes
    ]
    out = np.full((len(LEG_NAMES), len(LINK_GROUPS)), np.nan)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    poses = _shape_poses(robot, q)
    spheres = {s.leg: p.translation for s, p in zip(robot.leg_shapes, poses, strict=True) if s.is_foot}

    def supports(leg, index):  # whether obstacle ``index`` (0 ground, k + 1 box k) is the top a foot is on
        bottom = spheres[leg][2] - 0.03
        if index == 0:
            return abs(bottom - terrain.ground_height) <= 0.02
        box = terrain.boxes[index - 1]
        return box.contains_xy(spheres[leg][:2]) and abs(box.top_z - bottom) <= 0.02

    for shape, pose in zip(robot.leg_shapes, poses, strict=True):
        leg, group = LEG_NAMES.index(shape.leg), LINK_GROUPS.index(shape.group)
        if shape.is_foot and contact[leg]:
            continue
        tf = coal.Transform3s(pose.rotation, pose.translation)
        for index, (geometry, obstacle_tf) in enumerate(obstacles):
            if shape.name.endswith("_FOOT_0") and supports(shape.leg, index):
                continue  # a foot's adapter tube against the top it stands on or is at
            result.clear()
            d = coal.distance(shape.geometry, tf, geometry, obstacle_tf, request, result)
            out[leg, group] = np.fmin(out[leg, group], d)
    return out


def _knee_center(robot, q, leg="LF"):
    poses = _shape_poses(robot, q)
    return next(
        p.translation for s, p in zip(robot.leg_shapes, poses, strict=True) if s.name == f"{leg}_KFE_0"
    )


# --- the shapes --------------------------------------------------------------------------------------------


def test_leg_shapes_of_anymal_c(robot):
    shapes = robot.leg_shapes
    assert len(shapes) == 32 and len(robot.torso_shapes) == 13  # the torso shapes are unchanged
    for leg in LEG_NAMES:
        mine = [s for s in shapes if s.leg == leg]
        groups = [s.group for s in mine]
        assert {g: groups.count(g) for g in LINK_GROUPS} == {
            "hip": 1,
            "thigh": 2,
            "knee": 2,
            "shank": 2,
            "foot": 1,
        }
        kinds = {s.name.removeprefix(f"{leg}_"): type(s.geometry).__name__ for s in mine}
        assert kinds == {
            "HFE_0": "Cylinder",
            "thigh_fixed_0": "Cylinder",
            "thigh_fixed_1": "Box",
            "KFE_0": "Cylinder",
            "shank_fixed_0": "Cylinder",
            "shank_fixed_1": "Box",
            "FOOT_0": "Cylinder",
            "FOOT_1": "Sphere",
        }
        (foot,) = [s for s in mine if s.is_foot]
        assert foot.name == f"{leg}_FOOT_1" and foot.geometry.radius == pytest.approx(robot.foot_radius)
        assert robot.model.frames[foot.parent_frame].name == f"{leg}_FOOT"
        assert all(robot.model.names[s.parent_joint].startswith(f"{leg}_") for s in mine)


def test_leg_shape_placements_agree_in_joint_and_frame(robot):
    rng = np.random.default_rng(3)
    q = pin.randomConfiguration(robot.model, -np.ones(19), np.ones(19))
    q[7:] = robot.standing_joint_positions + rng.uniform(-0.5, 0.5, 12)
    data = robot.create_data()
    pin.framesForwardKinematics(robot.model, data, q)
    for s in robot.leg_shapes:
        by_joint = data.oMi[s.parent_joint] * s.placement_joint
        by_frame = data.oMf[s.parent_frame] * s.placement_frame
        assert np.allclose(by_joint.homogeneous, by_frame.homogeneous, atol=1e-12), s.name


def test_leg_shape_checks_its_fields(robot):
    shape = robot.leg_shapes[0]
    with pytest.raises(ValueError, match="group"):
        dataclasses.replace(shape, group="elbow")
    with pytest.raises(ValueError, match="leg"):
        dataclasses.replace(shape, leg="XX")
    with pytest.raises(ValueError, match="placement_frame"):
        dataclasses.replace(shape, placement_frame=np.eye(4))
    assert isinstance(shape, LegShape) and not shape.is_foot


# --- one configuration -------------------------------------------------------------------------------------


def test_standing_on_flat_ground(robot):
    q = _standing(robot)  # the SRDF's standing pose: the foot frames 4 mm below the ground
    clearance = LegTerrainClearance(robot, FLAT).clearance(q, ALL_DOWN)
    groups = clearance.by_group()
    assert set(groups) == {"hip", "thigh", "knee", "shank"}  # the stance feet are not measured
    assert groups["hip"] == pytest.approx(0.4699, abs=1e-3)
    assert groups["thigh"] == pytest.approx(0.2745, abs=1e-3)
    assert groups["knee"] == pytest.approx(0.2290, abs=1e-3)
    # The shank bracket: the stance feet's adapter tubes are not measured against the ground they stand on.
    assert groups["shank"] == pytest.approx(0.2567, abs=1e-3)
    assert clearance.min_non_foot == groups["knee"]
    assert np.all(clearance.nearest[:, :FOOT] == GROUND) and np.all(clearance.nearest[:, FOOT] == NOT_CHECKED)
    for leg in LEG_NAMES:  # a symmetric pose: every leg alike
        assert clearance.leg(leg) == pytest.approx(clearance.leg("LF"), abs=1e-9)
    assert np.allclose(clearance.distances, _brute_force(robot, FLAT, q, ALL_DOWN), atol=1e-9, equal_nan=True)
    # Swing feet at the ground (lifting off, touching down): their tubes are part of the feet there too, and
    # the spheres are measured.
    at_ground = LegTerrainClearance(robot, FLAT).clearance(q, np.zeros(4, dtype=bool))
    assert at_ground.group("shank") == pytest.approx(groups["shank"], abs=1e-9)
    assert np.isfinite(at_ground.group("foot"))
    # Swing feet 5 cm up, above the support band: their tubes are measured against the ground (6.7 cm).
    lifted_q = _standing(robot, SRDF_BASE_HEIGHT + 0.05)
    lifted = LegTerrainClearance(robot, FLAT).clearance(lifted_q, np.zeros(4, dtype=bool))
    assert lifted.group("shank") == pytest.approx(0.0170 + 0.05, abs=1e-3)
    assert np.allclose(
        lifted.distances,
        _brute_force(robot, FLAT, lifted_q, np.zeros(4, dtype=bool)),
        atol=1e-9,
        equal_nan=True,
    )


def test_ground_distance_agrees_with_the_support_function(robot):
    """Coal's distance of the cylinders and boxes to the ground equals the shape's lowest point."""
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = _standing(robot, 0.45)
        q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(rng.uniform(-0.4, 0.4, 3))).coeffs()
        q[7:] += rng.uniform(-0.4, 0.4, 12)
        clearance = LegTerrainClearance(robot, FLAT).clearance(q, np.zeros(4, dtype=bool))
        expected = np.full((4, len(LINK_GROUPS)), np.inf)
        poses = _shape_poses(robot, q)
        at_ground = {  # a foot within the support band of the ground: its tube is part of it (not measured)
            s.leg: abs(p.translation[2] - s.geometry.radius) <= 0.02
            for s, p in zip(robot.leg_shapes, poses, strict=True)
            if s.is_foot
        }
        for shape, pose in zip(robot.leg_shapes, poses, strict=True):
            if shape.name.endswith("_FOOT_0") and at_ground[shape.leg]:
                continue
            g, r = shape.geometry, pose.rotation
            if isinstance(g, coal.Box):
                reach = np.abs(r[2]) @ np.array(g.halfSide)
            elif isinstance(g, coal.Cylinder):
                reach = g.halfLength * abs(r[2, 2]) + g.radius * math.sqrt(max(1.0 - r[2, 2] ** 2, 0.0))
            else:
                reach = g.radius
            cell = LEG_NAMES.index(shape.leg), LINK_GROUPS.index(shape.group)
            expected[cell] = min(expected[cell], pose.translation[2] - reach)
        assert np.allclose(clearance.distances, expected, atol=1e-6)


def test_swing_foot_over_a_box_agrees_with_the_analytic_distance(robot):
    q = _standing(robot, 0.6)
    sphere = next(
        p for s, p in zip(robot.leg_shapes, _shape_poses(robot, q), strict=True) if s.name == "RF_FOOT_1"
    )
    center = sphere.translation
    for gap in (0.03, -0.01):  # above the box, then sunk into it
        top = center[2] - robot.foot_radius - gap
        block = Box(center=(center[0], center[1], top - 0.05), size=(0.3, 0.3, 0.1))
        terrain = Terrain(ground_height=PIT, ground_steppable=False, boxes=(block,))
        contact = np.array([True, False, True, True])
        clearance = LegTerrainClearance(robot, terrain).clearance(q, contact)
        assert clearance.distances[RF, FOOT] == pytest.approx(gap, abs=1e-6)
        assert clearance.nearest[RF, FOOT] == 0
        assert clearance.by_group()["foot"] == pytest.approx(gap, abs=1e-6)  # the only swing foot
        assert np.isnan(clearance.distances[[0, 2, 3], FOOT]).all()  # the stance feet are excluded
        assert clearance.min_non_foot > gap  # the foot is reported, not counted with the links


def test_a_lowered_base_drives_a_knee_into_a_box(robot):
    q = _standing(robot, 0.5)
    knee = _knee_center(robot, q)
    block = Box(center=(knee[0], knee[1], knee[2] - 0.15), size=(0.12, 0.12, 0.12), steppable=False)
    terrain = Terrain(ground_height=PIT, ground_steppable=False, boxes=(block,))
    clearance = LegTerrainClearance(robot, terrain)
    clear = clearance.clearance(q, ALL_DOWN)
    assert 0.0 < clear.distances[LF, KNEE] < 0.05 and clear.nearest[LF, KNEE] == 0
    lowered = q.copy()
    lowered[2] -= 0.06
    hit = clearance.clearance(lowered, ALL_DOWN)
    assert hit.distances[LF, KNEE] < -0.02 and hit.nearest[LF, KNEE] == 0
    # Penetration depth: the shortest way out, at most the 6 cm straight up less the former gap.
    assert clear.distances[LF, KNEE] - 0.06 - 1e-6 <= hit.distances[LF, KNEE]
    assert hit.group("knee") == hit.distances[LF, KNEE] and hit.min_non_foot <= hit.distances[LF, KNEE]
    others = np.delete(hit.distances[:, KNEE], LF)
    assert np.all(others > 0.1)  # the other knees are nowhere near the box
    assert np.allclose(
        hit.distances, _brute_force(robot, terrain, lowered, ALL_DOWN), atol=1e-9, equal_nan=True
    )


# --- a motion ----------------------------------------------------------------------------------------------


def _random_motion(robot, n, seed):
    rng = np.random.default_rng(seed)
    q = np.tile(_standing(robot, 0.5), (n, 1))
    q[:, :2] = rng.uniform(-0.3, 0.3, (n, 2))
    q[:, 2] = rng.uniform(0.3, 0.55, n)
    q[:, 3:7] = [pin.Quaternion(pin.rpy.rpyToMatrix(a)).coeffs() for a in rng.uniform(-0.3, 0.3, (n, 3))]
    q[:, 7:] += rng.uniform(-0.5, 0.5, (n, 12))
    return q, rng.random((n, 4)) < 0.7


def _rough_terrain():
    return Terrain(
        ground_height=0.02,
        ground_steppable=True,
        boxes=(
            Box(center=(0.4, 0.25, 0.05), size=(0.3, 0.3, 0.2)),
            Box(center=(-0.3, -0.2, 0.1), size=(0.2, 0.4, 0.3), yaw=0.5),
            Box(center=(0.1, -0.3, 0.15), size=(0.05, 0.05, 0.3), yaw=1.1, steppable=False),
        ),
    )


def test_profile_is_coal_exact_and_its_bounds_are_lower_bounds(robot):
    terrain = _rough_terrain()
    q, contact = _random_motion(robot, 40, seed=5)
    brute = np.array([_brute_force(robot, terrain, qi, ci) for qi, ci in zip(q, contact, strict=True)])
    clearance = LegTerrainClearance(robot, terrain)
    exact = clearance.profile(q, contact)
    assert exact.exact[~np.isnan(brute)].all()
    assert np.allclose(exact.distances, brute, atol=1e-9, equal_nan=True)
    assert (brute < 0.0).any() and (brute > 0.05).any()  # the samples do touch and clear the terrain
    # Exact only where needed: everywhere else a lower bound, but every column's minimum is coal's.
    for exact_below in (-np.inf, 0.01):
        lazy = clearance.profile(q, contact, exact_below=exact_below)
        assert np.all(np.isnan(lazy.distances) == np.isnan(brute))
        measured = ~np.isnan(brute)
        assert np.all(lazy.distances[measured] <= brute[measured] + 1e-9)
        assert np.allclose(lazy.distances[lazy.exact], brute[lazy.exact], atol=1e-9)
        assert np.all(lazy.exact[measured & (lazy.distances < exact_below)])
        assert lazy.by_group() == pytest.approx(exact.by_group(), abs=1e-9)
        assert lazy.min_non_foot == pytest.approx(exact.min_non_foot, abs=1e-9)
        assert lazy.exact.sum() < exact.exact.sum()
        if exact_below == 0.01:  # a threshold check needs nothing more exact than its threshold
            assert np.array_equal(lazy.non_foot_per_sample() < 0.01, exact.non_foot_per_sample() < 0.01)
    sample = exact.at(3)
    assert isinstance(sample, LegClearance)
    assert np.allclose(sample.distances, clearance.clearance(q[3], contact[3]).distances, equal_nan=True)


def test_a_thousand_samples_at_once_agree_with_the_exact_threshold(robot, reference_scenario):
    rng = np.random.default_rng(1)
    n = 1000
    q = np.tile(_standing(robot, 0.5 + 0.0115), (n, 1))
    q[:, 0] = np.linspace(0.0, 3.3, n)  # across the stepping stones (12 boxes)
    q[:, 7:] += rng.uniform(-0.2, 0.2, (n, 12))
    contact = rng.random((n, 4)) < 0.75
    clearance = LegTerrainClearance(robot, reference_scenario.terrain)
    profile = clearance.profile(q, contact, exact_below=0.01)
    assert profile.n_samples == n
    exact = clearance.profile(q, contact)
    assert np.array_equal(profile.non_foot_per_sample() < 0.01, exact.non_foot_per_sample() < 0.01)


def test_between_two_configurations_catches_a_knee_crossing_an_obstacle(robot):
    q0, q1 = _standing(robot, 0.5, x=-0.15), _standing(robot, 0.5, x=0.15)
    knee = _knee_center(robot, _standing(robot, 0.5))
    bar = Box(center=tuple(knee), size=(0.02, 0.02, 0.04), steppable=False)  # where the knee is midway
    terrain = Terrain(ground_height=PIT, ground_steppable=False, boxes=(bar,))
    clearance = LegTerrainClearance(robot, terrain)
    assert clearance.clearance(q0, ALL_DOWN).min_non_foot > 0.01
    assert clearance.clearance(q1, ALL_DOWN).min_non_foot > 0.01
    midpoint = clearance.between(q0, q1, ALL_DOWN, ALL_DOWN, max_step=None)
    assert midpoint.distances[LF, KNEE] < -0.02 and midpoint.nearest[LF, KNEE] == 0
    fine = clearance.between(q0, q1, ALL_DOWN, ALL_DOWN, max_step=0.01)  # 1 cm apart: near the deepest
    assert fine.distances[LF, KNEE] == pytest.approx(midpoint.distances[LF, KNEE], abs=0.01)
    # A foot is in contact between two samples only when at both: lifting RF measures its sphere.
    lifting = clearance.between(q0, q1, ALL_DOWN, np.array([True, False, True, True]))
    assert not np.isnan(lifting.distances[RF, FOOT]) and np.isnan(lifting.distances[LF, FOOT])
    profile = clearance.profile_between(np.stack([q0, q1, q0]), np.ones((3, 4), dtype=bool), max_step=0.02)
    assert profile.n_samples == 2 and np.all(profile.distances[:, LF, KNEE] < -0.02)


def test_bad_inputs_are_refused_clearly(robot):
    clearance = LegTerrainClearance(robot, FLAT)
    q = _standing(robot)
    with pytest.raises(ValueError, match=r"q: expected shape \(19,\), got \(18,\)"):
        clearance.clearance(q[:18], ALL_DOWN)
    with pytest.raises(ValueError, match=r"q: expected shape \(N, 19\), got \(19,\)"):
        clearance.profile(q, ALL_DOWN[None])
    with pytest.raises(ValueError, match=r"contact: expected shape \(2, 4\)"):
        clearance.profile(np.stack([q, q]), ALL_DOWN)
    with pytest.raises(ValueError, match="contact: expected booleans"):
        clearance.clearance(q, np.array([0.5, 1, 1, 1]))
    with pytest.raises(ValueError, match="finite"):
        clearance.clearance(np.where(np.arange(19) == 9, np.nan, q), ALL_DOWN)
    with pytest.raises(ValueError, match="quaternion"):
        clearance.clearance(np.where((np.arange(19) >= 3) & (np.arange(19) < 7), 0.0, q), ALL_DOWN)
    with pytest.raises(ValueError, match="max_step"):
        clearance.between(q, q, ALL_DOWN, ALL_DOWN, max_step=0.0)
    with pytest.raises(ValueError, match="at least two"):
        clearance.profile_between(q[None], ALL_DOWN[None])
    with pytest.raises(ValueError, match="shape"):
        LegClearance(np.zeros((4, 4)), np.zeros((4, 4), dtype=int))
    with pytest.raises(ValueError, match="NaN distances"):
        LegClearance(np.zeros((4, 5)), np.full((4, 5), NOT_CHECKED))
    with pytest.raises(ValueError, match="link group"):
        LegClearance(np.zeros((4, 5)), np.zeros((4, 5), dtype=int)).group("elbow")


# --- the validator's check ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def crafted(robot):
    """The valid crafted motion of ``tests/test_validator.py`` and its scenario."""
    return craft_motion(robot), parse_scenario(SCENARIO_TOML, source="flat_step.toml")


def test_a_knee_in_a_box_fails_leg_clearance_only(robot, crafted):
    motion, scenario = crafted
    # Swing the RF thigh forward mid-swing (samples 25-34; the foot is in the air, its positions follow).
    joints = motion.joint_positions.copy()
    joints[25:35, motion.joint_names.index("RF_HFE")] -= 0.6 * np.sin(np.linspace(0.0, np.pi, 12)[1:-1])
    q = motion.configurations(robot)
    q[:, 7:] = joints[:, motion.joint_order(robot)]
    data = robot.create_data()
    feet = np.array([robot.foot_positions(qi, data) for qi in q])[
        :, [robot.foot_names.index(f) for f in motion.feet]
    ]
    edited = dataclasses.replace(motion, joint_positions=joints, foot_positions=feet)
    assert validate_motion(edited, scenario, robot).valid
    # A small obstacle where the swung knee passes: the original motion clears it, the edited one does not.
    knee = _knee_center(robot, q[30], "RF")
    post = Box(center=tuple(knee), size=(0.03, 0.03, 0.03), steppable=False)
    world = dataclasses.replace(
        scenario, terrain=dataclasses.replace(scenario.terrain, boxes=(*scenario.terrain.boxes, post))
    )
    assert validate_motion(motion, world, robot).valid
    report = validate_motion(edited, world, robot)
    assert report.failed == ("leg_clearance",)
    check = report.check("leg_clearance")
    assert 30 in check.failing_samples and set(check.failing_samples) <= set(range(24, 35))
    assert report.min_leg_clearance_m < -0.05 and check.worst == report.min_leg_clearance_m
    assert report.leg_clearance_by_group_m["knee"] == report.min_leg_clearance_m
    assert "(RF knee" in check.message and "terrain.boxes[1]" in check.message
    # The same numbers as the clearance of every sample and every midpoint between two, brute force.
    contact = motion.contact[:, [motion.feet.index(f) for f in robot.foot_names]]
    q_mid, contact_mid = midpoints(q, contact)
    both_q, both_contact = np.concatenate([q, q_mid]), np.concatenate([contact, contact_mid])
    brute = np.array(
        [_brute_force(robot, world.terrain, qi, ci) for qi, ci in zip(both_q, both_contact, strict=True)]
    )
    rest = np.delete(brute, FOOT, axis=2).reshape(len(both_q), -1)
    below = np.flatnonzero(rest.min(axis=1) < 0.01)
    assert check.failing_samples == tuple(sorted({int(i) if i < len(q) else int(i - len(q)) for i in below}))
    assert report.min_leg_clearance_m == pytest.approx(rest.min(), abs=1e-9)
    assert report.leg_clearance_by_group_m["foot"] == pytest.approx(np.nanmin(brute[:, :, FOOT]), abs=1e-9)
    summary = report.summary()
    assert "FAIL leg_clearance" in summary and "leg clearance by link group [m]: hip " in summary
    document = json.loads(json.dumps(report.to_dict()))
    assert document["min_leg_clearance_m"] == pytest.approx(report.min_leg_clearance_m)
    assert list(document["leg_clearance_by_group_m"]) == ["hip", "thigh", "knee", "shank", "foot"]
    # The threshold is a setting: a penetration fails at any threshold >= 0; the original motion passes
    # exactly up to its own smallest clearance.
    assert not validate_motion(edited, world, robot, ValidatorSettings(min_leg_clearance=0.0)).valid
    smallest = validate_motion(motion, world, robot).min_leg_clearance_m
    strict = validate_motion(motion, world, robot, ValidatorSettings(min_leg_clearance=smallest + 1e-4))
    assert strict.failed == ("leg_clearance",)
    assert validate_motion(motion, world, robot, ValidatorSettings(min_leg_clearance=smallest - 1e-4)).valid


def test_report_fields_and_settings_check_their_values():
    with pytest.raises(ValueError, match="min_leg_clearance"):
        ValidatorSettings(min_leg_clearance=-0.01)
    with pytest.raises(ValueError, match="min_leg_clearance"):
        ValidatorSettings(min_leg_clearance=math.inf)
    assert ValidatorSettings().min_leg_clearance == 0.01
    with pytest.raises(ValueError, match="unknown link groups"):
        ValidationReport(True, (), None, None, 0, leg_clearance_by_group_m={"elbow": 0.1})
    report = ValidationReport(True, (), None, None, 0, leg_clearance_by_group_m={"shank": 0.02, "hip": 0.4})
    assert list(report.leg_clearance_by_group_m) == ["hip", "shank"] and report.min_leg_clearance_m is None
    assert report.to_dict()["min_leg_clearance_m"] is None


def test_anymal_bs_tube_at_the_ground_is_part_of_its_swing_foot():
    # ANYmal B's adapter tube reaches down to the foot frame, 7.8 mm above the sole: a swing foot 5 mm up
    # has it 1.3 cm from the ground, close to the validator's 1 cm (less when the leg tilts); 5 cm up it is
    # measured again.
    robot_b = load_robot("anymal_b")
    standing = robot_b.standing_base_height
    for lift, measured in ((0.005, False), (0.05, True)):
        q = robot_b.configuration(
            np.array([0.0, 0.0, standing + lift]),
            np.array([0.0, 0.0, 0.0, 1.0]),
            robot_b.standing_joint_positions,
        )
        clearance = LegTerrainClearance(robot_b, FLAT).clearance(q, np.zeros(4, dtype=bool))
        tube_bottom = lift + 0.0078
        if measured:
            # the tube's bottom disc (radius 1.5 cm), its rim lowered by the shank's tilt
            assert tube_bottom - 0.015 <= clearance.group("shank") <= tube_bottom
        else:
            assert (
                clearance.group("shank") > tube_bottom + 0.05
            )  # the tube is left out: the shank's box counts


def test_a_stance_foots_tube_is_measured_against_a_riser_beside_it(robot):
    q = _standing(robot)
    lf = robot.foot_positions(q)[0]
    # A 20 cm riser 2 cm in front of the LF foot's sphere: the tube of the standing foot must see it.
    riser = Box(center=(lf[0] + 0.03 + 0.02 + 0.1, lf[1], FLAT.ground_height + 0.1), size=(0.2, 0.2, 0.2))
    terrain = Terrain(ground_height=FLAT.ground_height, ground_steppable=True, boxes=(riser,))
    clearance = LegTerrainClearance(robot, terrain).clearance(q, ALL_DOWN)
    assert clearance.nearest[LEG_NAMES.index("LF"), LINK_GROUPS.index("shank")] == 0
    assert clearance.leg("LF")["shank"] < 0.05  # the tube (1.75 cm) is inset from the sphere (3 cm)
    brute = _brute_force(robot, terrain, q, ALL_DOWN)
    assert np.allclose(clearance.distances, brute, atol=1e-9, equal_nan=True)


@pytest.mark.parametrize("robot_id", ["anymal_c", "go2"])
def test_the_threshold_check_agrees_with_the_exact_clearances(robot_id):

    from scenarios.reader import resolve_scenario
    from scenarios.scaling import scaled_for_robot

    robot = load_robot(robot_id)
    terrain = scaled_for_robot(resolve_scenario("step_up_down"), robot_id).terrain
    checker = LegTerrainClearance(robot, terrain)
    rng = np.random.default_rng(4)
    contact = np.ones(4, dtype=bool)
    for _ in range(40):
        q = robot.configuration(
            np.array(
                [rng.uniform(0.0, 1.5), rng.uniform(-0.2, 0.2), rng.uniform(0.6, 1.1) * robot.leg_length]
            ),
            np.array([0.0, 0.0, 0.0, 1.0]),
            robot.standing_joint_positions + rng.uniform(-0.4, 0.4, 12),
        )
        exact = checker.clearance(q, contact).distances
        for threshold in (0.0, 0.01, 0.05):
            expected = np.array([np.nanmin(exact[leg]) >= threshold for leg in range(4)])
            np.testing.assert_array_equal(checker.clears(q, contact, threshold), expected)
