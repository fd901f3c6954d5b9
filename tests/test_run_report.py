"""The typed run report (``controller/harness/report.py``): today's ``cairn.run/1`` JSON, read and written."""

from __future__ import annotations

import copy
import json

import pytest

from controller.errors import ControllerInputError
from controller.harness.failures import Failure, FailureKind
from controller.harness.report import RunReport, TimingStats, WallTimeShares

# A report as `cairn run --report` wrote it before the types (an MPC run that failed; values trimmed).
TODAY = {
    "format": "cairn.run/1",
    "scenario": "stepping_stones",
    "motions": ["stepping_stones"],
    "controller": "mpc",
    "disturbances": [
        {"kind": "push", "at": 12.0, "duration": 0.3, "force": [0.0, 150.0, 0.0]},
        {"kind": "latency", "delay": 0.03},
        {
            "kind": "sensor_noise",
            "base_position_std": 0.01,
            "base_orientation_std": 0.0,
            "base_linear_velocity_std": 0.0,
            "base_angular_velocity_std": 0.0,
            "joint_position_std": 0.0,
            "joint_velocity_std": 0.2,
            "seed": 3,
        },
    ],
    "success": False,
    "failure": "off_terrain",
    "failure_detail": "at t = 3.215 s foot LF_FOOT touched the pit floor at [1.0, 0.2, -0.6]",
    "sim_time_s": 3.215,
    "wall_time_s": 2.4812,
    "real_time_factor": 1.296,
    "goal_error": {"position_m": 2.1, "yaw_rad": 0.0123},
    "tracking": {"base_position_rmse_m": 0.01234, "foot_position_rmse_m": 0.02345},
    "leg_contacts": 3,
    "late_touchdowns": {"count": 12, "longest_s": 0.0325, "missed": 0},
    "timing": {
        "inverse_dynamics": {
            "rate_hz": 400,
            "solve_ms": {"p50": 0.4123, "p95": 0.6, "max": 1.2},
            "torque_limits_relaxed_ticks": 0,
        },
        "share_of_wall_time": {
            "mujoco": 0.2,
            "pinocchio": 0.05,
            "osqp": 0.15,
            "qp_build": 0.1,
            "controller": 0.4,
        },
        "mpc": {
            "rate_hz": 50.0,
            "horizon_s": 1.0,
            "intervals": 20,
            "iterations": 161,
            "solve_ms": {"p50": 3.1, "p95": 4.8, "max": 9.0},
            "linearize_build_ms": {"p50": 1.1, "p95": 1.5, "max": 2.0},
            "osqp_ms": {"p50": 2.0, "p95": 3.3, "max": 7.0},
            "osqp_share": 0.6421,
            "osqp_iterations_p50": 50.0,
            "failed_solves": 3,
            "rejected_solves": {"maximum iterations reached": 1, "primal infeasible": 2},
        },
    },
    "physics": {"timestep_s": 0.0005, "fall_height_m": 0.25, "settle_time_s": 1.0},
    "run_id": "0123456789ab",
}


def _success() -> dict:
    report = copy.deepcopy(TODAY)
    report.update(success=True, failure=None, failure_detail=None, disturbances=[])
    del report["timing"]["mpc"]
    del report["run_id"]
    report["batch"] = {"profile": "nominal", "seed": 2}
    report["motions"] = ["stepping_stones@3"]
    return report


def test_todays_json_reads_into_types_and_writes_back_exactly():
    report = RunReport.from_dict(TODAY)
    assert not report.success and report.failure_kind is FailureKind.OFF_TERRAIN
    assert report.failure == Failure(FailureKind.OFF_TERRAIN, TODAY["failure_detail"], None)
    assert report.timing.mpc is not None and report.timing.mpc.solve_ms == TimingStats(3.1, 4.8, 9.0)
    assert report.timing.share_of_wall_time.harness is None
    assert report.disturbances[0].kind == "push" and report.disturbances[0].force == (0.0, 150.0, 0.0)
    assert report.run_id == "0123456789ab" and report.batch is None
    written = report.to_dict()
    assert written == TODAY
    assert list(written) == list(TODAY)  # the same key order
    assert json.dumps(written, indent=1) == json.dumps(TODAY, indent=1)


def test_a_successful_batch_report_round_trips():
    data = _success()
    report = RunReport.from_dict(data)
    assert report.success and report.failure is None and report.failure_detail is None
    assert report.batch is not None and report.batch.seed == 2
    assert report.to_dict() == data


def test_round_trip_of_the_types_with_the_added_fields():
    data = copy.deepcopy(TODAY)
    data["failure_time_s"] = 3.215
    data["timing"]["share_of_wall_time"]["harness"] = 0.1
    data["timing"]["realtime"] = {
        "kept_up": True,
        "late_ticks": 4,
        "max_lag_s": 0.002,
        "sleep_share": 0.3,
        "startup_wait_s": 0.9,
    }
    data["timing"]["mpc"]["asynchronous"] = {
        "skipped_iterations": 2,
        "handover_ms": {"p50": 7.1, "p95": 9.5, "max": 12.0},
    }
    report = RunReport.from_dict(data)
    assert report.timing.mpc.asynchronous.skipped_iterations == 2
    assert report.failure is not None and report.failure.time_s == 3.215
    assert report.timing.realtime is not None and report.timing.realtime.kept_up
    assert RunReport.from_dict(report.to_dict()) == report
    assert report.to_dict() == data
    assert report.with_run_id("x").run_id == "x"
    moved = report.in_batch("stepping_stones@1", "push_lateral_light", 0)
    assert (
        moved.motions == ("stepping_stones@1",)
        and moved.to_dict()["batch"]["profile"] == "push_lateral_light"
    )


