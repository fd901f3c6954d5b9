"""``cairn demo``: the whole chain as separate processes (plan, serve, run), its report, its stage times."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_demo_plans_serves_and_runs_the_reference_scenario(tmp_path):
    out = tmp_path / "demo"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "cairn",
            "demo",
            "--no-video",
            "--out",
            str(out),
            "--library",
            str(tmp_path / "l.db"),
        ],
        env={**os.environ, "COLUMNS": "200"},
        capture_output=True,
        text=True,
        timeout=880,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    assert report["success"] is True and report["controller"] == "mpc", report["failure_detail"]
    assert sorted(p.name for p in out.iterdir()) == [
        "plan.png",
        "report.json",
        "run.png",
        "service.log",
        "stepping_stones.json",
    ]
    (stages,) = [line for line in done.stdout.splitlines() if line.startswith("stages: ")]
    assert "plan (the service started beside it)" in stages and "the closed loop" in stages, stages
    log = (out / "service.log").read_text()
    assert "up, library" in log and "stored stepping_stones@1" in log and "stopped" in log, log
