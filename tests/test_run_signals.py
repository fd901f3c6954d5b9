"""SIGINT and SIGTERM stop ``cairn run`` mid-run within 2 s, exit 130, its MPC child process stopped too."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from .conftest import scenario_text
from .process_helpers import alive, signal_and_wait, wait_for_spawned

WALK = scenario_text(
    name="walk_far", goal="[2.0, 0, 0.5, 0]", ground="ground_height = 0.0\nground_steppable = true"
)


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    folder = tmp_path_factory.mktemp("walk")
    scenario = folder / "walk_far.toml"
    scenario.write_text(WALK)
    motion = folder / "walk_far.json"
    done = subprocess.run(
        [sys.executable, "-m", "cairn", "plan", str(scenario), "--no-store", "--out", str(motion)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return scenario, motion


@pytest.mark.slow
@pytest.mark.timeout(180)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_a_realtime_run_and_its_mpc_process(walk, tmp_path, signum):
    scenario, motion = walk
    report = tmp_path / "report.json"
    command = [
        sys.executable,
        "-m",
        "cairn",
        "run",
        str(scenario),
        "--motion-file",
        str(motion),
        "--realtime",
    ]
    process = subprocess.Popen(
        [*command, "--realtime", "--report", str(report)],
        env={**os.environ, "CAIRN_LIBRARY": str(tmp_path / "library.sqlite3")},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        children = wait_for_spawned(process, 1)
        time.sleep(2.0)  # running
        assert process.poll() is None, "the run ended before the signal"
        code, stopped_s = signal_and_wait(process, signum)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    _, err = process.communicate()
    assert code == 130, err
    assert stopped_s < 2.0, stopped_s
    assert "cairn run: interrupted" in err and "Traceback" not in err, err
    assert not report.exists()  # an interrupted run is no result
    time.sleep(0.2)
    assert alive(children) == []
