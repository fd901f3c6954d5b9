"""The offline-online gap disturbances (issue 14): start_offset, resample, time_scale, terrain_patch and
model_error.

Their fields are read (and refused) by key, drawn deterministically from a suite, resolved once, and applied:
the patch is in the simulated world only, the model error in MuJoCo only, the resampled motion is the
controller's input only, the faster motion everyone's, the start offset the simulated robot's.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from controller.harness.failures import SteppableTops
from controller.harness.run import SETTLE_TIME, START_OFFSET_CLEARANCE, _Loop, check_motion_fits
from controller.sim.disturbances import ResolvedDisturbances
from controller.sim.simulator import Simulator
from controller.sim.world import build_world, patch_geom_name
from library.motion import Motion, time_scaled, touchdown_footholds
from planner.pipeline import effective_settings, plan
from robots.rotations import yaw_of
from scenarios.disturbances import (
    ModelError,
    Resample,
    StartOffset,
    TerrainPatch,
    TimeScale,
)
from scenarios.errors import ScenarioError
from scenarios.profiles import GAP_SUITE, load_suite, packaged_suite_path, parse_suite, resolve_profile
from scenarios.reader import packaged_scenario_names, parse_scenario
from scenarios.terrain import Terrain

from .conftest import SCENARIOS

FLAT_TEXT = (SCENARIOS / "flat.toml").read_text()
HEADER = 'format = "cairn.disturbances/1"\n[[profiles]]\nname = "a"\n[[profiles.disturbances]]\n'
NEW_KINDS = {"start_offset", "resample", "time_scale", "terrain_patch", "model_error"}


def _flat_with(*tables: str):
    """flat.toml with ``[[disturbances]]`` tables appended (each the body of one table)."""
    text = FLAT_TEXT + "".join(f"\n[[disturbances]]\n{table}\n" for table in tables)
    return parse_scenario(text, source="<flat+>")


@pytest.fixture(scope="module")
def flat_motion(flat_scenario) -> Motion:
    return plan(flat_scenario, effective_settings(flat_scenario)).motion


@pytest.fixture(scope="module")
def held_motion(flat_motion) -> Motion:
    """The flat motion's first pose held for 1 s (0.04 s samples)."""
    n = 26
    first = lambda a: np.repeat(a[:1], n, axis=0)  # noqa: E731
    return dataclasses.replace(
        flat_motion,
        t=np.arange(n) * 0.04,
        base_position=first(flat_motion.base_position),
        base_orientation=first(flat_motion.base_orientation),
        joint_positions=first(flat_motion.joint_positions),
        contact=first(flat_motion.contact),
        foot_positions=first(flat_motion.foot_positions),
    )


