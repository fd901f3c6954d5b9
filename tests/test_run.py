"""The closed loop in MuJoCo: the MPC and the tracking controller walk motions; failures are detected."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from cairn.cli import main
from controller.errors import ControllerInputError
from controller.harness.failures import FailureKind
from controller.harness.references import checked_reference
from controller.harness.report import RunReport
from controller.harness.run import check_motion_fits, run_motion
from library.errors import MotionMismatchError
from library.motion import Motion, save_motion
from library.service import free_loopback_port
from library.store import Library
from planner.pipeline import effective_settings, plan
from scenarios.disturbances import Payload, Push, StartOffset
from scenarios.profiles import apply_profile, load_suite
from scenarios.reader import parse_scenario
from scenarios.writer import scenario_to_toml

from .conftest import SCENARIOS
from .service_helpers import running_service

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def flat_motion(flat_scenario):
    return plan(flat_scenario, effective_settings(flat_scenario)).motion


@pytest.fixture(scope="module")
def reference_motion(reference_scenario):
    return plan(reference_scenario, effective_settings(reference_scenario)).motion


def _standing(motion: Motion, seconds: float) -> Motion:
    n = int(seconds / 0.04) + 1
    repeat = lambda a: np.repeat(a[:1], n, axis=0)  # noqa: E731
    return dataclasses.replace(
        motion,
        t=np.arange(n) * 0.04,
        base_position=repeat(motion.base_position),
        base_orientation=repeat(motion.base_orientation),
        joint_positions=repeat(motion.joint_positions),
        contact=repeat(motion.contact),
        foot_positions=repeat(motion.foot_positions),
    )


def test_the_tracking_controller_walks_the_reference_scenario(reference_scenario, reference_motion):
    report = run_motion(reference_scenario, reference_motion, "tracking").report
    assert report.success, report.failure_detail
    assert report.tracking.base_position_rmse_m <= 0.03
    assert report.to_dict()["format"] == "cairn.run/1" and report.controller == "tracking"


def test_standing_five_seconds_drifts_less_than_a_centimetre(flat_scenario, flat_motion):
    stand = _standing(flat_motion, 5.0)
    scenario = dataclasses.replace(
        flat_scenario, goal=dataclasses.replace(flat_scenario.goal, base=flat_scenario.start)
    )
    result = run_motion(scenario, stand)
    drift = np.linalg.norm(np.array(result.record.base_position)[-1] - stand.base_position[0])
    assert result.report.success and drift < 0.01


def test_a_realtime_run_solves_the_mpc_beside_the_loop_and_reports_it(flat_scenario, flat_motion):
    # Paced to wall time (6 s of standing), the run waits for the MPC's child to be ready (about 1 s), then
    # every iteration but the first (there is no solution yet) is solved in the child; a lockstep run has
    # no asynchronous timing (its report is as before).
    stand = _standing(flat_motion, 6.0)
    scenario = dataclasses.replace(
        flat_scenario, goal=dataclasses.replace(flat_scenario.goal, base=flat_scenario.start)
    )
    result = run_motion(scenario, stand, "mpc", realtime=True)
    report = result.report
    assert report.success, report.failure_detail
    mpc = report.timing.mpc
    assert mpc.asynchronous is not None and mpc.iterations > 10
    assert mpc.asynchronous.handover_ms.p50 > 0.0
    assert len(result.controller.stats.handover_s) == mpc.iterations - 1
    assert report.timing.realtime.startup_wait_s > 0.0
    assert result.controller._worker is None  # closed at the run's end
    assert "asynchronous" in report.to_dict()["timing"]["mpc"]
    lockstep = run_motion(scenario, stand, "mpc").report
    assert (
        lockstep.timing.mpc.asynchronous is None and "asynchronous" not in lockstep.to_dict()["timing"]["mpc"]
    )


def test_a_foot_planned_into_the_pit_ends_off_terrain(reference_scenario, reference_motion):
    # The world lacks the first left stone the motion steps on: the foot lands in the pit.
    text = scenario_to_toml(reference_scenario)
    boxes = text.split("[[terrain.boxes]]")
    world = parse_scenario("[[terrain.boxes]]".join(boxes[:2] + boxes[3:]), source="<no first stone>")
    report = run_motion(world, reference_motion).report
    assert report.failure_kind is FailureKind.OFF_TERRAIN, report.failure_detail


def test_a_box_in_the_torso_path_is_body_contact(flat_scenario, flat_motion):
    text = (
        scenario_to_toml(flat_scenario)
        + """
