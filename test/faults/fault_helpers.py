"""Helpers of the fault tests: the run's graph in realtime or lockstep, goals, statuses.

Every fault test starts real node processes (``graph.py``'s graph, one process per node) on the
test's own ROS domain and kills them by pid. Quantities are measured in SIM time from message
stamps, never from the wall clock: these machines are shared and a realtime plant may run
slower than real time (it falls behind honestly, ``overruns``), which changes nothing measured.
"""
from __future__ import annotations

import re
import signal
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped, Transform, TwistStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from zmp_mm_control.graph import GraphOptions, gate_without, node_specs
from zmp_mm_control.ros.common import stamp_to_ns

DT_NS = 1_000_000          # [ns] the plant's default step
# Realtime tests run the plant at a twentieth of real time: sim time per wall time is what a
# realtime plant aims at, and the watchdogs count sim time, so a slower target only gives the
# other processes (on 2 shared cores) the wall time a real robot's computer would have.
RT_FACTOR = 0.05


def ns(msg) -> int:
    return stamp_to_ns(msg.header.stamp)


def status_values(msg) -> dict:
    return {kv.key: kv.value for kv in msg.status[0].values}


# The realtime fault runs: slowed to RT_FACTOR, where two cores keep the whole loop at 1 kHz,
# so that brake latencies and hand-overs are measured to the step (the default publishes the
# state every 4 ms: ros/params.py REALTIME_PERIOD)
REALTIME_1KHZ = {'plant': {'realtime_factor': RT_FACTOR, 'realtime_publish_period': 0.001},
                 'controller': {'realtime_period': 0.001},
                 'zmp_observer': {'realtime_period': 0.001}}
# the same for scripts/start (whose --realtime-factor sets the factor)
REALTIME_1KHZ_ARGS = [arg for node, params in REALTIME_1KHZ.items()
                      for name, value in params.items() if name != 'realtime_factor'
                      for arg in ('--param', f'{node}.{name}={value}')]


def start_run(graph, realtime: bool, extra: dict | None = None, skip=(), record=None,
              remaps: dict | None = None, settle: bool = False, **options):
    """Start the run's node graph (graph.py) as separate processes; returns the specs.

    `settle` False turns the controller's settle gate off: these tests send their goal soon
    after start-up and time their faults from it (the gate would hold it ~3 s of sim time,
    a minute of wall at the slow real-time factors; it has tests of its own)."""
    extra = {k: dict(v) for k, v in (extra or {}).items()}
    if not settle:
        extra.setdefault('controller', {}).setdefault('speed_scaling.settle_timeout', 0.0)
    if realtime:
        for node, params in REALTIME_1KHZ.items():
            for name, value in params.items():
                extra.setdefault(node, {}).setdefault(name, value)
    opts = GraphOptions(realtime=realtime, extra=extra, record=record, **options)
    specs = node_specs(opts)
    for spec in gate_without(specs, tuple(skip)):
        if spec.executable in skip:
            continue
        graph.start(spec.executable, params=spec.params, params_files=spec.params_files,
                    remaps=(remaps or {}).get(spec.executable))
    return specs


def restart(graph, specs, executable: str, name: str):
    """Start `executable` again with exactly the parameters it had (a new process, `name`)."""
    spec = next(s for s in specs if s.executable == executable)
    return graph.start(spec.executable, params=spec.params, params_files=spec.params_files,
                       name=name)


KILLED: set[int] = set()     # pids the tests killed on purpose


def unexpected_dead(graph) -> list[str]:
    """Nodes of `graph` that exited without a test killing them."""
    return [n.name for n in graph.dead() if n.pid not in KILLED]


def kill(node, sig=signal.SIGKILL, timeout: float = 10.0) -> int:
    """Send `sig` to the node's pid and wait for it to exit; its exit code."""
    KILLED.add(node.pid)
    node.send(sig)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        code = node.popen.poll()
        if code is not None:
            return code
        time.sleep(0.02)
    raise AssertionError(f'{node.name} (pid {node.pid}) did not exit after signal {sig}')


