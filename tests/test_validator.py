"""The motion validator on crafted motions: one valid motion, and one broken copy per check."""

from __future__ import annotations

import dataclasses
import json
import time

import coal
import numpy as np
import pinocchio as pin
import pytest

from library.motion import Motion
from library.validator import (
    CHECK_NAMES,
    CheckResult,
    ValidationReport,
    ValidatorSettings,
    convex_hull_xy,
    midpoints,
    support_margin,
    validate_motion,
)
from robots.model import load_robot
from scenarios.model import BasePose, Box, Goal, Terrain
from scenarios.reader import load_scenario

DT = 0.02  # [s]
FOOT_Z = 0.0075  # foot frame height on a top face at z = 0: the contact sphere touches it [m]
RF = 1  # index of RF_FOOT in LEG_NAMES order
LH = 2
RF_HAA = 6  # index of RF_HAA in the model's joint order
PLATFORM_X_MAX = 0.43  # front edge of the test platform [m]

SCENARIO_TOML = """\
format = "cairn.scenario/1"
name = "flat_step"
description = "A platform over a pit; the goal is next to the start"
robot = "anymal_c"

[start]
base = [0, 0, 0.5, 0]

[goal]
base = [0.02, 0, 0.5, 0]
position_tolerance = 0.05
yaw_tolerance = 0.1

[terrain]
ground_height = -0.6
ground_steppable = false

[[terrain.boxes]]
center = [-0.035, 0.0, -0.15]   # x in [-0.5, 0.43], y in [-0.4, 0.4], top at z = 0
size = [0.93, 0.8, 0.3]
"""


@pytest.fixture(scope="module")
def robot():
    return load_robot("anymal_c")


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenario") / "flat_step.toml"
    path.write_text(SCENARIO_TOML)
    return load_scenario(path)


def _with_boxes(scenario, *boxes, ground_height=None, ground_steppable=None, keep_platform=True):
    terrain = scenario.terrain
    return dataclasses.replace(
        scenario,
        terrain=Terrain(
            ground_height=terrain.ground_height if ground_height is None else ground_height,
            ground_steppable=terrain.ground_steppable if ground_steppable is None else ground_steppable,
            boxes=(*(terrain.boxes if keep_platform else ()), *boxes),
        ),
    )


# --- crafting motions ------------------------------------------------------------------------------------


def _solve_ik(robot, data, base, quaternion, targets, joints):
    """Damped Gauss-Newton on all four feet, the base fixed (independent of the planner's IK)."""
    joints = np.array(joints, dtype=float)
    for _ in range(100):
        q = robot.configuration(base, quaternion, joints)
        pin.computeJointJacobians(robot.model, data, q)
        pin.updateFramePlacements(robot.model, data)
        error = targets - np.array([data.oMf[f].translation for f in robot.foot_frame_ids])
        if np.abs(error).max() < 1e-12:
            break
        jacobian = np.vstack(
            [
                pin.getFrameJacobian(robot.model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3, 6:]
                for f in robot.foot_frame_ids
            ]
        )
        joints += np.linalg.solve(jacobian.T @ jacobian + 1e-10 * np.eye(12), jacobian.T @ error.ravel())
    assert np.abs(error).max() < 1e-9
    return joints


def _smooth(a):
    return a * a * (3.0 - 2.0 * a)


