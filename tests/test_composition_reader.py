"""Composition files (cairn.composition/1): what the reader takes and what it refuses, by key."""

from __future__ import annotations

import pytest

from scenarios.composition import load_composition, parse_composition
from scenarios.errors import ScenarioError

HEAD = 'format = "cairn.composition/1"\nname = "course"\nscenario = "flat"\n'


def test_a_composition_reads_with_its_defaults():
    composition = parse_composition(
        HEAD + '[[motions]]\nmotion = "walk"\n[[motions]]\nmotion = "crouch@2"\ntransition = "time"\n'
        'transition_time = 1\n[[motions]]\nmotion = "turn_left"\ntransition = "auto"\nalign = "world"\n'
    )
    assert [s.motion for s in composition.steps] == ["walk", "crouch@2", "turn_left"]
    assert [s.transition for s in composition.steps] == ["none", "time", "auto"]
    assert composition.steps[1].transition_time == 1.0
    assert [s.align for s in composition.steps] == ["previous", "previous", "world"]
    assert composition.scenario_reference() == "flat"


@pytest.mark.parametrize(
    ("body", "key", "words"),
    [
        ('[[motions]]\nmotion = "walk"\ntransition = "jump"\n', "motions[0].transition", "one of: none"),
        ('[[motions]]\nmotion = "walk"\ntransition = "time"\n', "motions[0].transition_time", "missing"),
        ('[[motions]]\nmotion = "walk"\ntransition_time = 1.0\n', "motions[0].transition_time", "only with"),
        (
            '[[motions]]\nmotion = "walk"\ntransition = "time"\ntransition_time = 11\n',
            "motions[0].transition_time",
            "10",
        ),
        ('[[motions]]\nmotion = "walk"\nalign = "here"\n', "motions[0].align", "one of: previous"),
        ('[[motions]]\nmotion = "walk@x"\n', "motions[0].motion", "NAME@V"),
        ('[[motions]]\nmotion = "walk"\nspeed = 2\n', "motions[0].speed", "unknown key"),
        ("", "motions", "missing"),
    ],
)
def test_bad_compositions_name_the_key(body, key, words):
    with pytest.raises(ScenarioError) as error:
        parse_composition(HEAD + body, source="course.toml")
    message = str(error.value)
    assert message.startswith("course.toml: " + key), message
    assert words in message, message


def test_too_many_motions_and_a_wrong_format_are_refused():
    with pytest.raises(ScenarioError, match="at most 64"):
        parse_composition(HEAD + '[[motions]]\nmotion = "walk"\n' * 65)
    with pytest.raises(ScenarioError, match=r"format.*cairn\.composition/1"):
        parse_composition(HEAD.replace("/1", "/2") + '[[motions]]\nmotion = "walk"\n')


def test_the_scenario_line_may_be_left_out_for_a_running_controller():
    text = 'format = "cairn.composition/1"\nname = "c"\n[[motions]]\nmotion = "walk"\n'
    with pytest.raises(ScenarioError, match="scenario: missing required key"):
        parse_composition(text)
    assert parse_composition(text, require_scenario=False).scenario is None


def test_a_relative_scenario_path_is_taken_from_the_file_folder(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(HEAD.replace('"flat"', '"terrain/course.toml"') + '[[motions]]\nmotion = "walk"\n')
    assert load_composition(path).scenario_reference() == str(tmp_path / "terrain" / "course.toml")
    with pytest.raises(ScenarioError, match="cannot read"):
        load_composition(tmp_path / "missing.toml")