# --- the scenario reader ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("table", "expected"),
    [
        ('kind = "start_offset"\nposition = [0.1, -0.2]\nyaw = 0.3', StartOffset((0.1, -0.2), 0.3)),
        ('kind = "start_offset"\nyaw = -0.8', StartOffset(yaw=-0.8)),
        ('kind = "resample"\ninterval = 0.25', Resample(0.25)),
        ('kind = "time_scale"\nfactor = 4', TimeScale(4.0)),
        (
            'kind = "terrain_patch"\ncenter = [1, 0, 0]\nsize = [0.3, 0.3, 2]\npitch = 0.5\nroll = -0.5',
            TerrainPatch((1.0, 0.0, 0.0), (0.3, 0.3, 2.0), pitch=0.5, roll=-0.5),
        ),
        (
            'kind = "model_error"\nmass_scale = 0.5\ncom_offset = [0.1, 0, -0.1]\ntorque_scale = 1.5',
            ModelError(0.5, (0.1, 0.0, -0.1), 1.5),
        ),
        ('kind = "model_error"', ModelError()),
    ],
)
def test_the_reader_accepts_each_kinds_fields(table, expected) -> None:
    (disturbance,) = _flat_with(table).disturbances
    assert disturbance == expected


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ('kind = "start_offset"\nposition = [0.51, 0]', "disturbances[0].position[0]"),
        ('kind = "start_offset"\nposition = [0, 0, 0]', "disturbances[0].position"),
        ('kind = "start_offset"\nyaw = 0.81', "disturbances[0].yaw"),
        ('kind = "start_offset"\nheading = 0.1', "disturbances[0].heading"),
        ('kind = "resample"\ninterval = 0.05', "disturbances[0].interval"),
        ('kind = "resample"\ninterval = 0.6', "disturbances[0].interval"),
        ('kind = "resample"', "disturbances[0].interval"),
        ('kind = "time_scale"\nfactor = 0.9', "disturbances[0].factor"),
        ('kind = "time_scale"\nfactor = 4.1', "disturbances[0].factor"),
        ('kind = "terrain_patch"\nsize = [0.3, 0.3, 0.1]', "disturbances[0].center"),
        ('kind = "terrain_patch"\ncenter = [0, 0, 0]\nsize = [0.3, 0, 0.1]', "disturbances[0].size[1]"),
        ('kind = "terrain_patch"\ncenter = [0, 0, 0]\nsize = [2.1, 1, 1]', "disturbances[0].size[0]"),
        ('kind = "terrain_patch"\ncenter = [0, 0, 0]\nsize = [1, 1, 1]\nyaw = 0.6', "disturbances[0].yaw"),
        (
            'kind = "terrain_patch"\ncenter = [0, 0, 0]\nsize = [1, 1, 1]\npitch = -0.6',
            "disturbances[0].pitch",
        ),
        ('kind = "terrain_patch"\ncenter = [0, 0, 0]\nsize = [1, 1, 1]\nroll = 0.6', "disturbances[0].roll"),
        ('kind = "model_error"\nmass_scale = 0.4', "disturbances[0].mass_scale"),
        ('kind = "model_error"\nmass_scale = 1.6', "disturbances[0].mass_scale"),
        ('kind = "model_error"\ncom_offset = [0, 0.11, 0]', "disturbances[0].com_offset[1]"),
        ('kind = "model_error"\ntorque_scale = 0', "disturbances[0].torque_scale"),
        ('kind = "model_error"\ntorque_scale = 1.6', "disturbances[0].torque_scale"),
    ],
)
def test_the_reader_refuses_a_bad_field_by_its_key(table, key) -> None:
    with pytest.raises(ScenarioError) as caught:
        _flat_with(table)
    assert caught.value.key == key


def test_the_gap_kinds_round_trip_through_the_writer_and_the_run_report() -> None:
    from controller.harness.report import _disturbance_from_dict
    from scenarios.writer import scenario_to_toml

    scenario = _flat_with(
        'kind = "start_offset"\nposition = [0.05, 0.02]',
        'kind = "resample"\ninterval = 0.2',
        'kind = "time_scale"\nfactor = 1.5',
        'kind = "terrain_patch"\ncenter = [1, 0, 0]\nsize = [0.3, 0.3, 0.06]\nyaw = 0.2',
        'kind = "model_error"\nmass_scale = 1.15',
    )
    assert parse_scenario(scenario_to_toml(scenario)).disturbances == scenario.disturbances
    assert (
        tuple(_disturbance_from_dict(d.to_dict(), "d") for d in scenario.disturbances)
        == scenario.disturbances
    )


# --- the suite reader and the draws -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "body",
    [
        'kind = "start_offset"\nposition = { horizontal = [0.05, 0.1] }\nyaw = { choice = [-0.1, 0.1] }',
        'kind = "terrain_patch"\ncenter = { foothold = "any" }\nsize = [0.3, 0.3, { uniform = [0.06, 0.1] }]',
        'kind = "model_error"\ncom_offset = { horizontal = [0.03, 0.03] }\nmass_scale = 0.9',
    ],
)
def test_the_suite_reader_accepts_the_new_draws(body) -> None:
    parse_suite(HEADER + body)


