"""The scripts' environment defaults to localhost-only discovery and honours ROS_DOMAIN_ID."""
import os
import subprocess
from pathlib import Path

from zmp_mm_control.launch import ros_environment

ROOT = Path(__file__).resolve().parents[2]


def test_node_environment_defaults_to_localhost_and_keeps_a_user_choice():
    env = ros_environment(42, base={'PATH': os.environ.get('PATH', '')})
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST' and env['ROS_DOMAIN_ID'] == '42'
    env = ros_environment(7, base={'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'     # an explicit choice is kept


def test_scripts_bootstrap_exports_localhost_unless_told_otherwise():
    boot = ROOT / 'scripts' / '_bootstrap.sh'
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST' in boot.read_text()
    env = {k: v for k, v in os.environ.items() if k != 'ROS_AUTOMATIC_DISCOVERY_RANGE'}
    out = subprocess.run(['bash', '-c', f'source {boot} >/dev/null 2>&1; '
                          'echo "$ROS_AUTOMATIC_DISCOVERY_RANGE"'],
                         env=env, capture_output=True, text=True, cwd=ROOT, timeout=60)
    print(f'scripts/_bootstrap.sh -> ROS_AUTOMATIC_DISCOVERY_RANGE={out.stdout.strip()!r}')
    assert out.stdout.strip().splitlines()[-1] == 'LOCALHOST'