def craft_motion(
    robot,
    *,
    base_shift=(-0.08, 0.05),
    rf_step=(0.05, 0.0),
    base_end=(0.02, 0.0),
    lh_drift=None,
    name="crafted",
):
    """A 60-sample motion: shift the torso over LF-LH-RH (0-19), step RF forward (20-39), shift back (40-59).

    The feet in contact stay put (IK at every sample); ``lh_drift(i)`` adds an x offset [m] to the LH foot.
    """
    data = robot.create_data()
    quaternion = np.array([0.0, 0.0, 0.0, 1.0])
    feet0 = robot.standing_foot_positions_base.copy()
    feet0[:, 2] = FOOT_Z
    b0, b1, b2 = (np.array([*xy, 0.5]) for xy in ((0.0, 0.0), base_shift, base_end))
    rf0 = feet0[RF].copy()
    rf1 = rf0 + np.array([*rf_step, 0.0])
    n = 60
    bases, feet, contact, joints = [], [], [], []
    guess = robot.standing_joint_positions
    for i in range(n):
        targets = feet0.copy()
        in_contact = np.ones(4, dtype=bool)
        if i < 20:
            base = b0 + _smooth(i / 19) * (b1 - b0)
        elif i < 40:
            base = b1
            beta = (i - 19) / 21
            targets[RF] = rf0 + beta * (rf1 - rf0)
            targets[RF, 2] += 0.05 * np.sin(np.pi * beta)
            in_contact[RF] = False
        else:
            base = b1 + _smooth((i - 40) / 19) * (b2 - b1)
            targets[RF] = rf1
        if lh_drift is not None:
            targets[LH, 0] += lh_drift(i)
        guess = _solve_ik(robot, data, base, quaternion, targets, guess)
        bases.append(base)
        feet.append(targets)
        contact.append(in_contact)
        joints.append(guess)
    return Motion(
        name=name,
        robot="anymal_c",
        scenario="flat_step",
        joint_names=robot.joint_names,
        feet=robot.foot_names,
        t=np.arange(n) * DT,
        base_position=np.array(bases),
        base_orientation=np.tile(quaternion, (n, 1)),
        joint_positions=np.array(joints),
        contact=np.array(contact),
        foot_positions=np.array(feet),
        provenance={"crafted_by": "tests/test_validator.py"},
    )


def _replace(motion, **arrays):
    return dataclasses.replace(motion, **arrays)


@pytest.fixture(scope="module")
def valid_motion(robot):
    return craft_motion(robot)


def _failed(report):
    return {check.name: check.failing_samples for check in report.checks if not check.passed}


# --- the valid motion ------------------------------------------------------------------------------------


def test_crafted_motion_passes_every_check(valid_motion, scenario, robot):
    report = validate_motion(valid_motion, scenario, robot)
    assert report.valid, report.summary()
    assert tuple(check.name for check in report.checks) == CHECK_NAMES
    assert report.n_samples == 60
    assert 0.05 < report.min_com_margin_m < 0.15  # three-foot support while RF swings
    assert 0.3 < report.min_torso_clearance_m < 0.5  # the torso over the platform
    # the shanks' brackets: the adapter tubes are part of the feet at the top (stance, and RF lifting off)
    assert 0.03 < report.min_leg_clearance_m < 0.06
    assert list(report.leg_clearance_by_group_m) == ["hip", "thigh", "knee", "shank", "foot"]
    assert report.min_leg_clearance_m == min(
        v for k, v in report.leg_clearance_by_group_m.items() if k != "foot"
    )
    assert report.summary().splitlines()[0].endswith("VALID, 60 samples")
    json.dumps(report.to_dict())


def test_joint_and_foot_order_of_the_motion_may_differ_from_the_model(valid_motion, scenario, robot):
    joints = np.random.default_rng(0).permutation(12)
    feet = [3, 1, 0, 2]
    permuted = _replace(
        valid_motion,
        joint_names=tuple(valid_motion.joint_names[j] for j in joints),
        joint_positions=valid_motion.joint_positions[:, joints],
        feet=tuple(valid_motion.feet[k] for k in feet),
        contact=valid_motion.contact[:, feet],
        foot_positions=valid_motion.foot_positions[:, feet],
    )
    report = validate_motion(permuted, scenario, robot)
    assert report.valid, report.summary()
    assert report.min_com_margin_m == pytest.approx(
        validate_motion(valid_motion, scenario, robot).min_com_margin_m
    )


def test_default_robot_is_the_scenarios(valid_motion, scenario):
    assert validate_motion(valid_motion, scenario).valid


# --- one failure per check -------------------------------------------------------------------------------


def test_two_feet_out_of_contact_fails_support_only(valid_motion, scenario, robot):
    contact = valid_motion.contact.copy()
    contact[25:28, 0] = False  # LF lifted as well while RF swings
    report = validate_motion(_replace(valid_motion, contact=contact), scenario, robot)
    assert _failed(report) == {"support": (25, 26, 27)}
    assert report.check("support").worst == 2.0
    summary = report.summary()
    assert "FAIL support" in summary and "25 (t=0.500 s)" in summary and "27 (t=0.540 s)" in summary


