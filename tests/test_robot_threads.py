"""The shared robot model from several threads at once: the same results as from one thread.

``load_robot`` gives one model per process; its forward kinematics, centre of mass and the validator (which
also runs coal on the shared collision shapes) are run from several threads together, with a tiny switch
interval so that the threads interleave inside every computation, and compared with single-threaded results.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest

from library.validator import validate_motion
from robots.model import RobotModel, load_robot

THREADS = 6


@contextmanager
def _interleaved() -> Iterator[None]:
    """Makes the interpreter switch threads as often as it can, so that races show."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        yield
    finally:
        sys.setswitchinterval(before)


def _in_threads(work: Callable[[int], Any], n: int = THREADS) -> list[Any]:
    """Runs ``work(i)`` for ``i < n`` in ``n`` threads started together; their results in order."""
    barrier = threading.Barrier(n)

    def run(index: int) -> Any:
        barrier.wait()
        return work(index)

    with _interleaved(), ThreadPoolExecutor(max_workers=n) as pool:
        return list(pool.map(run, range(n)))


def _configurations(robot: RobotModel, count: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    configurations = []
    for _ in range(count):
        quaternion = rng.normal(size=4)
        joints = rng.uniform(robot.joint_lower, robot.joint_upper)
        configurations.append(
            robot.configuration(rng.uniform(-1, 1, 3), quaternion / np.linalg.norm(quaternion), joints)
        )
    return configurations


def test_forward_kinematics_and_the_centre_of_mass_agree_across_threads():
    robot = load_robot("anymal_c")
    per_thread = [_configurations(robot, 400, seed) for seed in range(THREADS)]
    expected = [[(robot.foot_positions(q), robot.center_of_mass(q)) for q in qs] for qs in per_thread]

    def work(index: int) -> list[tuple[np.ndarray, np.ndarray]]:
        return [(robot.foot_positions(q), robot.center_of_mass(q)) for q in per_thread[index]]

    for index, results in enumerate(_in_threads(work)):
        for (feet, com), (feet_1, com_1) in zip(results, expected[index], strict=True):
            assert np.array_equal(feet, feet_1) and np.array_equal(com, com_1)


def test_each_thread_has_its_own_data_and_the_model_is_shared():
    robot = load_robot("anymal_c")
    assert load_robot("anymal_c") is robot
    mine = robot.thread_data()
    assert robot.thread_data() is mine and robot.create_data() is not mine
    others = _in_threads(lambda _: id(robot.thread_data()))
    assert len(set(others)) == THREADS and id(mine) not in others


def test_a_result_is_a_copy_that_another_call_does_not_overwrite():
    robot = load_robot("anymal_c")
    first, second = _configurations(robot, 2, seed=99)
    feet = robot.foot_positions(first)
    kept = feet.copy()
    robot.foot_positions(second)
    assert np.array_equal(feet, kept)


@pytest.mark.slow
def test_the_validator_gives_the_same_report_from_several_threads(flat_scenario):
    from planner.pipeline import effective_settings, plan

    motion = plan(flat_scenario, effective_settings(flat_scenario)).motion
    expected = validate_motion(motion, flat_scenario).to_dict()
    reports = _in_threads(lambda _: validate_motion(motion, flat_scenario).to_dict(), n=4)
    assert all(report == expected for report in reports)
    assert expected["valid"] is True
