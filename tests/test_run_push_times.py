"""A push at a step time runs at the moment of the executed motion's contact schedule it names."""

from __future__ import annotations

import dataclasses

import pytest

from controller.errors import ControllerInputError
from controller.harness.run import run_motion
from controller.sim.disturbances import ResolvedDisturbances
from scenarios.disturbances import Push, TimeScale
from scenarios.step_time import StepTime

from .conftest import PLATFORM, make_scenario
from .mpc_helpers import swing_motion


@pytest.fixture(scope="module")
def motion(robot):
    return swing_motion(robot)  # one step: foot 1 lifts at 1.02 s (the first sample out of contact); 3 s


def _scenario(motion, *disturbances):
    scenario = make_scenario(boxes=PLATFORM, start="[0, 0, 0.5, 0]", goal="[0, 0, 0.5, 0]")
    first = motion.base_position[0]
    start = dataclasses.replace(scenario.start, x=float(first[0]), y=float(first[1]), z=float(first[2]))
    goal = dataclasses.replace(scenario.goal, base=start)
    return dataclasses.replace(scenario, start=start, goal=goal, disturbances=disturbances)


@pytest.mark.parametrize("factor", [1.0, 1.5])
def test_the_report_records_the_push_at_its_moment_of_the_executed_motion(robot, motion, factor):
    push = Push(StepTime(0, 0.5), 0.1, (0.0, 20.0, 0.0))
    extra = () if factor == 1.0 else (TimeScale(factor),)
    report = run_motion(_scenario(motion, push, *extra), motion, "tracking", robot=robot).report
    (recorded,) = [d for d in report.disturbances if isinstance(d, Push)]
    lift_off, end = 1.02 / factor, motion.duration / factor
    assert recorded.at == pytest.approx(lift_off + 0.5 * (end - lift_off))
    assert recorded.duration == 0.1 and recorded.force == push.force


def test_a_step_the_motion_does_not_have_is_an_input_error(robot, motion):
    scenario = _scenario(motion, Push(StepTime(1, 0.0), 0.1, (0.0, 20.0, 0.0)))
    with pytest.raises(ControllerInputError, match=r"the motion has 1 steps \(0 to 0\)"):
        run_motion(scenario, motion, "tracking", robot=robot)


def test_the_simulator_takes_seconds_only():
    with pytest.raises(ControllerInputError, match="a step time is resolved on the executed motion first"):
        ResolvedDisturbances(pushes=(Push(StepTime(0, 0.5), 0.1, (0.0, 20.0, 0.0)),))