def test_foot_landing_off_the_platform_fails_foothold_only(robot, scenario):
    motion = craft_motion(robot, rf_step=(0.11, 0.0))  # RF lands at x = 0.47 > 0.43
    assert motion.foot_positions[-1, RF, 0] > PLATFORM_X_MAX
    report = validate_motion(motion, scenario, robot)
    assert _failed(report) == {"foothold": tuple(range(40, 60))}
    assert report.check("foothold").worst == pytest.approx(motion.foot_positions[-1, RF, 0] - PLATFORM_X_MAX)


def test_a_steppable_stone_under_the_foot_makes_it_valid_a_non_steppable_one_does_not(robot, scenario):
    motion = craft_motion(robot, rf_step=(0.11, 0.0))
    stone = Box(center=(0.5, -0.25, -0.15), size=(0.1, 0.1, 0.3))
    assert validate_motion(motion, _with_boxes(scenario, stone), robot).valid
    obstacle = dataclasses.replace(stone, steppable=False)
    report = validate_motion(motion, _with_boxes(scenario, obstacle), robot)
    assert _failed(report) == {"foothold": tuple(range(40, 60))}


@pytest.mark.parametrize(
    ("top_offset", "fails"), [(-0.03, True), (-0.015, False), (0.0025, False), (0.02, True)]
)
def test_foothold_height_band(valid_motion, scenario, robot, top_offset, fails):
    # The foot frames stand 7.5 mm above the top; the band is [top - 0.01, top + 0.025].
    platform = scenario.terrain.boxes[0]
    moved = dataclasses.replace(platform, center=(*platform.center[:2], platform.center[2] + top_offset))
    report = validate_motion(valid_motion, _with_boxes(scenario, moved, keep_platform=False), robot)
    failed = _failed(report)
    if fails:
        # Feet sunk 12.5 mm into the top (offset 0.02) also bring the shank adapters within 1 cm of it.
        expected = {"foothold", "leg_clearance"} if top_offset > 0.0 else {"foothold"}
        assert set(failed) == expected and failed["foothold"] == tuple(range(60))
    else:
        assert report.valid, report.summary()


def test_foothold_respects_box_yaw(valid_motion, scenario, robot):
    platform = scenario.terrain.boxes[0]
    turned = dataclasses.replace(platform, size=(0.8, 0.93, 0.3), yaw=np.pi / 2)  # the same footprint
    assert validate_motion(valid_motion, _with_boxes(scenario, turned, keep_platform=False), robot).valid
    narrow = dataclasses.replace(platform, yaw=np.pi / 2)  # x in [-0.435, 0.365]: RF's new foothold is off
    report = validate_motion(valid_motion, _with_boxes(scenario, narrow, keep_platform=False), robot)
    assert _failed(report) == {"foothold": tuple(range(40, 60))}


@pytest.mark.parametrize("yaw", [0.1, -0.1, 0.25, -0.25])
def test_foothold_on_a_turned_platform_agrees_with_box_contains_xy(valid_motion, scenario, robot, yaw):
    platform = Box(center=(0.02, 0.04, -0.15), size=(0.84, 0.62, 0.3), yaw=yaw)
    report = validate_motion(valid_motion, _with_boxes(scenario, platform, keep_platform=False), robot)
    expected = tuple(
        i
        for i in range(valid_motion.n_samples)
        if not all(
            platform.contains_xy(valid_motion.foot_positions[i, k])
            for k in range(4)
            if valid_motion.contact[i, k]
        )
    )
    assert expected  # some feet leave the turned top face
    assert _failed(report) == {"foothold": expected}


def test_foothold_margin_setting(valid_motion, scenario, robot):
    # RF lands 2 cm inside the front edge.
    assert validate_motion(valid_motion, scenario, robot, ValidatorSettings(foothold_margin_m=0.015)).valid
    report = validate_motion(valid_motion, scenario, robot, ValidatorSettings(foothold_margin_m=0.025))
    assert _failed(report) == {"foothold": tuple(range(40, 60))}