def subscribe_all(probe, depth: int = 100000, status_depth: int = 100):
    for topic, msg_type in (('/clock', Clock), ('/joint_states', JointState),
                            ('/joint_commands', JointState), ('/odom', Odometry),
                            ('/ground_truth/ee_pose', PoseStamped),
                            ('/reference', MultiDOFJointTrajectory),
                            ('/zmp', PointStamped),
                            ('/controller/base_command', TwistStamped),
                            ('/controller/status', DiagnosticArray),
                            ('/plant/status', DiagnosticArray)):
        probe.subscribe(topic, msg_type, depth=depth)
    probe.subscribe('/trajectory_status', DiagnosticArray, depth=status_depth, latched=True)


def sim_now(probe) -> int:
    clock = probe.messages.get('/clock') or []
    return stamp_to_ns(clock[-1].clock) if clock else 0


def wait_sim(probe, graph, until_ns: int, timeout: float = 60.0, node=None) -> None:
    ok = probe.spin_until(lambda: sim_now(probe) >= until_ns or bool(unexpected_dead(graph)),
                          timeout)
    dead = unexpected_dead(graph)
    assert ok and sim_now(probe) >= until_ns, (
        f'sim time {sim_now(probe) * 1e-9:.3f} s did not reach {until_ns * 1e-9:.3f} s; '
        f'dead: {dead}\n' + (node.log_text()[-3000:] if node else ''))


def last_status(probe, topic: str) -> dict:
    msgs = probe.messages.get(topic) or []
    return status_values(msgs[-1]) if msgs else {}


def wait_status(probe, topic: str, predicate, timeout: float = 30.0) -> dict:
    def ok():
        msgs = probe.messages.get(topic) or []
        return bool(msgs) and predicate(status_values(msgs[-1]))
    assert probe.spin_until(ok, timeout), f'{topic}: last {last_status(probe, topic)}'
    return last_status(probe, topic)


def hold_reference(probe, timeout: float = 60.0):
    """The controller's current /reference (it holds the tool's pose until a plan comes)."""
    assert probe.spin_until(lambda: len(probe.messages['/reference']) > 0, timeout), \
        'no /reference'
    return probe.messages['/reference'][-1].points[0].transforms[0]


def goal_msg(start: Transform, offset) -> MultiDOFJointTrajectory:
    """A one-waypoint goal: the tool moved by `offset` [m] (odom), orientation kept."""
    goal = MultiDOFJointTrajectory()
    goal.header.frame_id = 'odom'
    goal.joint_names = ['ee_link']
    point = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    tf.translation.x = start.translation.x + offset[0]
    tf.translation.y = start.translation.y + offset[1]
    tf.translation.z = start.translation.z + offset[2]
    tf.rotation = start.rotation
    point.transforms = [tf]
    goal.points = [point]
    return goal


def send_goal(probe, start: Transform, offset, timeout: float = 30.0) -> str:
    """Publish a goal and wait for it to be accepted; its goal id. A NO_STATE rejection (the
    generator has not heard the state yet: its subscription matched late on a loaded machine)
    is answered as a client would, by sending the goal again (up to 10 times, 0.5 s apart)."""
    pub = probe.publisher('/goal_trajectory', MultiDOFJointTrajectory)
    assert probe.wait_matched(pub, readers=1, timeout=20.0)
    for _attempt in range(10):
        seen = len(probe.messages['/trajectory_status'])
        pub.publish(goal_msg(start, offset))
        verdict = {}

        def answered(seen=seen, verdict=verdict):
            for m in probe.messages['/trajectory_status'][seen:]:
                v = status_values(m)
                if v.get('state') in ('accepted', 'executing', 'rejected'):
                    verdict.update(v)
                    return True
            return False
        assert probe.spin_until(answered, timeout), probe.messages['/trajectory_status'][-1:]
        if verdict.get('state') != 'rejected':
            return verdict.get('goal_id')
        assert verdict.get('code') == 'NO_STATE', verdict
        probe.spin_for(0.5)
    raise AssertionError(f'goal rejected NO_STATE 10 times: {verdict}')


