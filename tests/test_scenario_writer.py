"""Tests of scenarios.writer: TOML output that reads back to an equal scenario."""

from __future__ import annotations

import tomllib

import pytest

from scenarios.model import (
    BasePose,
    Box,
    BoxOffset,
    Friction,
    Goal,
    Latency,
    Payload,
    Push,
    Scenario,
    SensorNoise,
    Terrain,
)
from scenarios.reader import packaged_scenario_names, parse_scenario, resolve_scenario
from scenarios.step_time import StepTime
from scenarios.writer import scenario_to_toml, toml_value


def test_every_disturbance_kind_round_trips() -> None:
    base = resolve_scenario("stepping_stones")
    scenario = Scenario(
        name=base.name,
        description=base.description,
        robot=base.robot,
        start=base.start,
        goal=base.goal,
        terrain=base.terrain,
        planner={"seed": 0, "time_limit": 10.0},
        disturbances=(
            Push(4.0, 0.2, (0.0, 60.0, 0.0)),
            Push(StepTime(7, 0.25), 0.25, (-100.0, 0.0, 0.0)),
            BoxOffset(3, (0.02, -0.01, 0.0)),
            Friction(0.6),
            Payload(5.0, (0.1, 0.0, 0.05)),
            SensorNoise(base_position_std=0.01, joint_velocity_std=0.05, seed=4),
            Latency(0.02),
        ),
    )
    again = parse_scenario(scenario_to_toml(scenario), source="b.toml")
    assert again == scenario
    assert again.source == "b.toml"
    assert scenario_to_toml(again) == scenario_to_toml(scenario)
    assert "at = { step = 7, phase = 0.25 }" in scenario_to_toml(scenario)


@pytest.mark.parametrize("name", packaged_scenario_names())
def test_packaged_scenarios_round_trip(name: str) -> None:
    scenario = resolve_scenario(name)
    assert parse_scenario(scenario_to_toml(scenario)) == scenario


def test_awkward_values_round_trip_exactly() -> None:
    scenario = Scenario(
        name="awkward",
        description='Quotes " and \\ backslashes,\ttabs, newlines\n, \x7f and ünïcode',
        robot="anymal_c",
        start=BasePose(0.1 + 0.2, -0.0, 0.5, 1e-17),
        goal=Goal(BasePose(1 / 3, 2.0, 0.5, -3.141592653589793), 0.1, 0.2),
        terrain=Terrain(-0.6, False, (Box((0.0, 0.0, -0.15), (1.4, 1.2, 0.3), yaw=0.7, steppable=False),)),
        planner={"seed": 7, "time limit": 1e21, "flag": True, "name": "x"},
        disturbances=(Push(0, 0.5, (1.0, 2.0, 3.0)), Latency(0.5)),
    )
    text = scenario_to_toml(scenario)
    assert parse_scenario(text) == scenario
    assert tomllib.loads(text)["planner"]["time limit"] == 1e21


def test_toml_value_rejects_non_finite() -> None:
    with pytest.raises(ValueError):
        toml_value(float("nan"))
    with pytest.raises(ValueError):
        toml_value({"at": float("inf")})  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        toml_value({1, 2})  # type: ignore[arg-type]
    assert toml_value({"step": 3, "phase": 0.5}) == "{ step = 3, phase = 0.5 }"  # type: ignore[arg-type]