[[terrain.boxes]]
center = [1.0, 0.0, 0.62]
size = [0.3, 1.2, 0.2]
steppable = false
"""
    )
    report = run_motion(parse_scenario(text, source="<bar>"), flat_motion).report
    assert report.failure_kind is FailureKind.BODY_CONTACT, report


def test_a_truncated_motion_misses_the_goal(flat_scenario, flat_motion):
    half = int(len(flat_motion.t) * 0.4)
    short = dataclasses.replace(
        flat_motion,
        **{
            name: getattr(flat_motion, name)[:half]
            for name in (
                "t",
                "base_position",
                "base_orientation",
                "joint_positions",
                "contact",
                "foot_positions",
            )
        },
    )
    report = run_motion(flat_scenario, short).report
    assert report.failure_kind is FailureKind.GOAL_MISSED


def test_a_motion_for_another_start_is_refused(flat_scenario, flat_motion, robot, tmp_path):
    moved = dataclasses.replace(flat_scenario, start=dataclasses.replace(flat_scenario.start, x=0.5))
    with pytest.raises(MotionMismatchError, match=r"starts 0\.500 m"):
        check_motion_fits(flat_motion, moved, robot)
    path = tmp_path / "m.json"
    save_motion(flat_motion, path)
    toml = tmp_path / "moved.toml"
    toml.write_text(scenario_to_toml(moved))
    assert main(["run", str(toml), "--motion-file", str(path)]) == 2


def test_run_without_a_service_exits_2(capsys):
    port = free_loopback_port()
    assert (
        main(["run", "flat", "--motion", "flat", "--connect", f"tcp/127.0.0.1:{port}", "--timeout", "1"]) == 2
    )
    assert "no cairn service answered" in capsys.readouterr().err


def test_cli_writes_report_and_plot(tmp_path, flat_motion):
    path = tmp_path / "m.json"
    save_motion(_standing(flat_motion, 1.0), path)
    toml = tmp_path / "here.toml"
    original = (SCENARIOS / "flat.toml").read_text()
    scenario_text = original.replace("base = [2.0, 0.0, 0.5, 0.0]", "base = [0, 0, 0.5, 0]")
    toml.write_text(scenario_text)
    code = main(
        [
            "run",
            str(toml),
            "--motion-file",
            str(path),
            "--report",
            str(tmp_path / "r.json"),
            "--plot",
            str(tmp_path / "r.png"),
        ]
    )
    assert code == 0
    written = json.loads((tmp_path / "r.json").read_text())
    assert written["timing"]["mpc"]["rate_hz"] == 50  # the default
    assert RunReport.from_dict(written).to_dict() == written and len(written["run_id"]) == 12
    assert (tmp_path / "r.png").stat().st_size > 50_000  # with the MPC's horizons


def test_both_controllers_walk_the_step_up_and_down(robot):
    scenario = parse_scenario((SCENARIOS / "step_up_down.toml").read_text(), source="step_up_down.toml")
    motion = plan(scenario, effective_settings(scenario)).motion
    for controller in ("tracking", "mpc"):
        report = run_motion(scenario, motion, controller).report
        assert report.success, (controller, report.failure_detail)
        assert report.tracking.base_position_rmse_m <= 0.03


def test_an_unmodelled_heavy_payload_makes_the_robot_fall(flat_scenario, flat_motion):
    text = (
        scenario_to_toml(flat_scenario)
        + """