@pytest.mark.parametrize(
    ("body", "key"),
    [
        ('kind = "resample"\ninterval = 0.05', "profiles[0].disturbances[0].interval"),
        ('kind = "time_scale"\nfactor = { foothold = "any" }', "profiles[0].disturbances[0].factor"),
        ('kind = "terrain_patch"\ncenter = { foothold = "stone" }\nsize = [1, 1, 1]', None),
        ('kind = "terrain_patch"\ncenter = [{ foothold = "any" }, 0, 0]\nsize = [1, 1, 1]', None),
        ('kind = "start_offset"\nyaw = { horizontal = [0.1, 0.2] }', "profiles[0].disturbances[0].yaw"),
        ('kind = "model_error"\ntorque_scale = 2.0', "profiles[0].disturbances[0].torque_scale"),
    ],
)
def test_the_suite_reader_refuses_a_bad_value_or_draw(body, key) -> None:
    with pytest.raises(ScenarioError) as caught:
        parse_suite(HEADER + body)
    if key is not None:
        assert caught.value.key == key
    else:
        assert "center" in str(caught.value)


def test_a_drawn_profile_resolves_deterministically(flat_scenario, flat_motion) -> None:
    suite = parse_suite(
        HEADER
        + 'kind = "start_offset"\nposition = { horizontal = [0.05, 0.1] }\nyaw = { choice = [-0.1, 0.1] }\n'
        + '[[profiles.disturbances]]\nkind = "terrain_patch"\ncenter = { foothold = "any" }\n'
        + "size = [0.3, 0.3, { uniform = [0.06, 0.1] }]\nyaw = { uniform = [-0.5, 0.5] }\n"
    )
    profile = suite.get("a")
    footholds = touchdown_footholds(flat_motion)
    first = resolve_profile(profile, flat_scenario, 5, flat_motion.duration, footholds)
    assert first == resolve_profile(profile, flat_scenario, 5, flat_motion.duration, footholds)
    offset, patch = first
    assert 0.05 <= math.hypot(*offset.position) <= 0.1 and abs(offset.yaw) == 0.1
    # The patch is centred on a touchdown, at the planned terrain's height there (flat ground: 0).
    assert np.min(np.linalg.norm(footholds[:, :2] - patch.center[:2], axis=1)) == 0.0
    assert patch.center[2] == 0.0 and 0.06 <= patch.size[2] <= 0.1
    draws = {resolve_profile(profile, flat_scenario, seed, 22.4, footholds)[1].center for seed in range(8)}
    assert len(draws) > 3
    with pytest.raises(ScenarioError, match="footholds"):
        resolve_profile(profile, flat_scenario, 5, 22.4)


def test_touchdown_footholds_are_where_stances_begin(flat_motion, held_motion) -> None:
    footholds = touchdown_footholds(flat_motion)
    contact, feet = flat_motion.contact, flat_motion.foot_positions
    expected = [
        feet[k, f]
        for k in range(1, len(contact))
        for f in range(4)
        if contact[k, f] and not contact[k - 1, f]
    ]
    assert len(footholds) == len(expected) > 8 and footholds == pytest.approx(np.array(expected))
    assert touchdown_footholds(held_motion) == pytest.approx(held_motion.foot_positions[0])


# --- resolved once ------------------------------------------------------------------------------------------


def test_the_gap_kinds_resolve_once_and_combine_as_documented(flat_scenario) -> None:
    patch = TerrainPatch((1.0, 0.0, 0.0), (0.3, 0.3, 0.06))
    scenario = dataclasses.replace(
        flat_scenario,
        disturbances=(
            StartOffset((0.05, 0.0), 0.1),
            StartOffset((0.0, 0.02), -0.3),
            Resample(0.5),
            Resample(0.2),
            TimeScale(1.5),
            TimeScale(2.0),
            patch,
            ModelError(1.2, (0.01, 0.0, 0.0), 0.8),
            ModelError(1.1, (0.02, 0.0, 0.0), 0.5),
        ),
    )
    resolved = ResolvedDisturbances.resolve(scenario)
    assert resolved.start_offset_m == (0.05, 0.02) and resolved.start_yaw_offset_rad == pytest.approx(-0.2)
    assert resolved.resample_interval_s == 0.2  # the last one
    assert resolved.time_scale == 3.0
    assert resolved.patches == (patch,)
    assert resolved.mass_scale == pytest.approx(1.32) and resolved.torque_scale == pytest.approx(0.4)
    assert resolved.com_offset_m == pytest.approx((0.03, 0.0, 0.0))
    assert ResolvedDisturbances.resolve(flat_scenario) == ResolvedDisturbances()


