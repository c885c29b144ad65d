"""The node graph of one run: which nodes, with which parameters, for a set of options.

One definition shared by ``scripts/start``, ``scripts/demo`` and the whole-system tests, so
that they all run the same system. Each node gets its ``config/<node>.yaml`` and, on top, the
overrides the options imply.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from .launch import NodeProcess, ProcessGraph, ros_args
from .paths import config_path

COMPOSED = 'composed'    # the executable (zmp_mm_control.nodes.composed) of a composed run
# Nodes a supervisor may start again after they exit (scripts/start --respawn, the launch file's
# respawn:=true): they hold no state a new process could not rebuild from the topics.
RESPAWNABLE = ('controller', 'zmp_observer', 'trajectory_generator')

# Topics the recorder leaves out by default: high-rate and only of use to Foxglove users, who
# can add them back with --record-all.
RECORD_EXCLUDE = r'^/(parameter_events|rosout)$'

# What each node of the graph publishes and subscribes to (its own topics; /rosout and
# /parameter_events aside): the lockstep start gate waits for these subscriptions, and for the
# recorder's to every published topic it records (test/system/test_complete_bags.py checks the
# bag's topics against PUBLISHES).
PUBLISHES = {
    'plant': ('/clock', '/joint_states', '/odom', '/ground_truth/ee_pose', '/ground_truth/cop',
              '/ground_truth/external_wrench', '/ground_truth/payload', '/plant/status',
              '/robot_description'),
    'zmp_observer': ('/zmp', '/zmp/classic', '/com', '/stability', '/markers',
                     '/support_polygon', '/zmp_observer/status'),
    'trajectory_generator': ('/planned_trajectory', '/planned_path', '/trajectory_status'),
    'controller': ('/joint_commands', '/reference', '/controller/ee_pose', '/controller/ee_twist',
                   '/controller/base_command', '/controller/base_acceleration',
                   '/controller/status', '/controller/payload'),
}
SUBSCRIBES = {
    'plant': ('/joint_commands',),
    'zmp_observer': ('/joint_states', '/odom'),
    'trajectory_generator': ('/clock', '/joint_states', '/odom', '/goal_trajectory',
                             '/reference', '/controller/status', '/plant/status'),
    'controller': ('/joint_states', '/odom', '/planned_trajectory', '/zmp', '/com',
                   '/plant/status'),
}
# Nodes that run in a process of their own in a composed run too (the viewer must not slow it),
# and in realtime these as well: a goal's planning or a bag chunk's write in the loop's thread
# stalled it past the plant's watchdog
SEPARATE = ('viewer',)
REALTIME_SEPARATE = ('recorder', 'trajectory_generator')
# Every node a graph may hold (scripts/start --param names one of these).
GRAPH_NODES = ('plant', 'zmp_observer', 'trajectory_generator', 'controller', 'recorder',
               'viewer')


@dataclass
class GraphOptions:
    """What a run is: the scenario's plant conditions and the paper's ablations."""
    scenario: str = 'paper'            # name under config/scenarios or a path; '' = none
    realtime: bool = False             # plant on the wall clock (default: lockstep)
    gui: bool = False
    stability: bool = True             # False: --no-stability (base = feed-forward only)
    dob: bool = True                   # False: --no-dob (/zmp is the classic ZMP, eqs. 9-10)
    zmp_shaping: bool = True           # False: --no-shaping (eqs. 28-30 as published)
    duration: float | None = None      # [s sim time] the plant stops (brakes) after it
    record: str | None = None          # bag folder to record to; None: no recorder
    record_all: bool = False
    composed: bool = False             # every node in one process, one executor (nodes/composed.py)
    view: bool = False                 # live 3D view for Foxglove (nodes/viewer.py, docs/view.md)
    view_port: int = 8765
    rt_priority: int = 0               # realtime: SCHED_FIFO priority of the loop's nodes (0: none)
    extra: dict = field(default_factory=dict)   # node -> parameter overrides (tests, tuning)


# realtime: the nodes off the 1 kHz loop run at a lower CPU priority, so that on two cores the
# plant, the observer and the controller are never queued behind them (the generator only
# plans goals). Not the recorder: niced with its autogroup it fell more than its writers'
# history (4 s) behind when a node joined the graph, and lost 40 % of the states
BACKGROUND = ('viewer', 'trajectory_generator')
BACKGROUND_NICE = 10
# realtime: the loop's nodes (the plant's state -> observer -> controller -> plant chain) run
# under SCHED_FIFO at this priority when the launcher asks (scripts/start --realtime does, as
# ros2_control's controller manager runs its loop; docs/speed.md), so no other process delays
# a tick; the nodes fall back to normal scheduling with a warning where it is not permitted
LOOP = ('plant', 'zmp_observer', 'controller')
RT_PRIORITY = 50


@dataclass(frozen=True)
class NodeSpec:
    executable: str
    params: dict
    params_files: tuple
    nice: int = 0          # > 0: a background process (lower CPU priority)
    rt_priority: int = 0   # > 0: its threads under SCHED_FIFO at this priority (realtime)
    own_process: bool = False   # composed: in a process of its own all the same


def node_specs(options: GraphOptions) -> list[NodeSpec]:
    """The graph in start order (stopped in reverse)."""
    mode = 'realtime' if options.realtime else 'lockstep'
    plant = {'mode': mode, 'scenario': options.scenario, 'gui': options.gui}
    if options.duration is not None:
        plant['duration'] = float(options.duration)
    table = [
        ('plant', plant),
        ('zmp_observer', {'use_sim_time': True, 'mode': mode,
                          **({} if options.dob else {'zmp_form': 'classic'})}),
        ('trajectory_generator', {'use_sim_time': True, 'mode': mode}),
        ('controller', {'use_sim_time': True, 'mode': mode, 'use_reference': True,
                        'use_zmp': True, 'stability_enabled': options.stability,
                        'zmp_shaping': options.zmp_shaping}),
    ]
    if options.record:
        recorder = {'use_sim_time': True, 'output': str(options.record),
                    'scenario': Path(options.scenario).stem if options.scenario else 'none'}
        if not options.record_all:
            recorder['exclude_regex'] = RECORD_EXCLUDE
        table.insert(0, ('recorder', recorder))
    if mode == 'lockstep' and options.record:     # the bag holds the run from its first state
        plant['start_gate'] = ' '.join(f'{node}:{topic}' for node, topic
                                       in start_gate(options, [n for n, _ in table]))
    if options.view:
        table.insert(0, ('viewer', {'port': int(options.view_port)}))
    specs = []
    for name, params in table:
        params = {**params, **options.extra.get(name, {})}
        path = config_path(f'{name}.yaml')
        nice = BACKGROUND_NICE if mode == 'realtime' and name in BACKGROUND else 0
        rt = options.rt_priority if mode == 'realtime' and name in LOOP else 0
        own = name in SEPARATE or (mode == 'realtime' and name in REALTIME_SEPARATE)
        specs.append(NodeSpec(name, params, (path,) if path.exists() else (), nice, rt, own))
    return specs


def recorded_topics(options: GraphOptions) -> list[str]:
    """The topics of the graph the recorder of `options` records (PUBLISHES less the
    excluded ones)."""
    import re
    exclude = None if options.record_all else re.compile(RECORD_EXCLUDE)
    return [t for node in PUBLISHES for t in PUBLISHES[node]
            if exclude is None or not exclude.search(t)]


def start_gate(options: GraphOptions, nodes: list[str]) -> list[tuple[str, str]]:
    """(node, topic) subscriptions the lockstep plant waits for before its first state: every
    other node of the graph to its inputs, the recorder to every topic it records."""
    pairs = [(n, t) for n in nodes if n not in ('plant', 'recorder')
             for t in SUBSCRIBES.get(n, ()) if t != '/goal_trajectory']
    if 'recorder' in nodes:
        pairs += [('recorder', t) for t in recorded_topics(options)]
    return pairs


def gate_without(specs: list[NodeSpec], late: tuple) -> list[NodeSpec]:
    """`specs` with the plant's start gate not waiting for the nodes `late` (started later by
    a test, after the first state) nor for the recorder on the topics only they publish."""
    theirs = {t for n in late for t in PUBLISHES.get(n, ())}
    theirs -= {t for n in PUBLISHES if n not in late for t in PUBLISHES[n]}
    out = []
    for spec in specs:
        if spec.executable == 'plant' and spec.params.get('start_gate'):
            kept = [item for item in spec.params['start_gate'].split()
                    if item.partition(':')[0] not in late
                    and not (item.startswith('recorder:') and item.partition(':')[2] in theirs)]
            spec = replace(spec, params={**spec.params, 'start_gate': ' '.join(kept)})
        out.append(spec)
    return out


def composed_args(specs: list[NodeSpec]) -> list[str]:
    """The argv of ``zmp_mm_control.nodes.composed`` for `specs`: per node ``--node NAME`` and
    exactly the ``--ros-args`` its separate process would get."""
    args = []
    for spec in specs:
        args += ['--node', spec.executable, *ros_args(spec.params, spec.params_files)]
    return args


def start_graph(graph: ProcessGraph, options: GraphOptions) -> list[NodeSpec]:
    """Start every node of `options` in `graph`: one process per node, or with
    ``options.composed`` one process (named ``composed``) holding them all."""
    specs = node_specs(options)
    if options.composed:
        start_composed(graph, specs)
    else:
        for spec in specs:
            start_spec(graph, spec)
    return specs


def start_spec(graph: ProcessGraph, spec: NodeSpec) -> NodeProcess:
    return graph.start(spec.executable, params=spec.params, params_files=spec.params_files,
                       nice=spec.nice, rt_priority=spec.rt_priority)


def start_composed(graph: ProcessGraph, specs: list[NodeSpec]) -> NodeProcess:
    for spec in specs:
        if spec.own_process:
            start_spec(graph, spec)
    inside = [s for s in specs if not s.own_process]
    return graph.start(COMPOSED, extra_args=composed_args(inside),
                       rt_priority=max((s.rt_priority for s in inside), default=0))
