"""The same scenario, seed and settings give a byte-identical motion on an idle and on a loaded machine.

Every search is bounded by work (OMPL validity checks, crawl-search expansions, IPOPT iterations), with
the wall clock only as an outer cap; this test plans while busy processes spin on every core.
"""

import json
import multiprocessing
import os
import time

import pytest

from library.motion import motion_to_dict
from planner.pipeline import effective_settings, plan

_MACHINE_DEPENDENT = ("timings_s", "planning_time_s")


def _spin(deadline: float) -> None:
    x = 0
    while time.monotonic() < deadline:
        x = (x * 1103515245 + 12345) % 2147483648


def _motion_bytes(result) -> bytes:
    document = motion_to_dict(result.motion)
    for key in _MACHINE_DEPENDENT:
        document["provenance"].pop(key)
    return json.dumps(document, sort_keys=True).encode()


@pytest.mark.slow
def test_a_plan_is_byte_identical_on_an_idle_and_a_loaded_machine(robot, step_up_down_scenario):
    settings = effective_settings(step_up_down_scenario, {"seed": 1})
    idle = plan(step_up_down_scenario, settings, robot=robot)
    context = multiprocessing.get_context("spawn")
    deadline = time.monotonic() + 120.0
    spinners = [
        context.Process(target=_spin, args=(deadline,), daemon=True) for _ in range(os.cpu_count() or 2)
    ]
    for spinner in spinners:
        spinner.start()
    try:
        time.sleep(0.5)  # the spinners are up
        loaded = plan(step_up_down_scenario, settings, robot=robot)
    finally:
        for spinner in spinners:
            spinner.terminate()
            spinner.join()
    assert loaded.stage_times_s["pose_path"] > 0.0
    assert _motion_bytes(loaded) == _motion_bytes(idle)
    assert [a.to_dict() for a in loaded.attempts] == [a.to_dict() for a in idle.attempts]
