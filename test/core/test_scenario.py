"""sim.scenario: loading scenario files (plant conditions + goal) and running one in-process."""
import numpy as np
import pytest
import yaml

from zmp_mm_control.core.goal_spec import GoalSpec
from zmp_mm_control.core.trajectory import Limits
from zmp_mm_control.sim.model_errors import ModelErrors
from zmp_mm_control.sim.scenario import (
    GENERATOR_BLEND,
    GENERATOR_LIMITS,
    GENERATOR_QUATERNION_TOLERANCE,
    GENERATOR_WORKSPACE,
    ScenarioError,
    goal_of,
    load_scenario,
    run_in_process,
)

PAPER_HOME = (0.0, 0.032, 0.0, 1.286, 0.0, 1.824, 0.0)


def test_paper_scenario():
    s = load_scenario('paper')
    assert s.name == 'paper'
    assert s.initial_arm_positions == PAPER_HOME
    assert s.initial_base_pose == (0.0, 0.0, 0.0)
    assert s.model_errors == ModelErrors.default() and s.model_errors_label == 'default'
    assert isinstance(s.goal, GoalSpec) and not s.goal.relative
    assert len(s.goal.waypoints) == 5
    assert s.goal.waypoints[0].orientation is None
    assert s.limits() == Limits(0.1, 1.0, 50.0, 0.3, 1.0, 50.0)


def test_tipover_scenarios():
    side = load_scenario('tipover')
    assert side.model_errors_label == 'scenario'
    assert 3.0 <= side.model_errors.payload_mass <= 8.0
    assert side.goal.relative
    assert abs(side.goal.waypoints[-1].position[1]) >= 0.4      # carried out to the side
    dash = load_scenario('tipover_dash')
    assert dash.goal.relative
    assert all(wp.time_from_start is not None for wp in dash.goal.waypoints)
    assert dash.limits().linear_acceleration >= 2.0


def test_load_by_path(tmp_path):
    path = tmp_path / 'mine.yaml'
    path.write_text(yaml.safe_dump({'goal': {'waypoints': [{'position': [1, 0, 1]}]}}))
    s = load_scenario(str(path))
    assert s.name == 'mine'
    assert s.initial_arm_positions == (0.0,) * 7      # the plant's default
    assert s.limits() == Limits(**GENERATOR_LIMITS)    # the generator's defaults


def _write(tmp_path, data) -> str:
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return str(path)


GOAL = {'waypoints': [{'position': [1.0, 0.0, 1.0]}]}


@pytest.mark.parametrize('data, culprit', [
    ({'plant': {'initial_arm_positions': [0, 0, 0]}, 'goal': GOAL}, 'initial_arm_positions'),
    ({'plant': {'initial_arm_positions': [0, 0, 0, 'x', 0, 0, 0]}, 'goal': GOAL},
     'initial_arm_positions'),
    ({'plant': {'initial_base_pose': [0, 0]}, 'goal': GOAL}, 'initial_base_pose'),
    ({'plant': {'model_errors': {'payload_mass': -1}}, 'goal': GOAL}, 'payload_mass'),
    ({'plant': {'model_errors': {'payload_mas': 1}}, 'goal': GOAL}, 'payload_mas'),
    ({'plant': {'model_errors': 'lots'}, 'goal': GOAL}, 'model_errors'),
    ({'plant': {'initial_arm': [0] * 7}, 'goal': GOAL}, 'initial_arm'),
    ({'plant': [1, 2], 'goal': GOAL}, "'plant'"),
    ({'plant': {}}, "no 'goal'"),
    ({'goal': {'waypoints': []}}, 'waypoints'),
    ({'goal': {'waypoints': [{'position': [1, 0]}]}}, 'waypoint 0 position'),
    ({'goal': {'waypoints': [{'position': [1, 0, 1], 'speed': 1}]}}, 'speed'),
    ({'goal': {'limits': {'linear_speed': 1}, 'waypoints': [{'position': [1, 0, 1]}]}},
     'linear_speed'),
    ({'goal': {'waypoints': [{'position': [1, 0, 1], 'time_from_start': -1}]}},
     'time_from_start'),
    ('goal: [unclosed', 'not valid YAML'),
    ([1, 2], 'mapping'),
])
def test_bad_scenarios_name_the_culprit(tmp_path, data, culprit):
    path = _write(tmp_path, data)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    assert culprit in str(exc.value)
    assert 'bad.yaml' in str(exc.value)


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match='no_such_scenario'):
        load_scenario('no_such_scenario')


