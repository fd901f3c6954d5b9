"""Tests of controller.sim.simulator: standing, stepping, state conventions, contacts, pushes."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")  # before mujoco is first imported (by any module)

import numpy as np
import pinocchio as pin
import pytest

from controller.errors import ControllerInputError, SimulationError
from controller.sim.simulator import ContactReport, Simulator
from controller.sim.world import build_world
from controller.state import RobotState
from tests.conftest import make_scenario

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
KP, KD = 300.0, 8.0  # joint PD gains of the tests [N m/rad], [N m s/rad]


def pd_torques(robot, state: RobotState) -> np.ndarray:
    """Joint PD towards the standing posture (a test controller, not the project's)."""
    return KP * (robot.standing_joint_positions - state.joint_positions) - KD * state.joint_velocities


def stand(robot, simulator: Simulator, position=(0.0, 0.0, 0.6), **kwargs) -> RobotState:
    return simulator.reset(np.array(position), IDENTITY, robot.standing_joint_positions, **kwargs)


@pytest.fixture(scope="module")
def flat_world(robot, flat_scenario):
    return build_world(robot, flat_scenario)


def assert_summary_agrees(simulator: Simulator) -> None:
    """The per-tick contact summary gives the full report's verdicts (and the same normal forces)."""
    report, summary = simulator.contacts(), simulator.contact_summary()
    assert summary.torso_contact == bool(report.torso_contacts)
    assert summary.leg_contact == bool(report.leg_contacts)
    assert summary.foot_violation == bool(report.foot_violations)
    assert tuple(summary.feet_touching.tolist()) == report.feet_in_contact
    normal = np.zeros(4)
    for c in report.foot_contacts:
        normal[c.foot] += float(c.force @ c.normal)
    np.testing.assert_allclose(summary.foot_normal_force, normal, rtol=1e-12, atol=1e-9)


def test_standing_on_flat_ground_for_two_seconds(robot, flat_world) -> None:
    simulator = Simulator(flat_world)
    state = stand(robot, simulator)
    start = state.base_position.copy()
    reports: list[ContactReport] = []
    for tick in range(2000):
        state = simulator.step(pd_torques(robot, state))
        if tick % 100 == 99:
            reports.append(simulator.contacts())
    assert state.time == pytest.approx(2.0)
    assert state.base_position[2] > 0.45  # the torso stays up (a stiff PD sags ~2 cm)
    assert np.linalg.norm(state.base_position[:2] - start[:2]) < 0.01
    for report in reports:
        assert report.contacts, "the robot must stand on its feet"
        assert all(c.part == "foot" and c.surface == "ground" for c in report.contacts)
        assert report.feet_in_contact == (True, True, True, True)
        assert not report.torso_contacts and not report.leg_contacts and not report.foot_violations
    final = reports[-1]
    assert final.foot_forces.sum(axis=0) == pytest.approx([0.0, 0.0, robot.mass * 9.81], abs=1.0)
    assert all(c.normal == pytest.approx([0.0, 0.0, 1.0]) for c in final.contacts)


def test_reset_puts_the_lowest_foot_sphere_on_the_terrain(robot, flat_world) -> None:
    simulator = Simulator(flat_world)
    state = stand(robot, simulator, position=(0.3, -0.2, 0.9))
    sphere_bottoms = simulator.data.geom_xpos[flat_world.foot_geom_ids][:, 2] - robot.foot_radius
    assert sphere_bottoms.min() == pytest.approx(0.0, abs=1e-12)
    assert state.base_position == pytest.approx([0.3, -0.2, 0.9 + simulator.placement_offset_z])
    assert state.time == 0.0
    assert state.joint_positions == pytest.approx(robot.standing_joint_positions)
    assert np.all(state.v == 0.0)
    stand(robot, simulator, position=(0.0, 0.0, 0.3), clearance=0.02)  # feet start inside: lifted
    sphere_bottoms = simulator.data.geom_xpos[flat_world.foot_geom_ids][:, 2] - robot.foot_radius
    assert sphere_bottoms.min() == pytest.approx(0.02, abs=1e-12)


def test_state_is_in_pinocchio_conventions(robot, flat_world) -> None:
    simulator = Simulator(flat_world)
    rng = np.random.default_rng(3)
    quaternion = rng.normal(size=4)
    quaternion /= np.linalg.norm(quaternion)
    v = rng.normal(size=18)
    joints = robot.standing_joint_positions + rng.uniform(-0.1, 0.1, 12)
    state = simulator.reset(np.array([0.0, 0.0, 2.0]), quaternion, joints, v=v, place_on_terrain=False)
    assert state.q == pytest.approx(robot.configuration(np.array([0.0, 0.0, 2.0]), quaternion, joints))
    assert state.v == pytest.approx(v)
    rotation = pin.Quaternion(quaternion).toRotationMatrix()
    assert state.base_rotation == pytest.approx(rotation)
    assert state.base_linear_velocity_world == pytest.approx(rotation @ v[:3])
    assert state.base_angular_velocity_world == pytest.approx(rotation @ v[3:6])
    assert simulator.foot_positions() == pytest.approx(robot.foot_positions(state.q), abs=1e-12)
    with pytest.raises(ValueError):
        state.q[0] = 1.0  # read-only


def test_step_advances_time_by_n_timesteps(robot, flat_world) -> None:
    simulator = Simulator(flat_world)
    state = stand(robot, simulator)
    state = simulator.step(pd_torques(robot, state), n_substeps=7)
    assert state.time == pytest.approx(7 * flat_world.timestep)
    state = simulator.step(pd_torques(robot, state), n_substeps=3)
    assert state.time == pytest.approx(10 * flat_world.timestep)
    assert simulator.time == state.time
    for bad in (0, -1, 1.5):
        with pytest.raises(ControllerInputError, match="n_substeps"):
            simulator.step(np.zeros(12), n_substeps=bad)
    with pytest.raises(ControllerInputError):
        simulator.step(np.zeros(11))
    with pytest.raises(ControllerInputError):
        simulator.step(np.full(12, np.nan))


def test_torques_are_clamped_to_the_effort_limits(robot, flat_world) -> None:
    simulator = Simulator(flat_world)
    stand(robot, simulator)
    torques = np.linspace(-500.0, 500.0, 12)
    simulator.step(torques)
    assert simulator.applied_torques() == pytest.approx(
        np.clip(torques, -robot.effort_limit, robot.effort_limit)
    )


def test_lockstep_is_deterministic(robot, flat_world) -> None:
    finals = []
    for _ in range(2):
        simulator = Simulator(flat_world)
        state = stand(robot, simulator)
        for _ in range(300):
            state = simulator.step(pd_torques(robot, state), n_substeps=2)
        finals.append(np.concatenate([state.q, state.v]))
    assert np.array_equal(finals[0], finals[1])


def test_unstable_physics_raises(robot, flat_world, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo's default warning handler appends to ./MUJOCO_LOG.TXT
    simulator = Simulator(flat_world)
    v = np.zeros(18)
    v[6:] = 1e12
    stand(robot, simulator, position=(0.0, 0.0, 1.0), v=v, place_on_terrain=False)
    with pytest.raises(SimulationError, match="unstable"):
        for _ in range(10):
            simulator.step(np.zeros(12))


# --- contact classification ---------------------------------------------------------------------------------


def settle_into_contact(robot, simulator: Simulator, position, depth: float = 0.001) -> None:
    """Puts the lowest foot on the terrain, then lowers the robot by ``depth`` so that contact is active."""
    state = stand(robot, simulator, position=position)
    stand(robot, simulator, position=state.base_position - [0.0, 0.0, depth], place_on_terrain=False)


def test_torso_on_a_box_is_detected(robot) -> None:
    # An obstacle under the torso, its top 1 cm above the torso's underside when the feet are on the ground.
    scenario = make_scenario(
        ground="ground_height = 0.0\nground_steppable = true",
        boxes="[[terrain.boxes]]\ncenter = [0.0, 0.0, 0.36]\nsize = [0.2, 0.1, 0.2]\nsteppable = false\n",
        start="[0, 0, 0.55, 0]",
    )
    world = build_world(robot, scenario)
    simulator = Simulator(world)
    state = stand(robot, simulator)
    assert state.base_position[2] - 0.09 < 0.46  # the torso's underside is below the box top
    report = simulator.contacts()
    assert report.torso_contacts
    assert all(c.surface == "box" and c.box == 0 and c.robot_body == "base" for c in report.torso_contacts)
    assert all(c.normal[2] > 0.9 for c in report.torso_contacts)  # the box pushes the torso up
    assert_summary_agrees(simulator)


def test_foot_on_a_non_steppable_box(robot) -> None:
    flat = build_world(robot, make_scenario(ground="ground_height = 0.0\nground_steppable = true"))
    probe = Simulator(flat)
    stand(robot, probe)
    lf = probe.data.geom_xpos[flat.foot_geom_ids[0]]
    box = (
        f"[[terrain.boxes]]\ncenter = [{lf[0]:.4f}, {lf[1]:.4f}, 0.025]\n"
        "size = [0.2, 0.2, 0.05]\nsteppable = false\n"
    )
    world = build_world(
        robot, make_scenario(ground="ground_height = 0.0\nground_steppable = true", boxes=box)
    )
    simulator = Simulator(world)
    settle_into_contact(robot, simulator, (0.0, 0.0, 0.6))
    report = simulator.contacts()
    assert report.feet_in_contact == (True, False, False, False)  # the other feet hang 5 cm above the ground
    (contact,) = report.foot_contacts
    assert contact.foot == 0 and contact.robot_geom == "LF_FOOT_sphere"
    assert contact.surface == "box" and contact.box == 0
    assert not contact.steppable and contact.on_top_face
    assert report.foot_violations == (contact,)
    assert_summary_agrees(simulator)


def test_foot_on_the_side_of_a_steppable_box_is_off_its_top(robot) -> None:
    flat = build_world(robot, make_scenario(ground="ground_height = 0.0\nground_steppable = true"))
    probe = Simulator(flat)
    stand(robot, probe)
    lf = probe.data.geom_xpos[flat.foot_geom_ids[0]]
    # A tall steppable box whose -x face touches the LF sphere 1 mm deep, at the sphere's height.
    x = lf[0] + robot.foot_radius - 0.001 + 0.1
    box = f"[[terrain.boxes]]\ncenter = [{x:.5f}, {lf[1]:.4f}, 0.1]\nsize = [0.2, 0.2, 0.2]\n"
    world = build_world(
        robot, make_scenario(ground="ground_height = 0.0\nground_steppable = true", boxes=box)
    )
    simulator = Simulator(world)
    settle_into_contact(robot, simulator, (0.0, 0.0, 0.6))
    report = simulator.contacts()
    side = [c for c in report.foot_contacts if c.surface == "box"]
    assert side and all(c.foot == 0 and c.steppable and not c.on_top_face for c in side)
    assert all(c.normal[0] < -0.9 for c in side)  # the face pushes the foot back (-x)
    assert set(report.foot_violations) == set(side)
    assert_summary_agrees(simulator)


def test_feet_on_the_pit_floor(robot) -> None:
    world = build_world(robot, make_scenario())  # no boxes; the ground at -0.6 m is a pit
    simulator = Simulator(world)
    settle_into_contact(robot, simulator, (0.0, 0.0, 0.0))
    report = simulator.contacts()
    assert report.feet_in_contact == (True, True, True, True)
    assert all(c.surface == "ground" and not c.steppable for c in report.foot_contacts)
    assert len(report.foot_violations) == len(report.foot_contacts)
    assert_summary_agrees(simulator)


def test_leg_contacts_are_counted_separately(robot) -> None:
    flat_text = "ground_height = 0.0\nground_steppable = true"
    probe = Simulator(build_world(robot, make_scenario(ground=flat_text)))
    stand(robot, probe)
    knee = probe.data.xpos[probe.world.mjmodel.body("LF_SHANK").id]
    # A small obstacle just under the LF knee drive (a cylinder of radius 5 cm about the knee axis).
    box = (
        f"[[terrain.boxes]]\ncenter = [{knee[0]:.4f}, {knee[1]:.4f}, {knee[2] - 0.09:.4f}]\n"
        "size = [0.06, 0.06, 0.1]\n"
    )
    simulator = Simulator(build_world(robot, make_scenario(ground=flat_text, boxes=box)))
    settle_into_contact(robot, simulator, (0.0, 0.0, 0.6))
    report = simulator.contacts()
    assert report.leg_contacts
    assert all(c.part == "leg" and c.robot_body in ("LF_THIGH", "LF_SHANK") for c in report.leg_contacts)
    assert all(c.surface == "box" and c.box == 0 and c.steppable for c in report.leg_contacts)
    assert not report.torso_contacts
    assert report.feet_in_contact == (True, True, True, True)
    assert_summary_agrees(simulator)


# --- pushes -------------------------------------------------------------------------------------------------


def test_apply_base_force_changes_the_momentum_by_the_impulse(robot, flat_world) -> None:
    simulator = Simulator(flat_world)
    state = stand(robot, simulator, position=(0.0, 0.0, 3.0), place_on_terrain=False)  # in the air
    pin_data = robot.model.createData()

    def com_velocity(s: RobotState) -> np.ndarray:
        pin.centerOfMass(robot.model, pin_data, s.q, s.v)
        return np.array(pin_data.vcom[0])

    before = com_velocity(state)
    force = np.array([40.0, 80.0, 0.0])
    simulator.apply_base_force(force, duration=0.1)
    for _ in range(200):  # the push lasts 100 of these 200 steps
        state = simulator.step(pd_torques(robot, state))
    change = com_velocity(state) - before
    gravity = np.array([0.0, 0.0, -9.81 * 0.2])
    assert change == pytest.approx(force * 0.1 / robot.mass + gravity, abs=1e-3)
    assert state.base_linear_velocity_world[:2] @ force[:2] > 0.0
    with pytest.raises(ControllerInputError):
        simulator.apply_base_force(force, duration=0.0)


def test_push_while_standing_moves_the_torso_sideways(robot, flat_world) -> None:
    simulator = Simulator(flat_world)
    state = stand(robot, simulator)
    for _ in range(300):
        state = simulator.step(pd_torques(robot, state))
    simulator.apply_base_force(np.array([0.0, 150.0, 0.0]), duration=0.05)
    for _ in range(50):
        state = simulator.step(pd_torques(robot, state))
    velocity = state.base_linear_velocity_world
    assert velocity[1] > 0.05 and abs(velocity[1]) > abs(velocity[0])


def test_foot_contact_is_sensed_for_feet_that_bear_weight(robot, flat_world) -> None:
    simulator = Simulator(flat_world)
    state = stand(robot, simulator, clearance=0.05)  # every foot 5 cm up
    assert state.foot_contact.tolist() == [False] * 4
    for _ in range(600):
        state = simulator.step(pd_torques(robot, state))
    assert state.foot_contact.tolist() == [True] * 4  # landed, standing
    forces = simulator.contacts().foot_forces
    assert np.all(forces[:, 2] > 10.0)


def test_sim_state_checks_the_foot_contact_shape() -> None:
    q = np.zeros(19)
    q[6] = 1.0
    with pytest.raises(ValueError, match="foot_contact"):
        RobotState(time=0.0, q=q, v=np.zeros(18), foot_contact=np.zeros(3, dtype=bool))
    state = RobotState(time=0.0, q=q, v=np.zeros(18), foot_contact=[1, 0, 0, 1])
    assert state.foot_contact.dtype == bool and not state.foot_contact.flags.writeable


def test_the_contact_report_is_computed_once_per_state(robot, flat_world) -> None:
    simulator = Simulator(flat_world)
    state = stand(robot, simulator)
    first = simulator.contacts()
    assert simulator.contacts() is first
    simulator.step(pd_torques(robot, state))
    second = simulator.contacts()
    assert second is not first and second.time > first.time
    stand(robot, simulator)
    assert simulator.contacts().time == 0.0


def test_steps_without_a_push_in_c_equal_the_python_loop(robot, flat_world, monkeypatch) -> None:
    # mj_step(nstep=n) when no push acts on the steps; the same states, bit for bit, as one call per step.
    def run(simulator: Simulator) -> list[np.ndarray]:
        state = stand(robot, simulator)
        simulator.apply_base_force(np.array([0.0, 80.0, 0.0]), duration=0.0123)  # ends mid-call
        states = []
        for _ in range(60):
            state = simulator.step(pd_torques(robot, state), 5)
            if len(states) % 20 == 0:
                assert_summary_agrees(simulator)
            states.append(np.concatenate([simulator.data.qpos, simulator.data.qvel]))
        return states

    fast = run(Simulator(flat_world))
    monkeypatch.setattr(Simulator, "_pushes_touch", lambda self, n: True)  # always the Python loop
    slow = run(Simulator(flat_world))
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_array_equal(a, b)
    assert np.abs(fast[10][1] - fast[0][1]) > 1e-4  # the push moved the torso


def test_state_conversion_fast_path_equals_the_checked_conversions(robot, flat_world) -> None:
    simulator = Simulator(flat_world)
    state = stand(robot, simulator)
    for _ in range(20):
        state = simulator.step(pd_torques(robot, state), 5)
    qpos, qvel = simulator.data.qpos, simulator.data.qvel
    q, v = flat_world.pin_state_from_mj(qpos, qvel)
    np.testing.assert_array_equal(q, flat_world.pin_from_mj_q(qpos))
    np.testing.assert_array_equal(v, flat_world.pin_from_mj_v(qpos, qvel))
    feet = simulator.foot_positions()
    data, height = simulator.data, robot.foot_sphere_height
    expected = [
        data.geom_xpos[g] - height * data.geom_xmat[g].reshape(3, 3)[:, 2] for g in flat_world.foot_geom_ids
    ]
    np.testing.assert_array_equal(feet, np.array(expected))
