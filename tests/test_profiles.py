"""Disturbance profiles: the packaged suite reads; every profile draws valid disturbances, repeatably."""

from __future__ import annotations

import re

import pytest

from scenarios.disturbances import BoxOffset, Push, SensorNoise
from scenarios.errors import ScenarioError
from scenarios.profiles import apply_profile, load_suite, parse_suite, resolve_profile

HEADER = 'format = "cairn.disturbances/1"\n'
ONE = '[[profiles]]\nname = "a"\n[[profiles.disturbances]]\n'


def _suite(body: str):
    return parse_suite(HEADER + body, source="<test>")


def test_the_packaged_suite_covers_every_disturbance_kind(reference_scenario):
    suite = load_suite()
    kinds = {t["kind"] for p in suite.profiles for t in p.disturbances}
    assert kinds == {"push", "box_offset", "friction", "payload", "sensor_noise", "latency"}
    assert "nominal" in suite.names and len(suite.names) >= 15
    for profile in suite.profiles:
        for seed in range(3):
            scenario = apply_profile(reference_scenario, profile, seed, duration_s=45.0)
            assert len(scenario.disturbances) == len(profile.disturbances)


def test_draws_repeat_for_a_seed_and_differ_across_seeds(reference_scenario):
    suite = load_suite()
    profile = suite.get("push_lateral_medium")
    first = resolve_profile(profile, reference_scenario, 3, 45.0)
    assert first == resolve_profile(profile, reference_scenario, 3, 45.0)
    draws = {resolve_profile(profile, reference_scenario, seed, 45.0)[0].at for seed in range(10)}
    assert len(draws) == 10
    (push,) = first
    assert isinstance(push, Push) and 0.1 * 45.0 <= push.at <= 0.9 * 45.0 and abs(push.force[1]) == 120.0


def test_a_misplaced_stone_is_a_steppable_box_away_from_start_and_goal(reference_scenario):
    profile = load_suite().get("stone_misplaced_4cm")
    boxes = set()
    for seed in range(20):
        (offset,) = resolve_profile(profile, reference_scenario, seed, 45.0)
        assert isinstance(offset, BoxOffset)
        box = reference_scenario.terrain.boxes[offset.box]
        assert box.steppable and not box.contains_xy(reference_scenario.start.position[:2])
        assert (
            abs((offset.offset[0] ** 2 + offset.offset[1] ** 2) ** 0.5 - 0.04) < 1e-12
            and offset.offset[2] == 0
        )
        boxes.add(offset.box)
    assert len(boxes) > 3


def test_sensor_noise_without_a_seed_takes_the_runs(reference_scenario):
    suite = _suite(ONE + 'kind = "sensor_noise"\nbase_position_std = 0.01\n')
    (noise,) = resolve_profile(suite.get("a"), reference_scenario, 7, 10.0)
    assert isinstance(noise, SensorNoise) and noise.seed == 7


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ('[[profiles]]\nname = "a"\n[[profiles]]\nname = "a"\n', "duplicate profile names"),
        ('[[profiles]]\nname = "Bad Name"\n', "bad name"),
        ('[[profiles]]\nname = "a"\ncolour = 1\n', "unknown key 'colour'"),
        (
            ONE + 'kind = "earthquake"\n',
            "unknown disturbance kind",
        ),
        (ONE + 'kind = "push"\nstrength = 1\n', "unknown key"),
        (
            ONE + 'kind = "friction"\nvalue = { normal = [1, 2] }\n',
            "bad draw",
        ),
        (
            ONE + 'kind = "friction"\nvalue = { uniform = [2, 1] }\n',
            "lo <= hi",
        ),
        (
            ONE + 'kind = "friction"\nvalue = { fraction = [0, 1] }\n',
            "only for `at`",
        ),
        (ONE + 'kind = "payload"\nmass = "heavy"\n', "string"),
        (
            'description = 3\n[[profiles]]\nname = "a"\n',
            r"description: got an integer \(3\) \(expected a string\)",
        ),
        ("", "no profiles"),
    ],
)
def test_bad_suites_name_what_is_wrong(body, message):
    with pytest.raises(ScenarioError, match=message):
        _suite(body)


