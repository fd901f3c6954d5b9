"""The batch runner: a small grid writes every file, the same seeds give the same outcomes, locally and on a
Dask cluster of two worker processes; bad input exits 2."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cairn.cli import main
from library.service import free_loopback_port
from library.store import Library

from .conftest import scenario_text
from .process_helpers import alive, signal_and_wait, wait_for_spawned

SHORT = scenario_text(
    name="short_flat", goal="[0.4, 0, 0.5, 0]", ground="ground_height = 0.0\nground_steppable = true"
)
GRID = ["--profiles", "nominal,push_lateral_light", "--controllers", "mpc,tracking", "--seeds", "1"]
OUTCOME = ("scenario", "controller", "profile", "seed", "motion", "success", "failure", "sim_time_s")


@pytest.fixture
def short_scenario(tmp_path):
    path = tmp_path / "short_flat.toml"
    path.write_text(SHORT)
    return path


def _outcomes(out: Path) -> list[tuple]:
    with (out / "runs.csv").open() as handle:
        return [tuple(row[c] for c in OUTCOME) for row in csv.DictReader(handle)]


@pytest.mark.slow
def test_a_small_grid_writes_every_file_and_repeats(short_scenario, tmp_path, capsys):
    first, second = tmp_path / "first", tmp_path / "second"
    assert main(["batch", str(short_scenario), *GRID, "--jobs", "2", "--out", str(first)]) == 0
    assert "mpc: 2/2 runs succeeded" in capsys.readouterr().out
    reports = sorted(p.name for p in (first / "runs").iterdir())
    assert reports == [
        f"short_flat__{c}__{p}__seed0.json"
        for c in ("mpc", "tracking")
        for p in ("nominal", "push_lateral_light")
    ]
    for name in reports:
        report = json.loads((first / "runs" / name).read_text())
        assert report["format"] == "cairn.run/1" and report["motions"] == ["short_flat@1"]
        if "push_lateral_light" in name:
            assert report["disturbances"][0]["kind"] == "push"
    summary = (first / "summary.md").read_text()
    assert "| nominal | 1/1 (100 %) | 1/1 (100 %) |" in summary and "## Failures" in summary
    assert (first / "success.png").stat().st_size > 10_000
    # Again, into another folder, with one worker: the motion now comes from the library.
    assert main(["batch", str(short_scenario), *GRID, "--jobs", "1", "--out", str(second)]) == 0
    assert _outcomes(first) == _outcomes(second) and len(_outcomes(first)) == 4


@pytest.mark.slow
def test_the_same_grid_runs_on_a_dask_cluster(short_scenario, tmp_path):
    port = free_loopback_port()
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    scheduler = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--no-dashboard",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    workers = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_worker",
            f"tcp://127.0.0.1:{port}",
            "--nworkers",
            "2",
            "--nthreads",
            "1",
            "--no-dashboard",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    try:
        from distributed import Client

        with Client(f"tcp://127.0.0.1:{port}", timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        local, remote = tmp_path / "local", tmp_path / "remote"
        args = ["batch", str(short_scenario), *GRID, "--out"]
        assert main([*args, str(remote), "--scheduler", f"tcp://127.0.0.1:{port}"]) == 0
        assert "Dask scheduler" in (remote / "summary.md").read_text()
        assert main([*args, str(local), "--jobs", "2"]) == 0
        assert _outcomes(local) == _outcomes(remote)
    finally:
        for process in (workers, scheduler):
            process.terminate()
        for process in (workers, scheduler):
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--controllers", "mpc,pid"], "unknown controllers"),
        (["--seeds", "0"], "positive integer"),
        (["--jobs", "-1"], "positive integer"),
        (["--scheduler", "localhost:8786"], "tcp://HOST:PORT"),
        (["--profiles", "nominal,nominal"], "appears twice"),
    ],
)
def test_bad_arguments_exit_2(short_scenario, tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as exit_info:
        main(["batch", str(short_scenario), *args, "--out", str(tmp_path / "o")])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_bad_input_files_exit_2_before_anything_runs(short_scenario, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["batch", str(tmp_path / "nope.toml"), "--out", str(out)]) == 2
    assert "no scenario" in capsys.readouterr().err
    assert main(["batch", str(short_scenario), "--profiles", "hurricane", "--out", str(out)]) == 2
    assert "no profile 'hurricane'" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text('format = "cairn.disturbances/1"\n')
    assert main(["batch", str(short_scenario), "--disturbances", str(bad), "--out", str(out)]) == 2
    assert "no profiles" in capsys.readouterr().err
    assert not (out / "runs.csv").exists()


def test_an_unreachable_scheduler_exits_2(short_scenario, tmp_path, capsys):
    port = free_loopback_port()
    code = main(
        [
            "batch",
            str(short_scenario),
            "--profiles",
            "nominal",
            "--scheduler",
            f"tcp://127.0.0.1:{port}",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    assert code == 2 and "cannot reach the Dask scheduler" in capsys.readouterr().err
    with Library() as library:  # it failed before planning anything
        assert library.list() == []


def test_a_cell_scales_its_profile_to_the_scenarios_robot(reference_scenario, tmp_path):
    """The worker draws the suite's profile as the suite wrote it: for another robot than the suite's
    reference robot, its shoves are scaled by mass (a cell that dropped the reference robot shoved a
    16 kg Go2 with ANYmal C's forces)."""
    from controller.harness.batch import disturbed_scenario, grid_cells
    from library.motion import motion_to_json
    from robots.model import load_robot
    from scenarios.profiles import apply_profile, load_suite
    from scenarios.scaling import scaled_for_robot

    from .mpc_helpers import swing_motion

    go2 = scaled_for_robot(reference_scenario, "go2")
    motion = swing_motion(load_robot("go2"))
    profile = load_suite().get("push_lateral_medium")
    motions = {(go2.name, 0): (go2.text, f"{go2.name}@1", motion_to_json(motion))}
    (cell,) = grid_cells(motions, ["mpc"], [profile], [0], tmp_path, 60.0)
    (push,) = disturbed_scenario(cell, motion).disturbances
    (expected,) = apply_profile(go2, profile, 0, motion.duration).disturbances
    (written,) = apply_profile(reference_scenario, profile, 0, motion.duration).disturbances
    assert push == expected and abs(push.force[1]) < 0.5 * abs(written.force[1])


@pytest.mark.slow
@pytest.mark.timeout(180)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_a_running_batch_and_its_workers(short_scenario, tmp_path, signum):
    """Mid-run, SIGINT or SIGTERM ends the batch within 2 s with exit 130, and no worker is left running."""
    library = tmp_path / "library.sqlite3"
    env = {**os.environ, "CAIRN_LIBRARY": str(library)}
    command = [sys.executable, "-m", "cairn", "batch", str(short_scenario), *GRID, "--jobs", "2"]
    process = subprocess.Popen(
        [*command, "--out", str(tmp_path / "out")],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        for line in process.stdout:  # the grid has started once it says where it runs
            if "local worker processes" in line:
                break
        workers = wait_for_spawned(process, 2)
        time.sleep(1.0)  # the workers are importing or running their first cells
        code, stopped_s = signal_and_wait(process, signum)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    output = process.stdout.read()
    assert code == 130, output
    assert stopped_s < 2.0, stopped_s
    assert "interrupted" in output and "Traceback" not in output, output
    time.sleep(0.2)
    assert alive(workers) == []