def arrays(msgs, field: str) -> tuple[np.ndarray, np.ndarray]:
    """(stamps [ns], values) of JointState messages, by stamp, duplicates dropped."""
    by = {}
    for m in msgs:
        by.setdefault(ns(m), np.asarray(getattr(m, field), float))
    stamps = np.array(sorted(by), dtype=np.int64)
    return stamps, np.array([by[s] for s in stamps])


def ee_track(probe, since_ns: int = 0):
    """(t [s], p (n, 3) [m]) of /ground_truth/ee_pose by stamp, from `since_ns`."""
    by = {}
    for m in probe.messages['/ground_truth/ee_pose']:
        s = ns(m)
        if s >= since_ns:
            p = m.pose.position
            by[s] = (p.x, p.y, p.z)
    stamps = sorted(by)
    return np.array(stamps) * 1e-9, np.array([by[s] for s in stamps])


def goal_end_ns(final: dict) -> int:
    """[ns] sim time a goal ended, from its final /trajectory_status: start_time + duration."""
    return int(round((float(final['start_time']) + float(final['duration'])) * 1e9))


def tool_after_the_end(probe, final: dict, after_ns: int = 300_000_000,
                        timeout: float = 60.0) -> np.ndarray:
    """The ground-truth tool position [m] `after_ns` of sim time after the goal's own end
    (its status: start_time + duration), not after the moment the probe read the verdict: a
    probe that lags its /clock would measure before the goal ended."""
    when = goal_end_ns(final) + after_ns
    assert probe.spin_until(lambda: any(ns(m) >= when for m in
                                        probe.messages['/ground_truth/ee_pose'][-5:]), timeout)
    t, p = ee_track(probe, since_ns=when)
    return p[0]


def plant_statuses(probe) -> list[dict]:
    return [status_values(m) for m in probe.messages['/plant/status']]


def watchdog_brakes(graph) -> list[str]:
    """The plant's log lines of watchdog brakes (a command older than its watchdog_timeout):
    in realtime a stall of the controller longer than that, whatever the cause."""
    return [line for line in graph.nodes['plant'].log_text().splitlines()
            if 'braking at t =' in line and 'older than the watchdog' in line]


def assert_not_tipped(probe, tilt_limit: float = 0.1):
    statuses = plant_statuses(probe)
    assert statuses, 'no /plant/status'
    tipped = [s for s in statuses if s['tipped'] == 'true']
    max_tilt = max(float(s['tilt']) for s in statuses)
    assert not tipped, tipped[0]
    assert max_tilt < tilt_limit, max_tilt
    return max_tilt


def watchdog_command_stamp(reason: str) -> int | None:
    """The command stamp [ns] the plant's watchdog reason names ('stamp 1.234 s')."""
    m = re.search(r'stamp ([0-9.]+) s', reason)
    return int(round(float(m.group(1)) * 1e9)) if m else None


def first_braked_state(s_stamps, s_eff, t_cmd: int, window_ns: int = 60_000_000) -> int:
    """The stamp [ns] of the first state stepped braked after the plant's last command t_cmd.

    After its last command the realtime plant applies that same command (bit-identical
    efforts in consecutive /joint_states) until the watchdog brakes it; braked efforts are the
    brake motors' torques, which change every step while the robot decelerates.
    """
    sel = (s_stamps > t_cmd) & (s_stamps <= t_cmd + window_ns)
    st, ef = s_stamps[sel], s_eff[sel]
    same = np.all(ef[1:] == ef[:-1], axis=1) & (np.diff(st) == DT_NS)
    assert same.any(), 'no held command seen after the last command'
    last_held = np.nonzero(same)[0][-1] + 1
    return int(st[last_held] + DT_NS)


def start_moving(graph, probe, offset) -> tuple[list, str, int]:
    """The realtime graph up, the brakes off, and a goal `offset` [m] from the held tool sent:
    (the node specs, the goal id, the sim time [ns] it was sent at)."""
    specs = start_run(graph, realtime=True)
    subscribe_all(probe)
    start = hold_reference(probe)
    wait_status(probe, '/plant/status', lambda s: s['braking'] == 'false', 60)
    goal_id = send_goal(probe, start, offset)
    return specs, goal_id, sim_now(probe)
