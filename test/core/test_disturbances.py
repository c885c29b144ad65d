"""sim.disturbances: the scenario's ``plant: disturbances:`` list, its errors naming the culprit,
and the same list in the plant node's and the in-process runner's parser."""
import pytest
import yaml

from zmp_mm_control.sim.disturbances import Disturbances, Payload, Push
from zmp_mm_control.sim.plant_conditions import plant_conditions
from zmp_mm_control.sim.scenario import ScenarioError, load_scenario

GOAL = {'waypoints': [{'position': [1.0, 0.0, 1.0]}]}


def test_parse_sorts_by_time_and_keeps_the_file_order_at_equal_times():
    d = Disturbances.parse([
        {'payload': {'time': 8, 'mass': 5, 'offset': [0, 0, 0.05]}},
        {'push': {'time': 6.0, 'impulse': [10, 0, 0], 'at': 'tool'}},
        {'push': {'time': 8, 'impulse': [0, -5, 0], 'at': 'base', 'duration': 0.2}},
        {'payload': {'time': 9.5, 'mass': 0}},
    ], 'test.yaml')
    assert d.events == (
        Push(6.0, (10.0, 0.0, 0.0), 'tool', 0.1),
        Payload(8.0, 5.0, (0.0, 0.0, 0.05)),
        Push(8.0, (0.0, -5.0, 0.0), 'base', 0.2),
        Payload(9.5, 0.0, (0.0, 0.0, 0.0)))
    assert d.events[0].force == pytest.approx((100.0, 0.0, 0.0))   # [N] impulse / duration
    assert Disturbances.parse(None) == Disturbances() and not Disturbances.parse([])


@pytest.mark.parametrize('entries, culprit', [
    ('push', 'plant.disturbances must be a list'),
    ([{'shove': {'time': 1}}], 'plant.disturbances[0]'),
    ([{'push': {'time': 1, 'impulse': [1, 0, 0]}, 'payload': {'time': 1, 'mass': 1}}],
     'plant.disturbances[0]'),
    ([{'push': [1, 2]}], 'plant.disturbances[0].push must be a mapping'),
    ([{'push': {'time': 1, 'impulse': [1, 0, 0], 'force': 3}}],
     "plant.disturbances[0].push: unknown keys ['force']"),
    ([{'push': {'impulse': [1, 0, 0]}}], "plant.disturbances[0].push: missing ['time']"),
    ([{'payload': {'time': 1}}], "plant.disturbances[0].payload: missing ['mass']"),
    ([{'push': {'time': -1, 'impulse': [1, 0, 0]}}], 'plant.disturbances[0].push.time'),
    ([{'push': {'time': float('nan'), 'impulse': [1, 0, 0]}}],
     'plant.disturbances[0].push.time'),
    ([{'push': {'time': True, 'impulse': [1, 0, 0]}}], 'plant.disturbances[0].push.time'),
    ([{'push': {'time': 1, 'impulse': [1, 0]}}], 'plant.disturbances[0].push.impulse [N s]'),
    ([{'push': {'time': 1, 'impulse': [1, float('inf'), 0]}}],
     'plant.disturbances[0].push.impulse'),
    ([{'push': {'time': 1, 'impulse': [400, 400, 0]}}], 'above 500 N s'),
    ([{'push': {'time': 1, 'impulse': [1, 0, 0], 'at': 'elbow'}}],
     'plant.disturbances[0].push.at'),
    ([{'push': {'time': 1, 'impulse': [1, 0, 0], 'duration': 0}}],
     'plant.disturbances[0].push.duration'),
    ([{'push': {'time': 1, 'impulse': [1, 0, 0]}},
      {'payload': {'time': 2, 'mass': -1}}], 'plant.disturbances[1].payload.mass'),
    ([{'payload': {'time': 2, 'mass': 60}}], 'plant.disturbances[0].payload.mass'),
    ([{'payload': {'time': 2, 'mass': 1, 'offset': [0, 0, 'x']}}],
     'plant.disturbances[0].payload.offset [m]'),
    ([{'payload': {'time': 2, 'mass': 1, 'offset': [0, 0, 2.0]}}], 'above 1 m'),
])
def test_bad_entries_name_the_index_and_key(entries, culprit):
    with pytest.raises(ValueError) as exc:
        Disturbances.parse(entries, 'bad.yaml')
    assert culprit in str(exc.value)
    assert str(exc.value).startswith('bad.yaml: ')


def test_events_built_in_code_are_validated_too():
    with pytest.raises(ValueError, match=r'disturbances\[0\]\.push\.duration'):
        Disturbances((Push(1.0, (1.0, 0.0, 0.0), 'tool', -0.1),))
    with pytest.raises(ValueError, match=r'disturbances\[0\] is not a Push or Payload'):
        Disturbances(('push',))


def test_the_plant_section_and_the_scenario_give_the_same_disturbances(tmp_path):
    entries = [{'push': {'time': 2.0, 'impulse': [0.0, 5.0, 0.0], 'at': 'base'}},
               {'payload': {'time': 1.0, 'mass': 2.5}}]
    data = {'plant': {'disturbances': entries}, 'goal': GOAL}
    path = tmp_path / 'mine.yaml'
    path.write_text(yaml.safe_dump(data))
    node = plant_conditions(data, str(path)).disturbances
    assert node == load_scenario(str(path)).disturbances
    assert [type(e) for e in node] == [Payload, Push]
    assert plant_conditions({'plant': {}}).disturbances == Disturbances()   # none given

    data['plant']['disturbances'] = [{'push': {'time': 2.0, 'impulse': [0.0, 5.0]}}]
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ScenarioError, match=r'mine\.yaml: plant\.disturbances\[0\]\.push'):
        load_scenario(str(path))


def test_push_while_holding_scenario_loads():
    s = load_scenario('push_while_holding')
    pushes = [e for e in s.disturbances if isinstance(e, Push)]
    assert pushes and all(p.at == 'tool' for p in pushes)