def test_a_wrong_format_and_a_missing_file_are_errors(tmp_path):
    with pytest.raises(ScenarioError, match="format"):
        parse_suite('format = "cairn.scenario/1"\n[[profiles]]\nname = "a"\n')
    with pytest.raises(ScenarioError, match="cannot read"):
        load_suite(tmp_path / "missing.toml")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        parse_suite("format = ")


def test_a_drawn_value_out_of_range_is_an_error(reference_scenario):
    suite = _suite(ONE + 'kind = "friction"\nvalue = { uniform = [-2, -1] }\n')
    with pytest.raises(ScenarioError, match="value"):
        resolve_profile(suite.get("a"), reference_scenario, 0, 10.0)


def test_an_unknown_profile_lists_the_known_ones():
    with pytest.raises(ScenarioError, match="one of nominal"):
        load_suite().get("hurricane")


def test_a_scenario_without_stones_cannot_misplace_one(flat_scenario):
    with pytest.raises(ScenarioError, match="no steppable box"):
        resolve_profile(load_suite().get("stone_misplaced_2cm"), flat_scenario, 0, 10.0)


PUSH = 'kind = "push"\nduration = 0.25\nforce = [0.0, 100.0, 0.0]\n'


def test_a_step_time_is_drawn_and_left_for_the_run_to_resolve(flat_scenario):
    profile = _suite(ONE + PUSH + "at = { step = { choice = [3, 4] }, phase = { uniform = [0.2, 0.4] } }\n")
    draws = [resolve_profile(profile.profiles[0], flat_scenario, seed, 20.0)[0].at for seed in range(8)]
    assert {d.step for d in draws} == {3, 4} and all(0.2 <= d.phase <= 0.4 for d in draws)
    (fixed,) = resolve_profile(
        _suite(ONE + PUSH + "at = { step = 5, phase = 0.5 }\n").profiles[0], flat_scenario, 0, 20
    )
    assert fixed.at.step == 5 and fixed.at.phase == 0.5


@pytest.mark.parametrize(
    ("at", "message"),
    [
        ("{ step = 1.5, phase = 0.5 }", "at.step: got float 1.5"),
        ("{ step = 1, phase = 1.0 }", "at.phase: got 1.0"),
        ("{ step = { uniform = [1, 3] }, phase = 0.5 }", "at.step: bad draw"),
        ("{ step = 1, phase = { uniform = [0.5, 1.0] } }", "at.phase: bad uniform range"),
        ("{ step = { choice = [2, -1] }, phase = 0.5 }", "at.step: got integer -1"),
        ("{ step = 1 }", "at: bad draw"),
    ],
)
def test_bad_step_times_in_a_suite_name_what_is_wrong(at, message):
    with pytest.raises(ScenarioError, match=re.escape(message)):
        _suite(ONE + PUSH + f"at = {at}\n")


def test_a_step_time_is_only_a_pushs_at():
    with pytest.raises(ScenarioError, match="only a push's `at`"):
        _suite(ONE + 'kind = "payload"\nmass = { step = 1, phase = 0.5 }\n')


@pytest.mark.parametrize("where", ["scenario", "profile"])
def test_a_fraction_is_of_the_motion_as_executed(flat_scenario, where):
    import dataclasses

    from scenarios.disturbances import TimeScale

    body = ONE + PUSH + "at = { fraction = [0.5, 0.5] }\n"
    scenario = flat_scenario
    if where == "profile":
        body += '[[profiles.disturbances]]\nkind = "time_scale"\nfactor = 2.0\n'
    else:
        scenario = dataclasses.replace(flat_scenario, disturbances=(TimeScale(2.0),))
    push = resolve_profile(_suite(body).profiles[0], scenario, 0, 20.0)[0]
    assert push.at == 5.0  # half of 20 s run twice as fast
    plain = resolve_profile(
        _suite(ONE + PUSH + "at = { fraction = [0.5, 0.5] }\n").profiles[0], flat_scenario, 0, 20
    )
    assert plain[0].at == 10.0