def test_ground_counts_as_a_foothold_only_when_steppable(valid_motion, scenario, robot):
    flat = _with_boxes(scenario, ground_height=0.0, ground_steppable=True, keep_platform=False)
    assert validate_motion(valid_motion, flat, robot).valid
    pit = _with_boxes(scenario, ground_height=0.0, ground_steppable=False, keep_platform=False)
    report = validate_motion(valid_motion, pit, robot)
    assert _failed(report) == {"foothold": tuple(range(60))}
    entry = next(c for c in report.to_dict()["checks"] if c["name"] == "foothold")
    assert entry["n_failing"] == 60 and entry["failing_samples"] == list(range(50))
    assert entry["failing_times_s"][1] == pytest.approx(DT)


def test_com_outside_the_support_triangle_fails_com_margin_only(robot, scenario):
    motion = craft_motion(robot, base_shift=(0.0, 0.0))  # RF lifted without shifting the torso first
    report = validate_motion(motion, scenario, robot)
    assert _failed(report) == {"com_margin": tuple(range(20, 40))}
    assert report.min_com_margin_m < 0.02
    assert report.check("com_margin").worst == report.min_com_margin_m
    stricter = validate_motion(craft_motion(robot), scenario, robot, ValidatorSettings(com_margin_m=0.1))
    assert _failed(stricter) == {"com_margin": tuple(range(20, 40))}


def test_sliding_stance_foot_fails_stance_slip_only(robot, scenario):
    def drift(i):
        return 0.005 * (i - 40) / 19 if i >= 40 else 0.0

    motion = craft_motion(robot, lh_drift=drift)
    report = validate_motion(motion, scenario, robot)
    expected = tuple(i for i in range(60) if drift(i) > 2e-3)
    assert expected[0] > 40
    assert _failed(report) == {"stance_slip": expected}
    assert report.check("stance_slip").worst == pytest.approx(0.005, abs=1e-6)


def test_slip_is_measured_per_contact_interval(valid_motion, scenario, robot):
    # RF moves 5 cm while lifted (samples 20-39): a new contact interval starts at 40, so no slip.
    report = validate_motion(valid_motion, scenario, robot)
    assert report.check("stance_slip").worst < 1e-6
    contact = valid_motion.contact.copy()
    contact[20:40, RF] = True  # claiming RF bears weight while it moves
    report = validate_motion(_replace(valid_motion, contact=contact), scenario, robot)
    assert "stance_slip" in _failed(report)
    moved = np.linalg.norm(valid_motion.foot_positions[:, RF] - valid_motion.foot_positions[0, RF], axis=1)
    assert report.check("stance_slip").worst == pytest.approx(moved.max(), abs=1e-6)
    assert _failed(report)["stance_slip"] == tuple(int(i) for i in np.flatnonzero(moved > 2e-3))


def test_joint_beyond_its_limit_fails_joint_limits_only(valid_motion, scenario, robot):
    joints = valid_motion.joint_positions.copy()
    feet = valid_motion.foot_positions.copy()
    data = robot.create_data()
    for i in range(28, 32):  # RF is in the air
        joints[i, RF_HAA] = robot.joint_upper[RF_HAA] + 0.05
        q = robot.configuration(valid_motion.base_position[i], valid_motion.base_orientation[i], joints[i])
        feet[i] = robot.foot_positions(q, data)
    report = validate_motion(
        _replace(valid_motion, joint_positions=joints, foot_positions=feet), scenario, robot
    )
    assert _failed(report) == {"joint_limits": (28, 29, 30, 31)}
    assert report.check("joint_limits").worst == pytest.approx(0.05)
    assert "RF_HAA" in report.check("joint_limits").message


def _brute_force_torso_distances(robot, motion, scenario):
    """Every torso shape against every box and the ground, with no prefilter, at the samples and then
    at the midpoints between them (``library.validator.midpoints``): shape (2 N - 1,)."""
    q = motion.configurations(robot)
    q_mid, _ = midpoints(q, np.ones((len(q), 4), dtype=bool))
    return _brute_force_torso_distances_q(robot, np.concatenate([q, q_mid]), scenario)


def _failing_samples(distances, n, threshold=0.0):
    """The samples a check fails: where a sample, or the midpoint after it, is below the threshold."""
    below = np.flatnonzero(distances < threshold)
    return tuple(sorted({int(i) if i < n else int(i - n) for i in below}))