# --- terrain_patch: the simulated world only, steppable -----------------------------------------------------


def test_the_simulated_world_has_the_patch_and_the_planners_terrain_does_not(robot, flat_scenario) -> None:
    patch = TerrainPatch((1.0, 0.2, 0.0), (0.4, 0.3, 0.08), yaw=0.2, pitch=0.1, roll=-0.05)
    scenario = dataclasses.replace(flat_scenario, disturbances=(patch,))
    world = build_world(robot, scenario)
    (geom,) = world.patch_geom_ids
    assert world.geom_name(int(geom)) == patch_geom_name(0) and world.is_terrain_geom(int(geom))
    assert world.mjmodel.geom_size[geom] == pytest.approx([0.2, 0.15, 0.04])
    assert world.mjmodel.geom_pos[geom] == pytest.approx(patch.center)
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, world.mjmodel.geom_quat[geom])
    assert rotation.reshape(3, 3) == pytest.approx(patch.rotation)
    # Not a box of the terrain, the planner's or the simulated one (the MPC is given the scenario's).
    assert world.terrain.boxes == () and scenario.terrain.boxes == ()
    assert world.patches == (patch,) and world.support_height_at(np.array([1.0, 0.2])) > 0.03
    assert scenario.terrain.height_at(np.array([1.0, 0.2])) == 0.0
    assert len(build_world(robot, flat_scenario).patch_geom_ids) == 0


def test_a_stance_foot_over_a_patch_is_on_a_steppable_top() -> None:
    pit = Terrain(ground_height=-0.6, ground_steppable=False, boxes=())
    patch = TerrainPatch((0.0, 0.0, 0.0), (0.4, 0.4, 0.1), pitch=0.3)
    feet = np.array([[0.0, 0.0, 0.05], [0.15, 0.1, 0.0], [0.5, 0.0, 0.0], [0.0, -0.3, 0.0]])
    stance = np.ones(4, dtype=bool)
    assert SteppableTops(pit).unsupported(feet, stance).tolist() == [True, True, True, True]
    assert SteppableTops(pit, (patch,)).unsupported(feet, stance).tolist() == [False, False, True, True]


@pytest.mark.parametrize("pitch", [0.0, 0.1])
def test_a_robot_standing_on_a_patch_touches_its_top_and_is_not_off_terrain(
    robot, held_motion, pitch
) -> None:
    """Every foot on one (tilted) patch over a pit: foot contacts on the patch's top face only."""
    feet = held_motion.foot_positions[0]
    centre = feet.mean(axis=0)
    scenario = parse_scenario(
        FLAT_TEXT.replace("ground_height = 0.0", "ground_height = -0.6").replace(
            "ground_steppable = true", "ground_steppable = false"
        )
        + f"""
[[disturbances]]
kind = "terrain_patch"
center = [{centre[0]}, {centre[1]}, -0.05]
size = [1.2, 0.9, 0.1]
pitch = {pitch}
"""
    )
    loop = _Loop(scenario, held_motion, "tracking", robot, None, None)
    for _ in range(80):  # 0.2 s
        assert loop.tick() is None
    report = loop.sim.contacts()
    assert report.foot_contacts and all(c.surface == "patch" and c.patch == 0 for c in report.foot_contacts)
    assert all(c.on_top_face for c in report.foot_contacts) and not report.foot_violations
    assert not loop.sim.contact_summary().foot_violation


# --- model_error: MuJoCo's robot only ----------------------------------------------------------------------


