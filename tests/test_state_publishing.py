"""A run publishes its state over zenoh at 50 Hz, so another process can watch it."""

from __future__ import annotations

import dataclasses
import json
import threading

import numpy as np
import pytest
import zenoh

from cairn.cli import main
from library.service import zenoh_config
from library.store import Library
from planner.pipeline import effective_settings, plan
from scenarios.writer import scenario_to_toml

from .service_helpers import running_service

pytestmark = pytest.mark.slow


def test_the_controller_publishes_its_state_while_a_watcher_listens(tmp_path, flat_scenario):
    motion = plan(flat_scenario, effective_settings(flat_scenario)).motion
    n = 51  # 2 s standing at the start, 0.04 s apart
    stand = dataclasses.replace(
        motion,
        name="stand",
        t=np.arange(n) * 0.04,
        provenance={},
        **{
            key: np.repeat(getattr(motion, key)[:1], n, axis=0)
            for key in ("base_position", "base_orientation", "joint_positions", "contact", "foot_positions")
        },
    )
    here = dataclasses.replace(
        flat_scenario, goal=dataclasses.replace(flat_scenario.goal, base=flat_scenario.start)
    )
    library_path = tmp_path / "lib.sqlite3"
    with Library(library_path) as library:  # validated (and stored checked) on a scenario it fits
        library.store(stand, scenario_text=scenario_to_toml(here))
    scenario_path = tmp_path / "here.toml"
    scenario_path.write_text(scenario_to_toml(here))
    received: list[dict] = []
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        with lock:
            received.append({"key": str(sample.key_expr), **json.loads(sample.payload.to_string())})

    with running_service(library_path) as endpoint:
        watcher = zenoh.open(zenoh_config((), [endpoint], scouting=False, mode="client"))
        try:
            subscriber = watcher.declare_subscriber("cairn/controller/*/state", on_sample)
            code = main(
                [
                    "run",
                    str(scenario_path),
                    "--motion",
                    "stand",
                    "--connect",
                    endpoint,
                    "--report",
                    str(tmp_path / "r.json"),
                ]
            )
            subscriber.undeclare()
        finally:
            watcher.close()
    assert code == 0
    run_id = json.loads((tmp_path / "r.json").read_text())["run_id"]
    with lock:
        mine = [message for message in received if message["key"] == f"cairn/controller/{run_id}/state"]
    assert len(mine) >= 0.8 * 50 * 2.0  # 50 Hz over about 3 s of simulated time, some lost at the start
    assert {"t", "base_position", "base_orientation", "joint_positions", "contact"} <= set(mine[-1])
    times = [message["t"] for message in mine]
    assert np.all(np.diff(times) > 0) and np.median(np.diff(times)) == pytest.approx(0.02, abs=0.003)
