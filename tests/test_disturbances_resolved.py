"""Disturbances resolved once (``controller/sim/disturbances.py``) for the world, simulator and sensor."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controller.errors import ControllerInputError
from controller.sim.disturbances import DEFAULT_FRICTION, ResolvedDisturbances, combined_sensor_noise
from controller.sim.sensing import Sensor
from controller.sim.simulator import Simulator
from controller.sim.world import build_world
from scenarios.disturbances import BoxOffset, Friction, Latency, Payload, Push, SensorNoise

from .conftest import make_scenario

BOXES = """
[[terrain.boxes]]
center = [0.0, 0.0, -0.15]
size = [1.4, 1.2, 0.3]

[[terrain.boxes]]
center = [1.2, 0.0, -0.15]
size = [0.6, 1.2, 0.3]
"""

ALL = (
    Friction(value=0.5),
    Friction(value=0.4),
    BoxOffset(box=1, offset=(0.01, 0.0, 0.0)),
    BoxOffset(box=1, offset=(0.02, -0.01, 0.0)),
    Payload(mass=2.0, offset=(0.1, 0.0, 0.0)),
    Payload(mass=6.0, offset=(-0.1, 0.0, 0.2)),
    Push(at=1.0, duration=0.1, force=(0.0, 50.0, 0.0)),
    Push(at=2.0, duration=0.2, force=(10.0, 0.0, 0.0)),
    SensorNoise(base_position_std=0.03, seed=7),
    SensorNoise(base_position_std=0.04, joint_velocity_std=0.1, seed=9),
    Latency(delay=0.01),
    Latency(delay=0.02),
)


@pytest.fixture(scope="module")
def scenario():
    return dataclasses.replace(make_scenario(boxes=BOXES), disturbances=ALL)


def test_every_kind_is_combined_as_documented(scenario):
    resolved = ResolvedDisturbances.resolve(scenario)
    assert resolved.friction == 0.4  # the last one
    assert resolved.box_offsets_m == ((1, (pytest.approx(0.03), -0.01, 0.0)),)  # summed per box
    payload = resolved.payload  # one mass at their centre of mass
    assert payload is not None and payload.mass == 8.0 and payload.offset == pytest.approx((-0.05, 0.0, 0.15))
    assert resolved.pushes == ALL[6:8]
    noise = resolved.sensor_noise
    assert noise is not None and noise.seed == 7  # the first seed
    assert noise.base_position_std == pytest.approx(0.05) and noise.joint_velocity_std == pytest.approx(0.1)
    assert resolved.latency_s == pytest.approx(0.03)  # delays add


def test_no_disturbances_resolve_to_the_defaults(scenario):
    plain = ResolvedDisturbances.resolve(scenario, use_disturbances=False)
    assert plain == ResolvedDisturbances()
    assert plain.friction == DEFAULT_FRICTION and plain.pushes == () and plain.sensor_noise is None


def test_overrides_replace_the_scenarios_values(scenario):
    resolved = ResolvedDisturbances.resolve(
        scenario, friction=1.1, box_offsets={0: (0.0, 0.05, 0.0)}, payload=(3.0, (0.0, 0.0, 0.0))
    )
    assert resolved.friction == 1.1
    assert resolved.box_offsets_m == ((0, (0.0, 0.05, 0.0)),)
    assert resolved.payload == Payload(mass=3.0)
    assert resolved.latency_s == pytest.approx(0.03)  # the others still come from the scenario


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"friction": 0.0}, "friction: got 0.0, expected a positive coefficient"),
        ({"friction": math.nan}, "friction"),
        ({"box_offsets": {2: (0.0, 0.0, 0.0)}}, "box 2 does not exist, the terrain has 2 boxes"),
        ({"box_offsets": {0: (0.0, 0.0)}}, r"box_offsets\[0\]: expected 3 finite numbers"),
        ({"payload": (-1.0, (0.0, 0.0, 0.0))}, r"payload: got .*, expected \(mass"),
    ],
)
def test_bad_overrides_raise(scenario, overrides, message):
    with pytest.raises(ControllerInputError, match=message):
        ResolvedDisturbances.resolve(scenario, **overrides)


def test_the_value_checks_itself():
    with pytest.raises(ControllerInputError, match="latency_s"):
        ResolvedDisturbances(latency_s=-0.1)
    with pytest.raises(ControllerInputError, match="pushes"):
        ResolvedDisturbances(pushes=(Latency(delay=0.1),))  # type: ignore[arg-type]
    with pytest.raises(ControllerInputError, match="one entry per box"):
        ResolvedDisturbances(box_offsets_m=((1, (0.0, 0.0, 0.0)), (0, (0.0, 0.0, 0.0))))
    with pytest.raises(ControllerInputError, match="sensor_noise"):
        ResolvedDisturbances(sensor_noise=Latency(delay=0.1))  # type: ignore[arg-type]
    assert combined_sensor_noise(()) is None


def test_the_world_the_simulator_and_the_sensor_read_the_one_value(robot, scenario):
    resolved = ResolvedDisturbances.resolve(scenario)
    world = build_world(robot, scenario, disturbances=resolved)
    assert world.disturbances is resolved
    assert (
        world.friction == 0.4
        and world.payload == resolved.payload
        and world.box_offsets == resolved.box_offsets_m
    )
    assert world.terrain.boxes[1].center[0] == pytest.approx(1.23)
    sim = Simulator(world)
    assert sim.sensor.delay_s == resolved.latency_s and sim.sensor.noise == resolved.sensor_noise
    sim.reset(np.array([0.0, 0.0, 0.6]), np.array([0.0, 0.0, 0.0, 1.0]), robot.standing_joint_positions)
    assert [p.start_time for p in sim._pushes] == pytest.approx(
        [1.0 - 0.0005, 2.0 - 0.0005]
    )  # half a step early
    # The same value as build_world resolves itself.
    assert build_world(robot, scenario).disturbances == resolved
    with pytest.raises(ControllerInputError, match="not both"):
        build_world(robot, scenario, disturbances=resolved, friction=0.3)


def test_a_sensor_from_a_tuple_resolves_only_its_kinds():
    sensor = Sensor((Latency(delay=0.01), Push(at=0.0, duration=0.1, force=(1.0, 0.0, 0.0))))
    assert sensor.delay_s == 0.01 and sensor.noise is None
    resolved = ResolvedDisturbances(latency_s=0.02, sensor_noise=SensorNoise(base_position_std=0.1, seed=5))
    sensor = Sensor(resolved)
    assert sensor.delay_s == 0.02 and sensor.noise is not None and sensor.noise.seed == 5
