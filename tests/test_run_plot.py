"""The picture of a run (``controller/harness/plot.py``): planned against executed, and the MPC's horizons."""

from __future__ import annotations

import dataclasses

import pytest

from controller.harness.plot import _moments, plot_run
from controller.harness.run import run_motion
from scenarios.disturbances import Push

from .conftest import make_scenario
from .mpc_helpers import swing_motion

pytestmark = pytest.mark.slow


def test_an_mpc_run_plots_its_horizons_after_the_push(robot, tmp_path):
    scenario = make_scenario(ground="ground_height = 0.0\nground_steppable = true", goal="[0, 0, 0.5, 0]")
    scenario = dataclasses.replace(
        scenario, disturbances=(Push(at=2.0, duration=0.2, force=(0.0, 60.0, 0.0)),)
    )
    motion = swing_motion(robot)
    result = run_motion(scenario, motion, "mpc")
    assert result.report.success, result.report.failure_detail
    moments = _moments(result.controller, scenario)
    assert 1 <= len(moments) <= 4
    assert any(2.0 <= m.t0 <= 2.6 for m in moments)  # one just after the push
    path = plot_run(motion, result.record, scenario, tmp_path / "run.png", mpc=result.controller)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 50_000