def test_failure_kinds_are_todays_strings():
    assert [kind.value for kind in FailureKind] == [
        "fell",
        "off_terrain",
        "body_contact",
        "goal_missed",
        "timeout",
        "controller_error",
    ]
    assert FailureKind("fell") is FailureKind.FELL and FailureKind.FELL == "fell"


def test_wall_time_shares_iterate_in_the_json_order():
    shares = WallTimeShares(0.1, 0.2, 0.3, 0.1, 0.2, harness=0.1)
    assert [k for k, _ in shares.items()] == [
        "mujoco",
        "pinocchio",
        "osqp",
        "qp_build",
        "controller",
        "harness",
    ]
    assert TimingStats.of_ms([]) == TimingStats(0.0, 0.0, 0.0)
    assert TimingStats.of_ms([1.0, 2.0, 3.0]).p50 == 2.0


def _broken(path: tuple, value: object) -> dict:
    data = copy.deepcopy(TODAY)
    target = data
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return data


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (("format",), "cairn.run/2", r"format: expected 'cairn\.run/1', got 'cairn\.run/2'"),
        (("success",), "yes", r"success: expected true or false, got 'yes'"),
        (("failure",), "tripped", r"failure: expected one of fell, off_terrain, .*, got 'tripped'"),
        (("failure",), None, r"failure: expected a failure kind when success is false"),
        (("sim_time_s",), "3 s", r"sim_time_s: expected a finite number, got '3 s'"),
        (("sim_time_s",), KeyError, r"sim_time_s: missing"),
        (("goal_error", "yaw_rad"), None, r"goal_error\.yaw_rad: expected a finite number, got None"),
        (("tracking",), [1, 2], r"tracking: expected an object, got \[1, 2\]"),
        (("leg_contacts",), -1, r"leg_contacts: expected an integer >= 0, got -1"),
        (("late_touchdowns", "missed"), 1.5, r"late_touchdowns\.missed: expected an integer >= 0, got 1\.5"),
        (
            ("timing", "inverse_dynamics", "solve_ms", "p95"),
            "fast",
            r"inverse_dynamics\.solve_ms\.p95: expected",
        ),
        (("timing", "share_of_wall_time", "osqp"), KeyError, r"share_of_wall_time\.osqp: missing"),
        (("timing", "mpc", "failed_solves"), True, r"timing\.mpc\.failed_solves: expected an integer >= 0"),
        (("timing", "mpc", "asynchronous"), {"skipped_iterations": 1}, r"asynchronous\.handover_ms: missing"),
        (("timing", "mpc", "rejected_solves"), [3], r"timing\.mpc\.rejected_solves: expected an object"),
        (
            ("timing", "mpc", "rejected_solves"),
            {"primal infeasible": -1},
            r"rejected_solves\.primal infeasible: expected an integer >= 0, got -1",
        ),
        (
            ("timing", "mpc", "rejected_solves"),
            {"primal infeasible": 2},
            r"rejected_solves: the counts add up to 2, expected failed_solves \(3\)",
        ),
        (("physics", "timestep_s"), KeyError, r"physics\.timestep_s: missing"),
        (("motions",), "stepping_stones", r"motions: expected a list of strings"),
        (
            ("disturbances",),
            [{"kind": "wind"}],
            r"disturbances\[0\]\.kind: expected one of push, .*, got 'wind'",
        ),
        (("disturbances",), [{"kind": "latency", "delay": 9.0}], r"disturbances\[0\]: expected a latency"),
        (("run_id",), 12, r"run_id: expected a string or null, got 12"),
    ],
)
def test_a_bad_report_raises_naming_the_key_and_what_was_expected(path, value, message):
    with pytest.raises(ControllerInputError, match=message):
        RunReport.from_dict(_broken(path, value))


def test_a_success_with_a_failure_and_a_non_object_are_refused():
    data = _success()
    data["failure"] = "fell"
    with pytest.raises(ControllerInputError, match="failure: expected null when success is true"):
        RunReport.from_dict(data)
    with pytest.raises(ControllerInputError, match="the report: expected an object"):
        RunReport.from_dict([TODAY])


def test_the_types_check_their_values():
    with pytest.raises(ControllerInputError, match=r"TimingStats\.p50: expected a finite number"):
        TimingStats(float("nan"), 0.0, 0.0)
    with pytest.raises(ControllerInputError, match="failure: expected one of"):
        Failure("slipped", "detail")  # type: ignore[arg-type]
    with pytest.raises(ControllerInputError, match="failure_time_s: expected a finite time"):
        Failure(FailureKind.FELL, "detail", float("inf"))


def test_a_report_from_before_rejected_solves_reads_with_none_given():
    data = copy.deepcopy(TODAY)
    del data["timing"]["mpc"]["rejected_solves"]
    mpc = RunReport.from_dict(data).timing.mpc
    assert mpc.failed_solves == 3 and mpc.rejected_solves == ()
