"""``controller.harness.sweep`` and the packaged push sweep: its points, its summary section and its plot."""

from __future__ import annotations

import hashlib
from collections import Counter

import pytest

from controller.harness.batch import summary_markdown, write_outputs
from controller.harness.sweep import SweepPoint, sweep_chart, sweep_markdown, sweep_point, sweep_points
from scenarios.profiles import SWEEP_SUITE, load_suite, packaged_suite_path, parse_suite

SWEEP_SHA256 = "518c7684c865860dc028a434696d3718586feeb40cffe7a627a88fdd39980f20"
"""The sweep as fixed before anything was measured on it (issue 26): a change would break the comparison."""


@pytest.fixture(scope="module")
def suite():
    return load_suite(packaged_suite_path(SWEEP_SUITE))


def test_the_sweep_is_the_file_fixed_before_measuring():
    assert hashlib.sha256(packaged_suite_path(SWEEP_SUITE).read_bytes()).hexdigest() == SWEEP_SHA256


def test_the_sweep_is_24_moments_of_8_steps_4_directions_and_2_strengths(suite):
    points = sweep_points(suite)
    assert len(points) == len(suite.profiles) == 192
    values = list(points.values())
    assert sorted({p.step for p in values}) == list(range(13, 21))
    assert sorted({round(p.phase, 6) for p in values}) == [0.0, 0.333333, 0.666667]
    assert sorted({p.heading_deg for p in values}) == [-90.0, 0.0, 90.0, 180.0]
    assert Counter(p.impulse_n_s for p in values) == {26.1: 96, 41.7: 96}  # 0.5 and 0.8 m/s of 52.13 kg
    assert {p.reference_robot for p in suite.profiles} == {"anymal_c"}


PUSH = '[[profiles.disturbances]]\nkind = "push"\n'
REST = "duration = 0.2\nforce = [1, 0, 0]\n"


def test_a_profile_is_a_sweep_point_only_as_one_fixed_push_at_a_step_time():
    text = 'format = "cairn.disturbances/1"\n' + "".join(
        f'[[profiles]]\nname = "{name}"\n{body}'
        for name, body in [
            ("fixed", PUSH + "at = { step = 2, phase = 0.5 }\nduration = 0.2\nforce = [0.0, -50.0, 0.0]\n"),
            ("seconds", PUSH + "at = 3.0\n" + REST),
            ("drawn", PUSH + "at = { step = { choice = [1, 2] }, phase = 0.5 }\n" + REST),
            ("nominal", "disturbances = []\n"),
        ]
    )  # fmt: skip
    suite = parse_suite(text)
    assert sweep_point(suite.get("fixed")) == SweepPoint(2, 0.5, -90.0, 10.0)
    assert [sweep_point(suite.get(n)) for n in ("seconds", "drawn", "nominal")] == [None, None, None]
    assert list(sweep_points(suite)) == ["fixed"] and sweep_points(None) == {}


def _rows(suite, fail_every: int) -> list[dict]:
    rows = []
    for i, profile in enumerate(suite.profiles):
        for controller in ("mpc", "tracking"):
            success = (i % fail_every != 0) or controller == "mpc"
            rows.append(
                {"scenario": "stepping_stones", "controller": controller, "profile": profile.name, "seed": 0,
                 "success": success, "failure": "" if success else "fell", "failure_detail": "",
                 "wall_time_s": 1.0, "real_time_factor": 1.0, "mpc_solve_p50_ms": "", "mpc_solve_p95_ms": "",
                 "motion": "m", "sim_time_s": 1.0, "goal_error_m": 0.0, "base_position_rmse_m": 0.0,
                 "report": ""}
            )  # fmt: skip
    return rows


def test_the_summary_counts_the_sweep_per_controller_strength_direction_and_phase(suite):
    rows = _rows(suite, fail_every=4)
    lines = sweep_markdown(rows, sweep_points(suite))
    assert lines[1] == "## Push sweep"
    assert "| mpc | 26.1 | 96/96 (100 %) |" in "\n".join(lines)
    tracking = [line for line in lines if line.startswith("| tracking | 41.7 |")]
    assert tracking and tracking[0].split(" | ")[2] == "72/96 (75 %)"  # every fourth profile failed
    assert "## Push sweep" in summary_markdown(rows, suite, {})
    assert sweep_markdown(rows, {}) == []


def test_a_batch_of_the_sweep_writes_the_polar_plot_and_another_does_not(suite, tmp_path):
    rows = _rows(suite, fail_every=3)
    paths = write_outputs(tmp_path, rows, suite, {})
    assert paths["sweep"].stat().st_size > 10_000
    assert not sweep_chart(rows, {}, tmp_path / "none.png") and not (tmp_path / "none.png").exists()
    other = tmp_path / "other"
    other.mkdir()
    assert "sweep" not in write_outputs(other, rows, None, {})