[[disturbances]]
kind = "payload"
mass = 150.0
offset = [0.0, 0.0, 0.1]
"""
    )
    report = run_motion(
        parse_scenario(text, source="<heavy>"), _standing(flat_motion, 3.0), "tracking"
    ).report
    assert report.failure_kind is FailureKind.FELL, report
    assert report.disturbances[0].kind == "payload"


def test_the_wrench_observer_holds_the_torso_up_under_a_payload(flat_scenario, flat_motion):
    # 10 kg, 10 cm behind and above the torso's origin: 98 N down and 9.8 N m nose-up about -y.
    scenario = dataclasses.replace(
        flat_scenario,
        goal=dataclasses.replace(flat_scenario.goal, base=flat_scenario.start),
        disturbances=(Payload(10.0, (-0.1, 0.0, 0.1)),),
    )
    stand = _standing(flat_motion, 4.0)
    sag = {}
    for observer in (True, False):
        result = run_motion(scenario, stand, "mpc", wrench_observer=observer)
        assert result.report.success, result.report.failure_detail
        last = result.record.t > result.record.t[-1] - 1.0  # the last second
        error = result.record.base_position[last, 2] - result.record.reference_base_position[last, 2]
        sag[observer] = -float(np.mean(error))
        if observer:
            wrench = result.report.external_wrench
            assert -115.0 < wrench.force_world[2] < -80.0, wrench
            assert -12.0 < wrench.torque_world[1] < -6.0, wrench
            assert RunReport.from_dict(result.report.to_dict()).external_wrench is not None
        else:
            assert result.report.external_wrench is None
    assert sag[True] < 0.005 and sag[False] > 0.015, sag


def test_the_reference_clock_waits_for_the_torso_and_the_run_ends_later(flat_scenario, flat_motion):
    # 12 cm behind the motion's start: the clock stops until the torso is within 10 cm, then slows.
    scenario = dataclasses.replace(flat_scenario, disturbances=(StartOffset((-0.12, 0.0), 0.0),))
    report = run_motion(scenario, flat_motion, "tracking").report
    clock = report.reference_clock
    assert report.success, report.failure_detail
    assert clock.stopped_s > 0.0 and clock.slowed_s >= clock.stopped_s and clock.final_lag_s > 0.0
    assert clock.max_torso_error_m >= 0.1 and not clock.lag_capped
    assert report.sim_time_s == pytest.approx(flat_motion.duration + 1.0 + clock.final_lag_s, abs=0.01)
    assert RunReport.from_dict(report.to_dict()).reference_clock == clock
    # Without the clock the motion marches on from the start: the run ends on time, no clock reported.
    marching = run_motion(scenario, flat_motion, "tracking", reference_clock=False).report
    assert marching.reference_clock is None and "reference_clock" not in marching.to_dict()
    assert marching.sim_time_s == pytest.approx(flat_motion.duration + 1.0, abs=0.01)


def test_cairn_run_ablations_turn_the_clock_and_the_observer_off(tmp_path, flat_motion):
    path = tmp_path / "m.json"
    save_motion(flat_motion, path)
    out = tmp_path / "r.json"
    args = ["run", "flat", "--motion-file", str(path), "--controller", "tracking", "--report", str(out)]
    assert main([*args, "--no-clock", "--no-observer"]) == 0
    document = json.loads(out.read_text())
    assert "reference_clock" not in document and "external_wrench" not in document
    assert main(args) == 0
    document = json.loads(out.read_text())
    assert (
        document["reference_clock"]["lag_capped"] is False
        and len(document["external_wrench"]["force_world"]) == 3
    )


def test_viewer_without_a_display_exits_2(monkeypatch, capsys, tmp_path, flat_motion):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    path = tmp_path / "m.json"
    save_motion(flat_motion, path)
    assert main(["run", "flat", "--motion-file", str(path), "--viewer"]) == 2
    assert "needs a display" in capsys.readouterr().err


def test_a_run_over_its_wall_time_limit_is_a_timeout(flat_scenario, flat_motion):
    report = run_motion(flat_scenario, flat_motion, "tracking", wall_time_limit=0.5).report
    assert report.failure_kind is FailureKind.TIMEOUT and report.sim_time_s < flat_motion.duration


def test_an_unsolvable_inverse_dynamics_is_a_controller_error(flat_scenario, flat_motion, monkeypatch):
    from controller.control.contact_model import ContactModel
    from controller.control.inverse_dynamics import WholeBodyController

    # Normal force bounds no foot can meet (ContactModel refuses them: set past its check).
    infeasible = ContactModel()
    object.__setattr__(infeasible, "f_min", 100.0)
    object.__setattr__(infeasible, "f_max", 50.0)
    monkeypatch.setattr(
        "controller.harness.run.WholeBodyController",
        lambda robot, gains=None, observer=None: WholeBodyController(
            robot, gains, contact_model=infeasible, observer=observer
        ),
    )
    report = run_motion(flat_scenario, flat_motion, "tracking").report
    assert report.failure_kind is FailureKind.CONTROLLER_ERROR and "QP" in report.failure_detail


def test_the_mpc_walks_the_reference_scenario_and_recovers_from_a_push(reference_scenario, reference_motion):
    nominal = run_motion(reference_scenario, reference_motion, "mpc").report
    assert nominal.success, nominal.failure_detail
    assert nominal.controller == "mpc"
    assert nominal.tracking.base_position_rmse_m <= 0.02
    mpc = nominal.timing.mpc
    assert mpc.rate_hz == 50 and mpc.intervals >= 20 and mpc.horizon_s == 1.0
    assert mpc.failed_solves == 0
    pushed = dataclasses.replace(
        reference_scenario, disturbances=(Push(at=12.0, duration=0.3, force=(0.0, 150.0, 0.0)),)
    )
    result = run_motion(pushed, reference_motion, "mpc")
    report = result.report
    assert report.success, report.failure_detail
    assert report.to_dict()["disturbances"] == [
        {"kind": "push", "at": 12.0, "duration": 0.3, "force": [0.0, 150.0, 0.0]}
    ]
    # The push moved the torso sideways (it happened), and the MPC brought it back.
    t = np.array(result.record.t)
    lateral = (
        np.array(result.record.base_position)[:, 1] - np.array(result.record.reference_base_position)[:, 1]
    )
    during = (t > 12.0) & (t < 13.0)
    assert np.abs(lateral[during]).max() > 0.01
    assert np.abs(lateral[t > 16.0]).max() < 0.02


@pytest.mark.parametrize(("profile", "seed"), [("sensor_noise", 1), ("latency_30ms", 0)])
def test_the_mpc_walks_the_reference_scenario_under_estimator_noise_or_latency(
    reference_scenario, reference_motion, profile, seed
):
    # Both failed before late touchdowns were handled and the gains scaled with the measurement's age.
    scenario = apply_profile(reference_scenario, load_suite().get(profile), seed, reference_motion.duration)
    report = run_motion(scenario, reference_motion, "mpc").report
    assert report.success, report.failure_detail
    late = report.late_touchdowns
    delay = sum(d.delay for d in report.disturbances if d.kind == "latency")
    # Every foot was down within 0.1 s of its scheduled touchdown, and no later than the estimate allows.
    # (The latency shows in the lateness, but a foot that lands a little early is seen less than the
    # delay late: the longest lateness can be just under the delay, 27.5 ms of 30 on one plan.)
    assert late.missed == 0 and 0.5 * delay <= late.longest_s < delay + 0.1


@pytest.mark.parametrize("rate", ["0", "-5", "fast", "1000"])
def test_a_bad_mpc_rate_exits_2(capsys, tmp_path, rate):
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "flat", "--motion-file", str(tmp_path / "m.json"), "--mpc-rate", rate])
    assert exit_info.value.code == 2
    assert "--mpc-rate" in capsys.readouterr().err


def test_the_recorded_reference_is_motion_reference_at(flat_motion, robot):
    from controller.control.reference import MotionReference
    from controller.harness.run import _ReferenceTrack

    reference = MotionReference(flat_motion, robot)
    track = _ReferenceTrack(reference)
    times = np.concatenate([[-0.1, 0.0, reference.t[3]], np.linspace(0.0, reference.duration + 0.5, 501)])
    base, feet = track.positions(times)
    for k, time_s in enumerate(times):
        sample = reference.at(float(time_s))
        np.testing.assert_array_equal(base[k], sample.base_position)  # bit for bit
        np.testing.assert_array_equal(feet[k], sample.foot_positions)
        np.testing.assert_array_equal(track.stance(float(time_s)), sample.contact)
        np.testing.assert_array_equal(track.base_position(float(time_s)), sample.base_position)


def test_steppable_tops_agree_with_the_terrains_own_test(reference_scenario):
    from controller.harness.failures import SteppableTops

    terrain = reference_scenario.terrain
    tops = SteppableTops(terrain)
    rng = np.random.default_rng(0)
    for _ in range(300):
        feet = np.column_stack([rng.uniform(-0.5, 3.8, 4), rng.uniform(-0.6, 0.6, 4), np.zeros(4)])
        stance = rng.random(4) < 0.75
        expected = [
            bool(stance[i]) and not any(box.contains_xy(feet[i]) for _, box in terrain.steppable_boxes())
            for i in range(4)
        ]
        assert tops.unsupported(feet, stance).tolist() == expected
    # A random walk: each foot's last box is tested first, and must not change the answer.
    feet = np.column_stack([rng.uniform(-0.5, 3.8, 4), rng.uniform(-0.6, 0.6, 4), np.zeros(4)])
    steppable = tops.steppable
    for _ in range(2000):
        feet = feet + rng.normal(0.0, 0.03, (4, 3))
        stance = rng.random(4) < 0.75
        expected = stance & ~terrain.footprints_contain(feet)[:, steppable].any(axis=1)
        assert tops.unsupported(feet, stance).tolist() == expected.tolist()
        assert tops.unsupported_feet(feet, stance) == expected.tolist()


# -- unchecked library motions are refused before anything is simulated ------------------------------------


def test_checked_reference_refuses_an_unchecked_entry_unless_allowed():
    entries = [
        {"name": "walk", "version": 1, "checked": True, "validated": True},
        {"name": "walk", "version": 3, "checked": False, "validated": True},
        {"name": "old", "version": 2, "validated": True},  # a service older than the checked flag
        {"name": "old_unknown", "version": 1, "validated": False},
        {"name": "walk", "version": 9, "checked": True, "validated": True, "robot": "go2"},  # another robot's
    ]
    for entry in entries[:4]:
        entry["robot"] = "anymal_c"
    assert checked_reference(entries, "walk@1", "anymal_c") == "walk@1"
    with pytest.raises(
        ControllerInputError, match=r"^motion walk@3 is unchecked: .* with --allow-unchecked$"
    ):
        checked_reference(entries, "walk", "anymal_c")  # the bare name is the latest version
    with pytest.raises(ControllerInputError, match="motion walk@3 is unchecked"):
        checked_reference(entries, "walk@3", "anymal_c")
    assert checked_reference(entries, "walk", "anymal_c", allow_unchecked=True) == "walk@3"
    assert checked_reference(entries, "old", "anymal_c") == "old@2"
    with pytest.raises(ControllerInputError, match="motion old_unknown@1 is unchecked"):
        checked_reference(entries, "old_unknown", "anymal_c")
    assert (
        checked_reference(entries, "nothing", "anymal_c") == "nothing"
    )  # fetching it reports the unknown motion
    assert checked_reference(entries, "walk@2", "anymal_c") == "walk@2"
    assert checked_reference(entries, "walk", "go2") == "walk@9"


def test_run_refuses_an_unchecked_library_motion_before_simulating(
    tmp_path, flat_motion, capsys, monkeypatch
):
    library_path = tmp_path / "lib.sqlite3"
    with Library(library_path) as library:
        library.store(flat_motion, name="walk")
        library.store(dataclasses.replace(flat_motion, scenario="elsewhere"), name="walk", unchecked=True)
    simulated: list[Motion] = []

    def no_simulation(scenario, motion, *args, **kwargs):
        simulated.append(motion)
        raise ControllerInputError("stopped before simulating")

    monkeypatch.setattr("controller.harness.run.run_motion", no_simulation)
    with running_service(library_path) as endpoint:
        code = main(["run", "flat", "--motion", "walk", "--connect", endpoint])
        err = capsys.readouterr().err
        assert code == 2 and simulated == []
        assert err.startswith("cairn run: error: motion walk@2 is unchecked: it was not found valid on its")
        assert err.endswith("or run it anyway with --allow-unchecked\n") and err.count("\n") == 1
        assert main(["run", "flat", "--motion", "walk@1", "--connect", endpoint]) == 2
        assert [m.scenario for m in simulated] == ["flat"]  # the checked version was fetched
        allowed = ["run", "flat", "--motion", "walk", "--connect", endpoint, "--allow-unchecked"]
        assert main(allowed) == 2
        assert [m.scenario for m in simulated] == ["flat", "elsewhere"]
    assert "stopped before simulating" in capsys.readouterr().err


@pytest.mark.parametrize(("reference", "what"), [("a b", "characters outside"), ("walk@0", "out of range")])
def test_a_bad_motion_reference_exits_2(capsys, reference, what):
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "flat", "--motion", reference])
    assert exit_info.value.code == 2
    assert what in capsys.readouterr().err


def test_a_failure_names_the_mpc_solutions_rejected_in_the_second_before_it():
    from controller.harness.failures import Failure, FailureKind
    from controller.harness.run import _with_rejections

    failure = Failure(FailureKind.BODY_CONTACT, "at t = 20.000 s the torso touched the box", 20.0)
    rejected = [(18.5, "maximum iterations reached"), (19.2, "maximum iterations reached")]
    rejected += [(19.4, "primal infeasible"), (19.6, "maximum iterations reached")]
    named = _with_rejections(failure, rejected)
    assert named.kind is failure.kind and named.time_s == 20.0
    assert named.detail == (
        "at t = 20.000 s the torso touched the box; the MPC rejected 3 solutions from t = 19.20 s, "
        "in the 1 s before (maximum iterations reached 2, primal infeasible 1)"
    )
    assert _with_rejections(failure, [(18.0, "primal infeasible")]) == failure  # none in the second before
    assert _with_rejections(Failure(FailureKind.FELL, "fell"), rejected).detail == "fell"  # no time
