"""Planner settings: defaults, overrides, every range and every validation error."""

import dataclasses
import re

import pytest

import planner.settings
from planner.errors import PlannerSettingsError
from planner.settings import _INT_RANGES, FLOAT_RANGES, MAX_SEED, MAX_TIME_LIMIT_S, PlannerSettings


def test_defaults_are_valid_and_round_trip_through_a_dict():
    settings = PlannerSettings.for_robot("anymal_c")
    assert PlannerSettings(**settings.to_dict()) == settings


def test_replace_applies_and_converts_integers_to_floats():
    settings = PlannerSettings.for_robot("anymal_c").replace(
        {"seed": 3, "time_limit": 5, "planner": "rrt", "stride": None}
    )
    assert settings.seed == 3 and settings.time_limit == 5.0 and isinstance(settings.time_limit, float)
    assert settings.planner == "rrt" and settings.stride == PlannerSettings.for_robot("anymal_c").stride


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"foo": 1}, "unknown planner setting 'foo'"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "expected an integer"),
        ({"seed": True}, "expected an integer"),
        ({"time_limit": "fast"}, "expected a number"),
        ({"time_limit": True}, "expected a number"),
        ({"time_limit": 0}, r"time_limit: expected a number in \(0, 3600\] s, got 0"),
        ({"time_limit": float("nan")}, r"time_limit: expected a number in \(0, 3600\] s, got nan"),
        ({"planner": "prm"}, "unknown planner 'prm'"),
        ({"planner": 3}, "expected a string"),
        ({"sample_dt": 0.08}, r"sample_dt: expected a number in \[0.005, 0.05\] s, got 0.08"),
        ({"leg_height_min": 0.6}, "leg_height_min"),
        ({"base_height": 0.9}, "base_height"),
        (
            {"com_margin": 0.01},
            r"com_margin: expected a number in \[0.02, 0.2\] m \(at least the validator's",
        ),
        ({"nlp_max_iterations": 0}, "nlp_max_iterations"),
        ({"seed": 2**31 - 1}, "seed: expected an integer in 0..2147483646"),
        ({"seed": 18446744073709551616}, "seed"),
        ({"pose_path_checks": 0}, "pose_path_checks: expected an integer in 1..1000000"),
        ({"pose_path_checks": 10**7}, "pose_path_checks"),
        ({"stance_expansions": 10**6}, "stance_expansions"),
        ({"attempts": 0}, "attempts"),
        ({"attempts": 2.0}, "expected an integer"),
        ({"foothold_resolution": 0.001}, r"foothold_resolution: expected a number in \[0.01, 0.2\] m"),
        ({"stance_weight": 0.5}, r"stance_weight: expected a number in \[1, 10\], got 0.5"),
        ({"max_torso_tilt": 0.5}, r"max_torso_tilt: expected a number in \(0, 0.35\] rad"),
    ],
)
def test_bad_overrides_name_the_key(overrides, message):
    with pytest.raises(PlannerSettingsError, match=message) as error:
        PlannerSettings.for_robot("anymal_c").replace(overrides, source="scenario.toml: [planner]")
    assert "scenario.toml" in str(error.value)
    assert error.value.exit_code == 2


FLOAT_FIELDS = [f.name for f in dataclasses.fields(PlannerSettings) if f.type == "float"]
INT_FIELDS = [f.name for f in dataclasses.fields(PlannerSettings) if f.type == "int"]
# Settings tied to others (leg_height_min < base_height < leg_height_max): their endpoints are tested apart.
_COUPLED = {"leg_height_min", "leg_height_max", "base_height", "reach_forward", "swing_reach_forward"}


def test_every_setting_has_a_documented_range():
    assert set(FLOAT_FIELDS) == set(FLOAT_RANGES)
    assert set(INT_FIELDS) == {"seed", *_INT_RANGES}
    table = planner.settings.__doc__
    for field in dataclasses.fields(PlannerSettings):
        assert re.search(rf"^{field.name} ", table, re.MULTILINE), field.name
    for name, allowed in FLOAT_RANGES.items():
        row = re.search(rf"^{name} +(\S+, \S+)", table, re.MULTILINE).group(1)
        assert row == str(allowed).split(" ")[0] + " " + str(allowed).split(" ")[1], name


@pytest.mark.parametrize("name", FLOAT_FIELDS)
def test_every_float_setting_outside_its_range_is_refused_naming_it_and_the_range(name):
    allowed = FLOAT_RANGES[name]
    below = allowed.low if allowed.open_low else allowed.low / 2
    for value in (below, allowed.high * 1.5, -1.0, float("inf"), float("nan"), True, "1", 10**400):
        with pytest.raises(PlannerSettingsError, match=rf"^options: {name}: expected a number in ") as error:
            PlannerSettings.for_robot("anymal_c").replace({name: value}, source="options")
        assert str(allowed) in str(error.value)
    with pytest.raises(PlannerSettingsError, match=rf"{name}: .*got an integer of 400 digits"):
        PlannerSettings.for_robot("anymal_c").replace({name: 10**399})