def _brute_force_torso_distances_q(robot, q, scenario):
    """Every torso shape against every box and the ground, with no prefilter, per configuration."""
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    obstacles = [
        (coal.Halfspace(np.array([0.0, 0.0, 1.0]), scenario.terrain.ground_height), coal.Transform3s())
    ]
    for box in scenario.terrain.boxes:
        obstacles.append((coal.Box(*box.size), coal.Transform3s(box.rotation, np.array(box.center))))
    distances = []
    for qi in q:
        base = pin.SE3(pin.Quaternion(qi[3:7]).toRotationMatrix(), qi[:3])
        best = np.inf
        for shape in robot.torso_shapes:
            pose = base * shape.placement_base
            tf = coal.Transform3s(pose.rotation, pose.translation)
            for geometry, obstacle_tf in obstacles:
                result.clear()
                best = min(best, coal.distance(shape.geometry, tf, geometry, obstacle_tf, request, result))
        distances.append(best)
    return np.array(distances)


def test_box_in_the_torso_fails_torso_collision_only(valid_motion, scenario, robot):
    # A thin obstacle behind the torso: clear at the start, hit while the torso is shifted back by 8 cm.
    obstacle = Box(center=(-0.60, 0.0, 0.5), size=(0.04, 0.3, 0.1), steppable=False)
    world = _with_boxes(scenario, obstacle)
    report = validate_motion(valid_motion, world, robot)
    failed = _failed(report)
    assert set(failed) == {"torso_collision"}
    samples = failed["torso_collision"]
    assert set(range(20, 40)) <= set(samples) and 0 not in samples and 59 not in samples
    assert samples == tuple(range(samples[0], samples[-1] + 1))
    distances = _brute_force_torso_distances(robot, valid_motion, world)
    assert samples == _failing_samples(distances, valid_motion.n_samples)
    assert report.min_torso_clearance_m == pytest.approx(distances.min(), abs=1e-9)
    assert "terrain.boxes[1]" in report.check("torso_collision").message


def test_torso_collision_of_tilted_torsos_agrees_with_brute_force(valid_motion, scenario, robot):
    rng = np.random.default_rng(7)
    n = 80
    rpy = rng.uniform(-0.6, 0.6, size=(n, 3))
    quaternions = np.array([pin.Quaternion(pin.rpy.rpyToMatrix(a)).coeffs() for a in rpy])
    positions = np.column_stack(
        [rng.uniform(-0.3, 0.3, n), rng.uniform(-0.2, 0.2, n), rng.uniform(0.1, 0.4, n)]
    )
    joints = np.tile(robot.standing_joint_positions, (n, 1))
    data = robot.create_data()
    feet = np.array(
        [
            robot.foot_positions(robot.configuration(p, o, j), data)
            for p, o, j in zip(positions, quaternions, joints, strict=True)
        ]
    )
    motion = _replace(
        valid_motion,
        t=np.arange(n) * DT,
        base_position=positions,
        base_orientation=quaternions,
        joint_positions=joints,
        contact=np.ones((n, 4), dtype=bool),
        foot_positions=feet,
    )
    pole = Box(center=(0.1, 0.05, 0.3), size=(0.05, 0.05, 0.6), yaw=0.4, steppable=False)
    world = _with_boxes(scenario, pole)
    report = validate_motion(motion, world, robot)
    distances = _brute_force_torso_distances(robot, motion, world)
    failing = _failing_samples(distances, n)
    assert 0 < len(failing) < n
    assert report.check("torso_collision").failing_samples == failing
    assert report.min_torso_clearance_m == pytest.approx(distances.min(), abs=1e-9)


def test_torso_clearance_setting_and_ground(valid_motion, scenario, robot):
    brute = _brute_force_torso_distances(robot, valid_motion, scenario)
    report = validate_motion(valid_motion, scenario, robot)
    assert report.min_torso_clearance_m == pytest.approx(brute.min(), abs=1e-6)
    settings = ValidatorSettings(torso_clearance_m=brute.min() + 0.01, torso_prefilter_m=1.0)
    strict = validate_motion(valid_motion, scenario, robot, settings)
    assert _failed(strict) == {
        "torso_collision": _failing_samples(brute, valid_motion.n_samples, brute.min() + 0.01)
    }
    sunk = _with_boxes(scenario, ground_height=0.45, keep_platform=False)  # the ground cuts the torso
    check = validate_motion(valid_motion, sunk, robot).check("torso_collision")
    assert check.failing_samples == tuple(range(60)) and "the ground" in check.message


