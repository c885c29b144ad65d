"""scripts/ros against running nodes: topic list / echo / hz, param list / get / set."""
from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from zmp_mm_control.cli.ros import parse_value, rate_figures

TRAFFIC = 'zmp_mm_control.testing.traffic'
RATE = 100.0      # [Hz] the traffic node's tick rate


def _ros(*argv, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'zmp_mm_control.cli.ros', *argv],
                          capture_output=True, text=True, timeout=timeout, env=dict(os.environ))


@pytest.fixture
def running(graph, tmp_path):
    """A traffic node (plant-like topics at RATE) and a recorder (runtime parameters)."""
    traffic = graph.start(TRAFFIC, params={'count': 100000, 'rate': RATE, 'wait_subscribers': 0,
                                           'topics': ['/joint_states', '/odom', '/zmp']})
    recorder = graph.start('recorder', params={'output': str(tmp_path / 'bag'),
                                               'use_sim_time': True})
    return traffic, recorder


def test_rate_figures_and_values():
    f = rate_figures([0.0, 0.01, 0.02, 0.04])
    assert f['rate'] == pytest.approx(1 / (0.04 / 3)) and f['window'] == 4
    assert f['min'] == pytest.approx(0.01) and f['max'] == pytest.approx(0.02)
    assert rate_figures([1.0]) is None
    assert parse_value('0.25') == 0.25 and parse_value('true') is True
    assert parse_value('[1, 2]') == [1, 2] and parse_value('odom') == 'odom'


def test_topic_list_echo_hz(running):
    out = _ros('topic', 'list', '-t', '--wait', '3')
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert '/joint_states [sensor_msgs/msg/JointState]' in lines, out.stdout
    assert '/odom [nav_msgs/msg/Odometry]' in lines, out.stdout

    out = _ros('topic', 'echo', '/joint_states', '--once', '--wait', '20', '--timeout', '60')
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert text.count('\n---') == 1, text
    assert re.search(r'^    sec: \d+$', text, re.M) and re.search(r'^    nanosec: \d+$', text, re.M)
    for line in ('header:', '  stamp:', "  frame_id: ''", 'name:',
                 '- arm_joint_1', '- right_wheel_joint'):
        assert line in text.splitlines(), (line, text)
    assert any(line.startswith('position: [') for line in text.splitlines()), text

    out = _ros('topic', 'echo', '/odom', '-n', '3', '--wait', '20', '--timeout', '60')
    assert out.returncode == 0, out.stderr
    assert out.stdout.count('\n---') == 3, out.stdout
    assert 'child_frame_id: base_link' in out.stdout, out.stdout

    out = _ros('topic', 'hz', '/zmp', '-n', '2', '--wait', '20')
    assert out.returncode == 0, out.stderr
    rates = [float(line.split()[2]) for line in out.stdout.splitlines()
             if line.startswith('average rate:')]
    assert rates and all(0 < r < 10 * RATE for r in rates), out.stdout
    print(f'scripts/ros topic hz /zmp: {rates} Hz (traffic node set to {RATE} Hz)')

    out = _ros('topic', 'echo', '/nope', '--once', '--wait', '1')
    assert out.returncode == 1 and "no publisher of '/nope'" in out.stderr, out


def test_param_list_get_set(running):
    out = _ros('param', 'list', 'recorder', '--wait', '30')
    assert out.returncode == 0, out.stderr
    assert '  flush_interval' in out.stdout.splitlines(), out.stdout
    out = _ros('param', 'get', 'recorder', 'flush_interval')
    assert (out.returncode, out.stdout.strip()) == (0, 'Double value is: 0.5'), out
    out = _ros('param', 'set', '/recorder', 'flush_interval', '0.25')
    assert (out.returncode, out.stdout.strip()) == (0, 'Set parameter successful'), out
    out = _ros('param', 'get', 'recorder', 'flush_interval')
    assert out.stdout.strip() == 'Double value is: 0.25', out
    out = _ros('param', 'set', 'recorder', 'flush_interval', '3.0')     # out of (0, 1]
    assert out.returncode == 1 and "'flush_interval' must be in (0, 1]" in out.stderr, out
    out = _ros('param', 'set', 'recorder', 'depth', '5')                # read at start only
    assert out.returncode == 1 and 'read at start only' in out.stderr, out
    out = _ros('param', 'get', 'recorder', 'topics_nope')
    assert out.returncode == 1 and "no parameter 'topics_nope'" in out.stderr, out
    out = _ros('param', 'get', 'no_such_node', 'x', '--wait', '1')
    assert out.returncode == 1 and "no service '/no_such_node/get_parameters'" in out.stderr
