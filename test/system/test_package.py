"""package.xml, requirements.txt and the package's imports say the same, with keys rosdep knows;
the node executables are where the docs say; LICENSE is the full Apache-2.0 text; the Foxglove
layout is installed and names topics the graph has."""
from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
import sysconfig
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# pip distribution of requirements.txt -> the package.xml keys that bring it in a ROS
# workspace. Non-ROS keys were looked up in ros/rosdistro rosdep/python.yaml and base.yaml at
# commit 8468e88ccd523427f9131e39d2af0938f1c298b2 (2026-08-22); `pinocchio` is a released ROS
# package of Jazzy (jazzy/distribution.yaml). python3-mcap-pip and python3-pinocchio are no keys.
PIP_TO_KEYS = {
    'ros-jazzy-rclpy': ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'rosgraph_msgs'),
    'ros-jazzy-common-interfaces': ('std_msgs', 'sensor_msgs', 'geometry_msgs', 'nav_msgs',
                                    'trajectory_msgs', 'visualization_msgs',
                                    'diagnostic_msgs'),
    'pybullet': ('python3-pybullet-pip',),
    'pin': ('pinocchio',),
    'numpy': ('python3-numpy',),
    'PyYAML': ('python3-yaml',),
    'mcap': ('mcap-ros2-support',),     # no key of its own; mcap-ros2-support requires it
    'mcap-ros2-support': ('mcap-ros2-support',),
    'rosbags': ('python3-rosbags-pip',),
    'matplotlib': ('python3-matplotlib',),
    'pytest': ('python3-pytest',),
    'hypothesis': ('python3-hypothesis',),
    'setuptools': ('python3-setuptools',),
    'wheel': (),                        # the venv's editable install only; colcon needs none
    # No rosdep keys: the optional live view (foxglove-sdk; websockets and protobuf for its
    # protocol client in the tests), the random-goal benchmark (dask, distributed, tqdm) and
    # the lint tools (ruff, mypy) come from pip in a ROS workspace too (README, colcon).
    'foxglove-sdk': (), 'websockets': (), 'protobuf': (), 'dask': (), 'distributed': (),
    'tqdm': (), 'ruff': (), 'mypy': (),
}
ROSDEP_KEYS = {'python3-pybullet-pip', 'python3-numpy', 'python3-yaml', 'mcap-ros2-support',
               'python3-rosbags-pip', 'python3-matplotlib', 'python3-pytest',
               'python3-hypothesis', 'python3-setuptools'}
# top-level import -> pip distribution
IMPORT_TO_PIP = {
    'numpy': 'numpy', 'yaml': 'PyYAML', 'pinocchio': 'pin', 'pybullet': 'pybullet',
    'mcap': 'mcap', 'mcap_ros2': 'mcap-ros2-support', 'rosbags': 'rosbags',
    'matplotlib': 'matplotlib', 'pytest': 'pytest', 'hypothesis': 'hypothesis',
    'setuptools': 'setuptools', 'foxglove': 'foxglove-sdk', 'websockets': 'websockets',
    'google': 'protobuf', 'dask': 'dask', 'distributed': 'distributed', 'tqdm': 'tqdm',
    **{m: pip for pip, keys in PIP_TO_KEYS.items() if pip.startswith('ros-jazzy-')
       for m in keys},
}
LOCAL = {'zmp_mm_control', 'bag_helpers', 'controller_at_rest', 'demo_runner', 'fault_helpers',
         'soak', 'bench_loop',
         'test_aggressive',
         'synthetic_run'}


def _package_xml() -> dict[str, set[str]]:
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    deps: dict[str, set[str]] = {}
    for tag in ('buildtool_depend', 'build_depend', 'exec_depend', 'depend', 'test_depend'):
        deps[tag] = {e.text.strip() for e in root.findall(tag)}
    return deps


def _requirements() -> set[str]:
    names = set()
    for line in (ROOT / 'requirements.txt').read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            names.add(re.split(r'[\[=<>~!; ]', line, maxsplit=1)[0])
    return names