@pytest.mark.parametrize(
    ("start", "ok"), [((0.05, 0, 0.5, 0), False), ((0, 0, 0.5, 0.05), False), ((0.005, 0, 0.505, 0.01), True)]
)
def test_start_pose(valid_motion, scenario, robot, start, ok):
    report = validate_motion(valid_motion, dataclasses.replace(scenario, start=BasePose(*start)), robot)
    assert _failed(report) == ({} if ok else {"start": (0,)})


@pytest.mark.parametrize(
    ("goal", "ok"),
    [((0.3, 0, 0.5, 0), False), ((0.02, 0, 0.5, 0.5), False), ((0.06, 0.0, 0.2, 0.09), True)],
)
def test_goal_pose(valid_motion, scenario, robot, goal, ok):
    world = dataclasses.replace(
        scenario, goal=Goal(BasePose(*goal), position_tolerance=0.05, yaw_tolerance=0.1)
    )
    report = validate_motion(valid_motion, world, robot)
    assert _failed(report) == ({} if ok else {"goal": (59,)})


def test_foot_positions_inconsistent_with_kinematics_fail_foot_positions_only(valid_motion, scenario, robot):
    feet = valid_motion.foot_positions.copy()
    feet[5:8, 0, 0] += 0.005
    report = validate_motion(_replace(valid_motion, foot_positions=feet), scenario, robot)
    assert _failed(report) == {"foot_positions": (5, 6, 7)}
    assert report.check("foot_positions").worst == pytest.approx(0.005, abs=1e-6)


def test_other_robot_fails_the_robot_check(valid_motion, scenario, robot):
    report = validate_motion(_replace(valid_motion, robot="spot"), scenario, robot)
    assert _failed(report) == {"robot": ()}
    assert "spot" in report.check("robot").message
    renamed = _replace(valid_motion, joint_names=("XX_HAA", *valid_motion.joint_names[1:]))
    report = validate_motion(renamed, scenario, robot)
    assert not report.valid
    assert [c.name for c in report.checks] == ["robot", "support", "start", "goal"]
    assert "not run" in report.check("robot").message
    assert "FAIL robot" in report.summary()


# --- speed ------------------------------------------------------------------------------------------------


def test_a_thousand_samples_validate_within_a_second(valid_motion, scenario, robot):
    n = 1000
    times = np.linspace(0.0, valid_motion.duration, n)
    samples = [valid_motion.sample(t) for t in times]
    data = robot.create_data()
    base = np.array([s.base_position for s in samples])
    orientation = np.array([s.base_orientation for s in samples])
    joints = np.array([s.joint_positions for s in samples])
    feet = np.array(
        [
            robot.foot_positions(robot.configuration(b, o, j), data)
            for b, o, j in zip(base, orientation, joints, strict=True)
        ]
    )
    # In contact between two samples only when in contact at both (the sample() flag is the earlier one's).
    later = np.minimum(np.searchsorted(valid_motion.t, times, side="left"), valid_motion.n_samples - 1)
    contact = np.array([s.contact for s in samples]) & valid_motion.contact[later]
    motion = _replace(
        valid_motion,
        t=times,
        base_position=base,
        base_orientation=orientation,
        joint_positions=joints,
        contact=contact,
        foot_positions=feet,
    )
    start = time.perf_counter()
    report = validate_motion(motion, scenario, robot)
    elapsed = time.perf_counter() - start
    assert report.n_samples == n
    assert report.valid, report.summary()
    assert elapsed < 1.0


# --- value classes and geometry ---------------------------------------------------------------------------


def test_support_margin_geometry():
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    assert support_margin(square, np.array([0.0, 0.0])) == pytest.approx(1.0)
    assert support_margin(square, np.array([0.5, 0.2])) == pytest.approx(0.5)
    assert support_margin(square, np.array([2.0, 0.0])) == pytest.approx(-1.0)
    assert support_margin(square, np.array([2.0, 2.0])) == pytest.approx(-np.sqrt(2.0))
    with_inner = np.vstack([square[:3], [[0.0, 0.0]]])  # the hull is the triangle of the first three
    assert len(convex_hull_xy(with_inner)) == 3
    assert support_margin(with_inner, np.array([-0.5, 0.5])) == pytest.approx(0.5)
    assert support_margin(with_inner, np.array([0.5, -0.5])) == pytest.approx(-np.sqrt(0.5))
    collinear = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert support_margin(collinear, np.array([1.0, 0.0])) == pytest.approx(0.0)
    assert support_margin(collinear, np.array([1.0, 0.3])) == pytest.approx(-0.3)


