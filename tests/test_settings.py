"""Planner settings: defaults, overrides and every validation error."""

import pytest

from planner.errors import PlannerSettingsError
from planner.settings import PlannerSettings


def test_defaults_are_valid_and_round_trip_through_a_dict():
    settings = PlannerSettings()
    assert PlannerSettings(**settings.to_dict()) == settings


def test_replace_applies_and_converts_integers_to_floats():
    settings = PlannerSettings().replace({"seed": 3, "time_limit": 5, "planner": "rrt", "stride": None})
    assert settings.seed == 3 and settings.time_limit == 5.0 and isinstance(settings.time_limit, float)
    assert settings.planner == "rrt" and settings.stride == PlannerSettings().stride


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"foo": 1}, "unknown planner setting 'foo'"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "expected an integer"),
        ({"seed": True}, "expected an integer"),
        ({"time_limit": "fast"}, "expected a number"),
        ({"time_limit": True}, "expected a number"),
        ({"time_limit": 0}, "expected a positive number"),
        ({"time_limit": float("nan")}, "expected a positive number"),
        ({"planner": "prm"}, "unknown planner 'prm'"),
        ({"planner": 3}, "expected a string"),
        ({"sample_dt": 0.08}, "at most 0.05"),
        ({"leg_height_min": 0.6}, "leg_height_min"),
        ({"base_height": 0.9}, "base_height"),
        ({"com_margin": 0.01}, "com_margin"),
        ({"nlp_max_iterations": 0}, "nlp_max_iterations"),
        ({"seed": 2**31 - 1}, "seed: expected an integer in 0..2147483646"),
        ({"seed": 18446744073709551616}, "seed"),
        ({"pose_path_checks": 0}, "pose_path_checks: expected an integer in 1..1000000"),
        ({"pose_path_checks": 10**7}, "pose_path_checks"),
        ({"stance_expansions": 10**6}, "stance_expansions"),
        ({"attempts": 0}, "attempts"),
        ({"attempts": 2.0}, "expected an integer"),
        ({"foothold_resolution": 0.001}, "foothold_resolution: expected 0.01 to 0.2 m"),
        ({"stance_weight": 0.5}, "stance_weight: expected 1 to 10"),
        ({"max_torso_tilt": 0.5}, "max_torso_tilt: expected at most 0.35 rad"),
    ],
)
def test_bad_overrides_name_the_key(overrides, message):
    with pytest.raises(PlannerSettingsError, match=message) as error:
        PlannerSettings().replace(overrides, source="scenario.toml: [planner]")
    assert "scenario.toml" in str(error.value)
    assert error.value.exit_code == 2
