"""launch/zmp_mm_control.launch.py starts the graph of graph.py: the same nodes, executables,
parameter files and parameters as scripts/start for the same choices, and setup.py installs it.

There is no ``launch`` / ``launch_ros`` wheel on PyPI: the test gives the file stand-ins that
record what it builds (``Node(...)`` keyword arguments, declared arguments, the shutdown on the
plant's exit) and runs its ``generate_launch_description()`` and its node function.
"""
import ast
import importlib.util
import sys
import types
from pathlib import Path

import pytest

from zmp_mm_control.graph import LOOP, RESPAWNABLE, RT_PRIORITY, GraphOptions, node_specs
from zmp_mm_control.paths import scenario_path
from zmp_mm_control.scheduling import RT_PRIORITY_ENV

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = ROOT / 'launch' / 'zmp_mm_control.launch.py'


class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context[self.name]


def _stand_ins(monkeypatch):
    names = {'launch': ['LaunchDescription'],
             'launch.actions': ['DeclareLaunchArgument', 'EmitEvent', 'OpaqueFunction',
                                'RegisterEventHandler'],
             'launch.event_handlers': ['OnProcessExit'], 'launch.events': ['Shutdown'],
             'launch.substitutions': [], 'launch_ros': [], 'launch_ros.actions': ['Node']}
    for module, classes in names.items():
        mod = types.ModuleType(module)
        for cls in classes:
            setattr(mod, cls, type(cls, (_Recorded,), {}))
        monkeypatch.setitem(sys.modules, module, mod)
    sys.modules['launch.substitutions'].LaunchConfiguration = _LaunchConfiguration


def _load(monkeypatch):
    _stand_ins(monkeypatch)
    spec = importlib.util.spec_from_file_location('zmp_launch_under_test', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(module, **overrides):
    """The launch actions the file's node function returns for these launch arguments."""
    description = module.generate_launch_description()
    entities = description.args[0]
    declared = {e.kwargs.get('name', e.args[0] if e.args else None): e.kwargs['default_value']
                for e in entities if type(e).__name__ == 'DeclareLaunchArgument'}
    unknown = set(overrides) - set(declared)
    assert not unknown, unknown
    opaque = [e for e in entities if type(e).__name__ == 'OpaqueFunction']
    assert len(opaque) == 1
    return opaque[0].kwargs['function']({**declared, **overrides})


@pytest.mark.parametrize('arguments, options', [
    ({}, GraphOptions(scenario=str(scenario_path('paper')))),
    ({'scenario': 'tipover', 'stability': 'false', 'dob': 'false', 'shaping': 'false',
      'record': 'bags/x', 'duration': '12.5'},
     GraphOptions(scenario=str(scenario_path('tipover')), stability=False, dob=False,
                  zmp_shaping=False, record='bags/x', duration=12.5)),
    ({'realtime': 'true', 'realtime_factor': '0.5', 'scenario': 'none', 'respawn': 'true'},
     GraphOptions(scenario='', realtime=True, extra={'plant': {'realtime_factor': 0.5}},
                  rt_priority=RT_PRIORITY)),
    ({'realtime': 'true', 'rt_priority': '0'}, GraphOptions(scenario=str(scenario_path('paper')),
                                                            realtime=True)),
])
def test_the_launch_file_starts_graph_py_s_nodes(monkeypatch, arguments, options):
    module = _load(monkeypatch)
    actions = _run(module, **arguments)
    nodes = [a for a in actions if type(a).__name__ == 'Node']
    specs = node_specs(options)
    assert [n.kwargs['executable'] for n in nodes] == [s.executable for s in specs]
    respawn = arguments.get('respawn') == 'true'
    for node, spec in zip(nodes, specs, strict=False):
        kw = node.kwargs
        assert kw['package'] == 'zmp_mm_control' and kw['name'] == spec.executable
        assert kw['parameters'] == [*(str(p) for p in spec.params_files), spec.params]
        assert kw['respawn'] == (respawn and spec.executable in RESPAWNABLE)
        # realtime: the loop's nodes under SCHED_FIFO, set by the node from its environment
        assert kw['additional_env'] == ({RT_PRIORITY_ENV: str(spec.rt_priority)}
                                        if spec.rt_priority else None)
    fifo = {s.executable for s in specs if s.rt_priority}
    assert fifo == (set(LOOP) if options.realtime and options.rt_priority else set())
    # the plant's exit shuts the launch down
    handlers = [a for a in actions if type(a).__name__ == 'RegisterEventHandler']
    assert len(handlers) == 1
    on_exit = handlers[0].args[0]
    assert on_exit.kwargs['target_action'] is nodes[[n.kwargs['executable']
                                                     for n in nodes].index('plant')]


def test_the_launch_file_declares_start_s_options_and_is_installed(monkeypatch):
    module = _load(monkeypatch)
    declared = {name for name, _, _ in module.ARGUMENTS}
    assert {'scenario', 'realtime', 'stability', 'dob', 'shaping', 'record', 'duration',
            'gui', 'respawn', 'realtime_factor', 'rt_priority'} == declared
    with pytest.raises(ValueError, match='stability'):
        _run(module, stability='maybe')
    # it imports only what a colcon workspace has: launch, launch_ros and this package
    tree = ast.parse(LAUNCH_FILE.read_text())
    roots = {(node.module or '').split('.')[0] for node in ast.walk(tree)
             if isinstance(node, ast.ImportFrom)}
    roots |= {a.name.split('.')[0] for node in ast.walk(tree) if isinstance(node, ast.Import)
              for a in node.names}
    assert roots <= {'launch', 'launch_ros', 'zmp_mm_control'}, roots
    setup = (ROOT / 'setup.py').read_text()
    assert "'/launch', glob('launch/*.launch.py')" in setup