def test_value_classes_check_their_fields():
    with pytest.raises(ValueError):
        CheckResult("support", True, (3,), 2.0, "passed with failing samples")
    with pytest.raises(ValueError):
        CheckResult("support", False, (3, 1), 2.0, "unsorted samples")
    failing = CheckResult("support", False, (1,), 2.0, "x")
    with pytest.raises(ValueError):
        ValidationReport(True, (failing,), None, None, 3)
    with pytest.raises(ValueError):
        ValidationReport(False, (failing, failing), None, None, 3)
    with pytest.raises(ValueError):
        ValidationReport(False, (failing,), None, None, 3, sample_times_s=(0.0, 0.1))
    with pytest.raises(ValueError):
        ValidatorSettings(stance_slip_m=-1.0)
    with pytest.raises(ValueError):
        ValidatorSettings(torso_clearance_m=0.5, torso_prefilter_m=0.1)
    with pytest.raises(ValueError):
        ValidatorSettings(min_contact_feet=5)


def test_a_plate_passed_between_two_samples_fails_torso_collision_there(valid_motion, scenario, robot):
    # The torso jumps from 0.3 m to 0.9 m in one sample: clear of a plate at 0.65 m at both, not halfway.
    positions = np.array([[0.0, 0.0, 0.3], [0.0, 0.0, 0.9], [0.0, 0.0, 0.9]])
    quaternions = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    joints = np.tile(robot.standing_joint_positions, (3, 1))
    data = robot.create_data()
    feet = np.array(
        [
            robot.foot_positions(robot.configuration(p, o, j), data)
            for p, o, j in zip(positions, quaternions, joints, strict=True)
        ]
    )
    motion = _replace(
        valid_motion,
        t=np.arange(3) * DT,
        base_position=positions,
        base_orientation=quaternions,
        joint_positions=joints,
        contact=np.ones((3, 4), dtype=bool),
        foot_positions=feet,
    )
    plate = Box(center=(0.0, 0.0, 0.65), size=(0.3, 0.3, 0.02), steppable=False)
    world = _with_boxes(scenario, plate)
    check = validate_motion(motion, world, robot).check("torso_collision")
    distances = _brute_force_torso_distances(robot, motion, world)
    assert np.all(distances[:3] > 0.1) and distances[3] < 0.0  # clear at the samples, not halfway
    assert check.failing_samples == (0,)
    assert "the midpoint of samples 0 and 1" in check.message


# --- what a report was made for (the store takes a report only for its motion and scenario) -----------------


def test_a_report_names_the_motion_content_scenario_content_and_thresholds_it_was_made_with(
    valid_motion, scenario, robot
):
    from library.motion import motion_content_sha256

    loose = ValidatorSettings(com_margin_m=0.0)
    report = validate_motion(valid_motion, scenario, robot, loose)
    assert report.motion_sha256 == motion_content_sha256(valid_motion)
    assert report.scenario_sha256 == scenario.content_sha256 and len(report.scenario_sha256) == 64
    assert (
        report.settings == loose
        and validate_motion(valid_motion, scenario, robot).settings == ValidatorSettings()
    )
    assert set(report.to_dict()) & {"motion_sha256", "scenario_sha256", "settings"} == set()  # not stored
    in_memory = dataclasses.replace(scenario, content_sha256="", text=None)
    assert validate_motion(valid_motion, in_memory, robot).scenario_sha256 == ""


def test_a_report_refuses_a_digest_that_is_not_one(valid_motion, scenario, robot):
    report = validate_motion(valid_motion, scenario, robot)
    with pytest.raises(
        ValueError, match=r"ValidationReport\.motion_sha256: expected a sha256 hex digest or ''"
    ):
        dataclasses.replace(report, motion_sha256="abc")
    with pytest.raises(ValueError, match=r"ValidationReport\.settings: expected ValidatorSettings, got dict"):
        dataclasses.replace(report, settings={})