def _imports(*folders: str) -> set[str]:
    found = set()
    for folder in folders:
        for path in (ROOT / folder).rglob('*.py'):
            for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
                if isinstance(node, ast.Import):
                    found |= {a.name.split('.')[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    found.add(node.module.split('.')[0])
    return found - set(sys.stdlib_module_names) - LOCAL - {'__future__'}


def test_requirements_and_package_xml_agree():
    deps = _package_xml()
    declared = set().union(*deps.values())
    required = _requirements()
    unmapped = required - set(PIP_TO_KEYS)
    assert not unmapped, f'requirements.txt names {unmapped}: add them to PIP_TO_KEYS'
    wanted = {k for pip in required for k in PIP_TO_KEYS[pip]}
    assert wanted - declared == set(), f'package.xml lacks {wanted - declared}'
    assert declared - wanted == set(), f'package.xml declares {declared - wanted}, ' \
        'which no requirement brings'
    non_ros = {k for k in declared if k not in IMPORT_TO_PIP and k != 'pinocchio'}
    assert non_ros <= ROSDEP_KEYS, f'keys not checked against rosdep: {non_ros - ROSDEP_KEYS}'


def test_every_import_is_declared_for_its_use():
    deps = _package_xml()
    required = _requirements()
    runtime = _imports('zmp_mm_control')
    tests = _imports('test', 'bench') - runtime
    for module in sorted(runtime | tests):
        assert module in IMPORT_TO_PIP, f"import '{module}': no pip distribution known"
        pip = IMPORT_TO_PIP[module]
        assert pip in required, f"import '{module}': '{pip}' is not in requirements.txt"
        keys = set(PIP_TO_KEYS[pip])
        if module in PIP_TO_KEYS['ros-jazzy-rclpy'] + PIP_TO_KEYS['ros-jazzy-common-interfaces']:
            keys = {module}                 # a ROS package: its own name
        kind = deps['exec_depend'] if module in runtime else \
            deps['exec_depend'] | deps['test_depend']
        assert keys <= kind, (f"import '{module}' ({'runtime' if module in runtime else 'tests'})"
                              f': package.xml lacks {keys - kind}')
    ros_exec = {k for k in deps['exec_depend'] if k in IMPORT_TO_PIP}
    assert ros_exec <= runtime, f'package.xml runs {ros_exec - runtime}, never imported'
    assert {'rosbags', 'pytest', 'hypothesis'} <= tests


def test_license_is_the_full_apache_2_text():
    text = (ROOT / 'LICENSE').read_text()
    purelib = Path(sysconfig.get_paths()['purelib'])
    canonical = sorted(purelib.glob('ros_common_interfaces-*.dist-info/licenses/LICENSE'))
    assert canonical, 'the Apache-2.0 text shipped with ros-jazzy-common-interfaces is missing'
    assert text == canonical[0].read_text()
    for heading in ('Version 2.0, January 2004', '1. Definitions.',
                    '9. Accepting Warranty or Additional Liability.',
                    'END OF TERMS AND CONDITIONS'):
        assert heading in text


def test_node_executables_are_on_the_scripts_path():
    setup = (ROOT / 'setup.py').read_text()
    nodes = ast.literal_eval(re.search(r'NODES = (\[.*?\])', setup, re.S).group(1))
    lib = Path(sys.prefix) / 'lib' / 'zmp_mm_control'
    out = subprocess.run(
        ['bash', '-c', f'source "{ROOT}/scripts/_bootstrap.sh" && for n in {" ".join(nodes)}; '
         'do command -v "$n"; done'], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    found = out.stdout.split()
    assert [Path(p).name for p in found] == nodes, out.stdout
    # the venv's own (pip's editable install puts console scripts in bin/; setup.cfg's
    # lib/zmp_mm_control is where colcon puts them for ros2 run)
    assert all(Path(p).parent in (lib, Path(sys.prefix) / 'bin') for p in found), (found, lib)


def _graph_topics() -> set[str]:
    text = (ROOT / 'README.md').read_text() + (ROOT / 'docs' / 'conventions.md').read_text()
    return set(re.findall(r'`(/[a-z_/]+)`', text))


def test_foxglove_layout_is_installed_and_names_graph_topics():
    setup = (ROOT / 'setup.py').read_text()
    assert "glob('config/foxglove/*.json')" in setup
    path = ROOT / 'config' / 'foxglove' / 'zmp_mm_control.json'
    layout = json.loads(path.read_text())
    panels = set(layout['configById'])

    def leaves(node):
        if isinstance(node, str):
            return {node}
        return leaves(node['first']) | leaves(node['second'])
    assert leaves(layout['layout']) == panels
    topics = _graph_topics() | {'/tf', '/tf_static'}
    named = set(layout['configById']['3D!robot']['topics'])
    for config in layout['configById'].values():
        named |= {p['value'].split('.', 1)[0] for p in config.get('paths', [])}
    assert named - topics == set(), f'the layout names unknown topics {named - topics}'
    assert {'/robot_description', '/zmp', '/ground_truth/cop', '/com', '/support_polygon',
            '/planned_path', '/stability', '/controller/status'} <= named


@pytest.mark.parametrize('argv', [['--help'], ['topic', 'hz', '--help'],
                                  ['param', 'get', '--help']])
def test_scripts_ros_help(argv):
    out = subprocess.run([str(ROOT / 'scripts' / 'ros'), *argv], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0 and 'usage: scripts/ros' in out.stdout, out.stderr