def test_goal_of_keeps_orientations_and_makes_relative_goals_absolute():
    s = load_scenario('tipover_dash')
    start = np.array([0.6, 0.0, 0.9])
    quat = (0.0, 1.0, 0.0, 0.0)
    goal = goal_of(s.goal, start, quat)
    for wp, pt in zip(s.goal.waypoints, goal.points, strict=False):
        np.testing.assert_allclose(pt.positions[0], start + np.array(wp.position))
        assert pt.quaternions[0] == quat
        assert pt.time_from_start_ns == round(wp.time_from_start * 1e9)


def test_generator_defaults_agree_with_the_node():
    """The defaults scenario.py keeps for the generator are the node's parameter defaults."""
    pytest.importorskip('rclpy')
    from zmp_mm_control.nodes.trajectory_generator import parameter_specs
    defaults = {s.name: s.default for s in parameter_specs()}
    for name, value in GENERATOR_LIMITS.items():
        assert defaults[f'limits.{name}'] == value
    assert defaults['workspace.min_height'] == GENERATOR_WORKSPACE['min_height']
    assert defaults['workspace.reach_margin'] == GENERATOR_WORKSPACE['margin']
    assert defaults['workspace.joint_margin'] == GENERATOR_WORKSPACE['joint_margin']
    assert defaults['workspace.reach_band'] == GENERATOR_WORKSPACE['reach_band']
    assert defaults['workspace.bearing_band'] == GENERATOR_WORKSPACE['bearing_band']
    assert defaults['workspace.max_distance'] == GENERATOR_WORKSPACE['max_distance']
    assert defaults['quaternion_tolerance'] == GENERATOR_QUATERNION_TOLERANCE
    assert defaults['blend'] == GENERATOR_BLEND


def test_plant_section_agrees_with_the_plant_node():
    pytest.importorskip('rclpy')
    from zmp_mm_control.sim.plant_conditions import load_plant_conditions
    for name in ('paper', 'tipover'):
        node = load_plant_conditions(name)
        mine = load_scenario(name)
        assert node.initial_arm_positions == mine.initial_arm_positions
        assert (node.model_errors or ModelErrors.default()) == mine.model_errors


def test_run_in_process_starts_at_the_hold_pose():
    """A short piece of the paper scenario: the reference starts at the pose measured at
    t = 0, holds it for `hold`, then the goal starts from it."""
    s = load_scenario('paper')
    loop, log = run_in_process(s, hold=0.2, seconds=0.5, stability=True)
    try:
        a = log.arrays()
    finally:
        loop.close()
    assert a['t'][0] == pytest.approx(0.0, abs=1e-9)
    dt = loop.dt
    n_hold = int(round(0.2 / dt))
    np.testing.assert_allclose(a['ref_position'][:n_hold], np.repeat(
        a['ref_position'][:1], n_hold, axis=0), atol=0)
    np.testing.assert_allclose(a['ref_velocity'][:n_hold], 0.0, atol=0)
    # the hold pose is where the tool was at t = 0 (ground truth, within the model errors)
    assert np.linalg.norm(a['ref_position'][0] - a['ee_position'][0]) < 5e-3
    # the goal starts at `hold` from that pose, toward the first waypoint
    assert loop.goal_start == pytest.approx(0.2, abs=1e-9)
    np.testing.assert_allclose(loop.trajectory.start_state.position, a['ref_position'][0],
                               atol=1e-12)
    assert loop.trajectory.duration == pytest.approx(28.4, abs=0.2)
    assert len(a['t']) == int(round(0.5 / dt))
    # the goal has started moving the reference by the end of the piece
    assert np.linalg.norm(a['ref_velocity'][-1]) > 1e-3
    assert not np.any(a['tipped'])