def test_model_error_scales_mujocos_mass_and_motors_not_the_controllers_model(robot, flat_scenario) -> None:
    pinocchio_mass = pin.computeTotalMass(robot.model)
    nominal = build_world(robot, flat_scenario)
    error = ModelError(mass_scale=1.15, com_offset=(0.03, -0.01, 0.0), torque_scale=0.8)
    world = build_world(robot, dataclasses.replace(flat_scenario, disturbances=(error,)))
    model = world.mjmodel
    assert float(model.body_mass.sum()) == pytest.approx(1.15 * float(nominal.mjmodel.body_mass.sum()))
    assert model.body_inertia[2] == pytest.approx(1.15 * nominal.mjmodel.body_inertia[2])
    base = world.base_body_id
    assert model.body_ipos[base] - nominal.mjmodel.body_ipos[base] == pytest.approx([0.03, -0.01, 0.0])
    assert model.actuator_gainprm[:, 0] == pytest.approx(0.8)
    assert model.actuator_forcerange == pytest.approx(0.8 * nominal.mjmodel.actuator_forcerange)
    assert model.actuator_ctrlrange == pytest.approx(nominal.mjmodel.actuator_ctrlrange)
    assert pin.computeTotalMass(robot.model) == pinocchio_mass  # the controllers' model is untouched
    assert float(nominal.mjmodel.body_mass.sum()) == pytest.approx(pinocchio_mass, abs=1e-9)


def test_weak_motors_deliver_the_scaled_torque(robot, flat_scenario, held_motion) -> None:
    world = build_world(
        robot, dataclasses.replace(flat_scenario, disturbances=(ModelError(torque_scale=0.5),))
    )
    sim = Simulator(world)
    sim.reset(held_motion.base_position[0], held_motion.base_orientation[0], held_motion.configuration(0)[7:])
    torques = np.linspace(-20.0, 20.0, 12)
    sim.step(torques)
    assert sim.applied_torques() == pytest.approx(0.5 * torques)


# --- resample, time_scale, start_offset: the run loop ------------------------------------------------------


def test_resample_gives_the_controller_coarse_samples_and_the_checks_the_original(robot, flat_motion) -> None:
    scenario = _flat_with('kind = "resample"\ninterval = 0.25')
    check_motion_fits(flat_motion, scenario, robot)
    loop = _Loop(scenario, flat_motion, "tracking", robot, None, None)
    given = loop.policy.reference
    duration = flat_motion.duration
    expected = [0.25 * k for k in range(int(duration / 0.25) + 1) if 0.25 * k < duration - 1e-9] + [duration]
    assert given.t.tolist() == pytest.approx(expected) and given.sample_interval_s == 0.25
    assert np.max(np.diff(given.t)) > 0.05  # beyond what the motion format allows
    order = [flat_motion.feet.index(name) for name in robot.foot_names]
    for k, time_s in enumerate(given.t):
        sample = flat_motion.sample(time_s)
        assert given.contact[k].tolist() == sample.contact[order].tolist()
        assert given.base_position[k] == pytest.approx(sample.base_position)
    # The checks (stance, recorded reference) and the robot's start keep the original motion.
    assert loop.track.reference is loop.reference and np.array_equal(loop.reference.t, flat_motion.t)
    assert loop.end_s == pytest.approx(duration + SETTLE_TIME)
    assert loop.sim.state().base_position[:2] == pytest.approx(flat_motion.base_position[0, :2])


def test_time_scale_shortens_the_runs_reference_by_the_factor(robot, flat_motion) -> None:
    scenario = _flat_with('kind = "time_scale"\nfactor = 2.0')
    loop = _Loop(scenario, flat_motion, "tracking", robot, None, None)
    assert loop.reference.duration == pytest.approx(flat_motion.duration / 2.0)
    assert loop.policy.reference is loop.reference and loop.track.reference is loop.reference
    assert loop.end_s == pytest.approx(flat_motion.duration / 2.0 + SETTLE_TIME)
    assert np.array_equal(loop.reference.t, flat_motion.t / 2.0)
    order = [flat_motion.feet.index(name) for name in robot.foot_names]
    for time_s in (1.0, 5.3, 11.1):
        assert (
            loop.reference.contact_at(time_s / 2.0).tolist()
            == flat_motion.sample(time_s).contact[order].tolist()
        )
    assert time_scaled(flat_motion, 1.0) is flat_motion