@pytest.mark.parametrize("name", sorted(set(FLOAT_FIELDS) - _COUPLED))
def test_the_ends_of_every_float_range_are_accepted(name):
    allowed = FLOAT_RANGES[name]
    low = allowed.low * (1.0 + 1e-9) + (1e-9 if allowed.open_low else 0.0)
    for value in (low, allowed.high):
        assert getattr(PlannerSettings.for_robot("anymal_c").replace({name: value}), name) == value


def test_coupled_reaches_accept_their_whole_range_and_refuse_a_swing_reach_below_the_standing_one():
    settings = PlannerSettings.for_robot("anymal_c").replace(
        {"reach_forward": 1.0, "swing_reach_forward": 1.0}
    )
    assert settings.reach_forward == settings.swing_reach_forward == 1.0
    low = FLOAT_RANGES["reach_forward"].low + 1e-9
    settings = PlannerSettings.for_robot("anymal_c").replace(
        {"reach_forward": low, "swing_reach_forward": low}
    )
    assert settings.swing_reach_forward == low
    for overrides in ({"reach_forward": 0.34}, {"swing_reach_forward": 0.25}):
        with pytest.raises(
            PlannerSettingsError, match="swing_reach_forward: expected at least reach_forward"
        ):
            PlannerSettings.for_robot("anymal_c").replace(overrides)


def test_coupled_leg_heights_accept_their_whole_range():
    settings = PlannerSettings.for_robot("anymal_c").replace(
        {"leg_height_min": 1e-6, "base_height": 1.0, "leg_height_max": 1.0}
    )
    assert settings.leg_height_min == 1e-6 and settings.base_height == 1.0
    for overrides, message in (
        ({"leg_height_max": 1.01}, r"leg_height_max: expected a number in \(0, 1\] m"),
        ({"base_height": 0.0}, r"base_height: expected a number in \(0, 1\] m"),
    ):
        with pytest.raises(PlannerSettingsError, match=message):
            PlannerSettings.for_robot("anymal_c").replace(overrides)


@pytest.mark.parametrize("name", INT_FIELDS)
def test_every_integer_setting_outside_its_range_is_refused_naming_it_and_the_range(name):
    high = MAX_SEED if name == "seed" else _INT_RANGES[name]
    low = 0 if name == "seed" else 1
    assert getattr(PlannerSettings.for_robot("anymal_c").replace({name: high}), name) == high
    for value in (low - 1, high + 1, 10**400):
        with pytest.raises(
            PlannerSettingsError, match=rf"{name}: expected an integer in {low}\.\.{high}, got "
        ):
            PlannerSettings.for_robot("anymal_c").replace({name: value})
    for value in (True, 2.0, "3"):
        with pytest.raises(PlannerSettingsError, match=rf"{name}: expected an integer"):
            PlannerSettings.for_robot("anymal_c").replace({name: value})


def test_a_huge_integer_is_named_by_its_length_not_printed():
    with pytest.raises(PlannerSettingsError, match="got an integer of more than 3999 digits") as error:
        PlannerSettings.for_robot("anymal_c").replace({"pose_path_checks": 16**5000})
    assert len(str(error.value)) < 200


def test_the_constructor_checks_types_too():
    settings = PlannerSettings.for_robot("anymal_c", time_limit=5, sample_dt=0.01)
    assert settings.time_limit == 5.0 and isinstance(settings.time_limit, float)
    assert settings == PlannerSettings.for_robot("anymal_c").replace({"time_limit": 5, "sample_dt": 0.01})
    with pytest.raises(PlannerSettingsError, match="time_limit: expected a number"):
        PlannerSettings.for_robot("anymal_c", time_limit=True)
    with pytest.raises(PlannerSettingsError, match="sample_dt: expected a number"):
        PlannerSettings.for_robot("anymal_c", sample_dt=None)
    with pytest.raises(PlannerSettingsError, match="planner: unknown planner"):
        PlannerSettings.for_robot("anymal_c", planner=["rrt"])


def test_sample_dt_has_a_floor_that_bounds_the_samples():
    for value in (1e-9, 1e-6, 0.004):
        with pytest.raises(PlannerSettingsError, match=r"sample_dt: expected a number in \[0.005, 0.05\] s"):
            PlannerSettings.for_robot("anymal_c").replace({"sample_dt": value}, source="s.toml: [planner]")
    assert PlannerSettings.for_robot("anymal_c").replace({"sample_dt": 0.005}).sample_dt == 0.005


def test_time_limit_is_capped_at_an_hour():
    assert (
        PlannerSettings.for_robot("anymal_c").replace({"time_limit": MAX_TIME_LIMIT_S}).time_limit == 3600.0
    )
    with pytest.raises(
        PlannerSettingsError, match=r"time_limit: expected a number in \(0, 3600\] s, got 3601"
    ):
        PlannerSettings.for_robot("anymal_c").replace({"time_limit": 3601})
