"""Scenario files: shipped ones load; malformed ones give errors naming file, field and expectation."""

import pytest

from proxemo_sim.sim.scenario import ScenarioError, available_scenarios, load_scenario, with_pedestrian_count

GOOD = """
name = "Test"
[arena]
size = [10.0, 8.0]
[[arena.boxes]]
center = [1.0, 1.0]
size = [1.0, 1.0, 1.0]
[robot]
start = { center = [-4.0, 0.0], size = [1.0, 1.0], yaw = [-10.0, 10.0] }
goal = { center = [4.0, 0.0], size = [1.0, 1.0] }
[[pedestrians]]
count = 3
emotion = "angry"
start = { center = [0.0, -3.0], size = [2.0, 1.0] }
goal = { center = [0.0, 3.0], size = [2.0, 1.0] }
"""


def _write(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def test_shipped_scenarios_load():
    shipped = available_scenarios()
    assert "social_nav" in shipped
    for name in shipped:
        s = load_scenario(name)
        assert s.name and s.arena.size[0] > 0


def test_a_good_file_round_trips(tmp_path):
    s = load_scenario(_write(tmp_path, GOOD))
    assert s.n_pedestrians == 3
    assert s.pedestrians[0].emotions["angry"] == 1.0
    assert s.arena.boxes[0].size == (1.0, 1.0, 1.0)
    assert with_pedestrian_count(s, 7).n_pedestrians == 7


@pytest.mark.parametrize("old, new, field, expected", [
    ('size = [10.0, 8.0]', 'size = [10.0]', "arena.size", "array of 2"),
    ('size = [10.0, 8.0]', 'size = "big"', "arena.size", "array of 2"),
    ('count = 3', 'count = -1', "pedestrians[0].count", "integer from 0 to 64"),
    ('emotion = "angry"', 'emotion = "furious"', "pedestrians[0].emotion", "happy, sad, angry, neutral"),
    ('[robot]', '[robot]\nspeed = 3', "robot", "unknown field"),
    ('goal = { center = [4.0, 0.0], size = [1.0, 1.0] }\n[[ped',
     'goal = { center = [40.0, 0.0], size = [1.0, 1.0] }\n[[ped', "robot.goal", "not inside the arena"),
    ('size = [1.0, 1.0, 1.0]', 'size = [1.0, 0.0, 1.0]', "arena.boxes[0].size", "> 0"),
])
def test_malformed_fields_are_named(tmp_path, old, new, field, expected):
    assert old in GOOD
    path = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    message = str(err.value)
    assert str(path) in message and field in message and expected in message


def test_invalid_toml_and_missing_tables(tmp_path):
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(_write(tmp_path, "name = [unclosed"))
    with pytest.raises(ScenarioError, match="arena: missing table"):
        load_scenario(_write(tmp_path, 'name = "x"'))


def test_unknown_scenario_names_list_the_shipped_ones():
    with pytest.raises(ScenarioError, match="unknown scenario 'nowhere'.*social_nav"):
        load_scenario("nowhere")
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario("/no/such/file.toml")


def test_a_file_cannot_ask_for_more_than_256_pedestrians_in_all(tmp_path):
    group = GOOD[GOOD.index("[[pedestrians]]"):].replace("count = 3", "count = 64")
    text = GOOD[:GOOD.index("[[pedestrians]]")] + group * 5  # 5 groups of 64: each allowed, 320 in all
    with pytest.raises(ScenarioError, match="5 groups of 320 people in all; at most 256"):
        load_scenario(_write(tmp_path, text))
    assert load_scenario(_write(tmp_path, GOOD[:GOOD.index("[[pedestrians]]")] + group * 4)).n_pedestrians == 256