def test_start_offset_resets_the_simulated_torso_at_the_offset(robot, flat_motion) -> None:
    scenario = _flat_with('kind = "start_offset"\nposition = [0.1, -0.05]\nyaw = 0.3')
    check_motion_fits(flat_motion, scenario, robot)  # the motion still starts at the scenario's start
    loop = _Loop(scenario, flat_motion, "tracking", robot, None, None)
    state = loop.sim.state()
    first_yaw = yaw_of(flat_motion.base_orientation[0])
    c, s = math.cos(first_yaw), math.sin(first_yaw)
    expected_xy = flat_motion.base_position[0, :2] + np.array([0.1 * c + 0.05 * s, 0.1 * s - 0.05 * c])
    assert state.base_position[:2] == pytest.approx(expected_xy, abs=1e-9)
    assert yaw_of(state.base_quaternion_xyzw) == pytest.approx(first_yaw + 0.3, abs=1e-9)
    assert loop.sim.placement_offset_z == pytest.approx(START_OFFSET_CLEARANCE, abs=0.01)
    spheres = loop.sim.data.geom_xpos[loop.sim.world.foot_geom_ids]
    assert spheres[:, 2].min() - robot.foot_radius == pytest.approx(START_OFFSET_CLEARANCE, abs=1e-9)
    # The controller and the checks are given the motion as it was planned, not moved.
    assert np.array_equal(loop.reference.base_position, flat_motion.base_position)


# --- the offline-online gap suite ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def stones_motion(reference_scenario) -> Motion:
    return plan(reference_scenario, effective_settings(reference_scenario)).motion


def test_the_gap_suite_reads_and_every_profile_resolves_on_stepping_stones(
    reference_scenario, stones_motion
) -> None:
    path = packaged_suite_path(GAP_SUITE)
    suite = load_suite(path)
    assert "offline_online_gap" not in packaged_scenario_names()
    required = {
        "nominal",
        "start_offset_small",
        "start_offset_large",
        "resample_010",
        "resample_025",
        "resample_050",
        "time_scale_15",
        "time_scale_2",
        "time_scale_3",
        "wedge",
        "plate",
        "mass_plus",
        "mass_minus",
        "com_offset",
        "weak_motors",
        "offset_and_resample",
        "fast_and_heavy",
        "plate_and_offset",
    }
    assert required <= set(suite.names)
    assert {t["kind"] for p in suite.profiles for t in p.disturbances} == NEW_KINDS
    footholds = touchdown_footholds(stones_motion)
    terrain = reference_scenario.terrain
    for profile in suite.profiles:
        for seed in range(3):
            drawn = resolve_profile(profile, reference_scenario, seed, stones_motion.duration, footholds)
            assert drawn == resolve_profile(
                profile, reference_scenario, seed, stones_motion.duration, footholds
            )
            assert len(drawn) == len(profile.disturbances)
            resolved = ResolvedDisturbances.resolve(
                dataclasses.replace(reference_scenario, disturbances=drawn)
            )
            for patch in resolved.patches:  # under a foothold, on the stone it was planned on
                xy = np.array(patch.center[:2])
                assert np.min(np.linalg.norm(footholds[:, :2] - xy, axis=1)) < 1e-9
                assert (
                    patch.center[2] == terrain.height_at(xy) and terrain.height_at(xy) > terrain.ground_height
                )
    wedge = resolve_profile(suite.get("wedge"), reference_scenario, 0, 44.0, footholds)[0]
    assert 0.087 <= abs(wedge.pitch) <= 0.175  # 5 to 10 degrees
    plate = resolve_profile(suite.get("plate"), reference_scenario, 0, 44.0, footholds)[0]
    assert 0.03 <= plate.size[2] / 2 <= 0.05  # 3 to 5 cm above the planned surface
    large = resolve_profile(suite.get("start_offset_large"), reference_scenario, 1, 44.0, footholds)[0]
    assert 0.10 <= math.hypot(*large.position) <= 0.15 and 0.2 <= abs(large.yaw) <= 0.3
